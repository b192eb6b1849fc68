"""Drift mode's figures (issue 12): the experts, a constant command, and every method of the
ablation table on training seeds 0-4 with 100 held-out episodes each. Prints them; asserts
nothing.

    python -m staff.benchmarks.bench_drift                  # everything
    python -m staff.benchmarks.bench_drift experts          # the experts only (~10 s)
    python -m staff.benchmarks.bench_drift bc_det dagger    # some methods
"""

from __future__ import annotations

import time

import numpy as np

from staff.benchmarks import command_line, known
from staff.benchmarks.bench_env import episode_lengths
from dagger import DeterministicExpert
from expert import Expert
from experiments.methods import train_and_evaluate
from provided.settings import METHODS, Run, settings_for
from provided.seeds import seed_everything

SEEDS = (0, 1, 2, 3, 4)
THREADS = 1


def experts() -> None:
    print("drift: expert survival to 1000 steps, 200 episodes (seeds 50000-50199):")
    for name, cls in (("Expert", Expert), ("DeterministicExpert", DeterministicExpert)):
        expert = cls(seed=0, command="speed")
        lengths = episode_lengths("drift", expert.act, 200, 50_000, expert.reset)
        print(f"  {name:20s} {np.mean(lengths >= 1000):.1%} (min length {lengths.min()})")
    const = episode_lengths("drift", lambda obs: 0.5, 200, 50_000)
    print(f"  constant command 0.5: episode length {const.min()}-{const.max()}")


def method_rows(method: str) -> None:
    per_seed, start = [], time.perf_counter()
    for seed in SEEDS:
        seed_everything(seed, THREADS)
        rows = train_and_evaluate(Run(method, settings_for(method, {}, "drift"), "drift",
                                      seed=seed))
        per_seed.append([r["mean"] for r in rows])
    per_seed = np.array(per_seed)  # (seeds, rounds)
    means = " ".join(f"{m:.0f}" for m in per_seed.mean(axis=0))
    finals = " / ".join(f"{m:.0f}" for m in per_seed[:, -1])
    print(f"{method:18s} mean over seeds per round: {means}   last round per seed: {finals}  "
          f"({(time.perf_counter() - start) / len(SEEDS):.1f} s per seed)", flush=True)


def main(argv=None) -> None:
    parser = command_line("bench_drift", __doc__)
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="experts and/or some of the methods (default: all)")
    names = known(parser, parser.parse_args(argv).names, ("experts", *METHODS), "name")
    if not names or "experts" in names:
        experts()
    for method in METHODS:
        if not names or method in names:
            method_rows(method)


if __name__ == "__main__":
    main()
