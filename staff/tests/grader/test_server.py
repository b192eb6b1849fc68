"""The student process's two forms (grader/sandboxed/server.py): both say READY before any
student code runs, and the one-task form writes it ahead of its answer."""

import io
import json
import socket
import subprocess
import sys

import numpy as np
import pytest

from grader.protocol import READY
from grader.trusted.assignment import ROOT


def test_a_one_task_interpreter_writes_ready_then_its_answer(tmp_path):
    request = tmp_path / "request.json"
    request.write_text(json.dumps({"task": "preflight", "args": {"module": "bc"}}))
    out = subprocess.run([sys.executable, "-m", "grader.sandboxed.server", "--once",
                          str(request), str(tmp_path / "answer")], cwd=ROOT, capture_output=True)
    assert out.returncode == 0, out.stderr
    data = (tmp_path / "answer").read_bytes()
    assert data.startswith(READY)
    with np.load(io.BytesIO(data[len(READY):]), allow_pickle=False) as npz:
        assert bool(npz["ok"])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is Linux's")
def test_the_fork_server_says_ready_on_its_socket():
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    server = subprocess.Popen([sys.executable, "-m", "grader.sandboxed.server",
                               str(theirs.fileno())], cwd=ROOT, pass_fds=[theirs.fileno()],
                              stderr=subprocess.PIPE)
    theirs.close()
    try:
        ours.settimeout(60)
        assert ours.makefile("rb").readline() == READY
    finally:
        ours.close()
        server.kill()
        server.wait()
