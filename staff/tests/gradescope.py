"""A Gradescope-like /autograder for the tests of the bundle (test_bundle and the attacks as
root: test_attacks_as_root, test_leftovers_as_root, test_gradings_as_root).

As root, run_autograder runs the student code as the unprivileged user setup.sh creates, so
the Python it names must be one that user can run: AUTOGRADER_PYTHON, or one built here
once with the OS's python3 in /opt (root's home is closed to other users).

Every test as root grades as TEST_USER: FLAPPY_TEST_STUDENT_USER, or the bundle's own
user. Two gradings as one user kill each other's processes, so whoever runs these tests
beside other gradings on one machine names a user of their own.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest

from grader.trusted.assignment import ROOT
from staff.build_autograder import STUDENT_USER, pinned_requirements, setup_script

# The user every test as root grades as (and makes where it is missing).
TEST_USER = os.environ.get("FLAPPY_TEST_STUDENT_USER") or STUDENT_USER

# Built once, reused by later runs; outside every folder the student user may write to, which
# the grader covers with a private tmpfs where it can (staff/grading/cleanup.py); one per user.
STUDENT_PYTHON = Path("/opt/flappy-student-python"
                      + ("" if TEST_USER == STUDENT_USER else f"-{TEST_USER}"))


def runs_as_student(python) -> bool:
    """Whether an unprivileged user can run `python` with the packages the grader needs."""
    check = subprocess.run(["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups",
                            str(python), "-c", "import torch, gymnasium, pytest_timeout"],
                           capture_output=True)
    return check.returncode == 0


@pytest.fixture(scope="session")
def student_python():
    """A Python with the pins that the student user can run."""
    if os.environ.get("AUTOGRADER_PYTHON"):
        python = Path(os.environ["AUTOGRADER_PYTHON"])
        assert runs_as_student(python), f"AUTOGRADER_PYTHON={python} cannot be run by other users"
        return python
    if os.name != "posix" or os.geteuid() != 0:
        return Path(sys.executable)  # no user switch without root: any Python will do
    python = STUDENT_PYTHON / "bin" / "python"
    if not runs_as_student(python):
        system = shutil.which("python3", path="/usr/local/bin:/usr/bin:/bin")
        assert system, "no python3 outside root's home to build the student's Python with"
        shutil.rmtree(STUDENT_PYTHON, ignore_errors=True)
        subprocess.run([system, "-m", "venv", str(STUDENT_PYTHON)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *pinned_requirements(ROOT)],
                       check=True, timeout=1200)
        STUDENT_PYTHON.chmod(0o755)
    assert runs_as_student(python), f"{python} was built but other users cannot run it"
    return python


@pytest.fixture(scope="session")
def student_user():
    """(uid, gid) of TEST_USER, the unprivileged user the student code runs as, made where
    it is missing by setup.sh's own user lines, as on Gradescope (root only)."""
    if os.name != "posix" or os.geteuid() != 0:
        pytest.skip("needs root, to create and become the student user")
    import pwd  # POSIX only

    make_test_user()
    user = pwd.getpwnam(TEST_USER)
    return user.pw_uid, user.pw_gid


def make_test_user() -> None:
    """Make TEST_USER with setup.sh's own user lines, where it is missing."""
    setup = setup_script([], TEST_USER)
    subprocess.run(["bash", "-c", setup[setup.index("# The unprivileged user"):]], check=True)


@pytest.fixture(scope="session")
def gradescope(student_python):
    """/autograder as Gradescope lays it out (world-readable, as unpacked), with the student
    user created by setup.sh's own user lines, and nothing of the apt and pip part."""
    base = Path(tempfile.mkdtemp(prefix="flappy-gradescope-"))
    base.chmod(0o755)
    root = base / "autograder"
    with tempfile.TemporaryDirectory() as private:  # the zip holds the reference: not here
        made = subprocess.run([sys.executable, "-m", "staff.build_autograder",
                               f"{private}/autograder.zip"], cwd=ROOT, capture_output=True,
                              text=True)
        assert made.returncode == 0, made.stderr
        with zipfile.ZipFile(f"{private}/autograder.zip") as bundle:
            bundle.extractall(root / "source")
    for path in [root, *root.rglob("*")]:
        path.chmod(0o755 if path.is_dir() else 0o644)
    shutil.copy(root / "source" / "run_autograder", root / "run_autograder")
    (root / "run_autograder").chmod(0o755)
    if os.name == "posix" and os.geteuid() == 0:
        make_test_user()
    yield root
    shutil.rmtree(base, ignore_errors=True)


def submit(gradescope, student_python, files: dict, umask: int = 0o022):
    """Run run_autograder on `files` ({name: text}) under `umask`; (its process,
    results.json, the scores by problem, the seconds it took)."""
    shutil.rmtree(gradescope / "submission", ignore_errors=True)
    (gradescope / "submission").mkdir()
    for name, text in files.items():
        (gradescope / "submission" / name).write_text(text)
    env = {**os.environ, "AUTOGRADER_ROOT": str(gradescope),
           "AUTOGRADER_PYTHON": str(student_python), "AUTOGRADER_STUDENT_USER": TEST_USER}
    start = time.monotonic()
    proc = subprocess.run(["bash", str(gradescope / "run_autograder")], capture_output=True,
                          text=True, env=env, timeout=600, preexec_fn=lambda: os.umask(umask))
    results = json.loads((gradescope / "results" / "results.json").read_text())
    scores = {}
    for test in results["tests"]:
        problem = test["name"].split(" ")[0]
        scores[problem] = scores.get(problem, 0) + test["score"]
    return proc, results, scores, time.monotonic() - start
