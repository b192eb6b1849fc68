"""Rehearse the local autograder on Windows, as far as Linux can: without POSIX's pieces.

    python staff/tests/pretend_windows.py -m grader bc        # the grader itself
    PYTHONPATH=tests python -m pytest -p pretend_windows ...  # as a pytest plugin

Windows has no `resource`, `pwd` or `fcntl`, no `os.fork`, `os.setsid` or `os.killpg`, no
process groups, no `signal.SIGKILL` or `SIGALRM`, and cannot pass file descriptors over a
socket. `pretend()` takes those away from the project's own code: an import of one of the
modules from a project module fails as on Windows, and the functions and signals are gone
(`subprocess.Popen.kill` still works, as Windows' TerminateProcess does). The standard
library's own POSIX internals are left alone, or nothing would run at all; `os.name` stays
"posix", so paths chosen by `os.name` alone are not rehearsed.

Run as a script, it pretends and then runs `-m MODULE ARGS...` like the interpreter would,
so that FLAPPY_STUDENT_PYTHON can name a wrapper that calls it: then the student process
pretends too.
"""

import builtins
import os
import runpy
import signal
import socket
import subprocess
import sys

POSIX_MODULES = ("resource", "pwd", "fcntl", "grp", "termios")
POSIX_FUNCTIONS = (os, ("fork", "forkpty", "setsid", "killpg", "setuid", "setgid", "setgroups",
                        "geteuid")), (signal, ("SIGKILL", "SIGALRM")), (socket, ("send_fds",
                                                                                 "recv_fds"))
PROJECT = ("bc", "dagger", "env", "expert", "flow", "main", "provided", "grader", "staff")
_import = builtins.__import__


def _windows_import(name, globals=None, locals=None, fromlist=(), level=0):
    importer = ((globals or {}).get("__name__") or "").split(".")[0]
    if name.split(".")[0] in POSIX_MODULES and importer in PROJECT:
        raise ModuleNotFoundError(f"No module named {name!r} (pretend_windows: {importer} "
                                  f"imported it on a path that Windows takes)", name=name)
    return _import(name, globals, locals, fromlist, level)


def _terminate(self):
    """Popen.kill as on Windows, which needs no SIGKILL."""
    if self.returncode is None:
        os.kill(self.pid, 9)


def pretend() -> None:
    builtins.__import__ = _windows_import
    for module, names in POSIX_FUNCTIONS:
        for name in names:
            if hasattr(module, name):
                delattr(module, name)
    subprocess.Popen.kill = _terminate


pretend()  # on import: as a pytest plugin, before the test files import the project

if __name__ == "__main__":
    args = sys.argv[1:]
    while args[0] != "-m":  # interpreter flags (-B -E -s) have nothing to rehearse
        args.pop(0)
    module, sys.argv = args[1], [args[1], *args[2:]]
    sys.path.insert(0, os.getcwd())
    runpy.run_module(module, run_name="__main__", alter_sys=True)
