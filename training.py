"""The training loop shared by BC and flow matching: minibatches and optimiser steps."""

from __future__ import annotations

import numpy as np
import torch
from tqdm.auto import tqdm


def iterate_minibatches(states: np.ndarray, actions: np.ndarray, epochs: int, batch_size: int,
                        device, seed: int, desc: str | None = None):
    """Yield shuffled (states, actions) minibatches as tensors on `device`, epoch by epoch.

    The data is moved to the device once; each epoch draws a fresh permutation from a
    generator seeded with `seed`, so training is reproducible.

    Args:
        states: float32 (N, 4).
        actions: float32 (N, T).
        epochs: number of passes.
        batch_size: rows per minibatch (the last one of an epoch may be smaller).
        device: torch device.
        seed: seed of the shuffling.
        desc: if given, show a tqdm progress bar over epochs with this label.

    Yields:
        (mb_states float32 (b, 4), mb_actions float32 (b, T)).
    """
    if len(states) != len(actions) or len(states) == 0:
        raise ValueError(f"need as many states as action chunks, and at least one; "
                         f"got {len(states)} and {len(actions)}")
    b_states = torch.as_tensor(states, dtype=torch.float32, device=device)
    b_actions = torch.as_tensor(actions, dtype=torch.float32, device=device)
    generator = torch.Generator().manual_seed(seed)
    for _ in tqdm(range(epochs), desc=desc, disable=desc is None, leave=False):
        perm = torch.randperm(len(b_states), generator=generator).to(device)
        for start in range(0, len(perm), batch_size):
            mb_idx = perm[start:start + batch_size]
            yield b_states[mb_idx], b_actions[mb_idx]


def fit(policy: torch.nn.Module, loss_fn, states: np.ndarray, actions: np.ndarray,
        optimizer: torch.optim.Optimizer, epochs: int, batch_size: int, device, seed: int,
        scheduler=None, desc: str | None = None) -> None:
    """Minimise `loss_fn(policy, mb_states, mb_actions)` over shuffled minibatches.

    The policy is in train mode while fitting and in eval mode afterwards.

    Args:
        policy: the module to train (already on `device`).
        loss_fn: called as loss_fn(policy, states (b, 4), actions (b, T)) -> scalar tensor.
        states: float32 (N, 4).
        actions: float32 (N, T).
        optimizer: steps `policy`'s parameters.
        epochs, batch_size, device, seed, desc: as in `iterate_minibatches`.
        scheduler: optional learning-rate scheduler, stepped after every optimiser step.
    """
    policy.train()
    for mb_states, mb_actions in iterate_minibatches(states, actions, epochs, batch_size, device,
                                                     seed, desc):
        loss = loss_fn(policy, mb_states, mb_actions)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
    policy.eval()
