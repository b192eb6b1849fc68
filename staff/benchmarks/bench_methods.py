"""The pipeline issue's quality and speed figures: each method on seeds 0, 1, 2 with 100
held-out evaluation episodes, wall time included. Prints them; asserts nothing.

    python -m staff.benchmarks.bench_methods            # everything (~5 minutes)
    python -m staff.benchmarks.bench_methods bc_reg     # one method
"""

from __future__ import annotations

import time

import numpy as np

from staff.benchmarks import command_line, known
from env.flappy import FlappyBirdEnv
from provided.evaluation import rollout_batch
from expert import collect_expert_data
from flow import FlowMatchingPolicy, train_flow
from experiments.methods import train_and_evaluate
from provided.settings import Run, settings_for
from provided.seeds import seed_everything

METHOD_ENVS = [("bc_reg", "easy"), ("bc_reg", "hard"), ("bc_flow", "hard"), ("dagger", "hard")]
THREADS = 1


def scalar_lengths(policy, seeds) -> np.ndarray:
    """The unbatched reference loop: one env, batch-of-one queries."""
    from dagger import rollout_episode

    env = FlappyBirdEnv("hard")
    return np.array([len(rollout_episode(env, policy, seed)[0]) for seed in seeds])


def vectorisation_ratio() -> None:
    seed_everything(0, THREADS)
    states, actions = collect_expert_data("hard", 20, seed=0)
    policy = FlowMatchingPolicy()
    train_flow(policy, states, actions, steps=100)
    seeds = range(100, 120)
    start = time.perf_counter()
    scalar_lengths(policy, seeds)
    scalar = time.perf_counter() - start
    start = time.perf_counter()
    rollout_batch(policy, "hard", seeds)
    batched = time.perf_counter() - start
    print(f"flow evaluation of 20 episodes: scalar loop {scalar:.1f} s, vectorised {batched:.1f} s "
          f"-> {scalar / batched:.1f}x faster")


def main(argv=None) -> None:
    parser = command_line("bench_methods", __doc__)
    choices = [*dict.fromkeys(method for method, _ in METHOD_ENVS), "vectorise"]
    parser.add_argument("methods", nargs="*", metavar="METHOD",
                        help=f"some of {', '.join(choices)} (vectorise: the flow evaluation's "
                             f"speed-up; default: all)")
    methods = known(parser, parser.parse_args(argv).methods, choices, "method")
    print(f"torch threads: {THREADS}")
    for method, difficulty in METHOD_ENVS:
        if methods and method not in methods:
            continue
        for seed in (0, 1, 2):
            seed_everything(seed, THREADS)
            start = time.perf_counter()
            rows = train_and_evaluate(Run(method, settings_for(method, {}, difficulty),
                                          difficulty, seed=seed))
            wall = time.perf_counter() - start
            means = " ".join(f"{r['mean']:.0f}" for r in rows)
            print(f"{method:8s} {difficulty}  seed {seed}: mean episode length {means}  ({wall:.1f} s)",
                  flush=True)
    if not methods or "vectorise" in methods:
        vectorisation_ratio()


if __name__ == "__main__":
    main()
