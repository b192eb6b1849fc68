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

Its settings, FLAPPY_*, are read in grader/trusted/session.py. How it starts and stops:
grader/trusted/launch.py; the two ways a task runs in it: grader/trusted/task_processes.py.
"""

from __future__ import annotations

import io
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

import numpy as np

from grader import protocol
from grader.trusted.answers import AnswerTooLarge, StudentError, StudentStartError, unpacked
from grader.trusted.launch import Launch, written
from grader.trusted.quoting import quoted
from grader.trusted.task_processes import ForkServer, one_interpreter

# One task; the slowest reference task takes about 1 s. FLAPPY_CALL_TIMEOUT lets the tests of
# the grader's limit on a whole problem outlast it.
CALL_TIMEOUT_S = float(os.environ.get("FLAPPY_CALL_TIMEOUT", "10"))


class StudentProcess:
    """The student side and the calls to it. One per test session.

    On Linux a fork server (fast); elsewhere, or with FLAPPY_SANDBOX=spawn, one fresh
    interpreter per call (a few seconds each: `import torch`).

    Args:
        tree, python, user: where, on what and as whom it runs (launch.Launch).
        mode: "fork" (Linux only) or "spawn".
    """

    def __init__(self, tree: Path, python: str, user: str | None, mode: str):
        self.launch = Launch(tree, python, user)
        self.broken: StudentError | None = None  # why no task can run: a bad file, no process
        self.checked: set[str] = set()   # student modules that imported fine
        self.server: ForkServer | None = None
        modes = ("fork", "spawn") if sys.platform.startswith("linux") else ("spawn",)
        if mode not in modes:
            self.broken = StudentStartError(f"the student process could not start: "
                                            f"FLAPPY_SANDBOX={quoted(mode, 'name')} is not one of "
                                            f"{', '.join(modes)} (the ways it runs here)")
        elif mode == "fork":
            try:
                self.server = ForkServer(self.launch)
            except StudentStartError as err:  # every call says why
                self.broken = err

    def call(self, task: str, args: dict, timeout: float = CALL_TIMEOUT_S,
             torch_seed: int = 0) -> dict:
        """Run `task` in a fresh student process; its answer as {name: np.ndarray}.

        Raises:
            StudentError: the student code raised, timed out, crashed, printed too much or
                answered with something that is not an answer.
            StudentStartError: the student process could not start, or has gone away; from
                then on every call says so.
        """
        if self.broken is not None:
            raise type(self.broken)(str(self.broken))
        request = self.launch.private / "request.json"
        written(request, json.dumps({"task": task, "args": args, "torch_seed": torch_seed}),
                0o600 if self.server is not None else 0o644)  # a one-task interpreter reads it
        with tempfile.TemporaryFile(dir=self.launch.private) as output:
            try:
                data, signalled, timed_out = (
                    self.server.run(request, output, timeout) if self.server is not None
                    else one_interpreter(self.launch, request, output, timeout))
            except StudentStartError as err:
                self.broken = err
                raise
            printed = output.seek(0, io.SEEK_END)
        return decoded(task, data, printed, signalled, timed_out, timeout)

    def close(self) -> None:
        """Stop the server and, under a dedicated user, every process of that user; remove
        the folders."""
        if self.server is not None:
            self.server.close()
        else:
            self.launch.kill_user()
        self.launch.remove_folders()


def decoded(task: str, data: bytes, printed: int, signalled: int | None, timed_out: bool,
            timeout: float) -> dict:
    """What one task answered, {name: np.ndarray}, its student text cut and made printable.

    Args:
        task: the task's name, for the errors.
        data: the answer's bytes (b"": none came).
        printed: how many bytes the task printed.
        signalled: the signal that killed it, or None.
        timed_out: whether its time ran out; timeout: that time, in seconds.

    Raises:
        StudentError: the student code raised, timed out, crashed, printed too much or
            answered with something that is not an answer.
    """
    if timed_out:
        raise StudentError(f"the student code did not finish within {timeout:g} s (a loop "
                           f"that never ends, or far too slow?) and was stopped", task)
    # Killed by SIGXFSZ, or (the first process of a PID namespace of its own, which the
    # signal does not kill: grader/sandboxed/server.py) stopped at the limit's size.
    if signalled == getattr(signal, "SIGXFSZ", None) or printed >= protocol.OUTPUT_LIMIT_BYTES:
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
