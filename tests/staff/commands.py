"""What the staff tests share: `python ...` in a process of its own, and the handout."""

import os
import subprocess
import sys
from pathlib import Path

from provided import ROOT


def run(*args, cwd=ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """`python *args` in `cwd` (default: the project root), with `env` added to this
    process's environment."""
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=timeout)


def built_handout(out: Path) -> Path:
    """The handout of this project, written to `out` by the staff command, as staff run it."""
    made = run("-m", "tools.make_handout", str(out))
    assert made.returncode == 0, made.stderr
    return out
