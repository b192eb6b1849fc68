"""Shared by the tests: the flat top-level modules importable from any working directory,
the student process started early, a seeded torch per test, tiny settings for runs that
only need to work, Ctrl-C, the colours in a picture, and the score at the end of every run
of the autograder files."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

if str(Path(__file__).resolve().parent.parent) not in sys.path:  # the project, from anywhere
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from provided import ROOT  # noqa: E402  (importable now)
from grader.trusted.score import (pytest_collectreport, pytest_runtest_logreport,  # noqa: E402,F401
                                  pytest_unconfigure)  # the score at the end (a plugin)

# Settings small enough that a run takes a second: the numbers mean nothing, the files do.
TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "5", "--episodes-per-round", "2"]


def other_interval() -> int:
    """A re-plan interval other than EXECUTE_STEPS (provided/chunks.py), for the tests of
    --execute-steps: half of it, or one more where that is 0."""
    from provided.chunks import EXECUTE_STEPS

    return EXECUTE_STEPS // 2 or EXECUTE_STEPS + 1


OTHER_INTERVAL = other_interval()


def pytest_configure(config):
    """If an autograder file is to run, start the student process now: its imports (torch,
    a second or more) then overlap this process's, which come with the test files, instead
    of following them. That is why this file imports torch only inside its fixtures."""
    from grader.trusted.assignment import PROBLEMS, WHOLE_RUN_MARK, WHOLE_RUN_SHARE
    from grader.trusted.session import student_process

    config.addinivalue_line("markers", f"{WHOLE_RUN_MARK}: runs a problem's blanks through "
                            f"main.py's own code; these tests carry {WHOLE_RUN_SHARE} of its "
                            f"points (grader/trusted/assignment.py)")
    files = [ROOT / p.test_file for p in PROBLEMS]
    for arg in config.args:
        path = Path(config.invocation_params.dir, arg.split("::")[0]).resolve()
        if any(f == path or f.is_relative_to(path) for f in files):
            student_process()
            return


@pytest.fixture(autouse=True)
def _seeded():
    """Every test starts from the same torch state and one thread, so results repeat."""
    import torch

    torch.manual_seed(0)
    torch.set_num_threads(1)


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
