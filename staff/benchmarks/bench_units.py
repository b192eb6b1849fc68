"""Speed in machine units: each method's wall time from the command line, divided by a unit
measured in the same run, so the figures compare across machines (which vary ~2x in speed).

    python -m staff.benchmarks.bench_units                 # bc_reg, dagger, bc_flow (~4 minutes)
    python -m staff.benchmarks.bench_units dagger          # one method
    python -m staff.benchmarks.bench_units dagger_flow     # DAgger with the flow learner (not run by default)
    python -m staff.benchmarks.bench_units --threads       # 1 against 2 torch threads per method

The unit is 2000 Adam steps of the BC MLP (4-256-256-20) at batch 256 on 2 torch threads,
the core of a BC run. The unit is measured before and after the methods and the smaller of the
two is used, so a neighbour's load during one of them does not inflate it. A method's time
is `python main.py --method M --env hard` with default settings, imports and evaluation
included. Targets: bc_reg <= 2.5 and dagger <= 3.0 units (issue #11), bc_flow <= 11 (issue #23),
dagger_flow <= 25 (issue #34; issue #25's 15 was out of reach).
The load average is printed too: two threads slow down badly when another process holds a
core, and then the unit is inflated. Prints the figures; asserts nothing.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import torch

from staff.benchmarks import command_line, known
from provided import ROOT

METHODS = ("bc_reg", "dagger", "bc_flow")  # the default; dagger_flow costs far more than all three
TARGETS = {"bc_reg": 2.5, "dagger": 3.0, "bc_flow": 11.0, "dagger_flow": 25.0}


def unit_seconds() -> float:
    """Wall time of one unit: 2000 Adam steps of a 4-256-256-20 MLP at batch 256, 2 threads.

    A plain torch loop, independent of the project's code, so that making the project
    faster cannot make the unit faster too.
    """
    torch.manual_seed(0)
    torch.set_num_threads(2)
    net = torch.nn.Sequential(torch.nn.Linear(4, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                              torch.nn.ReLU(), torch.nn.Linear(256, 20))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    b_states, b_actions = torch.rand(20_000, 4), torch.rand(20_000, 20)
    start = time.perf_counter()
    for _ in range(2000):
        mb_idx = torch.randint(0, len(b_states), (256,))
        loss = ((net(b_states[mb_idx]) - b_actions[mb_idx]) ** 2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return time.perf_counter() - start


def cli_seconds(method: str, extra: list[str] = ()) -> float:
    """Wall time of `python main.py --method M --env hard` with default settings."""
    with tempfile.TemporaryDirectory() as results_dir:
        start = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "main.py"), "--method", method, "--env", "hard",
                        "--no-progress", "--results-dir", results_dir, *extra],
                       check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        return time.perf_counter() - start


def main(argv=None) -> None:
    parser = command_line("bench_units", __doc__)
    parser.add_argument("methods", nargs="*", metavar="METHOD",
                        help=f"some of {', '.join(TARGETS)} (default: {', '.join(METHODS)})")
    parser.add_argument("--threads", action="store_true",
                        help="time each method on 1 and on 2 torch threads")
    args = parser.parse_args(argv)
    methods = known(parser, args.methods, TARGETS, "method") or list(METHODS)
    compare_threads = args.threads
    isa = os.environ.get("MKL_ENABLE_INSTRUCTIONS", "native")
    before = unit_seconds()
    print(f"{os.cpu_count()} cores, MKL_ENABLE_INSTRUCTIONS={isa}, load average "
          f"{os.getloadavg()[0]:.1f}; unit (first) {before:.2f} s", flush=True)
    walls = {}
    for method in methods:
        options = ([("--threads 1", ["--threads", "1"]), ("--threads 2", ["--threads", "2"])]
                    if compare_threads else [("defaults", [])])
        walls[method] = [(label, cli_seconds(method, extra)) for label, extra in options]
    after = unit_seconds()
    unit = min(before, after)
    print(f"load average {os.getloadavg()[0]:.1f}; unit (last) {after:.2f} s; unit used: {unit:.2f} s "
          f"(2000 Adam steps, 4-256-256-20 MLP, batch 256, 2 threads)")
    for method in methods:
        for label, wall in walls[method]:
            verdict = "ok" if wall / unit <= TARGETS[method] else "OVER"
            print(f"  {method:11s} hard, {label}: {wall / unit:5.2f} units ({wall:.1f} s; "
                  f"target <= {TARGETS[method]:g}: {verdict})")


if __name__ == "__main__":
    main()
