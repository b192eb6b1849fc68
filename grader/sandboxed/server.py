"""The student process: a fork server (Linux), or one task per interpreter (elsewhere).

    python -m grader.sandboxed.server SOCKET_FD [UID:GID]       # the fork server (Linux)
    python -m grader.sandboxed.server --once REQUEST ANSWER     # one task (other systems)

Both are started by grader/trusted/sandbox.py, never by hand. Each says protocol.READY once its
imports are done, before any student code runs: on the socket, or at the start of the
answer file.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys

import torch

from grader import protocol
from grader.protocol import READY
from grader.sandboxed.tasks import answer

def _die_with_parent() -> None:
    """Linux: be killed when the parent dies, so that nothing outlives a killed grader."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG


def _run_child(request_fd: int, result_fd: int, output_fd: int, user: tuple | None) -> None:
    """In the forked child: become the student user, limits, the task, the answer. Never
    returns."""
    os.setsid()  # a process group of its own, so the trusted side can kill all of it
    if user is not None:
        os.setgroups([])
        os.setgid(user[1])
        os.setuid(user[0])
    _die_with_parent()
    os.dup2(output_fd, 1)
    os.dup2(output_fd, 2)
    protocol.apply([("RLIMIT_FSIZE", protocol.OUTPUT_LIMIT_BYTES)])
    with os.fdopen(request_fd, "rb") as f:
        request = json.loads(f.read().decode("utf-8"))
    data = answer(request)
    with os.fdopen(result_fd, "wb") as f:
        f.write(data)
    os._exit(0)


def serve(sock_fd: int, user: tuple | None = None) -> None:
    """Answer the trusted side's requests on the Unix socket `sock_fd`, one at a time.

    Each request is a message "go" carrying three file descriptors: the request (JSON:
    {"task", "args", "torch_seed"}), the pipe for the answer (an .npz), and the file for
    the child's output. The reply is "pid N", then "status S" when the child has ended.

    Args:
        user: (uid, gid) that every child becomes before it reads its task (the server
            then runs as root, and runs no student code itself).
    """
    _die_with_parent()
    sock = socket.socket(fileno=sock_fd)
    sock.sendall(READY)
    while True:
        try:
            msg, fds, _, _ = socket.recv_fds(sock, 64, 3)
        except OSError:
            return
        if not msg or len(fds) != 3:
            return
        pid = os.fork()
        if pid == 0:
            sock.close()
            _run_child(*fds, user)
        for fd in fds:
            os.close(fd)
        sock.sendall(f"pid {pid}\n".encode())
        _, status = os.waitpid(pid, 0)
        sock.sendall(f"status {status}\n".encode())


def run_once(request_path: str, answer_path: str) -> None:
    """Where there is no fork server (not Linux): one request, one fresh interpreter. The
    answer file holds READY, then the answer."""
    with open(answer_path, "wb") as out:
        out.write(READY)
        out.flush()
        with open(request_path, "rb") as f:
            request = json.loads(f.read().decode("utf-8"))
        out.write(answer(request))


if __name__ == "__main__":
    torch.set_num_threads(1)
    if sys.argv[1] == "--once":
        run_once(sys.argv[2], sys.argv[3])
    else:
        serve(int(sys.argv[1]),
              tuple(int(x) for x in sys.argv[2].split(":")) if len(sys.argv) > 2 else None)
