"""How a flow policy's queries run: a frozen copy of its U-Net, and the temperature of the
noise its samples start from.

`flow.FlowMatchingPolicy.predict` samples with the student's `euler_sample`, which calls
the policy `num_steps` times per query; the policy's forward hands each call to
`Sampling.velocity`. Outside a query (training, with gradients; the autograder's calls)
that is the U-Net itself. Inside one it is:

- the U-Net traced and frozen with TorchScript, on the CPU in eval mode: the same
  function in about a third of the time at batch 1 (a DAgger rollout's) and three
  quarters at batch 100 (the evaluator's), as no Python runs between its operators;
- with a temperature other than 1, a start from temperature * x0 instead of x0. The
  student's loop draws x0 and steps x <- x + dt * v itself, so the start cannot change;
  instead, at a row's first step (t = 0) the velocity is v(temperature * x0, 0) +
  (temperature - 1) * x0 / dt, with dt = 1 / num_steps, and the step lands where a step
  from temperature * x0 would. 0 is a deterministic start at x0 = 0; 1 is plain sampling.
"""

from __future__ import annotations

import contextlib
import warnings

import torch
from torch import nn


class Sampling:
    """A flow policy's queries: which U-Net they run, and where their samples start.

    Attributes:
        temperature: the scale of the noise the samples start from (1: plain sampling).
    """

    def __init__(self, temperature: float = 1.0):
        self.temperature = temperature
        self._frozen = None  # (the weights' key, the frozen copy of the U-Net)
        self._query = None   # while a query runs: (its U-Net, its Euler steps)

    @contextlib.contextmanager
    def query(self, unet: nn.Module, num_steps: int):
        """While it lasts, `velocity` answers the Euler steps of one query of `num_steps`."""
        self._query = unet, num_steps
        try:
            yield
        finally:
            self._query = None

    def velocity(self, unet: nn.Module, x_t: torch.Tensor, t: torch.Tensor,
                 states: torch.Tensor) -> torch.Tensor:
        """`unet`'s velocity float32 (B, T) at x_t (B, T), t (B,), states (B, S), computed
        as a query computes it (the module docstring); outside a query, `unet` itself."""
        if self._query is None or torch.is_grad_enabled():  # not a query: training's calls
            return unet(x_t, t, states)
        fast = self.query_unet(unet, (x_t[:1], t[:1], states[:1]))
        if self.temperature == 1.0:
            return fast(x_t, t, states)
        first = (t == 0)[:, None]                                # (B, 1): rows at their first step
        start = torch.where(first, self.temperature * x_t, x_t)  # (B, T)
        return fast(start, t, states) + (start - x_t) * self._query[1]  # * num_steps is / dt

    def query_unet(self, unet: nn.Module, example: tuple) -> nn.Module:
        """The U-Net a query runs, with `unet`'s inputs and outputs.

        On the CPU in eval mode, `unet` traced on `example` (x_t, t, states of one row) and
        frozen: its weights become constants. The copy is rebuilt (about 0.1 s) whenever a
        weight has changed, as an optimiser step between DAgger rounds changes them in
        place: the key is each parameter's and buffer's data pointer and in-place version
        counter. In training mode or on another device, `unet` itself.
        """
        weights = [*unet.parameters(), *unet.buffers()]
        if unet.training or weights[0].device.type != "cpu":
            return unet
        key = [(w.data_ptr(), w._version) for w in weights]
        if self._frozen is None or self._frozen[0] != key:
            self._frozen = key, frozen_copy(unet, example)
        return self._frozen[1]

    def __getstate__(self) -> dict:
        # A TorchScript module does not pickle (torch.save(policy), multiprocessing): the
        # copy is left out, and rebuilt at the next query.
        return {**self.__dict__, "_frozen": None, "_query": None}


def frozen_copy(unet: nn.Module, example: tuple) -> torch.jit.ScriptModule:
    """`unet`, called as (x_t (B, T), t (B,), states (B, S)), traced on `example` (such
    inputs) and frozen; the copy takes any batch size."""
    # TorchScript is deprecated, and no API that replaces it serves here: torch.compile
    # needs a C++ compiler (students' laptops may lack one) and compiles for many seconds,
    # and torch.export's program runs no faster than the U-Net itself. Only these two
    # warnings are silenced: the deprecation, and the trace's note that group_norm's check
    # of the batch size is fixed at trace time (the trace holds for any batch size).
    with torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", r"`torch\.jit\.\w+` is deprecated", DeprecationWarning)
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(unet, example, check_trace=False))
