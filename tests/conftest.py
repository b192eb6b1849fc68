"""Shared by the autograder files: the flat top-level modules importable from any working
directory, the student process started early, a seeded torch per test, and the score at the
end of every run."""

import sys
from pathlib import Path

import pytest

if str(Path(__file__).resolve().parent.parent) not in sys.path:  # the project, from anywhere
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from provided import ROOT  # noqa: E402  (importable now)
from grader.trusted.score import (pytest_collection_finish, pytest_collectreport,  # noqa: E402,F401
                                  pytest_runtest_logreport, pytest_unconfigure)  # the score (a plugin)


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
