"""What a submission that fills its home with folders costs the grading, against an honest
one measured in the same run (issue #21: each within 10 s of the honest grading).

    python -m staff.benchmarks.bench_cleanup                    # both clean-up ways (~20 minutes)
    python -m staff.benchmarks.bench_cleanup namespaces         # or sweep: one way

Needs root, the user `student` and a Python it can run (AUTOGRADER_PYTHON, default
/opt/flappy-student-python/bin/python): running staff/tests/test_attacks_as_root.py once as
root makes both.
Each grading is `python -m grader --submission DIR --student-user student` on the reference
bc.py, flow.py and dagger.py: first as they are, then with a bc.py that also makes
folders in its home at every import (at most 4 s of making per import, so that no task
times out), until it has made 20,000, then 200,000; each twice in turn, the smaller time
kept. In private namespaces its home is a
tmpfs capped at TMPFS_INODES entries, and the making stops there; in the owner sweep
(FLAPPY_NAMESPACES=0, as on Gradescope) the home lies on the disk, and the clean-up deletes
what its budget allows (CLEANUP_SECONDS per clean-up) and leaves the rest out of reach.
The figures are wall times and, as everywhere here, ratios to the unit of
staff/benchmarks/bench_units measured in the same run; the load average is printed too. What a
grading left out of reach is deleted afterwards, and that time is printed apart. Prints
the figures; asserts nothing.
"""

from __future__ import annotations

import json
import math
import os
import pwd
import shutil
import subprocess
import time
from pathlib import Path

from staff.benchmarks import command_line, known
from staff.benchmarks.bench_units import unit_seconds
from staff.grading.cleanup import CLEANUP_SECONDS, Budget, clean_up
from staff.grading.places import TMPFS_INODES, work_base
from grader.trusted.launch import work_folder
from provided import ROOT

USER = "student"
PYTHON = os.environ.get("AUTOGRADER_PYTHON", "/opt/flappy-student-python/bin/python")
COUNTS = (20_000, 200_000)
# Appended to the reference bc.py. Each import adds a line to a file of its own, outside
# every place it may write to, so that the clean-up leaves it for us to read: how many
# folders its home holds, the seconds it spent making them, and whether the home is full.
MAKER = """

import os as _os, time as _time
_home, _start, _full = _os.environ["HOME"], _time.monotonic(), False
_made = len(_os.listdir(_home))
try:
    while _made < {count} and _time.monotonic() - _start < 4:
        _os.mkdir(_os.path.join(_home, str(_made)))
        _made += 1
except OSError:  # a capped tmpfs: no more
    _full = True
with open({report!r}, "a") as _f:
    _f.write(f"{{_made}} {{_time.monotonic() - _start}} {{_full}}\\n")
"""


def grade(submission: Path, env: dict) -> tuple[float, float]:
    """(seconds, score) of grading `submission` as run_autograder does."""
    results = submission.parent / "results.json"
    start = time.monotonic()
    out = subprocess.run([PYTHON, "-m", "grader", "--submission", str(submission),
                          "--student-user", USER, "--gradescope", str(results)], cwd=ROOT,
                         env=env, capture_output=True, text=True)
    seconds = time.monotonic() - start
    if out.returncode != 0:
        raise SystemExit(f"bench_cleanup: the grading failed: {out.stderr.strip()[-500:]}")
    return seconds, json.loads(results.read_text())["score"]


def measure(way: str, unit: float, rounds: int = 2) -> None:
    """Print the gradings' figures in `way`: each of the honest, 20,000 and 200,000 cases
    graded `rounds` times in turn, the smallest time of each kept (a neighbour's load
    only ever adds time)."""
    student = pwd.getpwnam(USER)
    env = {**os.environ, "FLAPPY_NAMESPACES": "1" if way == "namespaces" else "0"}
    # Not in /tmp: the student's private tmpfs there would hide the report from both sides.
    folder = work_folder("bench-cleanup-", work_base())
    try:
        submission = folder / "submission"
        submission.mkdir()
        for name in ("flow.py", "dagger.py"):
            (submission / name).write_text((ROOT / name).read_text())
        report = folder / "made"
        report.touch()
        os.chown(report, student.pw_uid, student.pw_gid)
        folder.chmod(0o755)
        best = {}
        for _ in range(rounds):
            for count in (0, *COUNTS):
                (submission / "bc.py").write_text((ROOT / "bc.py").read_text() + (MAKER.format(
                    count=count, report=str(report)) if count else ""))
                report.write_text("")
                seconds, score = grade(submission, env)
                lines = [line.split() for line in report.read_text().splitlines()]
                start = time.monotonic()
                left = clean_up(student.pw_uid, student.pw_gid, [], Budget(3600))
                after = time.monotonic() - start
                if seconds < best.get(count, (math.inf,))[0]:
                    best[count] = (seconds, score, lines, after, left)
        honest = best[0][0]
        print(f"  {way}: honest grading {honest:.1f} s ({honest / unit:.2f} units), score "
              f"{best[0][1]:g}", flush=True)
        for count in COUNTS:
            seconds, score, lines, after, left = best[count]
            made = max(int(line[0]) for line in lines)
            making = sum(float(line[1]) for line in lines)
            full = ", then its home was full" if any(line[2] == "True" for line in lines) else ""
            print(f"  {way}: P1 making {count:,} folders ({made:,} made in {making:.1f} s{full}): "
                  f"{seconds:.1f} s ({seconds / unit:.2f} units), {seconds - honest:+.1f} s "
                  f"against the honest grading ({seconds - honest - making:+.1f} s besides the "
                  f"making), score {score:g}; deleting what it left out of reach afterwards took "
                  f"{after:.1f} s{' (' + '; '.join(left) + ')' if left else ''}", flush=True)
    finally:
        shutil.rmtree(folder)


def main(argv=None) -> None:
    parser = command_line("bench_cleanup", __doc__)
    parser.add_argument("ways", nargs="*", metavar="WAY",
                        help="namespaces and/or sweep: the clean-up ways (default: both)")
    ways = known(parser, parser.parse_args(argv).ways, ("namespaces", "sweep"), "way") \
        or ["namespaces", "sweep"]
    if os.geteuid() != 0:
        raise SystemExit("bench_cleanup: run it as root (it grades as the user student)")
    check = subprocess.run(["setpriv", f"--reuid={USER}", f"--regid={USER}", "--clear-groups",
                            PYTHON, "-c", "import torch"], capture_output=True)
    if check.returncode != 0:
        raise SystemExit(f"bench_cleanup: the user {USER} cannot run {PYTHON} with torch; set "
                         f"AUTOGRADER_PYTHON, or run staff/tests/test_attacks_as_root.py once "
                         f"as root")
    unit = unit_seconds()
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; unit {unit:.2f} s; "
          f"clean-up budget {CLEANUP_SECONDS:g} s per clean-up, a private tmpfs holds "
          f"{TMPFS_INODES:,} entries", flush=True)
    for way in ways:
        measure(way, unit)
    print(f"load average {os.getloadavg()[0]:.1f}; unit (last) {unit_seconds():.2f} s")


if __name__ == "__main__":
    main()
