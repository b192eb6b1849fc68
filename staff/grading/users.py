"""The student user's processes (Linux, as root): found in /proc, and killed by root one
by one; and what the user may do, tried by a child that becomes the user (`as_user`).
"""

from __future__ import annotations

import os
import signal
import time
from typing import Callable

KILL_TIMEOUT_S = 10.0    # to kill every process of the user; a fork bomb takes milliseconds
HELPER_TIMEOUT_S = 10.0  # for a child that became the user (`as_user`) to finish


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


def as_user(uid: int, gid: int, action: Callable[[], object],
            timeout: float = HELPER_TIMEOUT_S) -> bool:
    """Run `action()` in a forked child that has become user `uid` (group `gid`, no
    others), and wait for it, `timeout` seconds at most; whether it returned without
    raising (for an action that execs a program: whether that program exited 0). POSIX,
    as root.

    The child is the user's from its first step, so a process of that user can stop it
    (SIGSTOP): call this only once `kill_user` has left none, and even so the wait ends,
    with the child killed by root, when `timeout` runs out (False).

    The child leaves by os._exit, so nothing of the grader's (buffers, atexit handlers,
    pytest) runs twice. `action` should make system calls only, and load nothing (no
    dlopen): after fork only the calling thread exists, and a lock another thread held
    stays held.
    """
    pid = os.fork()
    if pid == 0:
        try:
            os.setgroups([])
            os.setgid(gid)
            os.setuid(uid)
            action()
            os._exit(0)
        except BaseException:
            os._exit(1)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)  # root's signal: a stopped child dies too
            os.waitpid(pid, 0)
            return False
        time.sleep(0.005)


def kill_user(uid: int, timeout: float = KILL_TIMEOUT_S) -> list[str]:
    """SIGKILL every process of user `uid`, detached, stopped ones and fork bombs included,
    within `timeout` seconds; notes on any still alive then, for the results.

    Root signals each process by its id, from /proc: no helper that becomes the user,
    which a process of the user could stop (SIGSTOP) and so hang the grader. A process
    that forks on between a scan and its kill is found by the next scan; RLIMIT_NPROC
    (grader/protocol.py) caps how many there are, and in its private PID namespace the
    kernel kills them all with its first process. A pid is opened (pidfd) and checked
    again before the signal, so a pid reused by another user's process is never signalled.
    """
    deadline = time.monotonic() + timeout
    while pids := processes_of(uid):
        if time.monotonic() > deadline:
            return [f"{len(pids)} processes of the student's were still alive "
                    f"{timeout:g} s after the grader began to kill them"]
        for pid in pids:
            _kill_if_theirs(pid, uid)
        time.sleep(0.001)
    return []


def _kill_if_theirs(pid: int, uid: int) -> None:
    """SIGKILL process `pid` if user `uid` is still its real user."""
    try:
        handle = os.pidfd_open(pid) if hasattr(os, "pidfd_open") else None
    except OSError:  # gone already
        return
    try:
        if _real_user(pid) != uid:
            return
        if handle is not None:
            signal.pidfd_send_signal(handle, signal.SIGKILL)
        else:
            os.kill(pid, signal.SIGKILL)
    except (OSError, ValueError):  # gone in between
        pass
    finally:
        if handle is not None:
            os.close(handle)


def _real_user(pid: int) -> int | None:
    try:
        return int(_status(f"/proc/{pid}/status")["Uid"].split()[0])
    except (OSError, KeyError, ValueError, IndexError):
        return None


def readable_by(uid: int, gid: int, path) -> bool:
    """Whether user `uid` (group `gid`, no others) can read the file `path`: a child that
    becomes the user tries. POSIX, as root."""
    return as_user(uid, gid, lambda: os.close(os.open(path, os.O_RDONLY)))
