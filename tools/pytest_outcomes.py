"""pytest plugin for `tools.grade`: log every test outcome as it happens.

    python -m pytest -p tools.pytest_outcomes --outcomes-log LOG tests/test_bc.py

`command` and `ENVIRONMENT` give the way the grader runs an autograder file with it, and
`read` the records it logged.

Appends one JSON object per line to LOG, {"nodeid", "when", "outcome", "text"}: one per
setup/call/teardown report of a test, and one with "when": "collect" for a file that
fails to collect (a syntax error, a missing function). "text" is what a failure says: the
test's own message, or a collection error's traceback. Each line is flushed at once, so
a run killed for taking too long still leaves the outcomes of the tests that finished.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

TEXT_CHARS = 20_000  # per report: what tools.grade cuts to a few KiB anyway
_log = None  # the open LOG of this pytest process, if --outcomes-log was given

# Graded runs load no pytest plugin that happens to be installed, only those named in
# `command`: the grade must not depend on the machine (pytest-randomly would reorder the
# tests), and a plugin's import costs every run (hypothesis's alone takes a second here).
ENVIRONMENT = {"PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1"}


def command(log: Path, *args: str) -> list[str]:
    """How the grader runs pytest with `args` (an autograder file, options), logging to `log`;
    to be run with ENVIRONMENT added to the environment."""
    return [sys.executable, "-m", "pytest", "-p", "pytest_timeout", "-p", "no:cacheprovider",
            "-p", "tools.pytest_outcomes", "--outcomes-log", str(log), *args]


def read(log: Path) -> list[dict]:
    """The outcome records in `log`, in the order the tests ran; a line cut short by a kill
    is skipped, and so is anything that is not a record."""
    records = []
    lines = log.read_text(encoding="utf-8", errors="replace").splitlines() if log.exists() else []
    for line in lines:
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and {"nodeid", "when", "outcome", "text"} <= set(record):
            records.append(record)
    return records


def pytest_addoption(parser):
    parser.addoption("--outcomes-log", metavar="LOG", default=None,
                     help="append one JSON line per test report to LOG (tools.grade)")


def pytest_configure(config):
    global _log
    path = config.getoption("outcomes_log")
    if path:
        _log = open(path, "a", buffering=1, encoding="utf-8")  # line-buffered: flushed per report


def pytest_unconfigure(config):
    global _log
    if _log is not None:
        _log.close()
        _log = None


def _message(report) -> str:
    """What a failed report says: the test's own message (the one line of an assert, or of
    pytest.fail), not pytest's traceback around it; a collection error's whole text."""
    crash = getattr(report.longrepr, "reprcrash", None)
    if crash is None or report.when == "collect":
        return report.longreprtext
    return re.sub(r"^(AssertionError|Failed): ?", "", crash.message).strip()


def record(report, when: str) -> dict:
    """A report as one outcome record: {"nodeid", "when", "outcome", "text"}."""
    text = "" if report.outcome == "passed" else _message(report)[:TEXT_CHARS]
    return {"nodeid": report.nodeid, "when": when, "outcome": report.outcome, "text": text}


def _write(report, when: str) -> None:
    if _log is not None:
        _log.write(json.dumps(record(report, when)) + "\n")


def pytest_collectreport(report):
    if report.failed:
        _write(report, "collect")


def pytest_runtest_logreport(report):
    _write(report, report.when)
