"""Shared by the staff's tests: the project and this folder importable from any working
directory (support.py's helpers among them), the autograder's seeded torch per test, and
the `lesson` mark."""

import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for folder in (ROOT, HERE):  # the project, and this folder's helpers (commands, attacks, ...)
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))


def _autograder_conftest():
    """tests/conftest.py, loaded by its path: both files are "conftest" to pytest, so neither
    can import the other by name."""
    spec = importlib.util.spec_from_file_location("autograder_conftest",
                                                  ROOT / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_autograder = _autograder_conftest()
_seeded = _autograder._seeded  # every test starts from the same torch state, on one thread


def pytest_configure(config):
    config.addinivalue_line("markers", "lesson: the homework's lesson itself, from real runs "
                            "(python -m pytest -m lesson; staff/tests/test_lesson.py)")
    config.addinivalue_line("markers", "as_root: the grader's attacks as root, minutes of "
                            "gradings (python -m pytest -m as_root)")
