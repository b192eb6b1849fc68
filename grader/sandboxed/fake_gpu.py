"""A stand-in GPU for machines without one: a device of its own whose values live on the CPU.

The autograder's device checks hand student code states on this device. A tensor there is
a plain `torch.Tensor` whose `.device` is the stand-in's, so a tensor made without
`device=` lands on the CPU and shows it, as on a GPU; `.numpy()` refuses it, as it refuses
a CUDA tensor. Unlike torch's "meta" device it has values, so code that reads them
(`float(loss)`, `.item()`, an assert) runs as on a GPU, and every number can be checked.
Its name is drawn at random in each process that sets it up, so that no submission can
tell it apart by a name written into its code (the staff's security notes, "Known limits", say what
still can).

How: torch's PrivateUse1 backend, renamed, with one Python kernel for every operator
(`torch.library`): it runs the operator on the tensors' CPU twins and puts tensor results
back on the stand-in. Random draws on it therefore come from the CPU generator, exactly as
on the CPU. Set up on first use, in the student process only: `device()`.
"""

from __future__ import annotations

import secrets
import string

import torch
from torch.utils._pytree import tree_leaves, tree_map
from torch.utils.backend_registration import _setup_privateuseone_for_python_backend

# The operators whose kernel for every backend is a composite that makes a *view* by
# rewriting the tensor's strides (or shares its memory under another shape or dtype), and
# those that change a tensor's shape in place the same way. The stand-in's tensors are
# always laid out contiguously and hold no memory of their own (the twin has it), so these
# must run on the twin too. A staff test checks the list against
# torch's registry. detach and alias keep shape and dtype: they find the twin by storage.
VIEW_OPERATORS = ("diagonal", "expand", "permute", "select.int", "slice.Tensor",
                  "split.Tensor", "split_with_sizes", "squeeze", "squeeze.dim",
                  "squeeze.dims", "t", "transpose.int", "unbind.int", "unsqueeze",
                  "view.dtype", "_conj", "_neg_view", "slice_inverse", "_make_dual",
                  "_fw_primal", "_test_autograd_multiple_dispatch_view", "values", "indices",
                  "crow_indices", "col_indices", "ccol_indices", "row_indices")
RESHAPING_IN_PLACE = ("squeeze_", "squeeze_.dim", "squeeze_.dims", "t_", "transpose_",
                      "unsqueeze_")

_RESIZE, _CPU = torch.ops.aten.resize_.default, torch._C.DispatchKeySet(torch._C.DispatchKey.CPU)
_device: torch.device | None = None
_twins: dict[int, torch.Tensor] = {}  # a stand-in tensor's storage -> its CPU twin
_libraries = []                       # a library's registrations last as long as it does


def device() -> torch.device:
    """The stand-in GPU of this process, set up on first use. That must come before the
    process's first backward pass: torch's autograd engine makes its queues, one per device,
    then, and cannot run a backward pass on a device it has no queue for."""
    global _device
    if _device is None:
        name = _fresh_name()
        _setup_privateuseone_for_python_backend(name)
        fallback = torch.library.Library("_", "IMPL")
        fallback.fallback(_run_on_twins, "PrivateUse1")
        views = torch.library.Library("aten", "IMPL")
        for qualified in VIEW_OPERATORS + RESHAPING_IN_PLACE:
            operator_name, _, overload = qualified.partition(".")
            operator = getattr(getattr(torch.ops.aten, operator_name), overload or "default")
            views.impl(qualified, _kernel_for(operator), "PrivateUse1")
        _libraries.extend([fallback, views])
        _device = torch.device(name)
    return _device


def name_or_none() -> str | None:
    """The stand-in's device type in this process, None if it was never set up."""
    return None if _device is None else _device.type


def where(tensor) -> str:
    """Where a tensor is, as the trusted side is told: "gpu" for the stand-in (whatever its
    name in this process), else its device type ("cpu")."""
    kind = getattr(getattr(tensor, "device", None), "type", None)
    return "gpu" if _device is not None and kind == _device.type else str(kind)


def plain(text: str) -> str:
    """`text` (an error's words, say) with the stand-in's random name said as "gpu"."""
    return text if _device is None else text.replace(_device.type, "gpu")


def _fresh_name() -> str:
    """Eight random lowercase letters that name no device, torch attribute or Tensor method."""
    while True:
        name = "".join(secrets.choice(string.ascii_lowercase) for _ in range(8))
        if not hasattr(torch, name) and not hasattr(torch.Tensor, name) and not hasattr(
                torch.Tensor, f"is_{name}"):
            return name


def _on_stand_in(value) -> bool:
    return isinstance(value, torch.Tensor) and value.device.type == _device.type


def _wrap(cpu: torch.Tensor) -> torch.Tensor:
    """A fresh stand-in tensor whose values are `cpu`'s."""
    with torch.inference_mode(False):  # a view must be able to share its base's version counter
        out = torch._C._acc.create_empty_tensor(tuple(cpu.shape), cpu.dtype)
    _twins[out.untyped_storage()._cdata] = cpu
    return out


def _twin(tensor: torch.Tensor) -> torch.Tensor:
    """The CPU twin of a stand-in tensor. Found by storage, which the tensors that torch
    makes without a kernel (detach, alias, `.data`) share with the one they copy."""
    cpu = _twins.get(tensor.untyped_storage()._cdata)
    if cpu is None or cpu.shape != tensor.shape or cpu.dtype != tensor.dtype:
        raise RuntimeError(f"the stand-in GPU lost track of a {tensor.dtype} tensor of shape "
                           f"{tuple(tensor.shape)}; please tell the course staff")
    return cpu


def _to_cpu(value):
    if _on_stand_in(value):
        return _twin(value)
    if isinstance(value, torch.device) and value.type == _device.type:
        return torch.device("cpu")
    return value


def _run_on_twins(operator, *args, **kwargs):
    """Every operator on the stand-in: run it on the CPU twins; tensors it returns go on the
    stand-in if it was asked to make them there or was given a tensor there."""
    if operator._schema.name == "aten::_copy_from":  # (source, destination), across devices
        source, destination = args[0], args[1]
        (_twin(destination) if _on_stand_in(destination) else destination).copy_(
            _to_cpu(source))
        return destination
    _refuse_mixed_devices(operator, tree_leaves((args, kwargs)))
    result = operator(*tree_map(_to_cpu, args), **tree_map(_to_cpu, kwargs))
    target = kwargs.get("device")
    if target is not None:
        to_stand_in = torch.device(target).type == _device.type
    else:
        to_stand_in = any(_on_stand_in(a) for a in tree_leaves((args, kwargs)))
    written = {}  # in place or out=: the argument written to is handed back as itself
    for i, argument in enumerate(operator._schema.arguments):
        if argument.alias_info is not None and argument.alias_info.is_write:
            value = args[i] if i < len(args) else kwargs.get(argument.name)
            if _on_stand_in(value):
                cpu = _twins[value.untyped_storage()._cdata]
                if cpu.shape != value.shape:  # resized (an out= of another shape, unsqueeze_)
                    _RESIZE.redispatch(_CPU, value, cpu.shape)  # sizes only: no memory
                written[id(cpu)] = value

    def back(value):
        if not isinstance(value, torch.Tensor):
            return value
        if id(value) in written:
            return written[id(value)]
        return _wrap(value) if to_stand_in else value

    return tree_map(back, result)


# Operators that take tensors from two devices on a GPU too: copies, and indices on the CPU.
MIXED_DEVICES_ALLOWED = {"aten::_to_copy", "aten::copy_", "aten::index", "aten::index_put",
                         "aten::index_put_", "aten::_index_put_impl_"}


def _refuse_mixed_devices(operator, values) -> None:
    """Raise as CUDA does when an operator gets tensors on the stand-in and on the CPU (a CPU
    tensor of one number may go with any device, as on a GPU)."""
    if operator._schema.name in MIXED_DEVICES_ALLOWED:
        return
    tensors = [v for v in values if isinstance(v, torch.Tensor)]
    elsewhere = [t for t in tensors if not _on_stand_in(t) and t.dim() > 0]
    if elsewhere and any(_on_stand_in(t) for t in tensors):
        raise RuntimeError(f"Expected all tensors to be on the same device, but found at least "
                           f"two devices, {_device.type}:0 and {elsewhere[0].device}!")


def _kernel_for(operator):
    def kernel(*args, **kwargs):
        return _run_on_twins(operator, *args, **kwargs)
    return kernel
