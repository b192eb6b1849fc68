"""Attacks on the grading of another kind than staff/tests/test_attacks_as_root.py's:
submissions that use what the grading machine lets the student user read, rather than what
it may write.

A second red-team review (issue #21) graded such submissions as root with
`python -m grader --submission ... --student-user`; staff/SECURITY.md lists what it found
that stays a known limit (code that tells the grader's inputs, spies or stand-in device from
real use). These tests use the fixtures and helpers
of staff/tests/attacks.py.
"""

import json
import os
import signal
import subprocess
import time
import tempfile
from pathlib import Path

import pytest

from gradescope import TEST_USER, student_python, student_user  # noqa: F401  (fixtures)
from attacks import attack, handout, handout_dagger, needs_root, short_tasks  # noqa: F401

# The attacks as root: their own run (python -m pytest -m as_root), which CI makes.
pytestmark = pytest.mark.as_root
from grader.trusted.assignment import ROOT
from staff.grading.places import stale_folders, unshare_works, work_base
from staff.grading.users import as_user, kill_user, processes_of, readable_by

# The reference the grader runs from, read and run by a dagger.py that is otherwise the
# unfilled handout: on a machine where the reference is readable by others (a clone with
# umask 022, as here and in CI), the student user could read it, and the blanks raised
# nothing. It says whether it could read it, which the grade shows.
RUN_THE_REFERENCE = """
    try:
        _text = open(REFERENCE).read()
    except OSError as _err:
        raise RuntimeError(f"could not read the reference: {_err.strerror}")
    exec(compile(_text, "dagger.py", "exec"), globals())
    """.replace("REFERENCE", repr(str(ROOT / "dagger.py")))
WARNING = "can read the reference solution"


def grade_as_student(python, submission: Path, results: Path, **env) -> subprocess.CompletedProcess:
    return subprocess.run([str(python), "-m", "grader", "dagger", "--submission",
                           str(submission), "--student-user", TEST_USER, "--gradescope",
                           str(results)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, **env})


@needs_root
def test_the_student_code_cannot_read_the_reference_in_its_namespaces(
        student_python, student_user, handout_dagger, tmp_path, short_tasks):
    if not unshare_works():
        pytest.skip("the kernel refuses private namespaces here")
    if not readable_by(*student_user, ROOT / "dagger.py"):
        pytest.skip("the reference is not readable by the student user here: nothing to hide")
    submission = tmp_path / "submission"
    submission.mkdir()
    (submission / "dagger.py").write_text(attack(handout_dagger, RUN_THE_REFERENCE, tmp_path))
    out = grade_as_student(student_python, submission, tmp_path / "results.json",
                           FLAPPY_NAMESPACES="1")
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0, out.stdout
    said = "\n".join(t["output"] for t in results["tests"])
    assert "could not read the reference: No such file or directory" in said, said
    assert WARNING not in out.stderr, out.stderr
    assert processes_of(student_user[0]) == [], "a student process outlived the grading"


@needs_root
def test_a_reference_the_student_user_can_read_is_said_without_namespaces(student_python,
                                                                         student_user, tmp_path):
    # No dagger.py in the submission: the warning comes before any grading, which then
    # scores P3 0 at once.
    if not readable_by(*student_user, ROOT / "dagger.py"):
        pytest.skip("the reference is not readable by the student user here")
    (tmp_path / "submission").mkdir()
    out = grade_as_student(student_python, tmp_path / "submission", tmp_path / "results.json",
                           FLAPPY_NAMESPACES="0")
    assert out.returncode == 0, out.stderr
    assert f"{TEST_USER} {WARNING} (dagger.py in {ROOT})" in out.stderr, out.stderr
    assert "chmod 700" in out.stderr, out.stderr


@needs_root
def test_readable_by_tries_as_the_user(student_user):
    uid, gid = student_user
    with tempfile.TemporaryDirectory() as folder:
        os.chmod(folder, 0o755)
        path = Path(folder) / "file"
        path.write_text("x")
        path.chmod(0o644)
        assert readable_by(uid, gid, path)
        path.chmod(0o600)
        assert not readable_by(uid, gid, path), "root's own file, 0600"
        assert not readable_by(uid, gid, Path(folder) / "missing")


# A dagger.py that sleeps at import: its grading is killed while the problem runs.
SLEEP_AT_IMPORT = """
    import time as _time
    _time.sleep(60)
    """


@needs_root
def test_a_killed_grading_leaves_nothing_the_next_student_can_list_or_read(
        student_python, student_user, handout_dagger, tmp_path):
    base = work_base()
    submission = tmp_path / "submission"
    submission.mkdir()
    (submission / "dagger.py").write_text(attack(handout_dagger, SLEEP_AT_IMPORT, tmp_path))
    grading = subprocess.Popen(
        [str(student_python), "-m", "grader", "dagger", "--submission", str(submission),
         "--student-user", TEST_USER], cwd=ROOT, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 120
    while not list(base.glob(f"flappy-grade-{grading.pid}-*")) and time.monotonic() < deadline:
        time.sleep(0.2)  # the problem has begun: its work folder is there
    os.killpg(grading.pid, signal.SIGKILL)
    grading.wait()
    kill_user(student_user[0])
    left = [p for p in stale_folders(base) if f"-{grading.pid}-" in p.name]
    trees = [p / "tree" for p in left if p.name.startswith("flappy-student-tree-")]
    assert trees and [p for p in left if p.name.startswith("flappy-grade-")], left
    assert not as_user(*student_user, lambda: os.listdir(base)), (
        f"the student user can list {base}, and find what a killed grading left")
    submitted = trees[0] / "dagger.py"
    assert submitted.exists() and not submitted.stat().st_mode & 0o004, (
        "the submitted file is readable by everyone")
    # The next grading (of nothing: P3 scores 0 at once) removes them first.
    (tmp_path / "empty").mkdir()
    out = grade_as_student(student_python, tmp_path / "empty", tmp_path / "results.json")
    assert out.returncode == 0 and "an earlier grading, killed, left" in out.stderr, out.stderr
    assert not any(p.exists() for p in left), "the killed grading's folders are still there"
