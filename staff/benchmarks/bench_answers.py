"""The answer key's figures (issue #33, staff/ANSWERS.md): prints every figure the key
cites that bench_questions does not. Asserts nothing.

    python -m staff.benchmarks.bench_answers dagger       # dagger hard, seeds 0-9, three MKL settings
    python -m staff.benchmarks.bench_answers methods      # bc_reg and bc_flow hard, seeds 0-4
    python -m staff.benchmarks.bench_answers mistakes     # DAgger mutants as whole runs, seeds 0-4
    python -m staff.benchmarks.bench_answers replan       # dagger hard trained and evaluated at K
    python -m staff.benchmarks.bench_answers modes        # bc_flow hard: the gap each re-plan heads for
    python -m staff.benchmarks.bench_answers drift        # how drift runs end (Q11's other half)
    python -m staff.benchmarks.bench_answers experts      # the experts' episode lengths
    python -m staff.benchmarks.bench_answers compounding  # the bound, dead episodes charged
    python -m staff.benchmarks.bench_answers flow         # flow DAggers on hard, seeds 0-2
    python -m staff.benchmarks.bench_answers timing       # one main.py run of each method, timed

Every run is `python main.py ...` (the homework's own command line) into --results-dir
(default results/answers), in a subfolder per condition; a run whose results file already
holds the seeds is not trained again, so a second call only reads. A mutant runs in a copy
of the project with staff/mutation_check's change applied, as bench_health does. Start it
under `nice` on a shared machine; the seeds of one main.py run go in parallel, one per core.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from env.flappy import (DEFAULT_PIPE_SPEED, DOUBLE_GAP_CENTRES, DOUBLE_GAP_PIPE, MAX_EPISODE_STEPS,
                        OFF_SCREEN, SINGLE_GAP_PIPE, SURVIVED, double_gap_arrivals)
from staff.benchmarks import command_line, known
from provided import ROOT
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS

ISAS = ("native", "AVX2", "SSE4_2")  # MKL_ENABLE_INSTRUCTIONS: unset, AVX2, SSE4_2
TEN, FIVE, THREE = tuple(range(10)), tuple(range(5)), tuple(range(3))
# The mutants run as whole DAgger runs: rollout_episode's pitfalls and the labeller's
# mistakes (staff/mutation_check.py's MUTANTS), and the lower gap as the expert's choice.
MISTAKES = ("policy actions stored", "no expert reset", "states not copied",
            "ignores truncation", "expert action executed", "labels from expert.Expert",
            "requery every step", "det expert lower gap")
REPLAN = (1, 2, 5, ACTION_CHUNK)
re_counts = re.compile(r"\b\d+ of \d+\b")
MIDPOINT = 0.5 * sum(DOUBLE_GAP_CENTRES)
LEFT_MIDPOINT = 0.05  # a bird this far from the midpoint has started for one gap
FIRST_WALL = double_gap_arrivals("hard")[0]  # 238: the first double-gap pipe reaches the bird


def load() -> str:
    return f"load average {os.getloadavg()[0]:.1f}"


def main_py(args, results_dir: Path, tree: Path = ROOT, env: dict | None = None) -> str:
    """`python main.py ARGS --results-dir DIR --no-progress` in `tree`; its output and time."""
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "main.py", *map(str, args), "--results-dir",
                          str(results_dir), "--no-progress"], cwd=tree, capture_output=True,
                         text=True, env={**os.environ, **(env or {})})
    took = f"({time.perf_counter() - start:.0f} s, {load()})"
    if out.returncode != 0:
        return f"the run stopped: {(out.stderr.strip().splitlines() or [''])[-1]} {took}"
    return out.stdout.rstrip() + f"\n  {' '.join(map(str, args))}: {took}"


def rows(path: Path) -> dict:
    """{seed: (means per round, n_samples per round)} of a results file ({} if none)."""
    from experiments.results import ResultsError, read_results

    try:
        res = read_results(path)
    except ResultsError:
        return {}
    out = {}
    for seed in res.seeds():
        mine = res.column("seed") == seed
        out[seed] = (list(res.column("mean")[mine]), [int(n) for n in res.column("n_samples")[mine]])
    return out


def ensure(method: str, difficulty: str, seeds, results_dir: Path, extra=(), tree: Path = ROOT,
           env: dict | None = None, name: str | None = None) -> dict:
    """Train `method` on `seeds` through main.py unless its results file has them; its rows."""
    from provided.settings import settings_for

    path = results_dir / f"{name or method}_{difficulty}.txt"
    rounds = getattr(settings_for(method, {}, difficulty), "rounds", 1)
    have = rows(path)
    if not all(s in have and len(have[s][0]) >= rounds for s in seeds):
        print(main_py(["--method", method, "--env", difficulty, "--seeds", *seeds, *extra],
                      results_dir, tree, env).splitlines()[-1], flush=True)
        have = rows(path)
    return have


def show_rows(label: str, have: dict, seeds) -> None:
    for seed in seeds:
        if seed in have:
            print(f"  {label} seed {seed}: " + " ".join(f"{m:.0f}" for m in have[seed][0]))
    finals = [have[s][0][-1] for s in seeds if s in have]
    if len(finals) > 1:
        per_round = np.mean([have[s][0] for s in seeds if s in have], axis=0)
        print(f"  {label} mean over seeds per round: " + " ".join(f"{m:.0f}" for m in per_round)
              + f"; last round {min(finals):.0f}-{max(finals):.0f}")


def drops(have: dict) -> list[tuple]:
    """(drop, seed, round) of every round below the one before, largest first."""
    found = [(before - after, seed, r + 2) for seed, (means, _) in have.items()
             for r, (before, after) in enumerate(zip(means, means[1:])) if after < before]
    return sorted(found, reverse=True)


def dagger_bands(root: Path, seeds=TEN) -> None:
    """dagger hard on seeds 0-9 under each MKL setting: rows, drops, new pairs per round."""
    import torch

    print(f"torch {torch.__version__}, CPU capability {torch.backends.cpu.get_cpu_capability()}")
    got = {}
    for isa in ISAS:
        env = {} if isa == "native" else {"MKL_ENABLE_INSTRUCTIONS": isa}
        if isa == "native":
            os.environ.pop("MKL_ENABLE_INSTRUCTIONS", None)
        got[isa] = ensure("dagger", "hard", seeds, root / f"isa_{isa}", env=env)
        print(f"MKL_ENABLE_INSTRUCTIONS {'unset' if isa == 'native' else isa}:")
        show_rows("dagger hard", got[isa], seeds)
        worst = drops(got[isa])
        print("  drops: " + ", ".join(f"{d:.0f} (seed {s}, round {r})" for d, s, r in worst[:5]))
    same = all(got[isa] == got["native"] for isa in ISAS)
    print(f"the three settings give {'the same' if same else 'different'} rows here")
    new = np.array([[b - a for a, b in zip(sizes, sizes[1:])] for _, sizes in got["native"].values()])
    print(f"new (state, chunk) pairs per round, seeds {seeds[0]}-{seeds[-1]}: "
          + "; ".join(f"round {r + 2}: {col.min()}-{col.max()}" for r, col in enumerate(new.T))
          + f"; all rounds {new.min()}-{new.max()}, mean {new.mean():.0f}")
    first = [sizes[0] for _, sizes in got["native"].values()]
    print(f"  demonstrations' pairs (round 1's data): {min(first)}-{max(first)}; a 1000-step "
          f"episode gives {MAX_EPISODE_STEPS - ACTION_CHUNK + 1} pairs")


def methods(root: Path, seeds=FIVE) -> None:
    """The three methods on hard, seeds 0-4 (dagger from the `dagger` figures), bc_det on hard
    (the guide's "both fixes happen at once") and bc_reg on easy."""
    folder = root / "isa_native"
    for method in ("bc_reg", "bc_flow", "dagger"):
        show_rows(f"{method} hard", ensure(method, "hard", seeds, folder), seeds)
    shares = ends_of(folder / "bc_reg_hard.txt", seeds)
    print(f"  bc_reg hard: share of episodes ending at the first double-gap pipe's wall (step "
          f"{FIRST_WALL}): " + " / ".join(f"{shares[(s, 1)][2]:.2f}" for s in seeds))
    show_rows("bc_det hard", ensure("bc_det", "hard", seeds, folder), seeds)
    show_rows("bc_reg easy", ensure("bc_reg", "easy", seeds, folder), seeds)


def mistakes(root: Path, seeds=FIVE, which=MISTAKES) -> None:
    """Each mutant as a whole `dagger` hard run: its rounds, and the health lines it gets."""
    from staff.benchmarks.bench_health import mutated
    from grader.trusted.assignment import copy_project

    clauses = (ROOT / "staff" / "CLAUSES.md").read_text().splitlines()
    for mutant in which:
        named = sorted({line.split("|")[3].strip() for line in clauses
                        if line.rstrip().endswith(f"| {mutant} |")})
        folder = root / "mutants" / "".join(c if c.isalnum() else "_" for c in mutant)
        if not all(s in rows(folder / "dagger_hard.txt") for s in seeds):
            with tempfile.TemporaryDirectory() as tmp:
                tree = Path(tmp) / "tree"
                copy_project(tree)
                mutated(tree, mutant)
                print(f"{mutant}: " + main_py(["--method", "dagger", "--env", "hard", "--seeds",
                                               *seeds], folder, tree).splitlines()[-1])
        have = rows(folder / "dagger_hard.txt")
        print(f"{mutant} (the autograder's test: {', '.join(named) or 'none in CLAUSES.md'}):")
        show_rows("dagger hard", have, seeds)
        if have:
            from experiments.health import check_results
            lines = check_results(folder / "dagger_hard.txt", folder / "checkpoints")
            bugs = {}
            for line in lines:
                if "likely bug" in line:
                    seed, said = line.split(": ", 1)
                    said = re_counts.sub("N", said)  # one line per kind, not per count
                    bugs.setdefault(said, []).append(seed.split()[-1])
            for said, where in bugs.items():
                print(f"  health, seeds {' '.join(sorted(set(where)))}: {said}")
            if not bugs:
                print("  health: no likely bug on any seed")
            new = [[b - a for a, b in zip(sizes, sizes[1:])] for _, sizes in have.values()]
            print("  new pairs per round, per seed: "
                  + "; ".join(" / ".join(map(str, n)) for n in new))


def replan(root: Path, seeds=FIVE, intervals=REPLAN) -> None:
    """dagger hard trained and evaluated re-planning every K steps (`--execute-steps K`)."""
    folder = root / "isa_native"
    for k in (*intervals, EXECUTE_STEPS):
        extra = () if k == EXECUTE_STEPS else ("--execute-steps", k)
        name = "dagger" if k == EXECUTE_STEPS else f"dagger_replan{k}"
        show_rows(f"every {k:2d}", ensure("dagger", "hard", seeds, folder, extra, name=name), seeds)


def heading(chunk: np.ndarray) -> int:
    """The gap a height chunk heads for: +1 the upper, -1 the lower, 0 neither (its last
    target within 0.05 of the midpoint between the gaps)."""
    end = float(chunk[-1])
    return 0 if abs(end - MIDPOINT) <= 0.05 else (1 if end > MIDPOINT else -1)


def gap_switches(policy, seeds, every: int) -> dict:
    """Re-plan every `every` steps and read, at each re-plan of a double-gap pipe's approach
    once the expert would have committed (the pipe's left edge ahead, nearer than the
    commit distance), the gap the new chunk heads for; count the switches between the two
    gaps within one approach, and the approaches with a switch after the bird has left the
    midpoint (by more than LEFT_MIDPOINT): a switch of the gap it is flying to."""
    from expert import GapTrackingExpert
    from experiments.ablations import replanning
    from provided.evaluation import rollout_batch

    horizon = GapTrackingExpert().commit_dist
    seen = {}  # (episode, which double-gap pipe) -> headings in order

    def on_step(batch, live, chunks, k):
        if k:
            return
        obs = batch.obs()
        for row, i in enumerate(live):
            s = obs[i]
            if s[1] != s[2] and 0 <= s[3] <= horizon:
                # the heading, and whether the bird has left the midpoint for one gap
                seen.setdefault((i, batch.steps[i] // 300), []).append(
                    (heading(chunks[row]), abs(float(s[0]) - MIDPOINT) > LEFT_MIDPOINT))

    with replanning(every):
        lengths = rollout_batch(policy, "hard", seeds, on_step=on_step)
    approaches = [[(h, away) for h, away in hs if h] for hs in seen.values()]
    switches = [[away for (a, _), (b, away) in zip(hs, hs[1:]) if a != b] for hs in approaches]
    return {"mean": float(lengths.mean()), "approaches": len(approaches),
            "replans": float(np.mean([len(hs) for hs in seen.values()])),
            "switched": sum(bool(s) for s in switches), "switches": sum(map(len, switches)),
            "late": sum(any(s) for s in switches),
            "lower": float(np.mean([hs[-1][0] < 0 for hs in approaches if hs]))}


def modes(root: Path, seeds=THREE, episodes: int = 100,
          intervals=(1, EXECUTE_STEPS, ACTION_CHUNK)) -> None:
    """Q7's "temporal consistency": how often bc_flow's chunks change gap within one approach."""
    import torch

    from experiments.checkpoints import checkpoint_config, checkpoint_path, load_policy
    from provided.seeds import eval_seeds, seed_everything
    from provided.settings import Run, settings_for

    folder = root / "isa_native"
    ensure("bc_flow", "hard", seeds, folder)
    settings = settings_for("bc_flow", {}, "hard")
    for k in intervals:
        for seed in seeds:
            seed_everything(seed)
            config = checkpoint_config(Run("bc_flow", settings, "hard", seed=seed))
            policy = load_policy(checkpoint_path(folder / "checkpoints", "bc_flow", "hard", seed),
                                 {key: config[key] for key in ("run", "env", "seed")},
                                 torch.device("cpu"))
            start = time.perf_counter()
            got = gap_switches(policy, eval_seeds(seed, episodes), k)
            print(f"  bc_flow hard seed {seed}, re-plan every {k:2d}: mean {got['mean']:.0f}; "
                  f"{got['approaches']} double-gap approaches, {got['replans']:.1f} re-plans "
                  f"each; {got['switched']} with a switch of gap ({got['switches']} switches), "
                  f"{got['late']} with one after the bird left the midpoint; last heading lower "
                  f"in {got['lower']:.0%} ({time.perf_counter() - start:.0f} s)",
                  flush=True)


def ends_of(path: Path, seeds) -> dict:
    """{(seed, round): shares of episodes (off screen before the first double-gap pipe,
    at a single-gap pipe before it, at the first double-gap pipe, later, survived)}."""
    from experiments.results import read_results

    res = read_results(path)
    out = {}
    for seed in seeds:
        for r in res.rounds(seed):
            lengths, ends = res.record("lengths", seed, r), res.record("ends", seed, r)
            early = lengths < FIRST_WALL - 3
            wall = (np.abs(lengths - FIRST_WALL) <= 3) & (ends == DOUBLE_GAP_PIPE)
            later = ~early & ~wall & (ends != SURVIVED)
            out[(seed, r)] = (np.mean(early & (ends == OFF_SCREEN)),
                              np.mean(early & (ends == SINGLE_GAP_PIPE)), np.mean(wall),
                              np.mean(later), np.mean(ends == SURVIVED))
    return out


def drift(root: Path, seeds=FIVE) -> None:
    """Q11's "yes to distribution shift": how drift runs' episodes end, per round; and Q10's
    dagger_noagg on both envs."""
    folder = root / "isa_native"
    print("shares of episodes: off screen before the first double-gap pipe / at a single-gap "
          "pipe before it / at the first double-gap pipe / later / survived (over seeds)")
    for difficulty, methods_ in (("drift", ("bc_reg", "bc_det", "dagger_stochastic", "dagger",
                                            "dagger_noagg")),
                                 ("hard", ("dagger_stochastic", "dagger_noagg"))):
        for method in methods_:
            have = ensure(method, difficulty, seeds, folder)
            show_rows(f"{method} {difficulty}", have, seeds)
            shares = ends_of(folder / f"{method}_{difficulty}.txt", seeds)
            for r in sorted({r for _, r in shares}):
                mean = np.mean([v for (s, rr), v in shares.items() if rr == r], axis=0)
                print(f"    round {r}: " + " / ".join(f"{x:.2f}" for x in mean))


def charged(lengths, eps_lists, horizon: int = MAX_EPISODE_STEPS) -> np.ndarray:
    """C(T) for T = 1..horizon: the mean over episodes of the summed per-step error up to T,
    a step after the episode's end charged 1 (the largest squared error of an action in
    [0, 1]: the bird is lost)."""
    total = np.zeros(horizon)
    for length, eps in zip(lengths, eps_lists):
        per_step = np.ones(horizon)
        per_step[:length] = eps[:horizon]
        total += np.cumsum(per_step)
    return total / len(lengths)


def exponent(cost: np.ndarray, low: int, high: int) -> float:
    """The slope of log C(T) against log T for T from `low` to `high`: 1 where the cost
    grows linearly (a flat per-step error), 2 where it grows as T^2 (a dead share that grows
    linearly with T: a constant hazard of crashing)."""
    t = np.arange(1, len(cost) + 1)
    keep = (t >= low) & (t <= high) & (cost > 0)
    return float(np.polyfit(np.log(t[keep]), np.log(cost[keep]), 1)[0])


def compounding(root: Path, seeds=FIVE, episodes: int = 100, envs=("drift", "hard"),
                methods_=("bc_reg", "bc_det", "bc_flow", "dagger")) -> None:
    """The bound on training seeds 0-4 x 100 held-out episodes: the per-step error of the
    live episodes, and the costs that charge the dead ones."""
    import torch

    from experiments.checkpoints import checkpoint_config, checkpoint_path, load_policy, saved_rounds
    from experiments.questions import executed_episodes, expert_along
    from provided.seeds import eval_seeds, seed_everything
    from provided.settings import DAGGER_METHODS, Run, settings_for

    folder = root / "isa_native"
    cpu = torch.device("cpu")
    for difficulty in envs:
        print(f"\n{difficulty}: seeds {seeds[0]}-{seeds[-1]} x {episodes} held-out episodes; "
              f"eps = squared error against the DeterministicExpert at the visited state, pooled "
              f"over the live steps; lost = 1000 - mean length; C(T): the error summed to T "
              f"with each step after a crash charged 1, mean over episodes; live: C(1000)'s "
              f"part from live steps; p: slope of log C(T) against log T over T = 20-300 "
              f"and 300-1000")
        print(f"  {'run':18s} {'eps t<100':>9s} {'100-300':>8s} {'300+':>8s} {'mean len':>8s} "
              f"{'lost':>6s} {'C(100)':>7s} {'C(300)':>7s} {'C(1000)':>8s} {'live':>5s} "
              f"{'p early':>7s} {'p late':>6s}")
        for method in methods_:
            ensure(method, difficulty, seeds, folder)
            settings = settings_for(method, {}, difficulty)
            named = {}
            for seed in seeds:
                if method in DAGGER_METHODS:
                    paths = saved_rounds(folder / "checkpoints", method, difficulty, seed)
                    for r in (1, 3, len(paths)):
                        named.setdefault(f"{method} round {r}", []).append((seed, paths[r - 1]))
                else:
                    named.setdefault(method, []).append(
                        (seed, checkpoint_path(folder / "checkpoints", method, difficulty, seed)))
            for name, parts in named.items():
                lengths, eps_lists = [], []
                for seed, path in parts:
                    seed_everything(seed)
                    config = checkpoint_config(Run(method, settings, difficulty, seed=seed))
                    policy = load_policy(path, {k: config[k] for k in ("run", "env", "seed")}, cpu)
                    states, actions = executed_episodes(policy, difficulty,
                                                        eval_seeds(seed, episodes), DEFAULT_PIPE_SPEED, cpu)
                    for s, a in zip(states, actions):
                        det, _ = expert_along(s, difficulty)
                        lengths.append(len(s))
                        eps_lists.append((a - det) ** 2)
                steps = np.concatenate([np.arange(len(e)) for e in eps_lists])
                eps = np.concatenate(eps_lists)

                def window(lo, hi):
                    part = eps[(steps >= lo) & (steps < hi)]
                    return f"{part.mean():.4f}" if len(part) else "-"

                cost = charged(lengths, eps_lists)
                live = np.mean([e.sum() for e in eps_lists])
                print(f"  {name:18s} {window(0, 100):>9s} {window(100, 300):>8s} "
                      f"{window(300, 1000):>8s} {np.mean(lengths):8.0f} "
                      f"{MAX_EPISODE_STEPS - np.mean(lengths):6.0f} {cost[99]:7.2f} "
                      f"{cost[299]:7.1f} {cost[-1]:8.1f} {live:5.1f} "
                      f"{exponent(cost, 20, 300):7.2f} {exponent(cost, 300, 1000):6.2f}",
                      flush=True)
    hazard = np.random.default_rng(0).geometric(1 / 3000, 2000).clip(1, MAX_EPISODE_STEPS)
    print(f"\np over T = 300-1000 of synthetic episodes with no error and a constant hazard of "
          f"1/3000 a step: {exponent(charged(hazard, [np.zeros(n) for n in hazard]), 300, 1000):.2f};"
          f" with a flat error and no crash: "
          f"{exponent(charged([MAX_EPISODE_STEPS], [np.full(MAX_EPISODE_STEPS, 0.01)]), 300, 1000):.2f}")
    t, e = MAX_EPISODE_STEPS, 0.01
    print(f"the bound's arithmetic at T = {t}, eps = {e}: T^2 eps = {t * t * e:g}, "
          f"T eps = {t * e:g}; no policy can lose more than T = {t} steps")


def experts(root: Path, seeds=FIVE, episodes: int = 100) -> None:
    """How long the experts fly on the held-out episodes of seeds 0-4 (the yardstick of
    `compounding`'s lost steps)."""
    import dagger
    from env.flappy import ACTION_MEANING, FlappyBirdEnv
    from expert import Expert
    from provided.seeds import eval_seeds

    for difficulty in ("hard", "drift"):
        command = ACTION_MEANING[difficulty]
        for name, make in (("Expert", lambda: Expert(seed=0, command=command)),
                           ("DeterministicExpert", lambda: dagger.DeterministicExpert(command=command))):
            env, lengths = FlappyBirdEnv(difficulty), []
            for seed in seeds:
                for env_seed in eval_seeds(seed, episodes):
                    expert = make()
                    obs, _ = env.reset(seed=env_seed)
                    done, steps = False, 0
                    while not done:
                        obs, _, terminated, truncated, _ = env.step(
                            np.array([expert.act(obs)], dtype=np.float32))
                        done, steps = terminated or truncated, steps + 1
                    lengths.append(steps)
            print(f"  {name} {difficulty}: {sum(n == MAX_EPISODE_STEPS for n in lengths)} of "
                  f"{len(lengths)} episodes last {MAX_EPISODE_STEPS} steps (shortest {min(lengths)})",
                  flush=True)


def flow(root: Path, seeds=THREE) -> None:
    """Flow DAggers on hard: the labellers, and the issue's two explanations."""
    for label, method, extra in (("", "bc_flow", ()), ("", "dagger_flow", ()),
                                 ("", "dagger_flow_det", ()), ("", "dagger_flow_near", ()),
                                 ("steps900", "dagger_flow_det", ("--steps-per-round", 900)),
                                 ("demos20", "dagger_flow_det", ("--demo-episodes", 20))):
        folder = root / ("isa_native" if not label else f"flow_{label}")
        have = ensure(method, "hard", seeds, folder, extra)
        show_rows(f"{method} {' '.join(map(str, extra))}".strip(), have, seeds)


def timing(root: Path) -> None:
    """One `python main.py --method M --env hard` of each method, one after the other."""
    with tempfile.TemporaryDirectory() as tmp:
        total = 0.0
        for method in ("bc_reg", "dagger", "bc_flow"):
            start = time.perf_counter()
            before = load()
            out = main_py(["--method", method, "--env", "hard", "--no-health"], Path(tmp))
            took = time.perf_counter() - start
            total += took
            print(f"  python main.py --method {method} --env hard: {took:.0f} s ({before} before, "
                  f"{load()} after); {out.splitlines()[0]}", flush=True)
        print(f"  the three: {total:.0f} s")


def main(argv=None) -> None:
    steps = {"dagger": dagger_bands, "methods": methods, "mistakes": None, "replan": replan,
             "modes": modes, "drift": drift, "experts": experts, "compounding": compounding,
             "flow": flow, "timing": timing}
    parser = command_line("bench_answers", __doc__)
    parser.add_argument("figures", nargs="*", metavar="FIGURE",
                        help=f"some of {', '.join(steps)} (default: all of them, in that order)")
    parser.add_argument("--results-dir", type=Path, default=ROOT / "results" / "answers")
    parser.add_argument("--mutants", nargs="+", default=list(MISTAKES),
                        help="mistakes: these staff/mutation_check mutants")
    args = parser.parse_args(argv)
    wanted = known(parser, args.figures, steps, "figure") or list(steps)
    print(f"{os.cpu_count()} cores, {load()}", flush=True)
    start = time.perf_counter()
    for name in wanted:
        print(f"\n== {name}", flush=True)
        if name == "mistakes":
            mistakes(args.results_dir, which=args.mutants)
        else:
            steps[name](args.results_dir)
    print(f"\n{time.perf_counter() - start:.0f} s, {load()}")


if __name__ == "__main__":
    main()
