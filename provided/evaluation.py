"""Vectorised, receding-horizon evaluation of a chunk policy on held-out seeds.

This is the same loop as `dagger.rollout_episode` (predict a chunk, execute
`EXECUTE_STEPS` of it, re-query), run for many episodes at once: every re-plan is one
batched policy query for all live episodes, and the env is `FlappyBirdBatch`. For the flow
policy, whose query is 20 U-Net passes, batching is what makes evaluation take seconds.
"""

from __future__ import annotations

import numpy as np
import torch
from tqdm.auto import tqdm

from provided.chunks import EXECUTE_STEPS
from env.batch import FlappyBirdBatch
from env.flappy import DEFAULT_PIPE_SPEED, MAX_EPISODE_STEPS
from provided.policy import ChunkPolicy, predict_chunks


def rollout_batch(policy: ChunkPolicy, difficulty: str, seeds, pipe_speed: float = DEFAULT_PIPE_SPEED,
                  device: str | torch.device = "cpu", record_states: bool = False,
                  progress: bool = False, on_step=None):
    """Run one episode per seed with `policy`, all in lockstep.

    Args:
        policy: a ChunkPolicy; queried with float32 (n_live, 4) states.
        difficulty: "easy", "hard" or "drift".
        seeds: env seeds, one per episode (length N).
        pipe_speed: the env's pipe speed.
        device: where the policy lives.
        record_states: also return every visited state.
        progress: show a tqdm bar over env steps.
        on_step: called as on_step(batch, live, chunks, k) before every env step, with
            the FlappyBirdBatch, the live episodes' indices (n_live,), their chunks
            (n_live, T) and the index k of the chunk entry about to be executed.

    Returns:
        lengths: int64 (N,), the episode lengths (= returns).
        states: only if `record_states`; a list of N float32 arrays, states[i] of shape
            (lengths[i], 4): the observation before each executed action.
    """
    batch = FlappyBirdBatch(difficulty, seeds, pipe_speed)
    visited = [[] for _ in range(len(batch.done))] if record_states else None
    targets = np.zeros(len(batch.done))
    with tqdm(total=MAX_EPISODE_STEPS, desc="evaluating", disable=not progress, leave=False) as bar:
        while not batch.done.all():
            live = np.flatnonzero(~batch.done)  # shrink the query as episodes end
            chunks = predict_chunks(policy, batch.obs()[live], device)  # (n_live, T)
            for k in range(EXECUTE_STEPS):
                if on_step is not None:
                    on_step(batch, live, chunks, k)
                if record_states:
                    obs = batch.obs()
                    for i in np.flatnonzero(~batch.done):
                        visited[i].append(obs[i])
                targets[live] = chunks[:, k]
                batch.step(targets)
                bar.update(1)
                if batch.done.all():
                    break
    if record_states:
        return batch.steps.copy(), [np.asarray(v, dtype=np.float32).reshape(-1, 4) for v in visited]
    return batch.steps.copy()


def evaluate_policy(policy: ChunkPolicy, difficulty: str, seeds, pipe_speed: float = DEFAULT_PIPE_SPEED,
                    device: str | torch.device = "cpu", progress: bool = False) -> dict:
    """Mean and standard deviation of the episode length over `seeds`.

    Returns:
        {"mean": float, "std": float, "n_episodes": int, "lengths": int64 (N,)}.
    """
    lengths = rollout_batch(policy, difficulty, seeds, pipe_speed, device, progress=progress)
    return {"mean": float(lengths.mean()), "std": float(lengths.std()),
            "n_episodes": int(len(lengths)), "lengths": lengths}


def result_row(dagger_round: int, result: dict, n_samples: int) -> dict:
    """One evaluation as a row of the results file (provided/runs/results.py adds the seed
    and the interval).

    Args:
        dagger_round: 1 for BC and flow; the DAgger round otherwise.
        result: what `evaluate_policy` returned.
        n_samples: the (state, chunk) pairs the evaluated policy was trained on.

    Returns:
        {"round", "mean", "std", "n_episodes", "n_samples"}.
    """
    return {"round": dagger_round, "mean": result["mean"], "std": result["std"],
            "n_episodes": result["n_episodes"], "n_samples": n_samples}
