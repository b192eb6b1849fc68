"""The trusted side of the autograder's split: run student code in a process of its own.

A test never imports a student file. It calls `call(task, **args)`, which hands the task
to `grader.sandboxed` in the *student process* and returns what came back: a dict of numpy
arrays, or a `StudentError` saying in words why nothing usable came back. The test then
decides from data it can check by itself (replaying the env, recomputing the answer).

The student process is a small server started once per test session: it imports torch and
the provided code (no student file, no solution), says it is ready, then forks a fresh
child per task, so a task costs milliseconds instead of the seconds of `import torch`. A
student process that cannot start (no torch for that interpreter, say) is reported in one
line, the last line of its own error. Each child
- runs in the student tree (the submission plus the handout's other files), with a clean
  environment, in a session of its own;
- becomes the user FLAPPY_STUDENT_USER before it reads its task, when the grader runs as
  root (tools/grade and run_autograder set it), so it can read neither the reference nor
  the tests and cannot write the results; only root can switch users, so a local run
  keeps the caller's user (the server itself then stays root and runs no student code);
- is limited in memory, processes, time and output size (grader/protocol.py; a
  limit the platform refuses, as macOS refuses memory limits, is skipped), and is killed,
  with everything it started, when it answers or its time is up. Under a dedicated user
  every process of that user is killed too, detached ones and fork bombs included.

Settings (environment variables of the trusted process):
    FLAPPY_STUDENT_TREE    the folder the student code runs in (default: this project)
    FLAPPY_STUDENT_PYTHON  the interpreter for it (default: this one)
    FLAPPY_STUDENT_USER    the user to run it as; root only (default: none)
    FLAPPY_SANDBOX         "fork" (Linux only; its default) or "spawn" (default elsewhere)
    FLAPPY_CALL_TIMEOUT    seconds one task may run (default: 10)
    FLAPPY_WORK_DIR        where its folders go (python -m grader sets it per problem)
"""

from __future__ import annotations

import atexit
import io
import json
import math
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

from grader import protocol
from grader.protocol import READY
from grader.trusted.cleanup import (Budget, covers, enter_private_namespaces, namespaces_allowed,
                                    refuse_key_calls, remove_tree, work_folder, writable_places)
from grader.trusted.quoting import quoted
from provided import ROOT

# One task; the slowest reference task takes about 1 s. FLAPPY_CALL_TIMEOUT lets the tests of
# the grader's limit on a whole problem outlast it.
CALL_TIMEOUT_S = float(os.environ.get("FLAPPY_CALL_TIMEOUT", "10"))
START_TIMEOUT_S = 60.0         # the server's imports (torch) on a slow machine
EXIT_WAIT_S = 10.0             # for a student process that failed to start to finish exiting
RESULT_LIMIT_BYTES = protocol.ANSWER_BYTES  # the largest answer read back
# Process groups, resource limits, users and the fork server are POSIX's; Windows has none
# of them. Every POSIX-only path here and in grader/trusted/grade.py is taken only where this holds;
# it asks for the pieces themselves, so that tests/staff/pretend_windows.py can take them away.
POSIX = all(hasattr(os, name) for name in ("killpg", "setsid", "fork"))

try:
    import pwd  # POSIX only: on Windows there is no user to switch to
except ImportError:
    pwd = None


class StudentError(Exception):
    """The student process gave no usable answer; the message says why, in words.

    Attributes:
        reason: why, without the task's name.
        raised_in: where the student code raised, as the student process says (words for a
            message, never a grade): the student function ("rollout_episode"), "" for no
            student function, None when it did not raise but gave no answer (stopped, killed).
    """

    def __init__(self, reason: str, task: str | None = None, raised_in: str | None = None):
        self.reason = reason
        self.raised_in = raised_in
        super().__init__(f"{task}: {reason}" if task else reason)


class StudentStartError(StudentError):
    """The student process itself could not start or has gone away: no student file is
    to blame (a missing torch, a wrong FLAPPY_STUDENT_PYTHON)."""


def last_line(text: str) -> str:
    """The last non-empty line of a process's error output, where it says what went wrong."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def _status(path: str) -> dict:
    with open(path) as f:
        return dict(line.split(":", 1) for line in f.read().splitlines() if ":" in line)


def processes_of(uid: int) -> list[int]:
    """The live pids whose real user is `uid`, read from /proc.

    A zombie is dead (it waits only for a parent, perhaps init, to collect its exit
    status), unless it is a thread-group leader whose main thread exited while other
    threads of it run on: that process lives, and counts.
    """
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            if _status(f"/proc/{entry}/status").get("Uid", "").split()[:1] != [str(uid)]:
                continue
            states = [_status(f"/proc/{entry}/task/{task}/status").get("State", "").strip()
                      for task in os.listdir(f"/proc/{entry}/task")]
        except OSError:
            continue
        if any(not state.startswith(("Z", "X")) for state in states):
            pids.append(int(entry))
    return pids


def kill_user(uid: int, gid: int) -> None:
    """SIGKILL every process of user `uid`, detached ones and fork bombs included.

    A helper becomes the user and signals -1: the kernel then kills every process of that
    user at once, which a loop over /proc cannot do against processes that keep forking.
    It signals at least once, whatever /proc shows, and again while any process lives.
    """
    for attempt in range(50):
        if attempt and not processes_of(uid):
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


class StudentProcess:
    """The student side and the calls to it. One per test session.

    On Linux a fork server (fast); elsewhere, or with FLAPPY_SANDBOX=spawn, one fresh
    interpreter per call (a few seconds each: `import torch`).
    """

    def __init__(self, tree: Path, python: str, user: str | None, mode: str):
        self.tree, self.python = Path(tree), python
        self.user = pwd.getpwnam(user) if user else None
        self.broken: StudentError | None = None  # why no task can run: a bad file, no process
        self.checked: set[str] = set()   # student modules that imported fine
        dedicated = self.user is not None
        self.private = work_folder("flappy-trusted-", dedicated)  # 0700, ours alone
        self.home = work_folder("flappy-student-home-", dedicated)
        # A dedicated user's files vanish with its process where the kernel allows private
        # namespaces (grader/trusted/cleanup.py): every place it may write to, its home among them,
        # is a capped tmpfs of its own. After every problem python -m grader sweeps them anyway.
        self.places = writable_places(self.user.pw_uid, self.user.pw_gid) if (
            dedicated and namespaces_allowed()) else None
        if self.places is not None and any(covers(self.places, p) for p in (
                python, Path(python).parent.parent, self.tree)):
            self.places = None  # a tmpfs over them would hide them: the sweep must do
        if self.places is not None:
            self.places = (*self.places, str(self.home))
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
        self.ready = False  # the fork server has said READY
        self.replies = b""
        modes = ("fork", "spawn") if sys.platform.startswith("linux") else ("spawn",)
        if mode not in modes:
            self.broken = StudentStartError(f"the student process could not start: "
                                            f"FLAPPY_SANDBOX={quoted(mode, 'name')} is not one of "
                                            f"{', '.join(modes)} (the ways it runs here)")
        elif mode == "fork":
            # The server runs no student code: it only imports torch and the provided code,
            # then forks. Under a dedicated user it stays root and each child becomes the
            # user before it reads its task, so that killing all of the user's processes
            # after a task spares the server, and no student process can touch it.
            ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            user = [f"{self.user.pw_uid}:{self.user.pw_gid}"] if self.user is not None else []
            try:
                self.server = self._start([str(theirs.fileno()), *user],
                                          pass_fds=[theirs.fileno()],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
                self.sock = ours
            except StudentStartError:  # every call says why (self.broken)
                ours.close()
            finally:
                theirs.close()

    def _start(self, argv: list[str], as_user: bool = False, **kwargs) -> subprocess.Popen:
        """The fork server, or (as_user) a one-task interpreter that runs as the user."""
        def prepare() -> None:  # in the new process, before it runs Python
            self._set_limits(as_user)

        try:
            return subprocess.Popen(
                [self.python, "-B", "-E", "-s", "-m", "grader.sandboxed.server", *argv],
                cwd=self.tree, env=self.environment, stdin=subprocess.DEVNULL,
                start_new_session=POSIX, preexec_fn=prepare if POSIX else None, **kwargs)
        except (OSError, subprocess.SubprocessError) as err:  # no such Python, say
            why = str(err)
            if isinstance(err, OSError) and err.strerror:
                why = f"{err.filename}: {err.strerror}" if err.filename else err.strerror
            self.broken = StudentStartError(f"the student process could not start: "
                                            f"{quoted(why, 'error')}")
            raise self.broken from None

    def _set_limits(self, as_user: bool) -> None:
        """Its private namespaces, if any (root's to make), what it (and the fork server's
        children, which inherit them) may use, and for a one-task interpreter the user, as
        the last step. A limit the platform refuses is skipped."""
        if self.places is not None:
            enter_private_namespaces(self.places)
        refuse_key_calls()  # kernel keys would outlive the process (grader/trusted/cleanup.py)
        limits = protocol.start_limits(dedicated_user=self.user is not None)
        if as_user:  # no fork server below it caps its files: cap every file at an answer's size
            limits.append(("RLIMIT_FSIZE", len(READY) + RESULT_LIMIT_BYTES + 1))
        protocol.apply(limits)
        if as_user and self.user is not None:
            os.setgroups([])
            os.setgid(self.user.pw_gid)
            os.setuid(self.user.pw_uid)

    def call(self, task: str, args: dict, timeout: float = CALL_TIMEOUT_S,
             torch_seed: int = 0) -> dict:
        """Run `task` in a fresh student process; its answer as {name: np.ndarray}.

        Raises:
            StudentError: the student code raised, timed out, crashed, printed too much or
                answered with something that is not an answer.
            StudentStartError: the student process could not start, or has gone away.
        """
        if self.broken is not None:
            raise type(self.broken)(str(self.broken))
        request = self.private / "request.json"
        written(request, json.dumps({"task": task, "args": args, "torch_seed": torch_seed}),
                0o600 if self.server is not None else 0o644)  # a one-task interpreter reads it
        with tempfile.TemporaryFile(dir=self.private) as output:
            run = self._fork if self.server is not None else self._spawn
            data, signalled, timed_out = run(request, output, timeout)
            printed = output.seek(0, io.SEEK_END)
        if timed_out:
            raise StudentError(f"the student code did not finish within {timeout:g} s (a loop "
                               f"that never ends, or far too slow?) and was stopped", task)
        if signalled == getattr(signal, "SIGXFSZ", None) or printed > protocol.OUTPUT_LIMIT_BYTES:
            raise StudentError(f"the student code printed more than "
                               f"{protocol.OUTPUT_LIMIT_BYTES // 1024} KiB and was stopped", task)
        if not data:
            how = f"was killed by signal {signalled}" if signalled else "exited"
            raise StudentError(f"the student process {how} before it answered (a call to exit() "
                               f"or os._exit(), or out of memory?); it printed {printed} bytes",
                               task)
        try:
            answer = unpacked(data)
        except AnswerTooLarge as err:
            raise StudentError(f"the student process answered with {err}", task)
        except Exception:  # anything unreadable is simply not an answer
            raise StudentError("the student process answered with something that is not an "
                               "answer", task)
        # The student's text, cut and made printable (one line) before any test quotes it.
        words = {name: answer.pop(name, None) for name in ("error", "raised_in")}
        for name, value in answer.items():
            if value.dtype.kind in "US":
                answer[name] = np.array([quoted(str(x), "name") for x in value.ravel()],
                                        dtype=str).reshape(value.shape)
        if words["error"] is not None:
            where = quoted(str(words["raised_in"]) if words["raised_in"] is not None else "",
                           "name")
            raise StudentError(f"the student code raised {quoted(str(words['error']), 'error')}"
                               + (f" (in {where})" if where else ""), task, where)
        return answer

    def _fork(self, request: Path, output, timeout: float):
        """One task through the fork server: (answer bytes, killing signal, timed out)."""
        self._await_ready()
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
            raise self._gone()
        pid_line = self._line(START_TIMEOUT_S)
        if pid_line is None or not pid_line.startswith("pid "):
            os.close(result_r)
            raise self._gone()
        pid = int(pid_line.split()[1])
        status_line = None
        try:
            data, timed_out = _read_until_closed(result_r, timeout)
        finally:  # also when the test itself is stopped (pytest-timeout) while we wait
            self._kill(pid)
            status_line = self._line(5.0)  # the server reaps the child: the call is over
        if status_line is None or not status_line.startswith("status "):
            raise self._gone()
        status = int(status_line.split()[1])
        return data, os.WTERMSIG(status) if os.WIFSIGNALED(status) else None, timed_out

    def _await_ready(self) -> None:
        """Wait for the fork server's READY, which it says once its imports are done."""
        if not self.ready:
            if self._line(START_TIMEOUT_S) != READY.decode().strip():
                raise self._gone(started=False)
            self.ready = True

    def _gone(self, started: bool = True) -> StudentStartError:
        """Why the fork server did not start or stopped answering, in its own last words;
        from now on every call says so."""
        try:
            self.server.wait(EXIT_WAIT_S)
            words = last_line(_read_available(self.server.stderr)) or (
                f"it exited with status {self.server.returncode} and printed no error")
        except subprocess.TimeoutExpired:  # alive but silent
            self._kill(self.server.pid, self.server)
            words = ("it stopped answering and was stopped" if started else
                     f"it did not say it was ready within {START_TIMEOUT_S:g} s")
        what = "has gone away" if started else "could not start"
        self.broken = StudentStartError(f"the student process {what}: {quoted(words, 'error')}")
        return self.broken

    def _spawn(self, request: Path, output, timeout: float):
        """One task in a fresh interpreter: (answer bytes, killing signal, timed out)."""
        answer_path = self.private / "answer.npz"
        answer_path.unlink(missing_ok=True)
        written(answer_path, "", 0o600)
        if self.user is not None:  # the student may write this one file, nothing else of ours
            self.private.chmod(0o711)
            os.chown(answer_path, self.user.pw_uid, self.user.pw_gid)
        proc = self._start(["--once", str(request), str(answer_path)], as_user=True,
                           stdout=output, stderr=subprocess.STDOUT)
        timed_out = False
        try:
            started = _answer_begins(proc, answer_path)  # the imports' time is not the task's
            if started:
                proc.wait(timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:
            self._kill(proc.pid, proc)
        if not started:
            output.seek(max(0, output.seek(0, io.SEEK_END) - 4096))
            words = last_line(output.read().decode("utf-8", "replace")) or (
                f"it exited with status {proc.returncode} and printed no error"
                if proc.returncode is not None else
                f"it did not say it was ready within {START_TIMEOUT_S:g} s")
            self.broken = StudentStartError(f"the student process could not start: "
                                            f"{quoted(words, 'error')}")
            raise self.broken
        with open(answer_path, "rb") as f:
            data = f.read(len(READY) + RESULT_LIMIT_BYTES + 1)[len(READY):]
        signalled = -proc.returncode if proc.returncode and proc.returncode < 0 else None
        return (b"" if len(data) > RESULT_LIMIT_BYTES else data), signalled, timed_out

    def _line(self, timeout: float) -> str | None:
        """The fork server's next reply line, or None if it has gone or is silent too long."""
        deadline = time.monotonic() + timeout
        while b"\n" not in self.replies:
            left = deadline - time.monotonic()
            try:
                if left <= 0 or not select.select([self.sock], [], [], left)[0]:
                    return None
                chunk = self.sock.recv(4096)
            except OSError:  # reset by a server that died: gone, as much as a closed socket
                return None
            if not chunk:
                return None
            self.replies += chunk
        line, self.replies = self.replies.split(b"\n", 1)
        return line.decode(errors="replace")

    def _kill(self, pid: int, proc: subprocess.Popen | None = None) -> None:
        """Kill a task's process group, and under a dedicated user all but the server."""
        if POSIX:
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

    def close(self) -> None:
        """Stop the server and, under a dedicated user, every process of that user."""
        if self.server is not None:
            self.sock.close()
            self._kill(self.server.pid, self.server)
        elif self.user is not None:
            kill_user(self.user.pw_uid, self.user.pw_gid)
        shutil.rmtree(self.private, ignore_errors=True)  # ours: only request and answer files
        # The student's: any depth; under a student user within a clean-up's time, and what
        # is left is out of its reach, for the grader's clean-up of the problem's folder.
        remove_tree(self.home, Budget() if self.user is not None else None)


def written(path: Path, text: str, mode: int) -> None:
    """Write `text` to the file `path` with exactly `mode`, whatever the umask, through no
    link (the trusted side's own files, in its own folder)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), mode)
    with open(fd, "w", encoding="utf-8") as f:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)
        f.write(text)


def _answer_begins(proc: subprocess.Popen, answer_path: Path) -> bool:
    """Wait until a one-task interpreter has written READY to its answer file (its imports
    are done), or has ended without, or START_TIMEOUT_S has passed; whether it did."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        ended = proc.poll() is not None
        try:
            with open(answer_path, "rb") as f:
                if f.read(len(READY)) == READY:
                    return True
        except OSError:
            pass
        if ended or time.monotonic() > deadline:
            return False
        time.sleep(0.02)


def _read_available(pipe, limit: int = 1 << 16) -> str:
    """What a dead process left in its pipe, at most `limit` bytes, without waiting for
    writers that may still hold it open."""
    if pipe is None:
        return ""
    chunks, size = [], 0
    while size < limit and select.select([pipe], [], [], 0.5)[0]:
        chunk = os.read(pipe.fileno(), limit - size)
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks).decode("utf-8", "replace")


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


class AnswerTooLarge(ValueError):
    """An answer holds more than protocol.ANSWER_* allow; the message says what, in words."""


def unpacked(data: bytes) -> dict:
    """An answer's arrays, {name: np.ndarray}, from the bytes of an .npz.

    Its size, its number of arrays, entries and strings are checked against
    protocol.ANSWER_* from the zip's directory and each array's header before any array
    is read, so that no answer (ten million one-byte strings, a zip bomb, a directory of a
    million entries) costs the checking side more than a bounded amount of time and memory.

    Raises:
        AnswerTooLarge: over a limit (its message says which, in words).
        ValueError, OSError, zipfile.BadZipFile: not an .npz of plain arrays.
    """
    # The zip's own end record, found as zipfile finds it, says how large its directory is:
    # checked before zipfile reads the directory. np.savez writes no comment and no zip64
    # end record; the bytes are cut after the record, so that zipfile reads this one.
    end = data.rfind(b"PK\x05\x06", max(0, len(data) - 22 - 0xFFFF))
    if end < 0 or len(data) < end + 22 or data[end + 20:end + 22] != b"\0\0":
        raise ValueError("no zip end record")
    if data[max(0, end - 20):end - 16] == b"PK\x06\x07":
        raise ValueError("a zip64 end record")
    count = int.from_bytes(data[end + 10:end + 12], "little")
    directory = int.from_bytes(data[end + 12:end + 16], "little")
    if count > protocol.ANSWER_ARRAYS or directory > protocol.ANSWER_ARRAYS * 1024:
        raise AnswerTooLarge(f"more than {protocol.ANSWER_ARRAYS} arrays")
    arrays, entries, strings = {}, 0, 0
    with zipfile.ZipFile(io.BytesIO(data[:end + 22])) as archive:
        members = archive.infolist()
        if len(members) > protocol.ANSWER_ARRAYS:
            raise AnswerTooLarge(f"more than {protocol.ANSWER_ARRAYS} arrays")
        if sum(m.file_size for m in members) > protocol.ANSWER_BYTES:  # no zip bombs
            raise AnswerTooLarge(f"more than {protocol.ANSWER_BYTES >> 20} MiB of arrays")
        for member in members:
            if not member.filename.endswith(".npy"):
                raise ValueError(f"{member.filename!r} is not an array")
            with archive.open(member) as f:
                version = np.lib.format.read_magic(f)
                if version not in ((1, 0), (2, 0)):  # what np.savez writes for plain arrays
                    raise ValueError(f"{member.filename!r} is not a plain array")
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0) else
                               np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(f)
            size = math.prod(shape)
            entries += size
            strings += size if dtype.kind in "US" else 0
            if entries > protocol.ANSWER_ENTRIES:
                raise AnswerTooLarge(f"more than {protocol.ANSWER_ENTRIES:,} entries in its arrays")
            if strings > protocol.ANSWER_STRINGS:
                raise AnswerTooLarge(f"more than {protocol.ANSWER_STRINGS:,} strings")
            if dtype.hasobject or size * dtype.itemsize > member.file_size:
                raise ValueError(f"{member.filename!r} is not a plain array")
        with np.load(io.BytesIO(data[:end + 22]), allow_pickle=False) as npz:
            for name in npz.files:
                arrays[name] = npz[name]
    return arrays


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
        if user and (not POSIX or os.geteuid() != 0):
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
        except StudentStartError:
            pass  # the process's own `broken` says why, once for every test of this file
        except StudentError as err:
            process.broken = StudentError(f"{module}.py cannot be used: {err.reason}")


def call(task: str, module: str, timeout: float = CALL_TIMEOUT_S, torch_seed: int = 0,
         **args) -> dict:
    """Run `task` of grader.sandboxed.tasks on the student's `module`; see StudentProcess.call."""
    prepare(module, timeout)
    return student_process().call(task, args, timeout, torch_seed)
