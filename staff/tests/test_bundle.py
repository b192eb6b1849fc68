"""The Gradescope bundle (staff.build_autograder): unpacked into a folder laid out as
Gradescope lays out /autograder (staff/tests/gradescope.py), its run_autograder run there;
and, as root, the student user it makes.
"""

import os
import subprocess
import sys
import zipfile

import pytest

from commands import AUTOGRADER_FILES, STUDENT_FILES, handout, mutant, reference  # noqa: F401
from gradescope import TEST_USER, gradescope, student_python, submit  # noqa: F401  (fixtures)
from grader.trusted.assignment import PROBLEMS, ROOT
from grader.trusted.grades import list_tests
from staff.build_autograder import BundleError, build_autograder, pinned_requirements


def run_autograder(gradescope, student_python, files):
    """Submit `files` ({name: text}) and run run_autograder; (its process, results.json)."""
    proc, results, _, _ = submit(gradescope, student_python, files)
    return proc, results


def test_bundle_has_executable_scripts_and_installs_every_pin(tmp_path):
    build_autograder(tmp_path / "autograder.zip")
    with zipfile.ZipFile(tmp_path / "autograder.zip") as bundle:
        modes = {info.filename: info.external_attr >> 16 & 0o777 for info in bundle.infolist()}
        setup = bundle.read("setup.sh").decode()
        bundle.extractall(tmp_path / "source")
    assert modes["setup.sh"] == modes["run_autograder"] == 0o755
    assert {"grader/trusted/grade.py", *STUDENT_FILES, *AUTOGRADER_FILES} <= set(modes)
    assert "staff/mutation_check.py" not in modes and "staff/tests/test_tools.py" not in modes
    for requirement in pinned_requirements(ROOT):
        assert f" {requirement}" in setup, f"setup.sh does not install {requirement}"
    assert "useradd" in setup.split("# The unprivileged user")[1], (
        "setup.sh creates the student user on lines of their own, after the install")
    for script in ("setup.sh", "run_autograder"):
        check = subprocess.run(["bash", "-n", str(tmp_path / "source" / script)],
                               capture_output=True, text=True)
        assert check.returncode == 0, check.stderr


def test_bundle_gives_the_reference_full_marks(gradescope, student_python):
    files = {n: reference(n) for n in STUDENT_FILES}
    proc, results = run_autograder(gradescope, student_python, files)
    assert proc.returncode == 0, proc.stderr
    assert results["score"] == 6.0
    assert all(t["score"] == t["max_score"] and t["status"] == "passed" for t in results["tests"])
    assert len({t["name"] for t in results["tests"]}) == len(results["tests"])
    assert sum(t["max_score"] for t in results["tests"]) == pytest.approx(6.0)
    # written through a temporary file and a rename: nothing else is left in results/
    assert [p.name for p in (gradescope / "results").iterdir()] == ["results.json"]


def test_bundle_gives_a_handout_file_zero_and_explains_a_missing_one(gradescope, student_python,
                                                                      handout):
    # One grading for three cases: an honest bc.py keeps its marks, the unfilled flow.py
    # scores 0 in every test without crashing, and the missing dagger.py is said per test.
    files = {"bc.py": reference("bc.py"), "flow.py": (handout / "flow.py").read_text()}
    proc, results = run_autograder(gradescope, student_python, files)
    assert proc.returncode == 0, proc.stderr
    assert results["score"] == 2.0
    expected = sum(len(list_tests(ROOT, p.test_file)) for p in PROBLEMS)
    assert len(results["tests"]) == expected
    p2 = [t for t in results["tests"] if t["name"].startswith("P2 ")]
    assert p2 and all(t["score"] == 0 and "NotImplementedError" in t["output"] for t in p2)
    assert "dagger.py is not in the submission" in results["output"]
    p3 = [t for t in results["tests"] if t["name"].startswith("P3 ")]
    assert p3 and all(t["score"] == 0 and "dagger.py is not in the submission" in t["output"]
                      for t in p3)


def test_bundle_takes_exactly_a_mutants_test_points(gradescope, student_python):
    file_name, text = mutant("flow t half range")
    proc, results = run_autograder(gradescope, student_python, {file_name: text})  # flow.py alone
    assert proc.returncode == 0, proc.stderr
    p2 = [t for t in results["tests"] if t["name"].startswith("P2 ")]
    lost = [t for t in p2 if t["score"] < t["max_score"]]
    assert [t["name"] for t in lost] == ["P2 flow.py: test_flow_loss_draws_t_uniformly_on_zero_one"]
    assert "t should be uniform on [0, 1]" in lost[0]["output"]
    assert results["score"] == pytest.approx(2.0 - lost[0]["max_score"])


def test_build_autograder_refuses_a_handout(handout, tmp_path):
    with pytest.raises(BundleError, match="no solution region"):
        build_autograder(tmp_path / "bundle.zip", root=handout)
    assert not (tmp_path / "bundle.zip").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                    reason="--student-user is root's, on Linux")
def test_grade_names_a_student_python_the_student_user_cannot_run(tmp_path, gradescope,
                                                                 student_python):
    # (gradescope: its setup.sh makes the user.) A Python behind a folder of root's alone,
    # as one in root's home is: before this check, every test failed with "the student
    # process exited before it answered".
    tmp_path.chmod(0o700)
    (tmp_path / "python").symlink_to(student_python)
    out = subprocess.run([sys.executable, "-m", "grader", "dagger", "--student-user", TEST_USER],
                         cwd=ROOT, capture_output=True, text=True, timeout=60,
                         env={**os.environ, "FLAPPY_STUDENT_PYTHON": str(tmp_path / "python")})
    assert out.returncode == 2 and out.stdout == "", out.stdout
    assert out.stderr.splitlines()[-1].endswith(
        f"--student-user {TEST_USER}: that user cannot run {tmp_path / 'python'}; name one it can "
        f"with FLAPPY_STUDENT_PYTHON (a venv outside root's home, built with the system's "
        f"python3)"), out.stderr
