"""The stand-in GPU (grader/sandboxed/fake_gpu.py): a device of its own that behaves as a GPU
does for what student code does with it, with its values on the CPU."""

import numpy as np
import pytest
import torch

from grader.sandboxed import fake_gpu


@pytest.fixture(scope="module")
def gpu():
    return fake_gpu.device()


def test_every_composite_view_operator_runs_on_the_twins():
    # A view that torch makes by rewriting strides would read the wrong memory: every
    # operator whose only kernel is such a composite must be in the list.
    views = set()
    for name in torch._C._dispatch_get_all_op_names():
        if not name.startswith("aten::") or not torch._C._dispatch_has_kernel_for_dispatch_key(
                name, "CompositeExplicitAutograd"):
            continue
        operator_name, _, overload = name[6:].partition(".")
        operator = getattr(getattr(torch.ops.aten, operator_name), overload or "default")
        if any(r.alias_info is not None and not r.alias_info.is_write
               for r in operator._schema.returns):
            views.add(name[6:])
    assert views - {"detach", "alias", "lift_fresh"} == set(fake_gpu.VIEW_OPERATORS)


def test_a_tensor_there_is_a_plain_tensor_on_a_device_of_its_own(gpu):
    x = torch.arange(6.0).reshape(2, 3).to(gpu)
    assert type(x) is torch.Tensor and x.device.type == gpu.type
    assert gpu.type not in ("cpu", "meta", "cuda") and not x.is_cuda and not x.is_meta
    assert fake_gpu.where(x) == "gpu" and fake_gpu.where(x.cpu()) == "cpu"
    with pytest.raises(TypeError, match="numpy"):
        x.numpy()
    assert fake_gpu.plain(f"a tensor on {gpu.type}:0") == "a tensor on gpu:0"


def test_views_share_their_values_with_their_base(gpu):
    x = torch.arange(12.0).reshape(3, 4).to(gpu)
    np.testing.assert_array_equal(x.t()[1].cpu(), [1, 5, 9])
    np.testing.assert_array_equal(x[:, 1:3].T[0].cpu(), [1, 5, 9])
    x[:, 0] = -1.0
    x.view(-1)[1] += 100
    np.testing.assert_array_equal(x.cpu()[0], [-1, 101, 2, 3])
    y = torch.zeros(3, device=gpu)
    y.unsqueeze_(0)
    assert y.shape == (1, 3) and y.cpu().shape == (1, 3)
    out = torch.empty(0, device=gpu)
    torch.abs(-torch.ones(2, 2, device=gpu), out=out)
    assert out.shape == (2, 2) and out.cpu().sum() == 4


def test_it_refuses_to_mix_devices_as_a_gpu_does(gpu):
    x = torch.ones(3, device=gpu)
    with pytest.raises(RuntimeError, match="same device"):
        x + torch.ones(3)
    np.testing.assert_array_equal((x * torch.tensor(2.0)).cpu(), [2, 2, 2])  # a CPU scalar may
    np.testing.assert_array_equal(x[torch.tensor([0, 2])].cpu(), [1, 1])     # CPU indices too


def test_its_draws_are_the_cpus(gpu):
    # Its backward passes are checked in a student process (staff/tests/grader/test_tasks.py): this one
    # ran backward passes before it set the stand-in up, which the autograd engine refuses.
    torch.manual_seed(3)
    on_gpu = torch.randn(5, device=gpu).cpu()
    torch.manual_seed(3)
    assert torch.equal(on_gpu, torch.randn(5))
    offset = torch.nn.Parameter(torch.tensor(0.5))
    loss = ((torch.ones(4, device=gpu) + offset.to(gpu)) ** 2).mean()
    assert fake_gpu.where(loss) == "gpu" and loss.requires_grad and float(loss.detach()) == 2.25


def test_modules_and_inference_mode_work_there(gpu):
    layer = torch.nn.Linear(4, 2).to(gpu)
    with torch.inference_mode():
        out = layer(torch.ones(3, 4, device=gpu)).detach().clone()
    assert fake_gpu.where(out) == "gpu" and out.cpu().shape == (3, 2)
    assert bool(torch.isfinite(out).all()) and len(out.tolist()) == 3
