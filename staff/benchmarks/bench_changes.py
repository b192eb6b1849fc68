"""A TA's typical changes, each made in its one home in a copy of this tree: does the lesson
hold, what do the real runs say, what does the grader give the reference, and which tests
ask for an update.

    python -m staff.benchmarks.bench_changes                  # every change (~25 minutes on 2 cores)
    python -m staff.benchmarks.bench_changes A C              # some changes ("none": the tree as it is)
    python -m staff.benchmarks.bench_changes --no-tests       # skip the tests of provided/env/experiments
    python -m staff.benchmarks.bench_changes --bandwidths 0.015 0.02 0.025 --only-averager
                                                        # the lesson's averager at other widths

The changes (issue #30's trial): A re-plans every 5 steps, B runs 8 DAgger rounds, C cuts
chunks of 16 and executes 8, E moves the pipes at 0.006. Each is one edit of a knob's line
(experiments/knobs.py) in a copy of the working tree (`git ls-files`). In the copy it runs
`python -m pytest -m lesson` (the lesson's verdict), `python main.py --method bc_reg` and
`--method dagger` on hard, seeds 0-2 (the lesson as it is), `python -m grader` (the
reference's score) and the tests of staff/tests/provided, staff/tests/env and staff/tests/experiments (the
places that ask for an update). Prints one block per change; asserts nothing.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from staff.benchmarks import command_line, known
from experiments.knobs import KNOBS
from experiments.results import read_results
from provided import ROOT

# name -> (what it is, [(knob, new value)])
CHANGES = {
    "none": ("the tree as it is", []),
    "A": ("re-plan every 5 steps", [("EXECUTE_STEPS", "5")]),
    "B": ("8 DAgger rounds", [("rounds", "8")]),
    "C": ("chunks of 16, executing 8", [("ACTION_CHUNK", "16"), ("EXECUTE_STEPS", "8")]),
    "E": ("pipe speed 0.006", [("DEFAULT_PIPE_SPEED", "0.006")]),
}
SEEDS = ("0", "1", "2")
TESTS = ("staff/tests/provided", "staff/tests/env", "staff/tests/experiments")
# In a copy: how many of 100 held-out episodes experiments/lesson.py's Averager, at each
# bandwidth, flies into the first double-gap pipe, from the demonstrations of starts
# 0, 1000 and 2000 (three sets of demonstrations, as three training seeds would have).
AVERAGER = """
import sys
from env.flappy import DEFAULT_PIPE_SPEED
from experiments.lesson import Averager, demonstrations, first_pipe_deaths
from provided.seeds import eval_seeds
for width in map(float, sys.argv[1:]):
    died = []
    for seed in (0, 1000, 2000):
        states, chunks, _ = demonstrations(seed=seed)
        policy = Averager(states, chunks, DEFAULT_PIPE_SPEED, bandwidth=width)
        died.append(first_pipe_deaths(policy, eval_seeds(0, 100)))
    print(f"    bandwidth {width:g}: dies at the first double-gap pipe in "
          + " / ".join(str(d) for d in died) + " of 100 episodes", flush=True)
"""


def set_knob(tree: Path, name: str, value: str) -> None:
    """Write `value` as knob `name`'s default on its line (experiments/knobs.py's home)."""
    path, start, _ = KNOBS[name]
    file = tree / path
    lines = file.read_text(encoding="utf-8").splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith(start))
    # The first number after the "=" or "option(" of the line is the default.
    lines[at] = re.sub(r"(=\s*(?:option\()?)[0-9.]+", rf"\g<1>{value}", lines[at], count=1)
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


def final_means(tree: Path, method: str, results: Path) -> str:
    """Each seed's rounds of `method` on hard, "248 284 1000 | ..."."""
    out = run(tree, "main.py", "--method", method, "--env", "hard", "--seeds", *SEEDS,
              "--results-dir", str(results), "--no-progress", "--no-health")
    if out.returncode:
        return f"failed: {out.stderr.strip().splitlines()[-1:]}"
    res = read_results(results / f"{method}_hard.txt")
    seeds = res.column("seed")
    return " | ".join(" ".join(f"{m:.0f}" for m in res.column("mean")[seeds == s])
                      for s in res.seeds())


def first_line(text: str, pattern: str) -> str:
    found = [line for line in text.splitlines() if re.search(pattern, line)]
    return found[0].strip() if found else "(none)"


def trial(name: str, base: Path, with_tests: bool, bandwidths=(), only_averager=False) -> None:
    what, edits = CHANGES[name]
    print(f"== {name}: {what}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        trial_tree(base, tree, edits)
        if bandwidths:
            print("  the lesson's averager (experiments/lesson.py) at other bandwidths:")
            print(run(tree, "-c", AVERAGER, *map(str, bandwidths)).stdout, end="", flush=True)
            if only_averager:
                return
        start = time.perf_counter()
        lesson = run(tree, "-m", "pytest", "-m", "lesson", "-q", "-p", "no:cacheprovider")
        verdict = "passes" if lesson.returncode == 0 else "FAILS"
        print(f"  pytest -m lesson: {verdict} ({time.perf_counter() - start:.0f} s)")
        if lesson.returncode:
            for line in lesson.stdout.splitlines():
                if line.startswith("FAILED") or line.startswith("E   "):
                    print(f"    {line.strip()[:400]}")
        for method in ("bc_reg", "dagger"):
            print(f"  {method} hard, seeds 0-2: {final_means(tree, method, Path(tmp) / 'results')}",
                  flush=True)
        graded = run(tree, "-m", "grader")
        print(f"  python -m grader: {first_line(graded.stdout, r'^total')}")
        for line in graded.stdout.splitlines():
            if "FAILED" in line:
                print(f"    {line.strip()[:300]}")
        if with_tests:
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
                        help=f"skip the tests of {', '.join(TESTS)}")
    parser.add_argument("--bandwidths", type=float, nargs="+", default=(), metavar="H",
                        help="also fly the lesson's averager at these bandwidths")
    parser.add_argument("--only-averager", action="store_true",
                        help="with --bandwidths: nothing else")
    args = parser.parse_args(argv)
    known(parser, args.changes, CHANGES, "change")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"  # the tree as it was when the benchmark started
        copy_tree(base)
        for name in args.changes or CHANGES:
            trial(name, base, not args.no_tests, args.bandwidths, args.only_averager)
    return 0


if __name__ == "__main__":
    sys.exit(main())
