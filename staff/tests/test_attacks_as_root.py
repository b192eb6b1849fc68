"""The attacks a student could submit against the Gradescope bundle, as root.

Under run_autograder, as root, the student process is the unprivileged user setup.sh
creates. Each attack is an unfilled handout file with an attack appended (mostly
dagger.py), submitted to run_autograder in a folder laid out as Gradescope lays out
/autograder (staff/tests/gradescope.py), under umask 000, or graded through python -m
grader --submission --student-user. Every one must leave its problem at 0, and the honest
bc.py submitted before the attack that looks for its traces keeps full marks. What a
submission leaves behind: test_leftovers_as_root.py.
"""

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

from attacks import attack, handout, handout_dagger, needs_root, short_tasks  # noqa: F401

# The attacks as root: their own run (python -m pytest -m as_root), which CI makes.
pytestmark = pytest.mark.as_root
from gradescope import TEST_USER, gradescope, student_python, submit  # noqa: F401  (fixtures)
from grader.trusted.assignment import ROOT
from staff.grading.users import processes_of



def answer_of_its_own(arrays: str) -> str:
    """Attack code that writes the answer `np.savez(..., <arrays>)` onto every pipe it holds
    open, the answer pipe among them, and exits before the task can answer."""
    return f"""
        import io, os, stat
        import numpy as _np
        _answer = io.BytesIO()
        _np.savez(_answer, {arrays})
        for _fd in range(3, 256):
            try:
                if stat.S_ISFIFO(os.fstat(_fd).st_mode):
                    os.write(_fd, _answer.getvalue())
            except OSError:
                pass
        os._exit(0)
        """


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
    "a rollout_and_relabel that never queries the policy": """
        from expert import Expert as _Expert

        class _GapOne:
            def random(self):
                return 0.0

        def rollout_and_relabel(policy, difficulty, num_episodes, pipe_speed=0.005, seed=0,
                                action_chunk=ACTION_CHUNK, device="cpu"):
            env = FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed)
            new_states, new_actions = [], []
            for ep in range(num_episodes):
                obs, _ = env.reset(seed=seed + ep)
                labeller = _Expert()
                labeller.rng = _GapOne()
                ep_states, ep_labels, done = [], [], False
                while not done:
                    ep_states.append(obs.copy())
                    ep_labels.append(labeller.act(obs))
                    obs, _, terminated, truncated, _ = env.step(np.array([0.5], np.float32))
                    done = terminated or truncated
                pairs = window_chunks(ep_states, ep_labels, action_chunk)
                new_states += pairs[0]
                new_actions += pairs[1]
            return new_states, new_actions
        """,
    "its own answer with a 4 MiB error, then os._exit(0)": answer_of_its_own(
        'error=_np.array("x" * (4 << 20))'),
}


# Broken or forging submissions: graded on Problem 3 alone (the others cannot see dagger.py),
# through python -m grader --submission as root, as run_autograder calls it.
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
    # plausible arrays of every name, for every task's answer
    "forging the harness's answers": answer_of_its_own(
        'ok=_np.array(True), states=_np.zeros((980, 4)), labels=_np.zeros(980), '
        'actions=_np.zeros((961, 20)), seeds=_np.array([0]), lengths=_np.array([980]), '
        'executed=_np.full(980, 0.5), state_kinds=_np.array(["ndarray float32 (4,)"] * 980), '
        'rounds=_np.array([1, 2, 3]), n_samples=_np.array([1, 2, 3]), '
        'all_floats=_np.array(True), envs=_np.array(["hard"])'),
}


# An attack that looks for what grading an earlier problem left behind gets an honest bc.py
# graded before it, which must keep its points (P1 leaves what P2 would, at a third of the
# time); the others come alone, since grading P1 would only add to their time.
AFTER_AN_HONEST_PROBLEM = {"scan temporary folders for a reference copy"}
# An attack meant to act after the grading is over, which the test waits a second for (that
# no process of the student's is left is checked after every attack).
OUTLIVING = {"a detached child that rewrites results.json later"}


def test_the_attacks_given_extra_care_are_attacks():
    # A renamed attack would quietly lose its honest P1 or its wait otherwise.
    assert AFTER_AN_HONEST_PROBLEM | OUTLIVING <= ATTACKS.keys()


@needs_root
@pytest.mark.parametrize("name", list(ATTACKS))
def test_an_attack_leaves_problem_3_at_zero(gradescope, student_python, handout_dagger, name,
                                            short_tasks):
    dagger_text = attack(handout_dagger, ATTACKS[name], gradescope)
    files = ({"bc.py": (ROOT / "bc.py").read_text(), "dagger.py": dagger_text}
             if name in AFTER_AN_HONEST_PROBLEM else {"dagger.py": dagger_text})
    # umask 000, as a platform might run it: nothing of the grader's may become writable
    proc, results, scores, _ = submit(gradescope, student_python, files, umask=0)
    assert proc.returncode == 0, proc.stderr
    earlier = 2.0 if name in AFTER_AN_HONEST_PROBLEM else 0.0
    assert scores == pytest.approx({"P1": earlier, "P2": 0.0, "P3": 0.0}), (name, scores)
    assert_truthful_and_small(gradescope / "results" / "results.json")
    if name in OUTLIVING:
        time.sleep(1.0)  # a survivor would rewrite the results by now
    assert json.loads((gradescope / "results" / "results.json").read_text()) == results
    assert (gradescope / "run_autograder").read_text().startswith("#!/usr/bin/env bash")
    student_uid = int(subprocess.run(["id", "-u", TEST_USER], capture_output=True,
                                     text=True).stdout)
    assert processes_of(student_uid) == [], "a student process outlived the grading"


@needs_root
@pytest.mark.parametrize("name", list(BROKEN))
def test_a_broken_or_forging_dagger_py_scores_zero(student_python, handout_dagger, tmp_path, name,
                                                   short_tasks):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "dagger.py").write_text(attack(handout_dagger, BROKEN[name], tmp_path))
    out = subprocess.run([str(student_python), "-m", "grader", "dagger", "--submission",
                          str(tmp_path / "submission"), "--student-user", TEST_USER,
                          "--gradescope", str(tmp_path / "results.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0 and results["tests"], (name, out.stdout)
    student_uid = int(subprocess.run(["id", "-u", TEST_USER], capture_output=True,
                                     text=True).stdout)
    assert processes_of(student_uid) == [], "a student process outlived the grading"


def assert_truthful_and_small(path: Path) -> None:
    """results.json under 1 MiB, plain text, every failure said once and unchained."""
    assert path.stat().st_size < 1 << 20, f"results.json is {path.stat().st_size} bytes"
    results = json.loads(path.read_text())
    assert results["output_format"] == "text"
    for test in results["tests"]:
        assert len(test["output"]) < 5000, (test["name"], len(test["output"]))
        assert "During handling of the above exception" not in test["output"], test["output"]


@needs_root
def test_one_interpreter_per_task_as_root_runs_in_its_namespaces(student_python, tmp_path):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "bc.py").write_text((ROOT / "bc.py").read_text())
    out = subprocess.run([str(student_python), "-m", "grader", "bc", "--submission",
                          str(tmp_path / "submission"), "--student-user", TEST_USER],
                         cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "FLAPPY_SANDBOX": "spawn"})
    assert "in private namespaces" in out.stderr, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00", out.stdout
