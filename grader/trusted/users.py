"""The student user's processes (Linux, as root): found in /proc, and killed all at once;
and what the user may do, tried by a child that becomes the user (`as_user`).
"""

from __future__ import annotations

import os
import signal
import time
from typing import Callable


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


def as_user(uid: int, gid: int, action: Callable[[], object]) -> bool:
    """Run `action()` in a forked child that has become user `uid` (group `gid`, no
    others), and wait for it; whether it returned without raising (for an action that
    execs a program: whether that program exited 0). POSIX, as root.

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
    _, status = os.waitpid(pid, 0)
    return os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0


def kill_user(uid: int, gid: int) -> None:
    """SIGKILL every process of user `uid`, detached ones and fork bombs included.

    A helper becomes the user and signals -1: the kernel then kills every process of that
    user at once, which a loop over /proc cannot do against processes that keep forking.
    It signals at least once, whatever /proc shows, and again while any process lives.
    """
    for attempt in range(50):
        if attempt and not processes_of(uid):
            return
        as_user(uid, gid, lambda: os.kill(-1, signal.SIGKILL))
        time.sleep(0.01)


def readable_by(uid: int, gid: int, path) -> bool:
    """Whether user `uid` (group `gid`, no others) can read the file `path`: a child that
    becomes the user tries. POSIX, as root."""
    return as_user(uid, gid, lambda: os.close(os.open(path, os.O_RDONLY)))
