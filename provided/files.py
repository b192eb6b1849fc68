"""Atomic file writes that a Ctrl-C cannot tear.

Every results file, checkpoint and data file is written through `write_atomically`: to a
temp file beside the destination, then renamed over it, so a reader sees the old file or
the new one, never half of one.

Renaming is not enough on its own. Python raises KeyboardInterrupt at whatever bytecode
runs when Ctrl-C arrives, and `torch.save` does not survive one raised inside it: its zip
writer's cleanup then fails with "RuntimeError: [enforce fail at inline_container.cc]",
which replaces the KeyboardInterrupt, so the run died with a traceback and exit status 1
instead of the clean "interrupted" exit 130 (measured: 1 run in 15 of an interrupted DAgger
run under a CPU hog). So Ctrl-C is held back while a file is written and raised right after.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from pathlib import Path


@contextlib.contextmanager
def ctrl_c_deferred():
    """Hold back SIGINT inside the block; if one arrived, deliver it when the block ends.

    Only the main thread can set signal handlers, and a pool worker ignores SIGINT (its
    parent handles Ctrl-C), so in those cases this does nothing.
    """
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    received = []
    signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            previous(signal.SIGINT, None)  # the default handler raises KeyboardInterrupt


def write_atomically(path, write, binary: bool = False, mode: int = 0o644) -> None:
    """Call write(file object) on a temp file beside `path`, then rename it to `path`.

    Args:
        path: destination file; its folder is created if needed.
        write: called once with the open temp file.
        binary: open the temp file in binary mode.
        mode: the file's permissions, whatever the umask (0o644: an ordinary file; the
            grader's results are 0o600, their owner's alone).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with ctrl_c_deferred():
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb" if binary else "w") as f:
                write(f)
            os.chmod(tmp, mode)  # mkstemp makes it 0600; most of these are ordinary files
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
