"""The trusted side of the autograder's split: run student code in a process of its own.

A test never imports a student file. It calls `call(task, **args)` (grader/trusted/session.py),
which hands the task to `grader.sandboxed` in the *student process* (a StudentProcess) and
returns what came back: a dict of numpy arrays (grader/trusted/answers.py), or a
`StudentError` saying in words why nothing usable came back. The test then decides from
data it can check by itself (replaying the env, recomputing the answer).

The student process is a small server started once per test session: it imports torch and
the provided code (no student file, no solution), says it is ready, then forks a fresh
child per task, so a task costs milliseconds instead of the seconds of `import torch`. A
student process that cannot start (no torch for that interpreter, say) is reported in one
line, the last line of its own error. Each child
- runs in the student tree (the submission plus the handout's other files), with a clean
  environment, in a session of its own;
- becomes the user FLAPPY_STUDENT_USER before it reads its task, when the grader runs as
  root (python -m grader and run_autograder set it), so it can read neither the reference nor
  the tests and cannot write the results; only root can switch users, so a local run
  keeps the caller's user (the server itself then stays root and runs no student code);
- is limited in memory, processes, time and output size (grader/protocol.py; a
  limit the platform refuses, as macOS refuses memory limits, is skipped), and is killed,
  with everything it started, when it answers or its time is up. Under a dedicated user
  every process of that user is killed too, detached ones and fork bombs included.

Its settings, FLAPPY_*, are read in grader/trusted/session.py.
"""

from __future__ import annotations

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
from pathlib import Path

import numpy as np

from grader import protocol
from grader.protocol import READY
from grader.trusted.answers import (RESULT_LIMIT_BYTES, AnswerTooLarge, StudentError,
                                    StudentStartError, read_available, read_until_closed,
                                    unpacked)
from grader.trusted.cleanup import Budget, remove_tree
from grader.trusted.kernel_objects import refuse_key_calls
from grader.trusted.places import (covers, enter_private_namespaces, namespaces_allowed, work_folder,
                                   writable_places)
from grader.trusted.quoting import quoted
from grader.trusted.users import kill_user
from provided import ROOT

# One task; the slowest reference task takes about 1 s. FLAPPY_CALL_TIMEOUT lets the tests of
# the grader's limit on a whole problem outlast it.
CALL_TIMEOUT_S = float(os.environ.get("FLAPPY_CALL_TIMEOUT", "10"))
START_TIMEOUT_S = 60.0         # the server's imports (torch) on a slow machine
EXIT_WAIT_S = 10.0             # for a student process that failed to start to finish exiting

# Process groups, resource limits, users and the fork server are POSIX's; Windows has none
# of them. Every POSIX-only path here and in grader/trusted/grade.py is taken only where this holds;
# it asks for the pieces themselves, so that tests/staff/pretend_windows.py can take them away.
POSIX = all(hasattr(os, name) for name in ("killpg", "setsid", "fork"))

try:
    import pwd  # POSIX only: on Windows there is no user to switch to
except ImportError:
    pwd = None


def student_python() -> str:
    """The interpreter the student process runs on: FLAPPY_STUDENT_PYTHON (default: this
    one), as an absolute path (a bare name found on PATH), so that a check of it in the
    grader's folder and the start in the student's tree name the same file."""
    python = os.environ.get("FLAPPY_STUDENT_PYTHON", sys.executable)
    return shutil.which(python) or os.path.abspath(python)


def last_line(text: str) -> str:
    """The last non-empty line of a process's error output, where it says what went wrong."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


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
        self.places = self._private_places()
        self.hidden = self._hidden_reference()
        self.environment = self._environment()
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
            self._start_server()

    def _private_places(self) -> tuple[str, ...] | None:
        """The places that become a capped tmpfs of the student process's own, its home among
        them; None where there are none (no dedicated user, or no private namespaces).

        A dedicated user's files vanish with its process where the kernel allows private
        namespaces (grader/trusted/cleanup.py). After every problem `python -m grader`
        sweeps them anyway.
        """
        if self.user is None or not namespaces_allowed():
            return None
        places = writable_places(self.user.pw_uid, self.user.pw_gid)
        if any(covers(places, p) for p in (self.python, Path(self.python).parent.parent,
                                           self.tree)):
            return None  # a tmpfs over them would hide them: the sweep must do
        return (*places, str(self.home))

    def _hidden_reference(self) -> list[str]:
        """The reference this side grades against (ROOT, when it is not the student tree),
        which becomes an empty folder in the student's namespaces however readable it is on
        the machine; [] without namespaces, or where a place's tmpfs hides it already, or
        where the student's Python, tree or home lie inside it."""
        if self.places is None or covers(self.places, ROOT) or any(
                covers([str(ROOT)], p) for p in (self.python, Path(self.python).parent.parent,
                                                  self.tree, self.home)):
            return []
        return [str(ROOT)]

    def _environment(self) -> dict[str, str]:
        """The student process's whole environment: nothing of the grader's but what it needs."""
        environment = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
                       "HOME": str(self.home), "TMPDIR": str(self.home),
                       "LANG": "C.UTF-8", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        # Instruction-set rehearsals (MKL_ENABLE_INSTRUCTIONS) must reach the student side.
        environment.update({k: v for k, v in os.environ.items() if k.startswith("MKL_ENABLE")})
        if os.name == "nt":  # Windows needs these to start Python at all
            environment.update({k: os.environ[k] for k in ("SYSTEMROOT", "TEMP", "TMP")
                                if k in os.environ})
        return environment

    def _start_server(self) -> None:
        """Start the fork server; a failure to start is kept in self.broken.

        The server runs no student code: it only imports torch and the provided code, then
        forks. Under a dedicated user it stays root and each child becomes the user before it
        reads its task, so that killing all of the user's processes after a task spares the
        server, and no student process can touch it.
        """
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        user = [f"{self.user.pw_uid}:{self.user.pw_gid}"] if self.user is not None else []
        try:
            self.server = self._start([str(theirs.fileno()), *user], pass_fds=[theirs.fileno()],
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
            enter_private_namespaces(self.places, self.hidden)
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
            data, timed_out = read_until_closed(result_r, timeout)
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
            words = last_line(read_available(self.server.stderr)) or (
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


