"""The suite on every Python a student may have, each with the torch its own pip install gives.

    python -m staff.benchmarks.bench_pythons                    # 3.11, 3.12 and 3.13 (from pyenv)
    python -m staff.benchmarks.bench_pythons 3.12.1 3.13.0      # some versions (pyenv names)
    python -m staff.benchmarks.bench_pythons --only-autograder  # the autograder files and the grade
    python -m staff.benchmarks.bench_pythons --venvs DIR        # where the venvs live

Each version gets a venv outside the repository (default /var/tmp/flappy-pythons/pyX.Y.Z,
built once and reused) into which `pip install -e "REPO[test]"`, the README's set-up
command, installs the pins. On Linux that gives Python 3.12 and 3.13 PyPI's CUDA build of
torch (about 5 GB per venv, downloaded once), and 3.11 the CPU build this machine keeps on
disk. Then, in the repository, with that venv's Python, it runs `python -m pytest` (or only
the three autograder files) and `python -m grader`, and prints per version the torch
build, pytest's count of passed and failed tests and the grade's total, with wall times in
seconds and in units (staff/benchmarks/bench_units.py, measured here at the start).

As root the suite also runs the grader's attack tests; their student side runs on the
Python that staff/tests/gradescope.py builds from the operating system's python3 (an unprivileged
user cannot run a pyenv Python inside root's home). Not part of CI: it takes about ten
minutes per version. Prints the figures; asserts nothing.
"""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

from staff.benchmarks import command_line
from staff.benchmarks.bench_units import unit_seconds
from provided import ROOT

VERSIONS = ("3.11", "3.12", "3.13")
AUTOGRADER_FILES = ("tests/test_bc.py", "tests/test_flow.py", "tests/test_dagger.py")
PYTEST_COUNT = r"\d+ (passed|failed) in "  # pytest's last line but the score table after it
GRADE_TOTAL = r"^total "


def pyenv_pythons(wanted: list[str]) -> dict[str, Path]:
    """{version: interpreter} for pyenv's versions that start with one of `wanted`."""
    listed = subprocess.run(["pyenv", "versions", "--bare"], capture_output=True, text=True,
                            check=True).stdout.split()
    found = {}
    for prefix in wanted:
        matches = [v for v in listed if v == prefix or v.startswith(prefix + ".")]
        if not matches:
            raise SystemExit(f"pyenv has no Python {prefix}; `pyenv versions` lists {listed}")
        version = matches[-1]
        prefix_dir = subprocess.run(["pyenv", "prefix", version], capture_output=True,
                                    text=True, check=True).stdout.strip()
        found[version] = Path(prefix_dir) / "bin" / "python"
    return found


def venv_for(version: str, python: Path, venvs: Path) -> Path:
    """The venv's interpreter, with the project installed as the README says."""
    venv = venvs / f"py{version}"
    if not (venv / "bin" / "python").exists():
        subprocess.run([str(python), "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "-e",
                    f"{ROOT}[test]"], check=True)
    return venv / "bin" / "python"


def timed(command: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    start = time.perf_counter()
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    return out, time.perf_counter() - start


def outcome(text: str, pattern: str) -> str:
    """The last line of `text` that matches `pattern`: pytest's count line ("312 passed in
    401.2s"; the score table follows it) or the grader's total line."""
    lines = [line.strip("= ") for line in text.splitlines() if re.search(pattern, line)]
    return lines[-1] if lines else "(no outcome printed)"


def main() -> None:
    parser = command_line("bench_pythons", __doc__)
    parser.add_argument("versions", nargs="*", default=list(VERSIONS),
                        help="pyenv versions or prefixes (default: 3.11 3.12 3.13)")
    parser.add_argument("--venvs", type=Path, default=Path("/var/tmp/flappy-pythons"))
    parser.add_argument("--only-autograder", action="store_true",
                        help="run the three autograder files instead of the whole suite")
    args = parser.parse_args()
    pythons = pyenv_pythons(args.versions)
    args.venvs.mkdir(parents=True, exist_ok=True)
    unit = unit_seconds()
    print(f"unit: {unit:.2f} s (staff/benchmarks/bench_units.py)", flush=True)
    tests = list(AUTOGRADER_FILES) if args.only_autograder else []
    for version, python in pythons.items():
        venv_python = str(venv_for(version, python, args.venvs))
        torch = subprocess.run([venv_python, "-c", "import torch; print(torch.__version__)"],
                               capture_output=True, text=True).stdout.strip()
        suite, suite_s = timed([venv_python, "-m", "pytest", "-p", "no:cacheprovider", *tests])
        grade, grade_s = timed([venv_python, "-m", "grader"])
        ran = " ".join(tests) or "(the whole suite)"
        print(f"Python {version}, torch {torch}:\n"
              f"  pytest {ran}: {outcome(suite.stdout, PYTEST_COUNT)} "
              f"(exit {suite.returncode}; {suite_s:.0f} s = {suite_s / unit:.1f} units)\n"
              f"  python -m grader: {outcome(grade.stdout, GRADE_TOTAL)} "
              f"(exit {grade.returncode}; {grade_s:.0f} s = {grade_s / unit:.1f} units)",
              flush=True)
        if suite.returncode != 0:
            failed = [line for line in suite.stdout.splitlines() if line.startswith("FAILED")]
            print("  " + "\n  ".join(failed[:20]), flush=True)


if __name__ == "__main__":
    main()
