"""Seeding: one `seed_everything`, and the disjoint seed ranges every run draws from.

Every run with `--seed s` owns the env seeds [s * RUN_STRIDE, (s + 1) * RUN_STRIDE). Inside
that block, demonstrations, DAgger rollouts and evaluation get their own sub-ranges, so
evaluation never plays an episode that was used for training.
"""

from __future__ import annotations

import random

import numpy as np

RUN_STRIDE = 10_000_000    # env seeds owned by one training seed
DEMO_OFFSET = 0            # expert demonstrations: [0, 1M) inside the block
ROLLOUT_OFFSET = 1_000_000  # DAgger rollouts: [1M, 9M), round r starts at 1M + r * 100k
ROLLOUT_ROUND_STRIDE = 100_000
EVAL_OFFSET = 9_000_000    # held-out evaluation: [9M, 10M)


# Torch threads per run, in a single run and per pool worker alike. One, by measurement on
# a 2-core machine (the staff's bench_units --threads): two threads train the MLP faster
# only on an idle machine, and with one busy neighbour process every parallel region waits
# for the descheduled thread, so bc_reg took 5x as long on two threads as on one.
DEFAULT_THREADS = 1


def seed_everything(seed: int, num_threads: int = DEFAULT_THREADS) -> None:
    """Seed Python, numpy and torch, and fix torch's thread count (results depend on it)."""
    import torch  # here, not at the top: main.py checks seed budgets before torch loads

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(num_threads)


def demo_seed(seed: int) -> int:
    """First env seed of the expert demonstrations of run `seed`."""
    return seed * RUN_STRIDE + DEMO_OFFSET


def rollout_seed(seed: int, dagger_round: int) -> int:
    """First env seed of the DAgger rollouts collected after evaluating round `dagger_round`."""
    return seed * RUN_STRIDE + ROLLOUT_OFFSET + dagger_round * ROLLOUT_ROUND_STRIDE


def eval_seeds(seed: int, num_episodes: int) -> range:
    """The held-out evaluation seeds of run `seed`."""
    start = seed * RUN_STRIDE + EVAL_OFFSET
    return range(start, start + num_episodes)


def check_budget(demo_episodes: int, rollout_episodes: int, eval_episodes: int, rounds: int) -> None:
    """Raise ValueError if the episode counts would overflow their seed sub-ranges."""
    if demo_episodes > ROLLOUT_OFFSET - DEMO_OFFSET:
        raise ValueError(f"at most {ROLLOUT_OFFSET - DEMO_OFFSET} demonstration episodes")
    if rollout_episodes > ROLLOUT_ROUND_STRIDE or rounds * ROLLOUT_ROUND_STRIDE > EVAL_OFFSET - ROLLOUT_OFFSET:
        raise ValueError(f"at most {ROLLOUT_ROUND_STRIDE} episodes per round and "
                         f"{(EVAL_OFFSET - ROLLOUT_OFFSET) // ROLLOUT_ROUND_STRIDE} rounds")
    if eval_episodes > RUN_STRIDE - EVAL_OFFSET:
        raise ValueError(f"at most {RUN_STRIDE - EVAL_OFFSET} evaluation episodes")


def seed_ranges(seed: int, demo_episodes: int, eval_episodes: int, rounds: int = 1,
                episodes_per_round: int = 0) -> dict:
    """Every env seed range a run uses, as "first-last" strings for the results metadata."""
    demo = demo_seed(seed)
    ranges = {"demo_seeds": f"{demo}-{demo + demo_episodes - 1}"}
    if rounds > 1 and episodes_per_round > 0:
        ranges["rollout_seeds"] = ", ".join(
            f"{rollout_seed(seed, r)}-{rollout_seed(seed, r) + episodes_per_round - 1}"
            for r in range(2, rounds + 1))
    evals = eval_seeds(seed, eval_episodes)
    ranges["eval_seeds"] = f"{evals.start}-{evals.stop - 1}"
    return ranges
