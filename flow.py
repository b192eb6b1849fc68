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

import numpy as np
import torch
from torch import nn

from provided.chunks import ACTION_CHUNK
from provided.policy import ChunkPolicy
from provided.sampling import Sampling
from provided.settings import FLOW
from provided.training import LossCurve, Schedule, fit

TIME_EMBED_SCALE = 100.0  # flow time t in [0, 1] is embedded as t * 100, as diffusion steps
STATE_OCTAVES = 6         # the state enters as Fourier features at frequencies pi * 2^0..2^5
EULER_STEPS = 20          # Euler steps per sampled chunk (model calls per policy query)
# U-Net channels per resolution (Diffusion Policy's default is (256, 512, 1024)). (16, 32)
# holds hard mode's band as (32, 64) did, at about half the time per training step and
# 0.6x per query (measured: the staff notes, "Flow matching in half the time").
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
    (measured: the staff notes).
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

    `predict` samples with `euler_sample`. How its queries run is provided/sampling.py's
    (`sampling`): the same velocity from a frozen copy of the U-Net, faster, and the
    `temperature` of the noise the samples start from. Every other call, training's among
    them, runs `unet` itself.

    Args:
        state_dim: size of the state.
        action_chunk: chunk length (must be divisible by 2 for the U-Net's one downsample).
        down_dims: U-Net channels per resolution.
        num_steps: Euler steps used by `predict`.
        temperature: scale of the noise `predict`'s samples start from (1: plain sampling).
    """

    def __init__(self, state_dim: int = 4, action_chunk: int = ACTION_CHUNK, down_dims=DOWN_DIMS,
                 num_steps: int = EULER_STEPS, temperature: float = 1.0):
        super().__init__()
        self.state_dim = state_dim
        self.action_chunk = action_chunk
        self.num_steps = num_steps
        self.unet = ConditionalUnet1D(state_dim, down_dims)
        self.sampling = Sampling(temperature)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        return self.sampling.velocity(self.unet, x_t, t, states)

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        with self.sampling.query(self.unet, self.num_steps):
            return euler_sample(self, states, self.num_steps)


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
