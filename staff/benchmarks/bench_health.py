"""What the health checks that read a run's records see (experiments/health.py's
thresholds, issue 24): the reference's runs and the runs of the staff/mutation_check
mutants each check is meant to catch, with the figures each check reads and the health
lines the run printed. Prints them; asserts nothing.

    python -m staff.benchmarks.bench_health                       # everything (long: bc_flow)
    python -m staff.benchmarks.bench_health bc_reg dagger         # some methods
    python -m staff.benchmarks.bench_health --reference DIR ...   # read the reference's runs from
                                                            # DIR's results files instead
    python -m staff.benchmarks.bench_health --samples             # the flow's sample reading, any
                                                            # settings (~25 minutes)
    python -m staff.benchmarks.bench_health --short               # the loss check at few steps

Each run is `python main.py --method M --env hard --seed S` in a copy of the project with
the mutant applied (the reference: none), default settings, on seeds 0-4 for the
reference and seed 0 for a mutant. A mutant that stops the run is reported as such.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from staff.benchmarks import command_line, known
from experiments.health import FALL_TELLS_AFTER, SAMPLES_TELL_AFTER, WALL_STEPS, check_results
from experiments.results import read_results
from grader.trusted.assignment import copy_project
from staff.mutation_check import MUTANTS

SEEDS = (0, 1, 2, 3, 4)
# The mutants each method's checks are meant to catch (staff/mutation_check's names).
CAUGHT = {
    "bc_reg": ("bc sum", "bc sum over chunk", "bc abs", "bc broadcast: action_chunks[:, None]"),
    "bc_flow": ("flow sum", "flow no scaling", "flow x0 scaled by 0.5", "flow sign",
                "flow swapped interp", "flow t half range"),
    "dagger": ("bc abs", "det expert never commits", "det expert random", "det expert lower gap"),
}


# The sample reading (experiments/health.py's sample_reading) on every env, at the default
# steps and at SAMPLES_TELL_AFTER, and the mutants it is meant to catch.
SAMPLE_ENVS = ("easy", "hard", "drift")
SAMPLE_MUTANTS = ("flow sign", "euler gives the model zeros for the states",
                  "euler gives every row the first row's state", "euler no clamp")
# The loss check at few steps: the reference and the mutant whose loss never falls.
SHORT_STEPS = (FALL_TELLS_AFTER, 1499)


def run(tree: Path, method: str, seed: int, results: Path, difficulty: str = "hard",
        extra=()) -> tuple[Path | None, str]:
    """(its results file or None, the last line of its error output)."""
    out = subprocess.run([sys.executable, "main.py", "--method", method, "--env", difficulty,
                          "--seed", str(seed), "--results-dir", str(results), "--no-progress",
                          *extra], cwd=tree, capture_output=True, text=True)
    path = results / f"{method}_{difficulty}.txt"
    error = (out.stderr.strip().splitlines() or [""])[-1]
    return (path if out.returncode == 0 and path.exists() else None), error


def figures(path: Path, seed: int) -> str:
    """What the checks read: the loss's first and last tenth, and per round the mean and the
    largest share of episodes that crash within WALL_STEPS of one step."""
    res = read_results(path)
    words = []
    for dagger_round in res.rounds(seed):
        loss = res.record("loss", seed, dagger_round)
        lengths, ends = res.record("lengths", seed, dagger_round), res.record("ends", seed, dagger_round)
        mean = lengths.mean()
        crashed = lengths[ends != 0]
        share = (np.abs(crashed[:, None] - crashed[None, :]) <= WALL_STEPS).sum(axis=1).max() \
            / len(lengths) if len(crashed) else 0.0
        text = f"r{dagger_round} mean {mean:.0f} wall {share:.0%}"
        if dagger_round == 1:
            tenth = max(1, len(loss) // 10)
            start, end = loss[:tenth].mean(), loss[-tenth:].mean()
            text = (f"loss {start:.4g} -> {end:.4g} ({end / start:.0%}"
                    f"{', NaN' if not np.isfinite(loss).all() else ''}); " + text)
        words.append(text)
    return "; ".join(words)


def measure(method: str, mutant: str | None, seeds, reference: Path | None,
            keep: Path | None = None) -> None:
    """Print the figures and health lines of `method`'s runs with `mutant` (None: the
    reference) on `seeds`; with `keep`, copy each results file there (how tests/data/'s
    were made)."""
    name = mutant or "reference"
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        copy_project(tree)
        mutated(tree, mutant)
        for seed in seeds:
            if mutant is None and reference is not None:
                path = reference / f"{method}_hard.txt"
                error = f"no {path}"
                path = path if path.exists() else None
            else:
                path, error = run(tree, method, seed, Path(tmp) / f"results{seed}")
            if path is None:
                print(f"{method} {name} seed {seed}: the run stopped: {error}", flush=True)
                continue
            print(f"{method} {name} seed {seed}: {figures(path, seed)}", flush=True)
            if keep is not None:
                slug = "".join(c if c.isalnum() else "_" for c in name)
                shutil.copy(path, keep / f"{method}_hard_{slug}_seed{seed}.txt")
            lines = check_results(path, path.parent / "checkpoints")
            several = len(read_results(path).seeds()) > 1
            for line in lines:
                if not several or line.startswith(f"health, seed {seed}: "):
                    print(f"    {line}", flush=True)


def mutated(tree: Path, mutant: str | None) -> None:
    """Apply staff.mutation_check's `mutant` (None: none) to the copy `tree`."""
    if mutant is not None:
        file_name, old, new, _ = next(m for m in MUTANTS if m[3] == mutant)
        path = tree / file_name
        path.write_text(path.read_text().replace(old, new))


def health_of(tree: Path, label: str, method: str, difficulty: str, seed: int, extra=()) -> None:
    """One run's record of `method` in the copy `tree`, and its health lines that read it."""
    with tempfile.TemporaryDirectory() as tmp:
        path, error = run(tree, method, seed, Path(tmp), difficulty, extra)
        if path is None:
            print(f"{label}: the run stopped: {error}", flush=True)
            return
        res = read_results(path)
        record = res.record("samples" if method == "bc_flow" else "loss", seed, 1)
        if method == "bc_flow":
            said = "samples " + " ".join(f"{x:.4f}" for x in record)
        else:
            tenth = max(1, len(record) // 10)
            said = f"loss last tenth {record[-tenth:].mean() / record[:tenth].mean():.0%} of first"
        lines = [line for line in check_results(path, Path(tmp) / "checkpoints")
                 if "samples" in line or "loss" in line or "sampled" in line]
        print(f"{label}: {said}; mean {res.column('mean')[-1]:.0f}", flush=True)
        for line in lines:
            print(f"    {line}", flush=True)


def samples() -> None:
    """The sample reading of bc_flow: the reference on seeds 0-4 of every env and the
    SAMPLE_MUTANTS on hard seed 0, at the default steps and at SAMPLES_TELL_AFTER."""
    for steps in (None, SAMPLES_TELL_AFTER):
        extra = [] if steps is None else ["--steps", str(steps)]
        for mutant in (None, *SAMPLE_MUTANTS):
            with tempfile.TemporaryDirectory() as tmp:
                tree = Path(tmp) / "tree"
                copy_project(tree)
                mutated(tree, mutant)
                for difficulty in SAMPLE_ENVS if mutant is None else ("hard",):
                    for seed in SEEDS if mutant is None else SEEDS[:1]:
                        health_of(tree, f"bc_flow {mutant or 'reference'} {difficulty} seed "
                                  f"{seed} steps {steps or 'default'}", "bc_flow", difficulty,
                                  seed, extra)


def short() -> None:
    """The loss check of bc_reg at SHORT_STEPS: the reference on seeds 0-4 and the mutant
    whose loss never falls, on seed 0."""
    for mutant in (None, "bc broadcast: action_chunks[:, None]"):
        with tempfile.TemporaryDirectory() as tmp:
            tree = Path(tmp) / "tree"
            copy_project(tree)
            mutated(tree, mutant)
            for steps in SHORT_STEPS:
                for seed in SEEDS if mutant is None else SEEDS[:1]:
                    health_of(tree, f"bc_reg {mutant or 'reference'} seed {seed} steps {steps}",
                              "bc_reg", "hard", seed, ["--steps", str(steps)])


def main(argv=None) -> None:
    parser = command_line("bench_health", __doc__)
    parser.add_argument("methods", nargs="*", metavar="METHOD",
                        help=f"some of {', '.join(CAUGHT)} (default: all)")
    parser.add_argument("--reference", type=Path, metavar="DIR",
                        help="read the reference's runs from DIR's results files")
    parser.add_argument("--samples", action="store_true",
                        help="only the flow's sample reading, at any settings")
    parser.add_argument("--short", action="store_true",
                        help="only the loss check at few steps")
    args = parser.parse_args(argv)
    methods = known(parser, args.methods, CAUGHT, "method")
    if args.samples or args.short:
        for wanted, measure_it in ((args.short, short), (args.samples, samples)):
            if wanted:
                measure_it()
        return
    for method in [m for m in CAUGHT if not methods or m in methods]:
        measure(method, None, SEEDS, args.reference)
        for mutant in CAUGHT[method]:
            measure(method, mutant, SEEDS[:1], None)


if __name__ == "__main__":
    main()
