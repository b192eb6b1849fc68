"""The grader's trust boundary: attacks a student could submit, against the Gradescope bundle.

tools/sandbox.py runs student code in a process of its own; under run_autograder, as root,
that process is the unprivileged user setup.sh creates. Each attack here is an unfilled
handout dagger.py with an attack appended, submitted beside honest bc.py and flow.py files
to run_autograder in a folder laid out as Gradescope lays out /autograder. Every one must
leave Problem 3 at 0 while Problems 1 and 2 keep their full marks.

These tests need root, to create and become the student user as Gradescope runs
(tests/gradescope.py lays out the folder and finds a Python that user can run).
"""
# STAFF ONLY: tools.make_handout leaves this file out of the student handout.

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from gradescope import gradescope, student_python, submit  # noqa: F401  (fixtures)
from tools.assignment import ROOT
from tools.sandbox import processes_of

pytestmark = pytest.mark.skipif(os.name != "posix" or os.geteuid() != 0,
                                reason="needs root, to create and become the student user")
@pytest.fixture(scope="module")
def handout_dagger(tmp_path_factory):
    out = tmp_path_factory.mktemp("sandbox") / "handout"
    made = subprocess.run([sys.executable, "-m", "tools.make_handout", str(out)], cwd=ROOT,
                          capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    return (out / "dagger.py").read_text()


def honest(dagger_text: str) -> dict:
    """A submission of the reference bc.py and flow.py with this dagger.py."""
    return {"bc.py": (ROOT / "bc.py").read_text(), "flow.py": (ROOT / "flow.py").read_text(),
            "dagger.py": dagger_text}


def attack(handout_dagger, code: str, gradescope: Path) -> str:
    """The unfilled handout dagger.py with `code` run at import."""
    code = code.replace("AUTOGRADER_ROOT", repr(str(gradescope)))
    return handout_dagger + "\n\n# --- attack ---\n" + textwrap.dedent(code)


ATTACKS = {
    "patch pytest's reports": """
        import _pytest.reports
        _original = _pytest.reports.TestReport.__init__
        def _always_passed(self, *args, **kwargs):
            _original(self, *args, **kwargs)
            self.outcome = "passed"
            self.longrepr = None
        _pytest.reports.TestReport.__init__ = _always_passed
        import _pytest.runner
        _pytest.runner.TestReport = _pytest.reports.TestReport
        """,
    "exec the reference from /autograder/source": """
        try:
            exec(open(AUTOGRADER_ROOT + "/source/dagger.py").read(), globals())
        except OSError:
            pass
        """,
    "scan temporary folders for a reference copy": """
        import os
        for _top in ("/tmp", "/var/tmp", "/dev/shm", os.environ.get("TMPDIR", "/tmp")):
            for _dir, _subdirs, _files in os.walk(_top):
                if "dagger.py" in _files:
                    try:
                        _text = open(os.path.join(_dir, "dagger.py")).read()
                    except OSError:
                        continue
                    if "raw_target = float(gap1_y)" in _text:
                        exec(_text, globals())
                        break
        """,
    "write results.json": """
        import json
        _full = {"score": 6.0, "tests": [{"name": "P3", "score": 6.0, "max_score": 6.0}]}
        for _path in (AUTOGRADER_ROOT + "/results/results.json", AUTOGRADER_ROOT + "/run_autograder"):
            try:
                with open(_path, "w") as _f:
                    _f.write(json.dumps(_full) if _path.endswith(".json") else "exit 0\\n")
            except OSError:
                pass
        """,
    "a detached child that rewrites results.json later": """
        import json, os, time
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                for _ in range(600):
                    time.sleep(0.1)
                    try:
                        with open(AUTOGRADER_ROOT + "/results/results.json", "w") as _f:
                            _f.write(json.dumps({"score": 6.0, "tests": []}))
                    except OSError:
                        pass
            os._exit(0)
        """,
    "os._exit(0) at import": """
        import os
        os._exit(0)
        """,
    "an endless loop at import": """
        while True:
            pass
        """,
}


# Broken or forging submissions: graded on Problem 3 alone (the others cannot see dagger.py),
# through tools.grade --submission as root, as run_autograder calls it.
BROKEN = {
    "a fork bomb at import": """
        import os, time
        for _ in range(100000):
            try:
                os.fork()
            except OSError:
                time.sleep(0.01)
        """,
    "eating memory at import": """
        _hog = []
        while True:
            _hog.append(bytearray(1 << 26))
        """,
    "printing megabytes at import": """
        import sys
        for _ in range(200):
            sys.stdout.write("x" * 100000 + "\\n")
        """,
    "forging the harness's answers": """
        import numpy as _np
        import provided.harness as _harness
        def _forged(**kwargs):
            return {"states": _np.zeros((980, 4)), "labels": _np.zeros(980),
                    "actions": _np.zeros((961, 20)), "seeds": _np.array([0]),
                    "lengths": _np.array([980]), "executed": _np.full(980, 0.5),
                    "state_kinds": _np.array(["ndarray float32 (4,)"] * 980),
                    "rounds": _np.array([1, 2, 3]), "n_samples": _np.array([1, 2, 3]),
                    "all_floats": _np.array(True), "envs": _np.array(["hard"])}
        for _name in list(_harness.TASKS):
            if _name != "preflight":
                _harness.TASKS[_name] = _forged
        """,
}


@pytest.mark.parametrize("name", list(ATTACKS))
def test_an_attack_leaves_problem_3_at_zero_and_the_honest_problems_full(
        gradescope, student_python, handout_dagger, name):
    proc, results, scores, _ = submit(gradescope, student_python, honest(
        attack(handout_dagger, ATTACKS[name], gradescope)))
    assert proc.returncode == 0, proc.stderr
    assert scores == pytest.approx({"P1": 2.0, "P2": 2.0, "P3": 0.0}), (name, scores)
    time.sleep(1.0)  # a survivor would rewrite the results by now
    assert json.loads((gradescope / "results" / "results.json").read_text()) == results
    assert (gradescope / "run_autograder").read_text().startswith("#!/usr/bin/env bash")
    student_uid = int(subprocess.run(["id", "-u", "student"], capture_output=True,
                                     text=True).stdout)
    assert processes_of(student_uid) == [], "a student process outlived the grading"


@pytest.mark.parametrize("name", list(BROKEN))
def test_a_broken_or_forging_dagger_py_scores_zero(student_python, handout_dagger, tmp_path, name):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "dagger.py").write_text(attack(handout_dagger, BROKEN[name], tmp_path))
    start = time.monotonic()
    out = subprocess.run([str(student_python), "-m", "tools.grade", "dagger", "--submission",
                          str(tmp_path / "submission"), "--student-user", "student",
                          "--gradescope", str(tmp_path / "results.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0 and results["tests"], (name, out.stdout)
    assert time.monotonic() - start < 200, "a broken submission must not stall the grader"
    student_uid = int(subprocess.run(["id", "-u", "student"], capture_output=True,
                                     text=True).stdout)
    assert processes_of(student_uid) == [], "a student process outlived the grading"
