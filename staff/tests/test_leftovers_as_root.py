"""Nothing a submission leaves outlives its grading, as root: one grading per way of
cleaning up (staff/grading/cleanup.py), in private namespaces and in the owner sweep,
with a dagger.py that leaves everything it can and a bc.py that forges its outcomes log or
leaves hard links. The other attacks: test_attacks_as_root.py.
"""

import os
import subprocess
import time
from pathlib import Path

import pytest

from attacks import handout, needs_root, with_code  # noqa: F401  (handout: a fixture)

# The attacks as root: their own run (python -m pytest -m as_root), which CI makes.
pytestmark = pytest.mark.as_root
from gradescope import TEST_USER, gradescope, student_python, submit  # noqa: F401  (fixtures)
from grader.trusted.assignment import ROOT
from staff.grading.cleanup import Budget, clean_up
from staff.grading.kernel_objects import KEY_SYSCALLS, keys_of
from grader.trusted.grades import list_tests
from grader.trusted.quoting import NOT_A_SCORE, passes_for_a_score_line
from grader.trusted.launch import pwd
from staff.grading.users import processes_of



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


def student_leftovers(uid: int, where=("/", "/dev/shm")) -> list[str]:
    """What user `uid` still owns anywhere (or in the folders `where`): files and folders
    on the local file systems (GNU find reaches any depth) but its home itself, which
    stays (emptied), SysV IPC objects, POSIX message queues."""
    home = pwd.getpwuid(uid).pw_dir
    found = [path for path in subprocess.run(["find", *where, "-xdev", "-uid", str(uid)],
                                             capture_output=True, text=True).stdout.split()
             if path != home]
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
    student = pwd.getpwnam(TEST_USER)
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
