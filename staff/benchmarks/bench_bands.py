"""The story on every instruction set: the expected bands, per MKL code path.

    python -m staff.benchmarks.bench_bands                    # the whole matrix (~20 minutes on 2 cores)
    python -m staff.benchmarks.bench_bands --isa native       # one instruction set
    python -m staff.benchmarks.bench_bands --bands dagger     # some bands only
    python -m staff.benchmarks.bench_bands --record           # ... and record the figures
    python -m staff.benchmarks.bench_bands --bands bc_flow_hard --isa SSE4_2 --record
                                                        # record one cell, keep the others
    python -m staff.benchmarks.bench_bands --show             # the recorded figures, no runs

Another CPU computes the same matrix products with other float round-off, and the
imitation-learning story must not hang on it. MKL picks its code path once, at start-up,
from `MKL_ENABLE_INSTRUCTIONS`, so each instruction set runs in a fresh child process
with that variable set; the child runs the seeds of each band one after the other on one
torch thread, the default of `main.py` (so each row is the row `main.py --seed k` writes).
Every number is a mean episode length over 100 held-out evaluation episodes.

The bands, their methods, seeds and instruction sets are provided/bands.py's.
Prints the matrix and each band's verdict; asserts nothing. With --record it also writes
each band's figures into provided/measured_bands.py, with the constants and default
settings they rest on (`conditions`), which staff/tests/experiments/test_health.py and staff/tests/provided/test_bands.py
read: a change of those fails test_bands until the figures are measured again.
"""

from __future__ import annotations

import argparse
import json
import os
import pprint
import runpy
import subprocess
import sys
import time

from staff.benchmarks import command_line
from provided import ROOT
from provided.bands import BANDS, ISAS
from provided.files import write_atomically
from experiments.knobs import conditions

RECORD = ROOT / "provided" / "measured_bands.py"  # shipped: health reads its conditions


def verdict(name: str, means: list[list[float]]) -> str:
    """Whether one band's per-seed means (each a list over rounds) lie in it."""
    band = next(b for b in BANDS if b.name == name)
    return "in band" if all(band.holds(seed) for seed in means) else "OUT OF BAND"


def child(isa: str, names: list[str]) -> None:
    """Run the chosen bands' seeds here (MKL already started with this process's code path)."""
    from env.flappy import DEFAULT_PIPE_SPEED
    from experiments.methods import train_and_evaluate
    from provided.seeds import seed_everything
    from provided.settings import Run, settings_for

    for band in BANDS:
        if band.name not in names or isa not in band.isas:
            continue
        means, start = [], time.perf_counter()
        for seed in band.seeds:
            seed_everything(seed, 1)
            rows = train_and_evaluate(Run(band.method, settings_for(band.method, {}, band.env),
                                          band.env, DEFAULT_PIPE_SPEED, seed))
            means.append([round(r["mean"], 2) for r in rows])
        print(json.dumps({"isa": isa, "band": band.name, "means": means,
                          "seconds": round(time.perf_counter() - start, 1)}), flush=True)


def show(isa: str, name: str, means: list[list[float]], seconds: float | None = None) -> str:
    label = "unset" if isa == "native" else isa
    rows = " / ".join(" ".join(f"{m:.0f}" for m in seed) for seed in means)
    took = "" if seconds is None else f"  ({seconds:.0f} s)"
    return (f"MKL_ENABLE_INSTRUCTIONS={label:6s} {name:13s} {verdict(name, means):12s} "
            f"{rows}{took}")


def record(isa: str, name: str, means: list[list[float]]) -> None:
    """Put one band's figures into provided/measured_bands.py, with today's conditions,
    keeping every other band's figures. The file is read again just before it is written,
    so that bands recorded by two benchmarks at once (say, one per instruction set) all land."""
    measured = runpy.run_path(str(RECORD))["MEASURED"]
    measured[(isa, name)] = means
    text = ('"""Mean episode lengths with the default settings, per (instruction set, band):\n'
            'one list per training seed, one mean per round, and the conditions they were\n'
            'measured under. Written by the staff\'s bench_bands --record; do not edit by hand.\n'
            'The bands they are checked against: provided/bands.py; health reads the\n'
            'conditions (experiments/knobs.py\'s changed_since_recorded).\n"""\n\n'
            f"MEASURED = {pprint.pformat(measured, width=100, compact=True, sort_dicts=False)}\n\n"
            f"MEASURED_WITH = {pprint.pformat(conditions(), width=100, compact=True)}\n")
    write_atomically(RECORD, lambda f: f.write(text))


def main() -> None:
    parser = command_line("bench_bands", __doc__)
    parser.add_argument("--isa", nargs="+", choices=ISAS, default=list(ISAS))
    parser.add_argument("--bands", nargs="+", default=[b.name for b in BANDS], metavar="BAND",
                        help="some of " + ", ".join(b.name for b in BANDS) + " (or a prefix: dagger)")
    parser.add_argument("--record", action="store_true",
                        help="write each band's figures into provided/measured_bands.py")
    parser.add_argument("--show", action="store_true", help="print the recorded figures only")
    parser.add_argument("--child", choices=ISAS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    names = [b.name for b in BANDS if any(b.name.startswith(x) for x in args.bands)]
    if args.child:
        child(args.child, names)
        return
    from provided.measured_bands import MEASURED

    if args.show:
        for (isa, name), means in MEASURED.items():
            if isa in args.isa and name in names:
                print(show(isa, name, means))
        return
    for isa in args.isa:
        env = dict(os.environ)
        env.pop("MKL_ENABLE_INSTRUCTIONS", None)
        if isa != "native":
            env["MKL_ENABLE_INSTRUCTIONS"] = isa
        proc = subprocess.Popen([sys.executable, "-m", "staff.benchmarks.bench_bands", "--child", isa,
                                 "--bands", *names], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                text=True)
        for line in proc.stdout:
            cell = json.loads(line)
            print(show(isa, cell["band"], cell["means"], cell["seconds"]), flush=True)
            if args.record:
                record(isa, cell["band"], cell["means"])
        if proc.wait() != 0:
            raise SystemExit(f"the {isa} child failed")


if __name__ == "__main__":
    main()
