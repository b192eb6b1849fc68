"""The study guide's questions, measured (issue #25): prints the figures, records what
--plot draws (replan_<env>.png, compounding_<env>.png, the ablation table's flow rows).
Asserts nothing.

    python -m staff.benchmarks.bench_questions                        # all three, training seed 0
    python -m staff.benchmarks.bench_questions flow --seeds 0 1 2 3 4 # Q11 with a flow learner
    python -m staff.benchmarks.bench_questions replan --seeds 0 1 2   # Q7, the re-plan interval
    python -m staff.benchmarks.bench_questions compounding            # the O(T^2 eps) bound
    python -m staff.benchmarks.bench_questions flow --table           # print, train nothing

The default is one training seed, so that the whole of it fits in about half an hour on 2
cores (staff/benchmarks/README.md has its time); the answer key (staff/ANSWERS.md) names the
seeds it used.

Every run it needs is `python main.py --method M --env E --seeds ...` into --results-dir
(default results/), the homework's own machinery; a run whose results file already holds
the seeds is not trained again. Q7 evaluates the trained policies again at every interval
(an evaluation-only sweep: the policies were trained re-planning every EXECUTE_STEPS), the
compounding curves replay the checkpoints of the first seed, and the label table reads the
data the flow DAggers' checkpoints saved.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from staff.benchmarks import command_line
from env.flappy import ACTION_MEANING, DEFAULT_PIPE_SPEED
from provided import ROOT
from provided.chunks import EXECUTE_STEPS
from provided.evaluation import result_row
from experiments.checkpoints import (checkpoint_config, checkpoint_path, data_path, load_data,
                                       load_policy, saved_rounds)
from experiments.pool import ResultsRecorder
from experiments.questions import (REPLAN_INTERVALS, REPLAN_METHODS, compounding,
                                     evaluate_replanning, growth_exponent, label_sides,
                                     sweep_name, write_compounding)
from experiments.replays import final_checkpoint
from experiments.results import ResultsError, read_results, results_path
from provided.seeds import eval_seeds, seed_everything
from provided.settings import DAGGER_METHODS, FLOW_DAGGERS, Run, settings_for

ENVS = ("hard", "drift")
# The guide's 2x2 (MSE or flow, times demonstrations only or DAgger), and the labellers.
TABLE = ("bc_reg", "dagger", "dagger_stochastic", "bc_flow", *FLOW_DAGGERS)
COMPOUNDING_METHODS = ("bc_reg", "bc_det", "bc_flow", "dagger")
COMPOUNDING_EPISODES = 20


def trained(results_dir: Path, method: str, difficulty: str, seeds) -> bool:
    """Whether the results file of `method` holds every seed's last row."""
    try:
        results = read_results(results_path(results_dir, method, difficulty))
    except ResultsError:
        return False
    rounds = getattr(settings_for(method, {}, difficulty), "rounds", 1)
    done = {int(s) for s, r in zip(results.column("seed"), results.column("round")) if r == rounds}
    return set(seeds) <= done


def ensure(results_dir: Path, method: str, difficulty: str, seeds, train: bool = True) -> None:
    """Train `method` on `seeds` through main.py unless its results file has them."""
    ensure_all(results_dir, [(method, difficulty)], seeds, train)


def ensure_all(results_dir: Path, method_envs, seeds, train: bool = True) -> None:
    """Train each (method, difficulty) of `method_envs` on `seeds` that its results file
    lacks, as many at once as the cores allow: main.py spreads one method's seeds over the
    cores itself, so methods go side by side only when each has fewer seeds than there are
    cores."""
    missing = [pair for pair in method_envs if train and not trained(results_dir, *pair, seeds)]
    cores = os.cpu_count() or 1
    side_by_side = max(1, cores // min(len(seeds), cores))
    with ThreadPoolExecutor(side_by_side) as pool:  # threads that only wait on main.py
        for line in pool.map(lambda pair: train_run(results_dir, *pair, seeds), missing):
            print(line, flush=True)


def train_run(results_dir: Path, method: str, difficulty: str, seeds) -> str:
    """`python main.py --method M --env E --seeds ...` into results_dir; what it printed,
    and its time."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, str(ROOT / "main.py"), "--method", method, "--env",
                          difficulty, "--seeds", *map(str, seeds), "--results-dir",
                          str(results_dir), "--no-progress"], capture_output=True, text=True,
                         cwd=ROOT)
    if out.returncode != 0:
        sys.exit(f"bench_questions: {method} {difficulty} failed:\n{out.stderr.strip()}")
    return (out.stdout.rstrip() + f"\n  ({method} {difficulty}: "
            f"{time.perf_counter() - start:.0f} s, load average {os.getloadavg()[0]:.1f})")


def flow_table(results_dir: Path, seeds, train: bool) -> None:
    """Q11: the 2x2 table per env, per-round means, and what the flow DAggers' labels say."""
    ensure_all(results_dir, [(method, difficulty) for difficulty in ENVS for method in TABLE],
               seeds, train)
    for difficulty in ENVS:
        print(f"\n{difficulty}: mean episode length over the seeds per round "
              f"(last round per seed)")
        for method in TABLE:
            try:
                results = read_results(results_path(results_dir, method, difficulty))
            except ResultsError:
                print(f"  {method:18s} not run")
                continue
            mine = np.isin(results.column("seed"), seeds)
            rounds = results.column("round")[mine]
            means = results.column("mean")[mine]
            per_round = [means[rounds == r].mean() for r in sorted(set(rounds))]
            finals = [means[(results.column("seed")[mine] == s) & (rounds == rounds.max())]
                      for s in seeds]
            print(f"  {method:18s} " + " -> ".join(f"{m:.0f}" for m in per_round)
                  + "   (" + " / ".join(f"{f[0]:.0f}" if len(f) else "-" for f in finals) + ")"
                  + f"  [{results.meta.get('wall_time_s', '?')} s for the file]")
        if ACTION_MEANING[difficulty] == "height":
            label_table(results_dir, difficulty, seeds)


def label_table(results_dir: Path, difficulty: str, seeds) -> None:
    """Per round, over the seeds: where the rollouts' birds are and where their labels head."""
    print(f"  labels at committed double-gap states of the rollouts (added after round r):")
    print(f"  {'run':18s} {'r':>2s} {'states':>7s} {'bird low':>8s} {'up|high':>8s} "
          f"{'up|low':>8s} {'unreachable':>11s}")
    for method in ("dagger", "dagger_stochastic", *FLOW_DAGGERS):
        per_round = {}
        for seed in seeds:
            path = data_path(results_dir / "checkpoints", method, difficulty, seed)
            try:
                sizes = read_results(results_path(results_dir, method, difficulty))
                mine = sizes.column("seed") == seed
                ends = [int(n) for n in sizes.column("n_samples")[mine]]
                states, actions = load_data(path, len(ends))  # the last round saved
            except Exception:  # not run (yet), or a round is being saved: nothing to read
                continue
            for r, (start, end) in enumerate(zip(ends, ends[1:]), start=1):
                per_round.setdefault(r, []).append((states[start:end], actions[start:end]))
        for r, parts in sorted(per_round.items()):
            sides = label_sides(np.concatenate([p[0] for p in parts]),
                                np.concatenate([p[1] for p in parts]))
            if sides:
                print(f"  {method:18s} {r:2d} {sides['committed']:7d} {sides['bird_low']:8.2f} "
                      f"{sides['up_if_high']:8.2f} {sides['up_if_low']:8.2f} "
                      f"{sides['unreachable']:11.2f}")


def replan_sweep(results_dir: Path, seeds, train: bool, episodes: int, envs=ENVS,
                 only=None) -> None:
    """Q7: each method's final policies evaluated again at every interval, into results
    files."""
    for difficulty, methods in REPLAN_METHODS.items():
        for method in methods:
            if difficulty not in envs or (only and method not in only):
                continue
            ensure(results_dir, method, difficulty, seeds, train)
            settings = settings_for(method, {}, difficulty)
            trained_run = Run(method, settings, difficulty)
            print(f"\n{method} {difficulty}: mean episode length per seed against the re-plan "
                  f"interval ({episodes} held-out episodes each; evaluation only)")
            for k in REPLAN_INTERVALS:
                if k == EXECUTE_STEPS and episodes == settings.eval_episodes:
                    results = read_results(results_path(results_dir, method, difficulty))
                    last = results.column("round") == results.column("round").max()
                    means = [results.column("mean")[last & (results.column("seed") == s)][0]
                             for s in seeds]
                    print(f"  every {k:2d}: " + " / ".join(f"{m:.0f}" for m in means)
                          + "  (the run's own evaluation)", flush=True)
                    continue
                start = time.perf_counter()
                played = dataclasses.replace(settings, eval_episodes=episodes)  # the meta's seeds
                recorder = ResultsRecorder(results_dir, Run(method, played, difficulty,
                                                            execute_steps=k), seeds, 1)
                recorder.meta["evaluated_only"] = (f"the policies trained re-planning every "
                                                   f"{EXECUTE_STEPS} steps, evaluated at {k}")
                recorder.path = results_path(results_dir, sweep_name(method, k), difficulty)
                recorder.meta["method"] = sweep_name(method, k)
                for seed in seeds:
                    seed_everything(seed)
                    seed_run = dataclasses.replace(trained_run, seed=seed)
                    policy = load_policy(final_checkpoint(results_dir / "checkpoints", seed_run),
                                         checkpoint_config(seed_run), "cpu")
                    result = evaluate_replanning(policy, difficulty, eval_seeds(seed, episodes),
                                                 DEFAULT_PIPE_SPEED, "cpu", k)
                    recorder.add(seed, result_row(getattr(settings, "rounds", 1), result, 0))
                means = [r["mean"] for r in recorder.rows]
                print(f"  every {k:2d}: " + " / ".join(f"{m:.0f}" for m in means)
                      + f"  mean {np.mean(means):.0f}  ({time.perf_counter() - start:.0f} s)",
                      flush=True)


def compounding_curves(results_dir: Path, seed: int, train: bool, envs=ENVS, only=None) -> None:
    """The compounding-error curves of the first seed's policies, recorded for --plot."""
    for difficulty in envs:
        curves = {}
        for method in COMPOUNDING_METHODS:
            if only and method not in only:
                continue
            ensure(results_dir, method, difficulty, [seed], train)
            config = checkpoint_config(Run(method, settings_for(method, {}, difficulty),
                                           difficulty, seed=seed))
            if method in DAGGER_METHODS:
                paths = saved_rounds(results_dir / "checkpoints", method, difficulty, seed)
                named = [(f"{method} round {r}", p) for r, p in enumerate(paths, start=1)]
            else:
                named = [(method, checkpoint_path(results_dir / "checkpoints", method,
                                                  difficulty, seed))]
            for name, path in named:
                seed_everything(seed)
                policy = load_policy(path, {key: config[key] for key in ("run", "env", "seed")},
                                     "cpu")
                curves[name] = compounding(policy, difficulty, eval_seeds(seed, COMPOUNDING_EPISODES),
                                         DEFAULT_PIPE_SPEED, "cpu")
        path = write_compounding(results_dir, difficulty, {
            "env": difficulty, "seed": seed, "episodes": COMPOUNDING_EPISODES, "runs": curves})
        print(f"\n{difficulty}: per-step error eps(t) against the DeterministicExpert, and "
              f"|height - nearer gap's target| ({COMPOUNDING_EPISODES} held-out episodes, "
              f"seed {seed}; recorded in {path})")
        print(f"  {'run':18s} {'p':>5s} {'eps t<100':>10s} {'eps 100-300':>11s} "
              f"{'eps 300+':>9s} {'dist t<100':>10s} {'dist 300+':>9s} {'alive@500':>9s}")
        for name, curve in curves.items():
            t, eps, dist = (np.array(curve[key]) for key in ("t", "eps", "dist"))
            alive = dict(zip(curve["t"], curve["alive"]))

            def mean(values, low, high):
                part = values[(t >= low) & (t < high)]
                return f"{part.mean():.4f}" if len(part) else "-"

            exponent = growth_exponent(curve)
            print(f"  {name:18s} {exponent if exponent is None else round(exponent, 2)!s:>5s} "
                  f"{mean(eps, 0, 100):>10s} {mean(eps, 100, 300):>11s} "
                  f"{mean(eps, 300, 1000):>9s} {mean(dist, 0, 100):>10s} "
                  f"{mean(dist, 300, 1000):>9s} {alive.get(500, 0):9.2f}")


def main(argv=None) -> None:
    parser = command_line("bench_questions", __doc__)
    parser.add_argument("questions", nargs="*", metavar="QUESTION",
                        help="flow, replan and/or compounding (default: all three)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="training seeds (default: 0; compounding replays the first)")
    parser.add_argument("--results-dir", type=Path, default=ROOT / "results")
    parser.add_argument("--replan-episodes", type=int, default=100,
                        help="held-out episodes per policy and interval in the Q7 sweep")
    parser.add_argument("--envs", nargs="+", choices=ENVS, default=list(ENVS),
                        help="replan and compounding: only these envs")
    parser.add_argument("--methods", nargs="+", default=None,
                        help="replan and compounding: only these methods' runs")
    parser.add_argument("--table", action="store_true",
                        help="train nothing: print what the results files hold")
    args = parser.parse_args(argv)
    wanted = args.questions or ["flow", "replan", "compounding"]
    unknown = set(wanted) - {"flow", "replan", "compounding"}
    if unknown:
        parser.error(f"unknown question(s) {', '.join(sorted(unknown))}; choose from flow, "
                     f"replan, compounding")
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}", flush=True)
    start = time.perf_counter()
    if "flow" in wanted:
        flow_table(args.results_dir, args.seeds, not args.table)
    if "replan" in wanted:
        replan_sweep(args.results_dir, args.seeds, not args.table, args.replan_episodes,
                     args.envs, args.methods)
    if "compounding" in wanted:
        compounding_curves(args.results_dir, args.seeds[0], not args.table, args.envs,
                           args.methods)
    print(f"\n{time.perf_counter() - start:.0f} s, load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
