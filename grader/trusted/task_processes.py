"""The two ways one task's student code runs (grader/trusted/sandbox.py picks one): in a
child of the fork server (`ForkServer.run`, Linux: milliseconds), or in a fresh interpreter
(`one_interpreter`: seconds, `import torch` each time). Either gives back what the task
answered as (the answer's bytes, the signal that killed it or None, whether its time ran
out), and kills it with all it started; a student process that could not start, or has
gone, is a StudentStartError in its own last words.
"""

from __future__ import annotations

import io
import os
import select
import socket
import subprocess
import time
from pathlib import Path

from grader.protocol import READY
from grader.trusted.answers import (RESULT_LIMIT_BYTES, StudentStartError, read_available,
                                    read_until_closed)
from grader.trusted.launch import START_TIMEOUT_S, Launch, written
from grader.trusted.quoting import quoted

EXIT_WAIT_S = 10.0             # for a student process that failed to start to finish exiting


def last_line(text: str) -> str:
    """The last non-empty line of a process's error output, where it says what went wrong."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


class ForkServer:
    """The student process as a server that forks a fresh child per task.

    It runs no student code: it only imports torch and the provided code, says READY, then
    forks. Under a dedicated user it stays root and each child becomes the user before it
    reads its task, so that killing all of the user's processes after a task spares the
    server, and no student process can touch it.

    Raises:
        StudentStartError: it could not start.
    """

    def __init__(self, launch: Launch):
        self.launch = launch
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        user = [f"{launch.user.pw_uid}:{launch.user.pw_gid}"] if launch.user is not None else []
        if user and launch.places is not None:  # in private namespaces: its own PIDs too
            user.append("own-pids")
        try:
            self.process = launch.start([str(theirs.fileno()), *user],
                                        pass_fds=[theirs.fileno()],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        except StudentStartError:
            ours.close()
            raise
        finally:
            theirs.close()
        self.sock = ours
        self.ready = False  # the fork server has said READY
        self.replies = b""

    def run(self, request: Path, output, timeout: float):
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
            self.launch.kill(pid)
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
        """Why the fork server did not start or stopped answering, in its own last words."""
        try:
            self.process.wait(EXIT_WAIT_S)
            words = last_line(read_available(self.process.stderr)) or (
                f"it exited with status {self.process.returncode} and printed no error")
        except subprocess.TimeoutExpired:  # alive but silent
            self.launch.kill(self.process.pid, self.process)
            words = ("it stopped answering and was stopped" if started else
                     f"it did not say it was ready within {START_TIMEOUT_S:g} s")
        what = "has gone away" if started else "could not start"
        return StudentStartError(f"the student process {what}: {quoted(words, 'error')}")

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

    def close(self) -> None:
        """Stop the server and, under a dedicated user, every process of that user."""
        self.sock.close()
        self.launch.kill(self.process.pid, self.process)


def one_interpreter(launch: Launch, request: Path, output, timeout: float):
    """One task in a fresh interpreter: (answer bytes, killing signal, timed out).

    Raises:
        StudentStartError: it did not start (said in its own last words).
    """
    answer_path = launch.private / "answer.npz"
    answer_path.unlink(missing_ok=True)
    written(answer_path, "", 0o600)
    if launch.user is not None:  # the student may write this one file, nothing else of ours
        launch.private.chmod(0o711)
        os.chown(answer_path, launch.user.pw_uid, launch.user.pw_gid)
    proc = launch.start(["--once", str(request), str(answer_path)], as_user=True,
                        stdout=output, stderr=subprocess.STDOUT)
    timed_out = False
    try:
        started = _answer_begins(proc, answer_path)  # the imports' time is not the task's
        if started:
            proc.wait(timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
    finally:
        launch.kill(proc.pid, proc)
    if not started:
        output.seek(max(0, output.seek(0, io.SEEK_END) - 4096))
        words = last_line(output.read().decode("utf-8", "replace")) or (
            f"it exited with status {proc.returncode} and printed no error"
            if proc.returncode is not None else
            f"it did not say it was ready within {START_TIMEOUT_S:g} s")
        raise StudentStartError(f"the student process could not start: {quoted(words, 'error')}")
    with open(answer_path, "rb") as f:
        data = f.read(len(READY) + RESULT_LIMIT_BYTES + 1)[len(READY):]
    signalled = -proc.returncode if proc.returncode and proc.returncode < 0 else None
    return (b"" if len(data) > RESULT_LIMIT_BYTES else data), signalled, timed_out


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
