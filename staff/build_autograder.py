"""Write the Gradescope autograder bundle.

    python -m staff.build_autograder OUT.zip

Gradescope unpacks the zip into /autograder/source. At its top level it holds:
- `setup.sh`: run once to build the image; installs Python and the dependencies pinned in
  pyproject.toml (torch from PyTorch's CPU index: Gradescope has no GPU).
- `run_autograder`: run per submission; grades the student files in
  /autograder/submission against the reference (`python -m grader --submission`) and writes
  /autograder/results/results.json. AUTOGRADER_ROOT (default /autograder) and
  AUTOGRADER_PYTHON (default the image's venv) move it, so it can be tested anywhere.
- the reference project files (`grader.trusted.assignment.project_files`), the tests among them.
"""

from __future__ import annotations

import io
import re
import shlex
import sys
import zipfile
from pathlib import Path

from provided.files import write_atomically
from staff import one_path_command
from grader.trusted.assignment import PROBLEMS, ROOT, project_files
from grader.trusted.handout import HandoutError, solution_regions

TORCH_INDEX = "https://download.pytorch.org/whl/cpu"  # CPU wheels: PyPI's pull in CUDA
VENV = "/autograder/venv"
STUDENT_USER = "student"  # runs the student code on Gradescope (setup.sh creates it)
ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed, so the same source gives the same bundle

SETUP_SH = """\
#!/usr/bin/env bash
# Gradescope runs this once, as root, to build the autograder image.
# Written by staff.build_autograder from pyproject.toml's pins; edit those, not this.
# The pins need Python 3.11 or newer: choose Gradescope's Ubuntu 24.04 base image (3.12).
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
apt-get update
apt-get install -y python3 python3-pip python3-venv
if ! python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
    echo "setup.sh: python3 is $(python3 --version 2>&1); the pinned packages need 3.11 or newer." >&2
    echo "setup.sh: choose the Ubuntu 24.04 base image in Gradescope's autograder settings." >&2
    exit 1
fi
python3 -m venv {venv}
{torch_line}{venv}/bin/pip install {requirements}
# The unprivileged user the student code runs as (grader/trusted/sandbox.py), on lines of their own
# so that a test layout can create it without the apt and pip part above.
id -u {student} >/dev/null 2>&1 || \
    useradd --system --no-create-home --shell /usr/sbin/nologin {student}
"""

RUN_AUTOGRADER = """\
#!/usr/bin/env bash
# Gradescope runs this for every submission, as root. Written by staff.build_autograder.
# AUTOGRADER_ROOT and AUTOGRADER_PYTHON override Gradescope's paths, AUTOGRADER_STUDENT_USER
# its user (for testing); the student code runs with that Python too, so it must live where
# the student user can run it.
set -uo pipefail
# Every file made from here on is its maker's alone, whatever umask Gradescope runs with:
# no log or result of the grader's can be written by the student user.
umask 077
root="${{AUTOGRADER_ROOT:-/autograder}}"
python="${{AUTOGRADER_PYTHON:-{venv}/bin/python}}"
student="${{AUTOGRADER_STUDENT_USER:-{student}}}"
results="$root/results/results.json"
mkdir -p "$root/results" "$root/submission"
rm -f "$results"
# The reference and the tests, the submission as uploaded and the results are root's alone:
# the student code (run as {student} by python -m grader) can neither read nor write them.
chmod 700 "$root/source" "$root/submission" "$root/results"
chmod go-w "$root" "$0"
cd "$root/source" || exit 1
user=()
if [ "$(id -u)" = 0 ]; then user=(--student-user "$student"); fi
"$python" -m grader --submission "$root/submission" --gradescope "$results" "${{user[@]}}"
status=$?
if [ ! -s "$results" ]; then
    # The grader itself failed (its error is in the log above); still give Gradescope a result.
    printf '{{"score": 0, "tests": [], "output": "The autograder failed before it could grade this submission (exit status %s). Please tell the course staff."}}\\n' "$status" > "$results"
fi
"""


class BundleError(Exception):
    """The bundle cannot be built; the message says why."""


def pinned_requirements(root: Path = ROOT) -> list[str]:
    """pyproject.toml's dependencies and its `test` extra, as written there."""
    try:
        import tomllib
    except ModuleNotFoundError:
        raise BundleError("building the bundle needs Python 3.11 or newer (tomllib)")
    project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return [*project.get("dependencies", []),
            *project.get("optional-dependencies", {}).get("test", [])]


def setup_script(requirements: list[str], student: str = STUDENT_USER) -> str:
    """setup.sh for these requirements: torch (if any) from the CPU index, then all of them;
    the user `student` made if missing (another name: tests as root with a user of theirs)."""
    torch = [r for r in requirements if re.match(r"torch\b(?![-_.\w])", r.strip())]
    torch_line = (f"{VENV}/bin/pip install --index-url {TORCH_INDEX} {shlex.quote(torch[0])}\n"
                  if torch else "")
    return SETUP_SH.format(venv=VENV, torch_line=torch_line, student=student,
                           requirements=" ".join(shlex.quote(r) for r in requirements))


def build_autograder(out_zip: Path, root: Path = ROOT) -> list[str]:
    """Write the bundle for the reference project at `root` to `out_zip` (atomically).

    Returns:
        The names in the zip.

    Raises:
        BundleError: `root` is not the reference (a student file has no solution region).
    """
    for problem in PROBLEMS:
        path = root / problem.student_file
        try:
            regions = solution_regions(path.read_text(encoding="utf-8"), problem.student_file)
        except (HandoutError, OSError) as err:
            raise BundleError(str(err))
        if not regions:
            raise BundleError(f"{problem.student_file} has no solution region: build the "
                              f"bundle from the reference solution, not from a handout")
    entries = [("setup.sh", setup_script(pinned_requirements(root)).encode(), 0o755),
               ("run_autograder", RUN_AUTOGRADER.format(venv=VENV, student=STUDENT_USER).encode(), 0o755)]
    entries += [(rel, (root / rel).read_bytes(), (root / rel).stat().st_mode & 0o777 | 0o644)
                for rel in project_files(root)]
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o100000 | mode) << 16  # a regular file with these permissions
            bundle.writestr(info, data)
    write_atomically(out_zip, lambda f: f.write(buffer.getvalue()), binary=True)
    return [name for name, _, _ in entries]


def main(argv=None) -> int:
    def run(out_zip: Path) -> str:
        names = build_autograder(out_zip)
        return f"wrote {out_zip} ({len(names)} files); upload it as the Gradescope autograder"

    return one_path_command(argv, "build_autograder", "Write the Gradescope autograder zip: "
                            "setup.sh, run_autograder and the reference with its tests.",
                            "OUT.zip", "the zip to write", run, (BundleError, OSError))


if __name__ == "__main__":
    sys.exit(main())
