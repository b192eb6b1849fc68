"""Problem 2: flow matching over action chunks.

A small conditional 1D U-Net (after Diffusion Policy's `ConditionalUnet1D`) predicts the
velocity that carries Gaussian noise to an expert action chunk, conditioned on the state
and the flow time. Sampling integrates that velocity with Euler steps. Unlike the MSE
regression of Problem 1, a sample lands in *one* mode ("upper gap" or "lower gap"), so
the policy survives hard mode.

Actions live in [0, 1]; the flow works on them rescaled to [-1, 1] (`to_flow_space`), the
scale of the N(0, I) noise.

Edit:
    flow_matching_loss
    euler_sample
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from torch import nn

from provided.chunks import ACTION_CHUNK
from provided.policy import ChunkPolicy
from provided.settings import FLOW
from provided.training import LossCurve, Schedule, fit

TIME_EMBED_SCALE = 100.0  # flow time t in [0, 1] is embedded as t * 100, as diffusion steps
STATE_OCTAVES = 6         # the state enters as Fourier features at frequencies pi * 2^0..2^5
EULER_STEPS = 20          # Euler steps per sampled chunk (model calls per policy query)
# U-Net channels per resolution (Diffusion Policy's default is (256, 512, 1024)). (16, 32)
# holds hard mode's band as (32, 64) did, at about half the time per training step and
# 0.6x per query (benchmarks/README.md, "Flow matching in half the time").
DOWN_DIMS = (16, 32)


def to_flow_space(actions: torch.Tensor) -> torch.Tensor:
    """Map actions from [0, 1] to the flow's [-1, 1]. Any shape."""
    return 2.0 * actions - 1.0


def from_flow_space(x: torch.Tensor) -> torch.Tensor:
    """Map flow samples back to action units (inverse of `to_flow_space`). Not clamped."""
    return 0.5 * (x + 1.0)


class SinusoidalTimeEmbedding(nn.Module):
    """t (B,) -> (B, dim): sines and cosines of t at geometrically spaced frequencies."""

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / (half - 1))
        angles = t[:, None] * freqs[None, :]  # (B, half)
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class Conv1dBlock(nn.Module):
    """Conv1d -> GroupNorm -> SiLU, keeping the length.

    SiLU where Diffusion Policy has Mish, here and in every block: the two curves are
    alike, and torch's CPU Mish took a fifth of the training time and a third of the
    evaluation time in the profile; SiLU saves a quarter of each training step
    (benchmarks/README.md).
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int = 8):
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, out_channels),
            nn.SiLU(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks with FiLM in between: the condition sets a per-channel scale and bias.

    x (B, in_channels, T), cond (B, cond_dim) -> (B, out_channels, T).
    """

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int):
        super().__init__()
        self.conv1 = Conv1dBlock(in_channels, out_channels, kernel_size)
        self.conv2 = Conv1dBlock(out_channels, out_channels, kernel_size)
        self.film = nn.Sequential(nn.SiLU(), nn.Linear(cond_dim, 2 * out_channels))
        self.residual = (nn.Conv1d(in_channels, out_channels, 1)
                         if in_channels != out_channels else nn.Identity())

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x)                                   # (B, C_out, T)
        scale, bias = self.film(cond)[:, :, None].chunk(2, dim=1)  # (B, C_out, 1) each
        h = self.conv2(scale * h + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """Velocity field over a chunk: (x_t (B, T), t (B,), states (B, S)) -> (B, T).

    Args:
        state_dim: size of the state.
        down_dims: channels at each resolution; the chunk is halved between them.
        kernel_size: temporal kernel of every convolution.
        time_dim: size of the sinusoidal embedding of the flow time.
    """

    def __init__(self, state_dim: int = 4, down_dims=DOWN_DIMS, kernel_size: int = 5,
                 time_dim: int = 32):
        super().__init__()
        cond_dim = 2 * time_dim
        # Fourier features let FiLM react sharply to the state: the expert's commit point
        # is a few steps of pipe distance wide, and raw state inputs blur it (measured here:
        # in tuning runs, hard-mode means of ~840 with raw states and ~970 with these).
        self.register_buffer("state_freqs", math.pi * 2.0 ** torch.arange(STATE_OCTAVES))
        self.state_embed = nn.Sequential(nn.Linear(2 * STATE_OCTAVES * state_dim, 4 * time_dim),
                                         nn.SiLU(), nn.Linear(4 * time_dim, time_dim))
        self.time_embed = nn.Sequential(SinusoidalTimeEmbedding(time_dim),
                                        nn.Linear(time_dim, 4 * time_dim), nn.SiLU(),
                                        nn.Linear(4 * time_dim, time_dim))
        dims = [1, *down_dims]
        in_out = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList()
        for i, (dim_in, dim_out) in enumerate(in_out):
            is_last = i == len(in_out) - 1
            self.down.append(nn.ModuleList([
                ConditionalResidualBlock1D(dim_in, dim_out, cond_dim, kernel_size),
                nn.Conv1d(dim_out, dim_out, 3, stride=2, padding=1) if not is_last else nn.Identity(),
            ]))
        self.mid = ConditionalResidualBlock1D(down_dims[-1], down_dims[-1], cond_dim, kernel_size)
        self.up = nn.ModuleList()
        for dim_in, dim_out in reversed(in_out[1:]):
            self.up.append(nn.ModuleList([
                ConditionalResidualBlock1D(2 * dim_out, dim_in, cond_dim, kernel_size),
                nn.ConvTranspose1d(dim_in, dim_in, 4, stride=2, padding=1),
            ]))
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel_size),
                                   nn.Conv1d(down_dims[0], 1, 1))

    def _fourier(self, states: torch.Tensor) -> torch.Tensor:
        """states (B, S) -> sines and cosines at every frequency, (B, 2 * STATE_OCTAVES * S)."""
        angles = states[:, :, None] * self.state_freqs  # (B, S, STATE_OCTAVES)
        return torch.cat([angles.sin(), angles.cos()], dim=-1).flatten(1)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        cond = torch.cat([self.time_embed(t * TIME_EMBED_SCALE),
                          self.state_embed(self._fourier(states))], dim=-1)  # (B, cond_dim)
        x = x_t[:, None, :]  # (B, 1, T)
        skips = []
        for block, downsample in self.down:
            x = block(x, cond)
            skips.append(x)
            x = downsample(x)
        x = self.mid(x, cond)
        for block, upsample in self.up:
            x = block(torch.cat([x, skips.pop()], dim=1), cond)  # skip from the same length
            x = upsample(x)
        return self.final(x)[:, 0, :]  # (B, T)


class FlowMatchingPolicy(ChunkPolicy):
    """A chunk policy whose chunks are Euler-integrated samples of a flow.

    Calling it, `policy(x_t, t, states)`, returns the velocity field:
    x_t float32 (B, action_chunk) in flow space, t float32 (B,) in [0, 1],
    states float32 (B, state_dim) -> velocity float32 (B, action_chunk).

    `predict` samples with `euler_sample`, and the policy's calls inside it run
    `inference_unet`, the same function as `unet` in about a third of the time at batch 1
    (a DAgger rollout's) and three quarters at batch 100 (the evaluator's). Every other
    call, training's (with gradients) among them, runs `unet` itself.

    `temperature` scales the noise that `predict`'s samples start from: they are Euler
    integrations from temperature * x0, x0 ~ N(0, I), instead of from x0 (0 is a
    deterministic start at x0 = 0; 1, the default, is plain sampling). euler_sample draws x0
    and steps x <- x + dt * v itself, so the policy cannot change its start; instead, at a
    row's first step (t = 0) it returns v(temperature * x0, 0) + (temperature - 1) * x0 / dt
    with dt = 1 / num_steps, and the step lands where a step from temperature * x0 would.
    That holds for euler_sample's loop with `predict`'s num_steps; a subclass with a forward
    of its own replaces all of this.

    Args:
        state_dim: size of the state.
        action_chunk: chunk length (must be divisible by 2 for the U-Net's one downsample).
        down_dims: U-Net channels per resolution.
        num_steps: Euler steps used by `predict`.
        temperature: scale of the noise `predict`'s samples start from.
    """

    def __init__(self, state_dim: int = 4, action_chunk: int = ACTION_CHUNK, down_dims=DOWN_DIMS,
                 num_steps: int = EULER_STEPS, temperature: float = 1.0):
        super().__init__()
        self.state_dim = state_dim
        self.action_chunk = action_chunk
        self.num_steps = num_steps
        self.temperature = temperature
        self.unet = ConditionalUnet1D(state_dim, down_dims)
        self._frozen = None          # inference_unet's cache: (the weights' key, the frozen copy)
        self._sampling_unet = None   # while `predict` runs: the U-Net its calls run

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        if self._sampling_unet is None or torch.is_grad_enabled():  # not a query of predict
            return self.unet(x_t, t, states)
        if self.temperature == 1.0:
            return self._sampling_unet(x_t, t, states)
        # The temperature's first step (the class docstring); * num_steps is / dt.
        first = (t == 0)[:, None]                                # (B, 1): rows at their first step
        start = torch.where(first, self.temperature * x_t, x_t)  # (B, T)
        return self._sampling_unet(start, t, states) + (start - x_t) * self.num_steps

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        # euler_sample calls the policy num_steps times: which U-Net those calls run, and
        # whether the frozen copy still matches the weights, is settled once per query here.
        # Its __call__, not the module itself, which as an attribute would become a submodule.
        self._sampling_unet = self.inference_unet().__call__
        try:
            return euler_sample(self, states, self.num_steps)
        finally:
            self._sampling_unet = None

    def inference_unet(self) -> nn.Module:
        """The U-Net that `predict`'s queries run, with `unet`'s inputs and outputs.

        On the CPU in eval mode it is `unet` traced and frozen with TorchScript: the weights
        become constants and no Python runs between the operators, which at the batch of 1
        of a DAgger rollout is most of a pass's time. The copy is rebuilt (about 0.1 s)
        whenever a weight has changed, as an optimiser step between DAgger rounds changes
        them in place: the key is each parameter's and buffer's data pointer and in-place
        version counter. Elsewhere it is `unet`: in training mode, on another device, and
        in a subclass with a forward of its own (the autograder's spy), which never runs it.

        Returns:
            A module called as (x_t (B, T), t (B,), states (B, S)) -> velocity (B, T), float32.
        """
        weights = [*self.unet.parameters(), *self.unet.buffers()]
        if (self.training or weights[0].device.type != "cpu"
                or type(self).forward is not FlowMatchingPolicy.forward):
            return self.unet
        key = [(w.data_ptr(), w._version) for w in weights]
        if self._frozen is None or self._frozen[0] != key:
            example = (weights[0].new_zeros(1, self.action_chunk), weights[0].new_zeros(1),
                       weights[0].new_zeros(1, self.state_dim))
            with torch.no_grad(), warnings.catch_warnings():
                # torch.jit warns that it is deprecated, and that group_norm's check of the
                # batch size is fixed at trace time; the trace holds for any batch size.
                warnings.simplefilter("ignore")
                frozen = torch.jit.freeze(torch.jit.trace(self.unet, example, check_trace=False))
            self._frozen = key, frozen
        return self._frozen[1]

    def __getstate__(self) -> dict:
        # A TorchScript module does not pickle (torch.save(policy), multiprocessing): the
        # cache is left out, and rebuilt at the next query.
        return {**super().__getstate__(), "_frozen": None}


def flow_matching_loss(model: FlowMatchingPolicy, states: torch.Tensor,
                       action_chunks: torch.Tensor) -> torch.Tensor:
    """Conditional flow-matching loss on a minibatch (rectified-flow / linear path).

    To do: draw x0 ~ N(0, I) and t ~ U[0, 1] per row, form x_t between x0 and
    x1 = to_flow_space(action_chunks), and return the mean squared error between
    model(x_t, t, states) and the velocity x1 - x0.

    For each row: x1 = to_flow_space(action_chunks) (actions in [-1, 1]),
    x0 ~ N(0, I) with x1's shape, t ~ U[0, 1] (one per row, shape (B,)),
    x_t = (1 - t) * x0 + t * x1, and the velocity target is x1 - x0 (it points from the
    noise towards the data). The loss is the MSE between model(x_t, t, states) and the
    target, averaged over all B * T entries.

    Args:
        model: velocity field, called as model(x_t (B, T), t (B,), states (B, 4)) -> (B, T),
            all float32.
        states: float32 (B, 4).
        action_chunks: float32 (B, T), expert actions in [0, 1].

    Returns:
        Scalar tensor, with its graph (train_flow calls loss.backward() on it). Pitfalls:
        broadcast t as t[:, None] against (B, T); the noise and t must be on `states.device`
        (torch.randn_like / torch.rand(..., device=...), or moved there); use the mean, not
        the sum; do not reseed.
    """
    # BEGIN SOLUTION
    x1 = to_flow_space(action_chunks)                        # (B, T)
    x0 = torch.randn_like(x1)                                # (B, T)
    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)
    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1          # (B, T)
    predicted = model(x_t, t, states)                        # (B, T)
    return ((predicted - (x1 - x0)) ** 2).mean()
    # END SOLUTION


@torch.inference_mode()
def euler_sample(model: FlowMatchingPolicy, states: torch.Tensor,
                 num_steps: int = EULER_STEPS) -> torch.Tensor:
    """Sample action chunks by integrating the velocity field from noise (t=0) to data (t=1).

    To do: start from x ~ N(0, I), take num_steps Euler steps along the model's velocity
    from t = 0 towards t = 1, and return from_flow_space(x) clamped to [0, 1].

    Start from x ~ N(0, I) of shape (B, model.action_chunk); with dt = 1 / num_steps, for
    i = 0, ..., num_steps - 1 set t = i * dt (a (B,) tensor) and x = x + dt * model(x, t,
    states). Finally map x back with from_flow_space and clamp to [0, 1].

    Args:
        model: velocity field, called as model(x_t (B, T), t (B,), states (B, 4)) -> (B, T),
            all float32.
        states: float32 (B, 4).
        num_steps: number of Euler steps (exactly this many model calls).

    Returns:
        float32 (B, T) action chunks in [0, 1]. Pitfalls: time runs forwards from 0 (noise)
        to 1 (data), never backwards; the last model call is at t = 1 - dt, not t = 1;
        x and t must be on `states.device` (the policy may live on a GPU); do not reseed.
    """
    # BEGIN SOLUTION
    dt = 1.0 / num_steps
    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)
    for i in range(num_steps):
        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)
        x = x + dt * model(x, t, states)
    return from_flow_space(x).clamp(0.0, 1.0)
    # END SOLUTION


def train_flow(policy: FlowMatchingPolicy, states: np.ndarray, actions: np.ndarray,
               steps: int = FLOW.steps, batch_size: int = FLOW.batch_size, lr: float = FLOW.lr,
               device: str | torch.device = "cpu", seed: int = 0,
               progress: bool = False) -> LossCurve:
    """Train `policy` in place with `flow_matching_loss`, Adam and a cosine learning rate.

    Args:
        policy: the FlowMatchingPolicy to train (already on `device`).
        states: float32 (N, 4).
        actions: float32 (N, action_chunk).
        steps: optimiser steps (the defaults live in provided/settings.py, `FLOW`).
        batch_size: minibatch size.
        lr: initial Adam learning rate, decayed to 0 along a cosine (training.fit).
        device: where to train.
        seed: seeds the shuffling (the noise and t come from torch's global generator,
            which `seed_everything` seeds).
        progress: show a tqdm bar over the steps.

    Returns:
        The training loss, the mean `flow_matching_loss` of each block of steps
        (training.LossCurve).
    """
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    return fit(policy, flow_matching_loss, states, actions, optimizer,
               Schedule(steps, lr, batch_size, seed), device,
               desc="flow steps" if progress else None)
