"""pytest plugin for `tools.grade`: log every test outcome as it happens.

    python -m pytest -p tools.pytest_outcomes --outcomes-log LOG tests/test_bc.py

Appends one JSON object per line to LOG, {"nodeid", "when", "outcome", "text"}: one per
setup/call/teardown report of a test, and one with "when": "collect" for a file that
fails to collect (a syntax error, a missing function). "text" is what a failure says: the
test's own message, or a collection error's traceback. Each line is flushed at once, so
a run killed for taking too long still leaves the outcomes of the tests that finished.
"""

from __future__ import annotations

import json
import re

TEXT_CHARS = 20_000  # per report: what tools.grade cuts to a few KiB anyway
_log = None  # the open LOG of this pytest process, if --outcomes-log was given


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
