"""What the staff's tests share beyond fixtures: tiny settings for runs that only need to
work, main.py in a process of its own, Ctrl-C, and the colours in a picture."""

import signal
import subprocess
import sys
import time
from pathlib import Path

from provided import ROOT

# Settings small enough that a run takes a second: the numbers mean nothing, the files do.
TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "5", "--episodes-per-round", "2"]


def run_cli(*args, cwd=ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """`python main.py *args` in a process of its own, the main.py of the project `cwd`
    (default: this one), with the environment `env` (default: this one's)."""
    return subprocess.run([sys.executable, str(Path(cwd) / "main.py"), *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


def interrupt_once_written(args: list, path: Path) -> tuple[int, str]:
    """Run main.py with `args`, press Ctrl-C once `path` exists; (exit status, stderr)."""
    # A child of a shell's background job would inherit an ignored SIGINT: restore it.
    proc = subprocess.Popen([sys.executable, str(ROOT / "main.py"), *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while not path.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def has_colour(image, colour, tolerance=12) -> bool:
    """Whether a picture has pixels of this matplotlib colour (bars, lines and marks are solid).

    Args:
        image: a PNG's path, or uint8 (H, W, 3) pixels (a GIF frame).
    """
    import imageio.v3 as iio  # here: every test loads this file, few look at pictures
    import matplotlib.colors
    import numpy as np

    pixels = (iio.imread(image) if isinstance(image, (str, Path)) else image)[..., :3].astype(int)
    want = np.array(matplotlib.colors.to_rgb(colour)) * 255
    return bool((np.abs(pixels - want).max(axis=-1) <= tolerance).any())
