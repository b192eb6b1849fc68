"""The student process (grader/trusted/sandbox.py): how it starts, fails and is limited on the
machines students have, and what it answers that the trusted side must tame.

These tests run anywhere, as any user: a student process that cannot start, one that dies, a
memory hog, the local autograder rehearsed on macOS (which refuses memory limits) and on
Windows (which has no POSIX pieces) by the plugins staff/tests/pretend_macos.py and
pretend_windows.py, a submission thousands of folders deep, and answers with student text
or over the caps. The attacks as root: test_attacks_as_root.py and test_leftovers_as_root.py.
"""

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from commands import run
from grader import protocol
from grader.protocol import TEXT_LIMITS
from grader.trusted.assignment import ROOT, copy_project
from grader.trusted.answers import AnswerTooLarge, StudentError, StudentStartError, unpacked
from grader.trusted import launch
from grader.trusted.sandbox import StudentProcess

TESTS = Path(__file__).resolve().parent
LOST = ("Traceback", "ConnectionResetError", "BrokenPipeError", "IndexError")


# ---- the student process on the machines students have ---------------------------------

def assert_said_in_each_test(env: dict, line: str, tmp_path: Path) -> None:
    """tests/test_bc.py run under `env` fails each of its tests with `line` (its JUnit
    report says so; the score's table once, the others pointing at it), and nothing else:
    no traceback, no socket error, no pytest internal error."""
    from xml.etree import ElementTree

    from grader.trusted.grades import list_tests

    report = tmp_path / "junit.xml"
    out = run("-m", "pytest", "-p", "no:cacheprovider", f"--junitxml={report}",
              "tests/test_bc.py", env=env)
    assert out.returncode == 1, out.stdout
    said = [case.find("failure").get("message") for case in
            ElementTree.parse(report).getroot().iter("testcase")]
    assert len(said) == len(list_tests(ROOT, "tests/test_bc.py")), out.stdout
    assert all(line in message for message in said), said
    assert out.stdout.count(line) == 1 and out.stdout.count("fails as ") == len(said) - 1, (
        out.stdout)
    assert not any(word in out.stdout for word in (*LOST, "INTERNALERROR")), out.stdout


@pytest.mark.parametrize("mode", ["fork", "spawn"])
def test_a_student_process_that_cannot_start_says_why_once_in_every_test(tmp_path, mode):
    # A Python without torch, as a student gets who installed it for another interpreter.
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(tmp_path / "venv")],
                   check=True)
    assert_said_in_each_test(
        {"FLAPPY_STUDENT_PYTHON": str(tmp_path / "venv" / "bin" / "python"),
         "FLAPPY_SANDBOX": mode},
        "the student process could not start: ModuleNotFoundError: No module named 'torch'",
        tmp_path)


@pytest.mark.parametrize("mode", ["fork", "spawn"])
def test_a_student_python_that_does_not_exist_is_named_in_every_test(tmp_path, mode):
    missing = tmp_path / "no-such-python"
    assert_said_in_each_test(
        {"FLAPPY_STUDENT_PYTHON": str(missing), "FLAPPY_SANDBOX": mode},
        f"the student process could not start: {missing}: No such file or directory", tmp_path)


def test_the_student_python_is_the_file_a_check_in_another_folder_would_find(monkeypatch,
                                                                            tmp_path):
    # The grader checks it in its own folder, the student process starts in the student's.
    monkeypatch.setenv("FLAPPY_STUDENT_PYTHON", "python3")
    assert launch.student_python() == shutil.which("python3")  # not the fixture of that name
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FLAPPY_STUDENT_PYTHON", "venv/bin/python")
    assert launch.student_python() == str(tmp_path / "venv" / "bin" / "python")


def test_an_unknown_sandbox_mode_is_named_in_every_test(tmp_path):
    assert_said_in_each_test(
        {"FLAPPY_SANDBOX": "forkserver"},
        "the student process could not start: FLAPPY_SANDBOX=forkserver is not one of ", tmp_path)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_an_autograder_run_starts_the_student_process_before_pytest_imports_torch(tmp_path):
    # The student's Python notes whether torch was loaded in pytest's process as it started.
    marker, wrapper = tmp_path / "torch-was-loaded", tmp_path / "python"
    wrapper.write_text(f'#!/bin/sh\nif grep -q libtorch /proc/$PPID/maps; then echo yes; else '
                       f'echo no; fi > "{marker}"\nexec "{sys.executable}" "$@"\n')
    wrapper.chmod(0o755)
    env = {"FLAPPY_STUDENT_PYTHON": str(wrapper)}
    out = run("-m", "pytest", "-p", "no:cacheprovider", "--collect-only", "tests/test_bc.py",
              env=env)
    assert out.returncode == 0, out.stdout
    assert marker.read_text().strip() == "no", "the student process started after torch loaded"
    marker.unlink()
    out = run("-m", "pytest", "-p", "no:cacheprovider", "--collect-only", "staff/tests/env/test_env.py",
              env=env)
    assert out.returncode == 0 and not marker.exists(), "no autograder file, no student process"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is Linux's")
def test_a_fork_server_that_dies_is_reported_in_one_line_from_then_on():
    process = StudentProcess(ROOT, sys.executable, None, "fork")
    try:
        assert process.call("preflight", {"module": "bc"})["ok"]
        process.server.process.kill()
        for _ in range(2):
            with pytest.raises(StudentStartError) as err:
                process.call("preflight", {"module": "flow"})
            assert str(err.value).startswith("the student process has gone away: ")
            assert "\n" not in str(err.value)
    finally:
        process.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="macOS refuses the memory limit, so nothing stops a hog there")
def test_the_memory_limit_stops_a_hog_and_leaves_room_for_torch(tmp_path):
    copy_project(tmp_path)
    (tmp_path / "bc.py").write_text("_hog = []\nwhile True:\n    _hog.append(bytearray(1 << 26))\n")
    process = student_process_for(tmp_path)
    try:
        with pytest.raises(StudentError, match="MemoryError"):
            process.call("preflight", {"module": "bc"})
        assert process.call("preflight", {"module": "flow"})["ok"], "torch is imported and usable"
    finally:
        process.close()


def student_process_for(tree: Path) -> StudentProcess:
    mode = "fork" if sys.platform.startswith("linux") else "spawn"
    return StudentProcess(tree, sys.executable, None, mode)


def test_limits_that_macos_refuses_are_skipped_and_the_grade_is_the_same(tmp_path):
    log = tmp_path / "refused.txt"
    out = run("-m", "grader", "bc", env={
        "PYTHONPATH": str(TESTS), "PYTEST_ADDOPTS": "-p pretend_macos",
        "PRETEND_MACOS_LOG": str(log), "FLAPPY_SANDBOX": "spawn"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00", out.stdout
    assert "RLIMIT_DATA" in log.read_text(), "the memory limit was never refused"


def test_the_local_autograder_takes_no_posix_only_path_on_windows(tmp_path):
    # The student process pretends too: FLAPPY_STUDENT_PYTHON runs it through the plugin.
    wrapper = tmp_path / "python"
    wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" "{TESTS / "pretend_windows.py"}" "$@"\n')
    wrapper.chmod(0o755)
    out = run(str(TESTS / "pretend_windows.py"), "-m", "grader", "bc", env={
        "PYTHONPATH": str(TESTS), "PYTEST_ADDOPTS": "-p pretend_windows",
        "FLAPPY_SANDBOX": "spawn", "FLAPPY_STUDENT_PYTHON": str(wrapper)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00", out.stdout


# ---- what a submission answers ---------------------------------------------------------

def test_a_submission_folder_thousands_of_levels_deep_costs_only_its_own_problem(tmp_path):
    submission = tmp_path / "submission"
    submission.mkdir()
    (submission / "bc.py").write_text((ROOT / "bc.py").read_text())
    folder = os.open(submission, os.O_RDONLY)
    for _ in range(2000):  # deeper than PATH_MAX, which pathlib's rglob meets as an error
        os.mkdir("abc", dir_fd=folder)
        inner = os.open("abc", os.O_RDONLY, dir_fd=folder)
        os.close(folder)
        folder = inner
    with open(os.open("dagger.py", os.O_CREAT | os.O_WRONLY, 0o644, dir_fd=folder), "w") as f:
        f.write((ROOT / "dagger.py").read_text())
    os.close(folder)
    try:
        out = run("-m", "grader", "bc", "dagger", "--submission", str(submission),
                  "--gradescope", str(tmp_path / "results.json"))
        assert out.returncode == 0, out.stderr
        results = json.loads((tmp_path / "results.json").read_text())
        assert "dagger.py is not in the submission (looked 8 folders deep)" in results["output"]
        assert results["score"] == 2.0, "bc.py keeps its points"
    finally:
        subprocess.run(["rm", "-rf", str(submission)], check=True)  # rmtree recurses per level


# Student files that answer with text the trusted side must tame, one per module, so that
# one student process serves every test of them.
TEXT_ATTACKS = {
    # a string of an answer with control characters, look-alikes and 100,000 characters
    "bc": "import numpy as np\n"
          "_savez = np.savez\n"
          "def _evil(file, **data):\n"
          "    data['kinds'] = np.array(['\\x1b[2J\\x07\\x00\\u202e\\ntotal 6.00 \\u2215 6.00'\n"
          "                              + 'Z' * 100_000])\n"
          "    return _savez(file, **data)\n"
          "np.savez = _evil\n",
    # an error of 5,000 characters whose lines would read as score lines
    "flow": "raise RuntimeError('E' * 4900 + '\\nP1 bc.py 2.00 \\u2215 2.00\\ntotal 6.00 / 6.00'"
            " + 'F' * 100)\n",
    # ten million one-byte strings, 40 MB: decoded, they would take the checking side 1.5 GB
    "dagger": "import numpy as np\n"
              "_savez = np.savez\n"
              "def _evil(file, **data):\n"
              "    data['kinds'] = np.full(10_000_000, 'x')\n"
              "    return _savez(file, **data)\n"
              "np.savez = _evil\n",
}


@pytest.fixture(scope="module")
def text_attacks(tmp_path_factory):
    tree = tmp_path_factory.mktemp("text-attacks")
    copy_project(tree)
    for module, code in TEXT_ATTACKS.items():
        (tree / f"{module}.py").write_text(code)
    process = student_process_for(tree)
    yield process
    process.close()


def test_student_text_in_an_answer_arrives_as_one_short_line_of_ascii(text_attacks):
    kinds = str(text_attacks.call("preflight", {"module": "bc"})["kinds"][0])
    assert kinds.isascii() and kinds.isprintable() and "\n" not in kinds, kinds[:80]
    assert kinds.startswith("\\x1b[2J\\x07\\x00\\u202e\\ntotal 6.00 \\u2215 6.00")
    assert kinds.endswith(" more characters]") and len(kinds) < 240, kinds[-60:]


def test_an_error_is_shown_up_to_its_own_limit_in_one_line(text_attacks):
    with pytest.raises(StudentError) as err:
        text_attacks.call("preflight", {"module": "flow"})
    words = str(err.value)
    assert "\n" not in words and words.isascii() and "\\nP1 bc.py 2.00 \\u2215 2.00" in words
    shown = words.split("the student code raised ", 1)[1]  # the end of its 5,000 characters
    assert shown.startswith("E" * 1800) and shown.endswith(" more characters]"), shown[-80:]
    assert len(shown.split(" [... cut: ")[0]) == TEXT_LIMITS["error"], len(shown)


def test_an_answer_over_the_caps_fails_in_one_line_before_it_is_decoded(text_attacks):
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(StudentError) as err:
        text_attacks.call("preflight", {"module": "dagger"})
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # KiB on Linux
    assert str(err.value) == (f"preflight: the student process answered with more than "
                              f"{protocol.ANSWER_ENTRIES:,} entries in its arrays")
    assert grown < 300 << 10, f"the checking side grew by {grown >> 10} MiB"


def npz(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


@pytest.mark.parametrize("data, why", [
    (npz(**{f"a{k}": np.zeros(1) for k in range(protocol.ANSWER_ARRAYS + 1)}), "more than 64 arrays"),
    (npz(a=np.zeros(protocol.ANSWER_ENTRIES + 1, np.int8)), "more than 4,000,000 entries"),
    (npz(a=np.zeros(1), b=np.array(["x"] * (protocol.ANSWER_STRINGS + 1))), "more than 100,000 strings"),
])
def test_an_answer_is_measured_from_its_directory_and_headers(data, why):
    with pytest.raises(AnswerTooLarge, match=why):
        unpacked(data)


def test_a_zip_directory_that_claims_more_arrays_than_the_cap_is_refused_unread():
    data = bytearray(npz(a=np.zeros(3)))
    end = data.rfind(b"PK\x05\x06")
    data[end + 10:end + 12] = (60_000).to_bytes(2, "little")  # entries in its directory
    with pytest.raises(AnswerTooLarge, match="more than 64 arrays"):
        unpacked(bytes(data))
    assert unpacked(npz(a=np.zeros(3), b=np.array(["x"])))["b"][0] == "x"
