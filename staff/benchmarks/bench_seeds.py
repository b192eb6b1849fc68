"""Multi-seed speed-up: `--seeds 0 1 2 3 4` against one seed, both as a user runs them.

    python -m staff.benchmarks.bench_seeds            # dagger on hard (~1 minute on 2 cores)
    python -m staff.benchmarks.bench_seeds bc_reg

Five sequential runs would take 5x one run; the process pool should bring that down to
about 5 / cores, plus the workers' start-up. Prints the figures; asserts nothing.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from staff.benchmarks import command_line
from provided import ROOT
from provided.settings import METHODS


def wall(args: list[str]) -> float:
    with tempfile.TemporaryDirectory() as results_dir:
        start = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "main.py"), *args, "--env", "hard",
                        "--no-progress", "--results-dir", results_dir],
                       check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        return time.perf_counter() - start


def main(argv=None) -> None:
    parser = command_line("bench_seeds", __doc__)
    parser.add_argument("method", nargs="?", default="dagger", choices=METHODS,
                        metavar="METHOD", help=f"one of {', '.join(METHODS)} (default: dagger)")
    method = parser.parse_args(argv).method
    one = wall(["--method", method, "--seed", "0"])
    five = wall(["--method", method, "--seeds", "0", "1", "2", "3", "4"])
    print(f"{method} hard on {os.cpu_count()} cores: one seed {one:.1f} s, five seeds {five:.1f} s "
          f"-> {five / one:.2f}x one seed (5x if sequential)")


if __name__ == "__main__":
    main()
