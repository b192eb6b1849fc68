"""Q11 completed (issue #34): what a flow learner needs under DAgger on drift.

    python -m staff.benchmarks.bench_flow_drift                         # every setting (hours)
    python -m staff.benchmarks.bench_flow_drift "temperature 0" base    # some settings
    python -m staff.benchmarks.bench_flow_drift --seeds 0 --methods dagger_flow_near
    python -m staff.benchmarks.bench_flow_drift --workers 2 --out runs.jsonl --figure q11.png

The flow DAggers relabelled by the nearer-gap labeller (dagger_flow_near) and by the
DeterministicExpert (dagger_flow_det) on drift, training seeds 0-2, from
provided/settings.py's DAGGER_FLOW_DRIFT (plain sampling, temperature 1: "base") with one
thing changed at a time (SETTINGS): more rollouts or steps per round, more rounds, the
sampler's starting noise (the flow policy's temperature: 0 starts every sample at x0 = 0),
a wider U-Net; and two at once where one alone climbed but stopped short ("temperature 0,
rounds 10" is what dagger_flow_near ships for drift). Every run is the same as `python
main.py --method M --env drift --seed S` with that setting (100 held-out episodes per
round). Prints each run's rounds and wall time as it ends, then per setting and labeller
the mean over seeds of each round and of the last with its 95% t-interval; with --out,
every run as a JSON line (runs already there are not run again); with --figure, the rounds
on the x-axis, one line per setting. Asserts nothing.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import multiprocessing
import time
from pathlib import Path
from unittest import mock

import numpy as np

from staff.benchmarks import command_line, known

METHODS = ("dagger_flow_near", "dagger_flow_det")
SEEDS = (0, 1, 2)
# name -> (the changes to the settings, the flow policy's own arguments)
SETTINGS = {
    "base": ({}, {}),
    "temperature 0": ({"temperature": 0.0}, {}),
    "temperature 0.5": ({"temperature": 0.5}, {}),
    "temperature 0.25": ({"temperature": 0.25}, {}),
    "rollouts 50": ({"episodes_per_round": 50}, {}),
    "rollouts 100": ({"episodes_per_round": 100}, {}),
    "steps 1400": ({"steps_per_round": 1400}, {}),
    "rounds 10": ({"rounds": 10}, {}),
    "width 32": ({}, {"down_dims": (32, 64)}),
    # two at once, where one alone climbed but stopped short
    "temperature 0, rounds 10": ({"temperature": 0.0, "rounds": 10}, {}),
    "temperature 0, rollouts 50": ({"temperature": 0.0, "episodes_per_round": 50}, {}),
}


def one_run(spec: tuple[str, str, int]) -> dict:
    """One flow DAgger run on drift with one setting (in a worker: imports torch here)."""
    from experiments import ablations
    from experiments.methods import train_and_evaluate
    from flow import FlowMatchingPolicy
    from provided.seeds import seed_everything
    from provided.settings import DAGGER_FLOW_DRIFT, Run

    name, method, seed = spec
    changes, policy_args = SETTINGS[name]
    # The learner run_dagger makes, as the flow DAggers make it, for this run alone: a
    # worker runs many specs, and a wider U-Net left in place would be every later run's.
    learner = {"BCPolicy": functools.partial(FlowMatchingPolicy, **policy_args)} \
        if policy_args else {}
    settings = dataclasses.replace(DAGGER_FLOW_DRIFT, **changes)
    seed_everything(seed, 1)
    start = time.perf_counter()
    with mock.patch.dict(ablations.FLOW_LEARNER, learner):
        rows = train_and_evaluate(Run(method, settings, "drift", seed=seed))
    return {"setting": name, "method": method, "seed": seed,
            "means": [row["mean"] for row in rows], "wall_s": round(time.perf_counter() - start, 1)}


def summary(runs: list[dict]) -> list[str]:
    """Per setting and method: the mean over seeds of every round, and the last round's
    mean with its 95% t-interval over seeds."""
    from experiments.results import t_interval

    lines = []
    for name in SETTINGS:
        for method in METHODS:
            mine = [r for r in runs if (r["setting"], r["method"]) == (name, method)]
            if not mine:
                continue
            rounds = np.array([r["means"] for r in mine])  # (seeds, rounds)
            low, high = t_interval(rounds[:, -1]) if len(mine) > 1 else (np.nan, np.nan)
            lines.append(f"{name:16s} {method:17s} seeds {','.join(str(r['seed']) for r in mine)}: "
                         f"rounds {' '.join(f'{m:.0f}' for m in rounds.mean(axis=0))}; last "
                         f"{rounds[:, -1].mean():.0f} [{low:.0f}, {high:.0f}] (per seed "
                         f"{' / '.join(f'{m:.0f}' for m in rounds[:, -1])}); "
                         f"{np.mean([r['wall_s'] for r in mine]):.0f} s a run")
    return lines


def figure(runs: list[dict], path: Path) -> None:
    """The mean over seeds per round, one line per setting (one colour each, in both
    panels), a panel per labeller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = dict(zip(SETTINGS, plt.get_cmap("tab10").colors + plt.get_cmap("Dark2").colors))
    fig, axes = plt.subplots(1, len(METHODS), figsize=(12, 4.6), sharey=True)
    for ax, method in zip(axes, METHODS):
        for name in SETTINGS:
            mine = [r["means"] for r in runs if (r["setting"], r["method"]) == (name, method)]
            if mine:
                curve = np.mean(mine, axis=0)
                ax.plot(range(1, len(curve) + 1), curve, "o-", color=colours[name],
                        label=f"{name} ({len(mine)} seeds)")
        ax.set_title(f"{method} on drift")
        ax.set_xlabel("DAgger round")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_ylabel("mean episode length (100 held-out episodes)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = command_line("bench_flow_drift", __doc__)
    parser.add_argument("settings", nargs="*", metavar="SETTING",
                        help=f"which settings ({', '.join(SETTINGS)}); default: all")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--workers", type=int, default=1, help="runs at a time (processes)")
    parser.add_argument("--out", type=Path, help="append every run here as a JSON line")
    parser.add_argument("--figure", type=Path, help="draw the rounds into this PNG")
    args = parser.parse_args(argv)
    names = known(parser, args.settings, SETTINGS, "setting") or list(SETTINGS)
    done = ([json.loads(line) for line in args.out.read_text().splitlines() if line.strip()]
            if args.out and args.out.exists() else [])
    have = {(r["setting"], r["method"], r["seed"]) for r in done}
    specs = [(n, m, s) for n in names for m in args.methods for s in args.seeds
             if (n, m, s) not in have]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for run in pool.imap_unordered(one_run, specs):
            done.append(run)
            print(json.dumps(run), flush=True)
            if args.out:
                with args.out.open("a") as f:
                    f.write(json.dumps(run) + "\n")
    print("\n".join(summary(done)))
    if args.figure:
        figure(done, args.figure)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
