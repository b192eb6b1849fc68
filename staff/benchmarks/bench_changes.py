"""A TA's typical changes, each made in its one home in a copy of this tree: does the lesson
hold, what do the real runs say, what do health and the grader say of the reference, and
which tests ask for an update.

    python -m staff.benchmarks.bench_changes                  # every change (minutes each)
    python -m staff.benchmarks.bench_changes A F              # some changes ("none": the tree as it is)
    python -m staff.benchmarks.bench_changes --no-tests       # skip the grader and the tests of
                                                        # provided/env/experiments

The changes: issue #30's A re-plans every 5 steps, B runs 8 DAgger rounds, C cuts chunks of
16 and executes 8, E moves the pipes at 0.006; issue #41's F moves the double-gap pipe's
gaps 30% nearer the middle, G halves BC's demonstrations, H makes the experts commit 1.5x
earlier; and #41's own trial, chosen before the lesson's test was written, T1 five times
the gusts, T2 narrower gaps, T3 a quicker bird. Each is one edit of a knob's line
(experiments/knobs.py) in a copy of the working tree (`git ls-files`). In the copy it runs
`python -m pytest -m lesson` (the lesson's verdict), then the runs the lesson is about with
`python main.py` on training seeds 0-2 (the lesson as it is: per seed the mean and how many
of 100 episodes ended at a double-gap pipe or survived, and every "likely bug" health
printed), `python -m grader` (the reference's score) and the tests of staff/tests/provided,
staff/tests/env and staff/tests/experiments (the places that ask for an update). Prints one block per
change; asserts nothing.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from staff.benchmarks import command_line, known
from env.flappy import DOUBLE_GAP_PIPE, SURVIVED
from experiments.knobs import KNOBS, line_number
from experiments.results import read_results
from provided import ROOT

# name -> (what it is, [(knob, new value)])
CHANGES = {
    "none": ("the tree as it is", []),
    "A": ("re-plan every 5 steps", [("EXECUTE_STEPS", "5")]),
    "B": ("8 DAgger rounds", [("DaggerSettings.rounds", "8")]),
    "C": ("chunks of 16, executing 8", [("ACTION_CHUNK", "16"), ("EXECUTE_STEPS", "8")]),
    "E": ("pipe speed 0.006", [("DEFAULT_PIPE_SPEED", "0.006")]),
    "F": ("the gaps 30% nearer the middle", [("DOUBLE_GAP_CENTRES", "(0.654, 0.346)")]),
    "G": ("half BC's demonstrations", [("BCSettings.demo_episodes", "25")]),
    "H": ("the experts commit 1.5x earlier", [("commit_dist", "0.327")]),
    "T1": ("five times the gusts", [("GUST_STD", "0.001")]),
    "T2": ("narrower gaps", [("GAP_HALF_HEIGHT", "0.10")]),
    "T3": ("a quicker bird", [("INERTIA", "0.25")]),
}
SEEDS = ("0", "1", "2")
RUNS = (("bc_reg", "hard"), ("bc_reg", "easy"), ("dagger", "hard"), ("bc_flow", "hard"))
TESTS = ("staff/tests/provided", "staff/tests/env", "staff/tests/experiments")


def set_knob(tree: Path, name: str, value: str) -> None:
    """Write `value` as knob `name`'s default on its line (experiments/knobs.py's home)."""
    file = tree / KNOBS[name].path
    lines = file.read_text(encoding="utf-8").splitlines(keepends=True)
    at = line_number(name) - 1
    # The first number (or tuple) after the "=" or "option(" of the line is the default.
    lines[at] = re.sub(r"(=\s*(?:option\()?)(\([^)]*\)|[0-9.e-]+)", rf"\g<1>{value}", lines[at],
                       count=1)
    file.write_text("".join(lines), encoding="utf-8")


def copy_tree(dest: Path) -> None:
    """The working tree's tracked files, as they are now (uncommitted edits included)."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for rel in files:
        if (ROOT / rel).is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)


def trial_tree(base: Path, dest: Path, edits: list) -> None:
    """A copy of `base` with the change's `edits` made."""
    shutil.copytree(base, dest)
    for knob, value in edits:
        set_knob(dest, knob, value)


def run(tree: Path, *args: str, timeout: int = 1800) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=tree, capture_output=True, text=True,
                          timeout=timeout)


def how_they_ended(tree: Path, method: str, env: str, results: Path) -> str:
    """Each seed's rounds, "241 [100 dg, 0 sv]" (of its episodes: at a double-gap pipe,
    survived), and every line of health's that says "likely bug"."""
    out = run(tree, "main.py", "--method", method, "--env", env, "--seeds", *SEEDS,
              "--results-dir", str(results), "--no-progress")
    if out.returncode:
        return f"failed: {out.stderr.strip().splitlines()[-1:]}"
    res = read_results(results / f"{method}_{env}.txt")
    seeds = []
    for seed in res.seeds():
        rounds = []
        for r in res.rounds(seed):
            ends = res.record("ends", seed, r)
            mean = res.column("mean")[(res.column("seed") == seed) & (res.column("round") == r)][0]
            rounds.append(f"{mean:.0f} [{int(np.sum(ends == DOUBLE_GAP_PIPE))} dg, "
                          f"{int(np.sum(ends == SURVIVED))} sv]")
        seeds.append(" -> ".join(rounds))
    bugs = [line for line in out.stdout.splitlines() if "likely bug" in line]
    return " | ".join(seeds) + "".join(f"\n      {line[:300]}" for line in bugs)


def first_line(text: str, pattern: str) -> str:
    found = [line for line in text.splitlines() if re.search(pattern, line)]
    return found[0].strip() if found else "(none)"


def trial(name: str, base: Path, with_tests: bool) -> None:
    what, edits = CHANGES[name]
    print(f"== {name}: {what}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        trial_tree(base, tree, edits)
        start = time.perf_counter()
        lesson = run(tree, "-m", "pytest", "-m", "lesson", "-q", "-p", "no:cacheprovider")
        verdict = "passes" if lesson.returncode == 0 else "FAILS"
        print(f"  pytest -m lesson: {verdict} ({time.perf_counter() - start:.0f} s)")
        for line in lesson.stdout.splitlines():
            if line.startswith("FAILED") or line.startswith("E   ") or "UserWarning" in line:
                print(f"    {line.strip()[:600]}")
        for method, env in RUNS:
            print(f"  {method} {env}, seeds 0-2: "
                  f"{how_they_ended(tree, method, env, Path(tmp) / 'results')}", flush=True)
        if with_tests:
            graded = run(tree, "-m", "grader")
            print(f"  python -m grader: {first_line(graded.stdout, r'^total')}")
            for line in graded.stdout.splitlines():
                if "FAILED" in line:
                    print(f"    {line.strip()[:300]}")
            tests = run(tree, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfs", *TESTS)
            failed = [line for line in tests.stdout.splitlines() if line.startswith("FAILED")]
            skipped = [line for line in tests.stdout.splitlines() if line.startswith("SKIPPED")]
            print(f"  tests of {', '.join(TESTS)}: {len(failed)} failed, {len(skipped)} skipped")
            for line in failed + skipped:
                print(f"    {line[:400]}")
        print(flush=True)


def main(argv=None) -> int:
    parser = command_line("bench_changes", __doc__)
    parser.add_argument("changes", nargs="*", metavar="CHANGE",
                        help=f"which changes ({', '.join(CHANGES)}); default: all")
    parser.add_argument("--no-tests", action="store_true",
                        help=f"skip the grader and the tests of {', '.join(TESTS)}")
    args = parser.parse_args(argv)
    known(parser, args.changes, CHANGES, "change")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"  # the tree as it was when the benchmark started
        copy_tree(base)
        for name in args.changes or CHANGES:
            trial(name, base, not args.no_tests)
    return 0


if __name__ == "__main__":
    sys.exit(main())
