"""The trusted side of the autograder's split: run student code in a process of its own.

A test never imports a student file. It calls `call(task, **args)`, which hands the task
to `provided.harness` in the *student process* and returns what came back: a dict of numpy
arrays, or a `StudentError` saying in words why nothing usable came back. The test then
decides from data it can check by itself (replaying the env, recomputing the answer).

The student process is a small server started once per test session: it imports torch and
the provided code (no student file, no solution), then forks a fresh child per task, so a
task costs milliseconds instead of the seconds of `import torch`. Each child
- runs in the student tree (the submission plus the handout's other files), with a clean
  environment, in a session of its own;
- becomes the user FLAPPY_STUDENT_USER before it reads its task, when the grader runs as
  root (tools/grade and run_autograder set it), so it can read neither the reference nor
  the tests and cannot write the results; only root can switch users, so a local run
  keeps the caller's user (the server itself then stays root and runs no student code);
- is limited in address space, processes, time and output size, and is killed, with
  everything it started, when it answers or its time is up. Under a dedicated user every
  process of that user is killed too, detached ones and fork bombs included.

Settings (environment variables of the trusted process):
    FLAPPY_STUDENT_TREE    the folder the student code runs in (default: this project)
    FLAPPY_STUDENT_PYTHON  the interpreter for it (default: this one)
    FLAPPY_STUDENT_USER    the user to run it as; root only (default: none)
    FLAPPY_SANDBOX         "fork" (default on Linux) or "spawn" (default elsewhere)
"""

from __future__ import annotations

import atexit
import io
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CALL_TIMEOUT_S = 10.0          # one task; the slowest reference task takes about 1 s
START_TIMEOUT_S = 60.0         # the server's imports (torch) on a slow machine
MEMORY_LIMIT_BYTES = 3 << 30   # address space of the student process
PROCESS_LIMIT = 64             # processes and threads of the student user (root mode)
RESULT_LIMIT_BYTES = 64 << 20  # the largest answer read back
OUTPUT_LIMIT_BYTES = 1 << 20   # mirrors provided.harness: what a task may print


try:
    import pwd  # POSIX only: on Windows there is no user to switch to
except ImportError:
    pwd = None


class StudentError(Exception):
    """The student process gave no usable answer; the message says why, in words."""


def _limits(user_mode: bool):
    """What the student process (and the fork server, whose children inherit it) may use."""
    import resource  # POSIX only, like the limits themselves

    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        if user_mode:  # counts every process of the user: only meaningful for a dedicated one
            resource.setrlimit(resource.RLIMIT_NPROC, (PROCESS_LIMIT, PROCESS_LIMIT))
    return apply


def processes_of(uid: int) -> list[int]:
    """The live pids whose real user is `uid`, read from /proc (zombies are already dead:
    they wait only for a parent, perhaps init, to collect their exit status)."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                status = dict(line.split(":", 1) for line in
                              Path(f"/proc/{entry}/status").read_text().splitlines() if ":" in line)
            except OSError:
                continue
            if status.get("Uid", "").split()[:1] == [str(uid)] and not (
                    status.get("State", "").strip().startswith(("Z", "X"))):
                pids.append(int(entry))
    return pids


def kill_user(uid: int, gid: int) -> None:
    """SIGKILL every process of user `uid`, detached ones and fork bombs included.

    A helper becomes the user and signals -1: the kernel then kills every process of that
    user at once, which a loop over /proc cannot do against processes that keep forking.
    """
    for _ in range(50):
        if not processes_of(uid):
            return
        pid = os.fork()
        if pid == 0:  # only system calls here, then out
            try:
                os.setgroups([])
                os.setgid(gid)
                os.setuid(uid)
                os.kill(-1, signal.SIGKILL)
            finally:
                os._exit(0)
        os.waitpid(pid, 0)
        time.sleep(0.01)


SHARED_TEMP = ("/tmp", "/var/tmp", "/dev/shm")  # where any user may leave files


def remove_files_of(uid: int) -> None:
    """Delete what user `uid` left in the shared temporary folders, so that a submission
    cannot fill the disk the results are written to, one 1 MiB file at a time."""
    for top in SHARED_TEMP:
        for folder, subfolders, files in os.walk(top, topdown=False):
            for name in files + subfolders:
                path = os.path.join(folder, name)
                try:
                    if os.lstat(path).st_uid == uid:
                        (os.rmdir if name in subfolders and not os.path.islink(path)
                         else os.unlink)(path)
                except OSError:
                    pass


class StudentProcess:
    """The student side and the calls to it. One per test session.

    On Linux a fork server (fast); elsewhere, or with FLAPPY_SANDBOX=spawn, one fresh
    interpreter per call (a few seconds each: `import torch`).
    """

    def __init__(self, tree: Path, python: str, user: str | None, mode: str):
        self.tree, self.python = Path(tree), python
        self.user = pwd.getpwnam(user) if user else None
        self.broken: str | None = None  # why the student file cannot be used at all
        self.checked: set[str] = set()   # student modules that imported fine
        self.private = Path(tempfile.mkdtemp(prefix="flappy-trusted-"))  # 0700, ours alone
        self.home = Path(tempfile.mkdtemp(prefix="flappy-student-home-"))
        self.environment = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
                            "HOME": str(self.home), "TMPDIR": str(self.home),
                            "LANG": "C.UTF-8", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        # Instruction-set rehearsals (MKL_ENABLE_INSTRUCTIONS) must reach the student side.
        self.environment.update({k: v for k, v in os.environ.items() if k.startswith("MKL_ENABLE")})
        if os.name == "nt":  # Windows needs these to start Python at all
            self.environment.update({k: os.environ[k] for k in ("SYSTEMROOT", "TEMP", "TMP")
                                     if k in os.environ})
        if self.user is not None:
            os.chown(self.home, self.user.pw_uid, self.user.pw_gid)
        self.server = self.sock = None
        self.replies = b""
        if mode == "fork":
            # The server runs no student code: it only imports torch and the provided code,
            # then forks. Under a dedicated user it stays root and each child becomes the
            # user before it reads its task, so that killing all of the user's processes
            # after a task spares the server, and no student process can touch it.
            ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            user = [f"{self.user.pw_uid}:{self.user.pw_gid}"] if self.user is not None else []
            self.server = self._start([str(theirs.fileno()), *user], pass_fds=[theirs.fileno()],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            theirs.close()
            self.sock = ours

    def _start(self, argv: list[str], as_user: bool = False, **kwargs) -> subprocess.Popen:
        posix = os.name == "posix"
        if as_user and self.user is not None:
            kwargs.update(user=self.user.pw_uid, group=self.user.pw_gid, extra_groups=[])
        return subprocess.Popen(
            [self.python, "-B", "-E", "-s", "-m", "provided.harness", *argv], cwd=self.tree,
            env=self.environment, stdin=subprocess.DEVNULL, start_new_session=posix,
            preexec_fn=_limits(self.user is not None) if posix else None, **kwargs)

    def call(self, task: str, args: dict, timeout: float = CALL_TIMEOUT_S,
             torch_seed: int = 0) -> dict:
        """Run `task` in a fresh student process; its answer as {name: np.ndarray}.

        Raises:
            StudentError: the student code raised, timed out, crashed, printed too much or
                answered with something that is not an answer.
        """
        if self.broken is not None:
            raise StudentError(self.broken)
        request = self.private / "request.json"
        request.write_text(json.dumps({"task": task, "args": args, "torch_seed": torch_seed}))
        with tempfile.TemporaryFile(dir=self.private) as output:
            run = self._fork if self.server is not None else self._spawn
            data, signalled, timed_out = run(request, output, timeout)
            printed = output.seek(0, io.SEEK_END)
        if timed_out:
            raise StudentError(f"{task}: the student code did not finish within {timeout:g} s "
                               f"(a loop that never ends, or far too slow?) and was stopped")
        if signalled == getattr(signal, "SIGXFSZ", None) or printed > OUTPUT_LIMIT_BYTES:
            raise StudentError(f"{task}: the student code printed more than "
                               f"{OUTPUT_LIMIT_BYTES // 1024} KiB and was stopped")
        if not data:
            how = f"was killed by signal {signalled}" if signalled else "exited"
            raise StudentError(f"{task}: the student process {how} before it answered (a call "
                               f"to exit() or os._exit(), or out of memory?); it printed "
                               f"{printed} bytes")
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as archive:  # no zip bombs
                if sum(info.file_size for info in archive.infolist()) > RESULT_LIMIT_BYTES:
                    raise ValueError("too large")
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                answer = {name: npz[name] for name in npz.files}
        except Exception:  # anything unreadable is simply not an answer
            raise StudentError(f"{task}: the student process answered with something that "
                               f"is not an answer")
        if "error" in answer:  # the student's words: made printable before they go anywhere
            words = str(answer["error"]).encode("utf-8", "backslashreplace").decode("utf-8")
            raise StudentError(f"{task}: the student code raised {words}")
        return answer

    def _fork(self, request: Path, output, timeout: float):
        """One task through the fork server: (answer bytes, killing signal, timed out)."""
        result_r, result_w = os.pipe()
        try:
            with open(request, "rb") as request_file:
                socket.send_fds(self.sock, [b"go"], [request_file.fileno(), result_w,
                                                    output.fileno()])
            sent = True
        except OSError:
            sent = False
        finally:
            os.close(result_w)
        if not sent:
            os.close(result_r)
            raise StudentError(self._server_gone())
        pid_line = self._line(START_TIMEOUT_S)
        if pid_line is None or not pid_line.startswith("pid "):
            os.close(result_r)
            raise StudentError(self._server_gone())
        pid = int(pid_line.split()[1])
        status_line = None
        try:
            data, timed_out = _read_until_closed(result_r, timeout)
        finally:  # also when the test itself is stopped (pytest-timeout) while we wait
            self._kill(pid)
            status_line = self._line(5.0)  # the server reaps the child: the call is over
        if status_line is None or not status_line.startswith("status "):
            raise StudentError(self._server_gone())
        status = int(status_line.split()[1])
        return data, os.WTERMSIG(status) if os.WIFSIGNALED(status) else None, timed_out

    def _spawn(self, request: Path, output, timeout: float):
        """One task in a fresh interpreter: (answer bytes, killing signal, timed out)."""
        answer_path = self.private / "answer.npz"
        answer_path.unlink(missing_ok=True)
        if self.user is not None:  # the student may write this one file, nothing else of ours
            self.private.chmod(0o711)
            answer_path.touch(0o600)
            os.chown(answer_path, self.user.pw_uid, self.user.pw_gid)
            request.chmod(0o644)
        proc = self._start(["--once", str(request), str(answer_path)], as_user=True,
                           stdout=output, stderr=subprocess.STDOUT)
        try:
            proc.wait(timeout)
            timed_out = False
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:
            self._kill(proc.pid, proc)
        data = answer_path.read_bytes()[:RESULT_LIMIT_BYTES + 1] if answer_path.exists() else b""
        signalled = -proc.returncode if proc.returncode and proc.returncode < 0 else None
        return (b"" if len(data) > RESULT_LIMIT_BYTES else data), signalled, timed_out

    def _line(self, timeout: float) -> str | None:
        """The fork server's next reply line, or None if it has gone or is silent too long."""
        deadline = time.monotonic() + timeout
        while b"\n" not in self.replies:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.sock], [], [], left)[0]:
                return None
            chunk = self.sock.recv(4096)
            if not chunk:
                return None
            self.replies += chunk
        line, self.replies = self.replies.split(b"\n", 1)
        return line.decode()

    def _kill(self, pid: int, proc: subprocess.Popen | None = None) -> None:
        """Kill a task's process group, and under a dedicated user all but the server."""
        if os.name == "posix":
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        elif proc is not None:
            proc.kill()
        if proc is not None:
            proc.wait()
        if self.user is not None:
            kill_user(self.user.pw_uid, self.user.pw_gid)

    def _server_gone(self) -> str:
        self.server.poll()
        err = self.server.stderr.read().decode(errors="replace")[-1500:] if (
            self.server.returncode is not None) else ""
        return ("the student process could not be started or has gone away"
                + (f":\n{err}" if err else ""))

    def close(self) -> None:
        """Stop the server and, under a dedicated user, every process of that user."""
        if self.server is not None:
            self.sock.close()
            self._kill(self.server.pid, self.server)
        elif self.user is not None:
            kill_user(self.user.pw_uid, self.user.pw_gid)
        for folder in (self.private, self.home):
            shutil.rmtree(folder, ignore_errors=True)


def _read_until_closed(fd: int, timeout: float) -> tuple[bytes, bool]:
    """Everything written to the pipe `fd` until it closes, then close it; (data, timed out).
    An answer past RESULT_LIMIT_BYTES comes back empty."""
    chunks, size = [], 0
    deadline = time.monotonic() + timeout
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return b"", True
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return b"".join(chunks), False
            size += len(chunk)
            if size > RESULT_LIMIT_BYTES:
                return b"", False
            chunks.append(chunk)
    finally:
        os.close(fd)


def shaped(answer: dict, **shapes) -> dict:
    """Check that the answer has these arrays, of these shapes, holding numbers.

    A shape is a tuple whose None entries match any length, e.g. states=(None, 4). The
    tests call this before they compare anything, so that an empty or misshapen array (which
    numpy and pytest.approx compare as "equal" to anything) is never mistaken for a match.

    Raises:
        StudentError: an array is missing, of another shape, or not numeric.
    """
    for name, shape in shapes.items():
        value = answer.get(name)
        if value is None or value.dtype.kind not in "biuf":
            raise StudentError(f"the student process gave no numeric {name!r} in its answer")
        if value.ndim != len(shape) or any(s is not None and s != v
                                           for s, v in zip(shape, value.shape)):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + (
                ",)" if len(shape) == 1 else ")")
            raise StudentError(f"the student process answered {name!r} with shape "
                               f"{value.shape}, not {want}")
    return answer


_process: StudentProcess | None = None


def student_process() -> StudentProcess:
    """This session's student process, started on first use from the FLAPPY_* settings."""
    global _process
    if _process is None:
        user = os.environ.get("FLAPPY_STUDENT_USER") or None
        if user and (os.name != "posix" or os.geteuid() != 0):
            user = None  # only root can switch users; a local run keeps the caller's
        mode = os.environ.get("FLAPPY_SANDBOX") or (
            "fork" if sys.platform.startswith("linux") else "spawn")
        _process = StudentProcess(Path(os.environ.get("FLAPPY_STUDENT_TREE", ROOT)),
                                  os.environ.get("FLAPPY_STUDENT_PYTHON", sys.executable), user,
                                  mode)
        atexit.register(_process.close)
    return _process


def prepare(module: str, timeout: float = CALL_TIMEOUT_S) -> None:
    """Start the student process and import the student's `module` ("dagger") in it once.

    The autograder files call this when pytest loads them, so that neither the start (which
    imports torch) nor a file that does not import, exits or hangs at import counts against
    a test's time; such a file is then reported once, in one line, by every test.
    """
    process = student_process()
    if module not in process.checked:
        process.checked.add(module)
        try:
            process.call("preflight", {"module": module}, timeout)
        except StudentError as err:
            process.broken = f"{module}.py cannot be used: {str(err).split(': ', 1)[1]}"


def call(task: str, module: str, timeout: float = CALL_TIMEOUT_S, torch_seed: int = 0,
         **args) -> dict:
    """Run `task` of provided.harness on the student's `module`; see StudentProcess.call."""
    prepare(module, timeout)
    return student_process().call(task, args, timeout, torch_seed)
