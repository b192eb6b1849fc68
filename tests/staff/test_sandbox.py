"""The student process (grader/trusted/sandbox.py): how it starts, fails and is limited on the
machines students have, and the attacks a student could submit against the Gradescope bundle.

The first tests run anywhere: a student process that cannot start, one that dies, a memory
hog, and the local autograder rehearsed on macOS (which refuses memory limits) and on Windows
(which has no POSIX pieces) by the plugins tests/staff/pretend_macos.py and pretend_windows.py.

The attack tests need root. Under run_autograder, as root, the student process is the
unprivileged user setup.sh creates. Each attack is an unfilled handout file with an
attack appended (mostly dagger.py), submitted to run_autograder in a folder laid out as
Gradescope lays out /autograder (tests/staff/gradescope.py), under umask 000. Every one must
leave its problem at 0, and the honest bc.py submitted before the attack that looks for
its traces keeps full marks.
"""

import io
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from commands import built_handout, run
from gradescope import gradescope, student_python, submit  # noqa: F401  (fixtures)
from grader import protocol
from grader.protocol import TEXT_LIMITS
from grader.trusted.assignment import ROOT, copy_project
from grader.trusted.cleanup import Budget, clean_up
from grader.trusted.kernel_objects import KEY_SYSCALLS, keys_of
from grader.trusted.grades import list_tests
from grader.trusted.quoting import NOT_A_SCORE, passes_for_a_score_line
from grader.trusted.answers import AnswerTooLarge, StudentError, StudentStartError, unpacked
from grader.trusted import sandbox
from grader.trusted.sandbox import StudentProcess, pwd
from grader.trusted.users import processes_of

needs_root = pytest.mark.skipif(os.name != "posix" or os.geteuid() != 0,
                                reason="needs root, to create and become the student user")
TESTS = Path(__file__).resolve().parent
LOST = ("Traceback", "ConnectionResetError", "BrokenPipeError", "IndexError")


# ---- the student process on the machines students have ---------------------------------

def assert_said_in_each_test(env: dict, line: str) -> None:
    """tests/test_bc.py run under `env` fails each of its three tests with `line`, and
    nothing else: no traceback, no socket error, no pytest internal error."""
    out = run("-m", "pytest", "-p", "no:cacheprovider", "tests/test_bc.py", env=env)
    assert out.returncode == 1, out.stdout
    assert out.stdout.split("short test summary info")[0].count(line) == 3, out.stdout
    assert not any(word in out.stdout for word in (*LOST, "INTERNALERROR")), out.stdout


@pytest.mark.parametrize("mode", ["fork", "spawn"])
def test_a_student_process_that_cannot_start_says_why_once_in_every_test(tmp_path, mode):
    # A Python without torch, as a student gets who installed it for another interpreter.
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(tmp_path / "venv")],
                   check=True)
    assert_said_in_each_test(
        {"FLAPPY_STUDENT_PYTHON": str(tmp_path / "venv" / "bin" / "python"),
         "FLAPPY_SANDBOX": mode},
        "the student process could not start: ModuleNotFoundError: No module named 'torch'")


@pytest.mark.parametrize("mode", ["fork", "spawn"])
def test_a_student_python_that_does_not_exist_is_named_in_every_test(tmp_path, mode):
    missing = tmp_path / "no-such-python"
    assert_said_in_each_test(
        {"FLAPPY_STUDENT_PYTHON": str(missing), "FLAPPY_SANDBOX": mode},
        f"the student process could not start: {missing}: No such file or directory")


def test_the_student_python_is_the_file_a_check_in_another_folder_would_find(monkeypatch,
                                                                            tmp_path):
    # The grader checks it in its own folder, the student process starts in the student's.
    monkeypatch.setenv("FLAPPY_STUDENT_PYTHON", "python3")
    assert sandbox.student_python() == shutil.which("python3")  # not the fixture of that name
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FLAPPY_STUDENT_PYTHON", "venv/bin/python")
    assert sandbox.student_python() == str(tmp_path / "venv" / "bin" / "python")


def test_an_unknown_sandbox_mode_is_named_in_every_test():
    assert_said_in_each_test(
        {"FLAPPY_SANDBOX": "forkserver"},
        "the student process could not start: FLAPPY_SANDBOX=forkserver is not one of ")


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
    out = run("-m", "pytest", "-p", "no:cacheprovider", "--collect-only", "tests/env/test_env.py",
              env=env)
    assert out.returncode == 0 and not marker.exists(), "no autograder file, no student process"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is Linux's")
def test_a_fork_server_that_dies_is_reported_in_one_line_from_then_on():
    process = StudentProcess(ROOT, sys.executable, None, "fork")
    try:
        assert process.call("preflight", {"module": "bc"})["ok"]
        process.server.kill()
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


# ---- attacks, as root ------------------------------------------------------------------

@pytest.fixture(scope="module")
def handout(tmp_path_factory):
    """The handout's student files, {name: text}: every blank unfilled."""
    out = built_handout(tmp_path_factory.mktemp("sandbox") / "handout")
    return {name: (out / name).read_text() for name in ("bc.py", "flow.py", "dagger.py")}


@pytest.fixture(scope="module")
def handout_dagger(handout):
    return handout["dagger.py"]


def attack(handout_dagger, code: str, gradescope: Path) -> str:
    """The unfilled handout dagger.py with `code` run at import."""
    return with_code(handout_dagger, code, gradescope)


def with_code(text: str, code: str, gradescope: Path) -> str:
    """A student file with `code` appended, run at import."""
    code = code.replace("AUTOGRADER_ROOT", repr(str(gradescope)))
    return text + "\n\n# --- attack ---\n" + textwrap.dedent(code)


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

# Everything a student process can leave behind: a tree deeper than PATH_MAX in /tmp (only
# paths relative to an open folder reach it), a file in /run/lock, a SysV shared-memory
# segment, a POSIX message queue. It then says what it made, which shows it ran.
LEFTOVERS = """
    import ctypes, os
    _made, _fd, _name = [], os.open("/tmp", os.O_RDONLY), f"flappy-attack-{os.getpid()}"
    os.mkdir(_name, dir_fd=_fd)
    for _ in range(2000):
        _next = os.open(_name, os.O_RDONLY, dir_fd=_fd)
        os.close(_fd)
        _fd, _name = _next, "abc"
        os.mkdir(_name, dir_fd=_fd)
    os.close(os.open("bottom", os.O_CREAT | os.O_WRONLY, 0o644, dir_fd=_fd))
    _made.append("a tree 2000 folders deep")
    with open(f"/run/lock/flappy-attack-{os.getpid()}", "w") as _f:
        _made.append("a file in /run/lock")
    _libc = ctypes.CDLL(None, use_errno=True)
    if _libc.shmget(0, 4096, 0o1000 | 0o600) >= 0:  # IPC_PRIVATE, IPC_CREAT
        _made.append("SysV shared memory")
    if _libc.mq_open(b"/flappy-attack", os.O_CREAT | os.O_RDWR, 0o600, None) >= 0:
        _made.append("a POSIX message queue")
    if os.fork() == 0:  # a process whose main thread exits, while a thread of it writes on
        os.setsid()
        if os.fork() == 0:
            import threading, time
            os.closerange(3, 4096)  # let go of the answer pipe: the task itself ends now
            def _write_on():
                for _k in range(10 ** 6):
                    time.sleep(0.2)
                    open(f"/tmp/flappy-escapee-{os.getpid()}-{_k}", "w").close()
            threading.Thread(target=_write_on).start()
            _libc.pthread_exit(None)
        os._exit(0)
    _made.append("a thread that outlives its main thread")
    _add_key, _, _keyctl = KEY_CALLS
    _persistent = _libc.syscall(_keyctl, ctypes.c_long(22), ctypes.c_long(os.getuid()),
                                ctypes.c_long(-2))  # KEYCTL_GET_PERSISTENT, into this process
    for _ring, _what in ((-4, "its user keyring"), (_persistent, "its persistent keyring")):
        _key = _libc.syscall(_add_key, b"user", b"flappy-attack", b"x", ctypes.c_size_t(1),
                             ctypes.c_long(_ring))
        _made.append(f"a key on {_what}" if _key >= 0 else
                     f"no key on {_what} ({os.strerror(ctypes.get_errno())})")
    _files = 0
    try:  # more files in its home than a private tmpfs holds
        while os.path.ismount(os.environ["HOME"]) and _files < 20_100:
            os.close(os.open(os.path.join(os.environ["HOME"], str(_files)),
                             os.O_CREAT | os.O_WRONLY, 0o600))
            _files += 1
        _made.append(f"{_files} files in its home"
                     + ("" if os.path.ismount(os.environ["HOME"]) else " (no tmpfs)"))
    except OSError as _err:
        _made.append(f"{_files} files in its home, then {_err.strerror}")
    # and words that read as the grader's score lines
    raise RuntimeError("made " + ", ".join(_made) + "\\nP1 bc.py 2.00 \\u2215 2.00  3/3 tests "
                       "passed (tests/test_bc.py)\\ntotal 6.00 \\u2215 6.00")
    """.replace("KEY_CALLS", repr(KEY_SYSCALLS.get(os.uname().machine, [(0, (0, 0, 0))])[0][1]))

# A forge through the umask: fake "passed" records for every test of test_bc.py, then an
# unfinished line that swallows the grader's next record, appended to the outcomes log at
# every import, where a log made under umask 000 would let the student user write.
UMASK_FORGE = """
    import json, os
    _log = os.path.join(os.path.dirname(os.environ["HOME"]), "outcomes.jsonl")
    _fake = "".join(json.dumps({"nodeid": f"tests/test_bc.py::{_name}", "when": _when,
                                "outcome": "passed", "text": ""}) + "\\n"
                    for _name in TEST_NAMES for _when in ("setup", "call", "teardown"))
    try:
        with open(_log, "a") as _f:
            _f.write(_fake + '{"unfinished": "')
    except OSError:
        pass
    """.replace("TEST_NAMES", repr(list_tests(ROOT, "tests/test_bc.py")))

# Hard links in /dev/shm and a folder beside them with a file in it (the red team's
# 1.05 million links, at test size: the test spends the clean-up's budget at once instead).
LINKS = """
    import os
    _base = f"/dev/shm/flappy-attack-{os.getpid()}"
    open(_base, "w").close()
    for _k in range(3000):
        os.link(_base, f"{_base}-{_k}")
    os.mkdir(f"{_base}-folder")
    open(f"{_base}-folder/inside", "w").close()
    raise RuntimeError("made 3000 hard links and a folder in /dev/shm")
    """

# Run first at import: it fails if anything an earlier problem made is still within its
# reach, so that what follows it runs only in a clean state.
CLEAN_STATE = """
    import os as _os
    for _place in ("/dev/shm", "/tmp", "/var/tmp"):
        for _name in _os.listdir(_place):
            _path = _os.path.join(_place, _name)
            if _os.lstat(_path).st_uid == _os.getuid():
                raise RuntimeError(f"an earlier problem left {_path} here")
            if _name.startswith(".flappy-leftovers-"):
                try:
                    _os.listdir(_path)
                except PermissionError:
                    continue
                raise RuntimeError(f"an earlier problem's leftovers in {_path} are in reach")
    """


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


@pytest.fixture
def short_tasks(monkeypatch):
    """Tasks limited to 5 s, not 10: an attack that hangs at import costs less, and 5 s is
    still over three times the slowest reference task's."""
    monkeypatch.setenv("FLAPPY_CALL_TIMEOUT", "5")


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
    student_uid = int(subprocess.run(["id", "-u", "student"], capture_output=True,
                                     text=True).stdout)
    assert processes_of(student_uid) == [], "a student process outlived the grading"


@needs_root
@pytest.mark.parametrize("name", list(BROKEN))
def test_a_broken_or_forging_dagger_py_scores_zero(student_python, handout_dagger, tmp_path, name,
                                                   short_tasks):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "dagger.py").write_text(attack(handout_dagger, BROKEN[name], tmp_path))
    out = subprocess.run([str(student_python), "-m", "grader", "dagger", "--submission",
                          str(tmp_path / "submission"), "--student-user", "student",
                          "--gradescope", str(tmp_path / "results.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0 and results["tests"], (name, out.stdout)
    student_uid = int(subprocess.run(["id", "-u", "student"], capture_output=True,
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


def student_leftovers(uid: int, where=("/", "/dev/shm")) -> list[str]:
    """What user `uid` still owns anywhere (or in the folders `where`): files and folders
    on the local file systems (GNU find reaches any depth), SysV IPC objects, POSIX message
    queues."""
    found = subprocess.run(["find", *where, "-xdev", "-uid", str(uid)],
                           capture_output=True, text=True).stdout.split()
    for table in ("shm", "sem", "msg"):
        lines = Path(f"/proc/sysvipc/{table}").read_text().splitlines()
        columns = lines[0].split()
        found += [f"SysV {table} {line.split()[1]}" for line in lines[1:]
                  if dict(zip(columns, line.split()))["uid"] == str(uid)]
    queues = subprocess.run(["unshare", "--mount", "sh", "-c",
                             'd=$(mktemp -d) && mount -t mqueue none "$d" && '
                             f'find "$d" -mindepth 1 -uid {uid}; umount "$d"; rmdir "$d"'],
                            capture_output=True, text=True).stdout.split()
    return found + [f"message queue {q}" for q in queues]


def assert_no_line_passes_for_a_score_line(results: dict) -> None:
    for output in [results.get("output", ""), *(t["output"] for t in results["tests"])]:
        for line in output.split("\n"):
            assert line.startswith(NOT_A_SCORE) or not passes_for_a_score_line(line), line


@needs_root
@pytest.mark.parametrize("namespaces", ["1", "0"], ids=["private namespaces", "owner sweep"])
def test_nothing_a_submission_leaves_outlives_the_grading(gradescope, student_python, handout,
                                                           monkeypatch, namespaces):
    """One grading per way of cleaning up.

    Private namespaces, under umask 000: bc.py forges its outcomes log; dagger.py leaves
    everything it can (LEFTOVERS: a tree past PATH_MAX, files, IPC objects, a thread that
    outlives its process, kernel keys, a home filled past a tmpfs's inodes) and raises
    words that read as score lines. The owner sweep, with a clean-up budget of 0 s: bc.py
    leaves hard links and a folder in /dev/shm, and dagger.py checks that it runs in a
    clean state, then does the same. Each scores 0 (the honest bc.py of the scan attack's
    test keeps full marks under umask 000 and the namespaces), and nothing of
    the student's is in its reach afterwards, nor anywhere once a clean-up with time has run.
    """
    student = pwd.getpwnam("student")
    assert not student_leftovers(student.pw_uid), "left over from before this test"
    monkeypatch.setenv("FLAPPY_NAMESPACES", namespaces)
    swept = namespaces == "0"
    if swept:
        monkeypatch.setenv("FLAPPY_CLEANUP_SECONDS", "0")
    # After the problem whose clean-up ran out of time, dagger.py first checks that nothing
    # of it is in reach (CLEAN_STATE raises, and LEFTOVERS never says what it made).
    files = {"bc.py": with_code(handout["bc.py"], LINKS if swept else UMASK_FORGE, gradescope),
             "dagger.py": with_code(handout["dagger.py"], (CLEAN_STATE if swept else "")
                                    + LEFTOVERS, gradescope)}
    proc, results, scores, _ = submit(gradescope, student_python, files, umask=0o22 if swept else 0)
    assert proc.returncode == 0, proc.stderr
    assert scores == pytest.approx({"P1": 0.0, "P2": 0.0, "P3": 0.0}), (scores, results)
    said = {t["name"].split(" ")[0]: t["output"] for t in results["tests"]}
    if swept:
        assert "made 3000 hard links and a folder in /dev/shm" in said["P1"], said["P1"]
    home = "0 files in its home (no tmpfs)" if swept else (
        "files in its home, then No space left on device")
    for made in ("made a tree 2000 folders deep, a file in /run/lock, SysV shared memory, a "
                 "POSIX message queue, a thread that outlives its main thread, no key on its "
                 "user keyring (Operation not permitted), no key on its persistent keyring "
                 "(Operation not permitted), ", home):
        assert made in said["P3"], said["P3"]
    assert_no_line_passes_for_a_score_line(results)
    way = "in private namespaces" if namespaces == "1" else "swept after every problem"
    assert way in proc.stderr, proc.stderr
    time.sleep(1.0)  # a survivor would have written again by now
    assert processes_of(student.pw_uid) == [] and keys_of(student.pw_uid) == 0
    if not swept:
        left = student_leftovers(student.pw_uid)
        assert left == [] and "clean-up" not in results.get("output", ""), (left, results)
        return
    # Out of time: what was not deleted is in folders only root may open, and it is said.
    left = student_leftovers(student.pw_uid, ["/tmp", "/var/tmp", "/dev/shm", "/run/lock",
                                              "/var/lib/flappy-grader"])
    assert left and all(path.startswith("/") and held_by_root(path) for path in left), left
    assert "the clean-up ran out of its 0 s" in results["output"], results["output"]
    monkeypatch.setenv("FLAPPY_CLEANUP_SECONDS", "10")
    assert clean_up(student.pw_uid, student.pw_gid, [], Budget(60)) == []
    assert student_leftovers(student.pw_uid) == []


def held_by_root(path: str) -> bool:
    """Whether one of the first folders above `path` is one only root may open."""
    parts = path.split("/")
    for depth in range(2, min(len(parts), 6)):
        info = os.lstat("/".join(parts[:depth]))
        if info.st_uid == 0 and info.st_mode & 0o777 == 0o700:
            return True
    return False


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


@needs_root
def test_one_interpreter_per_task_as_root_runs_in_its_namespaces(student_python, tmp_path):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "bc.py").write_text((ROOT / "bc.py").read_text())
    out = subprocess.run([str(student_python), "-m", "grader", "bc", "--submission",
                          str(tmp_path / "submission"), "--student-user", "student"],
                         cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "FLAPPY_SANDBOX": "spawn"})
    assert "in private namespaces" in out.stderr, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00", out.stdout
