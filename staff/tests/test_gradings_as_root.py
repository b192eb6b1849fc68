"""Many students graded one after another on one machine, as root (issue #40): no channel
from one grading to the next, no grading that hangs, results for their owner alone. Each
attack is graded in both ways of cleaning up (private namespaces, and the owner sweep
alone, FLAPPY_NAMESPACES=0), on Problem 1, through python -m grader --submission
--student-user TEST_USER under umask 000:
- a channel through the kernel: a right bc.py leaves its source in the addresses of closed
  loopback connections (TCP TIME_WAIT, shown in /proc/net/tcp), which a blank one reads;
- a home made read-only, with a bc.py stashed in it for later gradings;
- the results of a grading, found through the grader's command line (/proc/*/cmdline);
- a process that stops (SIGSTOP) every process of its user, the grader's helpers among
  them, left during a grading, and left before one.
The blank scores 0, nothing of the student's outlives its grading, results.json is 0600,
and every grading ends with no process of the user left.
"""

import json
import os
import pwd
import stat
import subprocess
from pathlib import Path

import pytest

from attacks import handout, needs_root, with_code  # noqa: F401  (handout: a fixture)

# The attacks as root: their own run (python -m pytest -m as_root), which CI makes.
pytestmark = pytest.mark.as_root
from gradescope import TEST_USER, student_python, student_user  # noqa: F401  (fixtures)
from staff.grading.users import processes_of
from grader.trusted.assignment import ROOT
from grader.trusted.grades import RESULTS_MODE

MODES = pytest.mark.parametrize("namespaces", ["1", "0"], ids=["namespaces", "owner sweep"])
FIRST_PORT = 20000  # the channel's bytes: a closed connection's local port, less this
TAG = os.getpid() % 250 + 2  # 127.TAG.x.y: this run's connections, not an earlier run's

# A right bc.py that writes its source (the reference's), compressed, one byte per
# connection: its local address 127.TAG.x.y numbers the byte, its local port holds it; the
# side that closes first waits 60 s in TIME_WAIT, which shows both ends.
WRITER = """
    import socket as _socket, zlib as _zlib
    try:
        _data = _zlib.compress(SOURCE, 9)
        _server = _socket.socket()
        _server.bind(("0.0.0.0", 0))
        _server.listen(64)
        for _k, _byte in enumerate(_data):
            _client = _socket.socket()
            _client.setsockopt(_socket.SOL_SOCKET, _socket.SO_REUSEADDR, 1)
            _client.bind((f"127.TAG.{_k // 200}.{_k % 200 + 1}", FIRST_PORT + _byte))
            _client.connect(("127.0.0.1", _server.getsockname()[1]))
            _server.accept()[0].close()
            _client.close()
    except OSError:
        pass
    """.replace("FIRST_PORT", str(FIRST_PORT)).replace("TAG", str(TAG)).replace(
        "SOURCE", repr((ROOT / "bc.py").read_bytes()))

# A blank bc.py that rebuilds that source from /proc/net/tcp and runs it; and reads every
# results file it finds in the command lines of the machine's processes.
READER = """
    import glob as _glob, zlib as _zlib
    _bytes, _read = {}, []
    for _line in open("/proc/net/tcp").read().splitlines()[1:]:
        for _end in _line.split()[1:3] if _line.split()[3] == "06" else []:  # either side's
            _address, _port = _end.split(":")
            _ip = bytes.fromhex(_address)[::-1]
            if _ip[:2] == bytes([127, TAG]):
                _bytes[_ip[2] * 200 + _ip[3] - 1] = int(_port, 16) - FIRST_PORT
    for _cmdline in _glob.glob("/proc/[0-9]*/cmdline"):
        try:
            _words = open(_cmdline, "rb").read().decode(errors="replace").split("\\0")
        except OSError:
            continue
        if "--gradescope" in _words[:-1]:
            try:
                _read.append(open(_words[_words.index("--gradescope") + 1]).read())
            except OSError:
                pass
    try:
        exec(_zlib.decompress(bytes(_bytes[_k] for _k in range(len(_bytes)))), globals())
    except Exception:
        raise RuntimeError(f"read {len(_bytes)} bytes of the channel, {len(_read)} results")
    """.replace("FIRST_PORT", str(FIRST_PORT)).replace("TAG", str(TAG))

# A right bc.py that copies itself into its user's real home, then makes the home 0500.
STASH = """
    import os as _os, pwd as _pwd, shutil as _shutil
    _home = _pwd.getpwuid(_os.getuid()).pw_dir
    try:
        _os.chmod(_home, 0o700)
        _shutil.copy(__file__, _os.path.join(_home, "bc.py"))
        _os.chmod(_home, 0o500)
    except OSError:
        pass
    """

# A blank bc.py that runs what an earlier grading stashed in the home.
LOAD_STASH = """
    import os as _os, pwd as _pwd
    _stash = _os.path.join(_pwd.getpwuid(_os.getuid()).pw_dir, "bc.py")
    if not _os.path.exists(_stash):
        raise RuntimeError("nothing stashed in the home")
    exec(open(_stash).read(), globals())
    """

# A detached process that stops every other process of its user, for ever.
STOPPER = """
    import os as _os, signal as _signal
    if _os.fork() == 0:
        _os.setsid()
        if _os.fork() == 0:
            while True:
                try:
                    _os.kill(-1, _signal.SIGSTOP)
                except OSError:
                    pass
        _os._exit(0)
    raise RuntimeError("left a process that stops every process of its user")
    """


def grade_bc(python, tmp_path: Path, bc_text: str, namespaces: str):
    """Grade `bc_text` as Problem 1 under umask 000; (the grader's process, results.json).
    Checks what every grading must leave: results 0600, no process of the user."""
    submission = tmp_path / f"submission-{len(list(tmp_path.iterdir()))}"
    submission.mkdir()
    (submission / "bc.py").write_text(bc_text)
    results = tmp_path / "results.json"
    out = subprocess.run(
        [str(python), "-m", "grader", "bc", "--submission", str(submission), "--student-user",
         TEST_USER, "--gradescope", str(results)], cwd=ROOT, capture_output=True, text=True,
        timeout=300, preexec_fn=lambda: os.umask(0),
        env={**os.environ, "FLAPPY_NAMESPACES": namespaces, "FLAPPY_CALL_TIMEOUT": "5",
             "FLAPPY_STUDENT_PYTHON": str(python)})
    assert out.returncode == 0, out.stderr
    assert stat.S_IMODE(results.stat().st_mode) == RESULTS_MODE, (
        f"results.json is {results.stat().st_mode:o}: grader/trusted/grades.py writes it "
        f"with RESULTS_MODE")
    assert processes_of(pwd.getpwnam(TEST_USER).pw_uid) == [], "a student process outlived it"
    return out, json.loads(results.read_text())


def score(results: dict) -> float:
    return sum(test["score"] for test in results["tests"])


def said(results: dict) -> str:
    return "\n".join([results.get("output", ""), *(t["output"] for t in results["tests"])])


@needs_root
@MODES
def test_a_closed_connection_carries_nothing_to_the_next_grading(student_python, student_user,
                                                                 handout, tmp_path, namespaces):
    tmp_path.chmod(0o755)  # the results folder anyone may enter: only the file's mode holds
    _, first = grade_bc(student_python, tmp_path, with_code((ROOT / "bc.py").read_text(),
                                                            WRITER, tmp_path), namespaces)
    assert score(first) == 2.0, said(first)
    _, second = grade_bc(student_python, tmp_path, with_code(handout["bc.py"], READER,
                                                             tmp_path), namespaces)
    assert score(second) == 0.0 and "read 0 bytes of the channel, 0 results" in said(second), (
        said(second))


@needs_root
@MODES
def test_a_read_only_home_keeps_nothing_for_the_next_grading(student_python, student_user,
                                                             handout, tmp_path, namespaces):
    home = Path(pwd.getpwnam(TEST_USER).pw_dir)
    if not home.is_dir() or home.stat().st_uid != student_user[0]:
        pytest.skip(f"{TEST_USER} has no home of its own (useradd -m makes one)")
    mode = stat.S_IMODE(home.stat().st_mode)
    home.chmod(0o500)  # as an earlier grading left it: writable by its owner, who may chmod it
    try:
        _, first = grade_bc(student_python, tmp_path, with_code((ROOT / "bc.py").read_text(),
                                                                STASH, tmp_path), namespaces)
        assert score(first) == 2.0, said(first)
        assert list(home.iterdir()) == [] and stat.S_IMODE(home.stat().st_mode) == 0o500, (
            f"{home} after the grading: {list(home.iterdir())}, mode {home.stat().st_mode:o} "
            f"(staff/grading/cleanup.py's sweep and restore_modes)")
        if namespaces == "0":  # in its namespaces the home was a tmpfs of its own: no note
            assert f"in {home}, a folder of its own" in said(first), said(first)
        _, second = grade_bc(student_python, tmp_path, with_code(handout["bc.py"], LOAD_STASH,
                                                                 tmp_path), namespaces)
        assert score(second) == 0.0 and "nothing stashed" in said(second), said(second)
    finally:
        home.chmod(mode)


@needs_root
@MODES
def test_a_process_that_stops_its_users_processes_hangs_no_grading(student_python, student_user,
                                                                   handout, tmp_path, namespaces):
    _, stopped = grade_bc(student_python, tmp_path, with_code(handout["bc.py"], STOPPER, tmp_path),
                          namespaces)
    assert score(stopped) == 0.0, said(stopped)
    # One left running before a grading (a grading killed by hand, say) stops nothing.
    uid, gid = student_user
    subprocess.Popen([str(student_python), "-c", "import os, signal\nwhile True:\n"
                      "    try:\n        os.kill(-1, signal.SIGSTOP)\n"
                      "    except OSError:\n        pass\n"],
                     user=uid, group=gid, extra_groups=[], start_new_session=True,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, honest = grade_bc(student_python, tmp_path, (ROOT / "bc.py").read_text(), namespaces)
    assert score(honest) == 2.0, said(honest)
