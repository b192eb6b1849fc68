"""The limits of a student process (grader/protocol.py). Each check runs in a
child process: lowering a limit here would lower it for the rest of the tests."""

import subprocess
import sys

import pytest

from grader import protocol
from grader.trusted.assignment import ROOT

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX resource limits")


def child(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_dedicated_user_alone_gets_a_process_limit():
    assert dict(protocol.start_limits(dedicated_user=False)) == {
        "RLIMIT_DATA": protocol.MEMORY_LIMIT_BYTES, "RLIMIT_CORE": 0}
    assert dict(protocol.start_limits(dedicated_user=True))["RLIMIT_NPROC"] == protocol.PROCESS_LIMIT


def test_apply_sets_each_limit_and_skips_the_ones_the_platform_refuses():
    printed = child(
        "import resource\n"
        "from grader import protocol\n"
        "real = resource.setrlimit\n"
        "def refuse(which, limits):\n"
        "    if which == resource.RLIMIT_DATA:\n"
        "        raise ValueError('current limit exceeds maximum limit')\n"
        "    real(which, limits)\n"
        "resource.setrlimit = refuse\n"
        "print(protocol.apply([('RLIMIT_DATA', 1 << 30), ('RLIMIT_CORE', 0), ('RLIMIT_NOPE', 1)]))\n"
        "print(resource.getrlimit(resource.RLIMIT_CORE))\n")
    assert printed.splitlines() == ["['RLIMIT_DATA', 'RLIMIT_NOPE']", "(0, 0)"]


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="macOS refuses the memory limit, so nothing stops a hog there")
def test_the_memory_limit_counts_private_memory_not_mapped_libraries():
    # The CUDA build of torch maps 3.2 GB of libraries but writes to 0.78 GB of them: under
    # this limit torch imports, and a hog stops.
    printed = child(
        "from grader import protocol\n"
        "protocol.apply(protocol.start_limits(False))\n"
        "import torch\n"
        "try:\n"
        "    hog = [bytearray(1 << 26) for _ in range(200)]\n"
        "    print('not stopped')\n"
        "except MemoryError:\n"
        "    print('stopped')\n")
    assert printed == "stopped"
