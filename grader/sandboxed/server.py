"""The student process: a fork server (Linux), or one task per interpreter (elsewhere).

    python -m grader.sandboxed.server SOCKET_FD [UID:GID [own-pids]]  # the fork server (Linux)
    python -m grader.sandboxed.server --once REQUEST ANSWER     # one task (other systems)

Both are started by grader/trusted/sandbox.py, never by hand. Each says protocol.READY once its
imports are done, before any student code runs: on the socket, or at the start of the
answer file.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import socket
import sys

import torch

from grader import protocol
from grader.protocol import READY
from grader.sandboxed.tasks import answer

# Linux's C library, loaded before any fork: a child must not load it (a lock another
# thread held at the fork stays held in the child).
LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None
CLONE_NEWNS, CLONE_NEWPID = 0x00020000, 0x20000000
MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_REC, MS_PRIVATE = 2, 4, 8, 16384, 1 << 18


def _die_with_parent() -> None:
    """Linux: be killed when the parent dies, so that nothing outlives a killed grader."""
    if LIBC is not None:
        LIBC.prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG


def _checked(result: int, what: str) -> None:
    if result != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def _own_pids(fds) -> None:
    """In the forked child, as root, where the grader asked for it: go on as the first
    process of a PID namespace of its own, with a /proc of its own, which shows none of the
    machine's processes (the grader's command line, other gradings) and no socket but its
    own network namespace's. When that process ends, the kernel kills all it started.

    The child itself stays outside, waits for it, and ends as it ended, so that the trusted
    side's process group kill and the server's status work as without. The first process of
    a PID namespace ignores the signals it sends itself: it cannot kill itself, and printing
    past its limit fails with EFBIG instead of SIGXFSZ (grader/trusted/sandbox.py says so).
    """
    _checked(LIBC.unshare(CLONE_NEWPID), "unshare")
    pid = os.fork()
    if pid == 0:
        _checked(LIBC.unshare(CLONE_NEWNS), "unshare")
        _checked(LIBC.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount --make-rprivate /")
        _checked(LIBC.mount(b"proc", b"/proc", b"proc", MS_NOSUID | MS_NODEV | MS_NOEXEC, None),
                 "mount proc")
        return
    _die_with_parent()
    for fd in fds:
        os.close(fd)  # the answer pipe closes when the task's side does
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status) and os.WTERMSIG(status) not in (signal.SIGKILL, signal.SIGSTOP):
        signal.signal(os.WTERMSIG(status), signal.SIG_DFL)
    if os.WIFSIGNALED(status):
        os.kill(os.getpid(), os.WTERMSIG(status))
    os._exit(os.WEXITSTATUS(status) if os.WIFEXITED(status) else 1)


def _run_child(request_fd: int, result_fd: int, output_fd: int, user: tuple | None,
               own_pids: bool = False) -> None:
    """In the forked child: a PID namespace of its own (`own_pids`), become the student
    user, limits, the task, the answer. Never returns."""
    os.setsid()  # a process group of its own, so the trusted side can kill all of it
    if own_pids:
        _own_pids((request_fd, result_fd, output_fd))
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


def serve(sock_fd: int, user: tuple | None = None, own_pids: bool = False) -> None:
    """Answer the trusted side's requests on the Unix socket `sock_fd`, one at a time.

    Each request is a message "go" carrying three file descriptors: the request (JSON:
    {"task", "args", "torch_seed"}), the pipe for the answer (an .npz), and the file for
    the child's output. The reply is "pid N", then "status S" when the child has ended.

    Args:
        user: (uid, gid) that every child becomes before it reads its task (the server
            then runs as root, and runs no student code itself).
        own_pids: each task runs in a PID namespace of its own (root only; `_own_pids`).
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
            try:
                _run_child(*fds, user, own_pids)
            except BaseException:  # no task without its namespace: the call fails
                os._exit(1)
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
              tuple(int(x) for x in sys.argv[2].split(":")) if len(sys.argv) > 2 else None,
              sys.argv[3:4] == ["own-pids"])
