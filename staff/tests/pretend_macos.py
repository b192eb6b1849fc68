"""Rehearse the local autograder on macOS, as far as Linux can: its refusal of memory limits.

    PYTHONPATH=tests FLAPPY_SANDBOX=spawn python -m pytest -p pretend_macos tests/test_bc.py

macOS refuses `setrlimit(RLIMIT_AS, ...)` and `setrlimit(RLIMIT_DATA, ...)` with
"ValueError: current limit exceeds maximum limit" (CPython issues 78783 and 84698), and has
no fork server (`FLAPPY_SANDBOX=spawn` is its default). grader/trusted/launch.py sets the student
process's limits in the child it forks from this process, before exec, so refusing them
here is what that child meets. Each refusal is appended to the file $PRETEND_MACOS_LOG, if
set, so that a test can check the refusal was met and not merely allowed for.
"""

import os
import resource

REFUSED = {resource.RLIMIT_AS: "RLIMIT_AS", resource.RLIMIT_DATA: "RLIMIT_DATA"}
_setrlimit = resource.setrlimit


def _refuse_memory_limits(which, limits):
    if which in REFUSED:
        if os.environ.get("PRETEND_MACOS_LOG"):
            with open(os.environ["PRETEND_MACOS_LOG"], "a") as log:
                log.write(REFUSED[which] + "\n")
        raise ValueError("current limit exceeds maximum limit")
    return _setrlimit(which, limits)


resource.setrlimit = _refuse_memory_limits
