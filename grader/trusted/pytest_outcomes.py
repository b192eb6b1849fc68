"""pytest plugin for `python -m grader`: log every test outcome as it happens.

    python -m pytest -p grader.trusted.pytest_outcomes --outcomes-log LOG tests/test_bc.py

`command` and `ENVIRONMENT` give the way the grader runs an autograder file with it, and
`read` the records it logged.

Appends one JSON object per line to LOG, {"nodeid", "when", "outcome", "text", "crashed"}:
one per setup/call/teardown report of a test, and one with "when": "collect" for a file
that fails to collect (a syntax error, a missing function). "text" is what a failure says:
the test's own message, or a collection error's traceback. "crashed" tells a verdict from
a bug of the grader's: a failure is a verdict when the test raised it deliberately
(pytest.fail, which every check of grader/trusted/checks.py raises, or an assert), and a
crash when anything else escaped the test (an AttributeError of the trusted side, a file
that cannot be collected). The student's code cannot crash a test: it runs in the student
process, whose errors come back as words that the checks turn into verdicts. Each line is
flushed at once, so a run killed for taking too long still leaves the outcomes of the
tests that finished.

The log decides the grade, so only the grader may write it: it is made 0600 (whatever the
umask), and `read` refuses a log that is not the reader's, that others may write, or
that holds a line the plugin did not write (UntrustedLog).
"""

from __future__ import annotations

import json
import os
import re
import stat
import sys
from pathlib import Path

import pytest

from grader.trusted.quoting import cut

_log = None  # the open LOG of this pytest process, if --outcomes-log was given
LOG_MODE = 0o600

# Graded runs load no pytest plugin that happens to be installed, only those named in
# `command`: the grade must not depend on the machine (pytest-randomly would reorder the
# tests), and a plugin's import costs every run (hypothesis's alone takes a second here).
ENVIRONMENT = {"PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1"}


def command(log: Path, *args: str) -> list[str]:
    """How the grader runs pytest with `args` (an autograder file, options), logging to `log`;
    to be run with ENVIRONMENT added to the environment."""
    return [sys.executable, "-m", "pytest", "-p", "pytest_timeout", "-p", "no:cacheprovider",
            "-p", "grader.trusted.pytest_outcomes", "--outcomes-log", str(log), *args]


class UntrustedLog(Exception):
    """The outcomes log may have been written by someone other than the grader; the
    message says why, in words."""


def create(log: Path) -> Path:
    """Make the empty log, the caller's alone (LOG_MODE, whatever the umask); `log`."""
    os.close(_open(log, os.O_CREAT | os.O_EXCL))
    return log


def _open(log, flags: int) -> int:
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0) | flags, LOG_MODE)
    if hasattr(os, "fchmod"):
        os.fchmod(fd, LOG_MODE)
    return fd


def read(log: Path) -> list[dict]:
    """The outcome records in `log`, in the order the tests ran (none if there is no log);
    a last line cut short by a kill is skipped.

    Raises:
        UntrustedLog: the log is not the reader's own regular file, others may write it,
            or a line other than the last is not a record, or a report comes twice: it was
            changed by someone else (a student process, say) and says nothing reliable.
    """
    try:
        fd = os.open(log, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return []
    except OSError as err:
        raise UntrustedLog(f"its outcomes log cannot be opened ({err.strerror})")
    with open(fd, encoding="utf-8", errors="replace") as f:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
            raise UntrustedLog("its outcomes log is not a plain file of the grader's")
        if hasattr(os, "geteuid"):  # POSIX: Windows has neither owners nor these modes
            if info.st_uid != os.geteuid():
                raise UntrustedLog("its outcomes log belongs to another user")
            if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
                raise UntrustedLog("its outcomes log could be written by others")
        *complete, last = f.read().split("\n")  # `last`: "" or a line cut short by a kill
    records, seen = [], set()
    for number, line in enumerate([*complete, last], 1):
        record = _record(line)
        if record is None:
            if number <= len(complete):
                raise UntrustedLog(f"line {number} of its outcomes log is not the grader's")
            continue
        key = (record["nodeid"], record["when"])
        if key in seen and record["when"] != "collect":
            raise UntrustedLog(f"line {number} of its outcomes log repeats a report")
        seen.add(key)
        records.append(record)
    return records


def _record(line: str) -> dict | None:
    """The record a line holds, or None if it holds none."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError:
        return None
    keys = {"nodeid", "when", "outcome", "text"}
    return record if isinstance(record, dict) and keys <= set(record) else None


def pytest_addoption(parser):
    parser.addoption("--outcomes-log", metavar="LOG", default=None,
                     help="append one JSON line per test report to LOG (python -m grader)")


def pytest_configure(config):
    global _log
    path = config.getoption("outcomes_log")
    if path:  # line-buffered: flushed per report
        _log = open(_open(path, os.O_CREAT), "a", buffering=1, encoding="utf-8")


def pytest_sessionfinish(session, exitstatus):
    session.config._outcomes_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Close the log; in a graded run (--outcomes-log), then end the process at once.

    Everything the grade needs is in the log by now (this hook runs after every other
    plugin's), and the student process is stopped here as atexit would stop it. What is
    left is the interpreter's own teardown with torch loaded: it took 0.95 s of a 4.0 s
    P1 grading here, for nothing. The exit status is pytest's own.
    """
    global _log
    if _log is None:
        return
    _log.close()
    _log = None
    from grader.trusted import session

    session.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(getattr(config, "_outcomes_status", 0))


VERDICTS = (pytest.fail.Exception, pytest.skip.Exception, AssertionError)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """Mark the report of a phase that raised anything but a verdict (VERDICTS) `crashed`."""
    report = yield
    report.crashed = call.excinfo is not None and not call.excinfo.errisinstance(VERDICTS)
    return report


def _message(report) -> str:
    """What a failed report says: the test's own message (the one line of an assert, or of
    pytest.fail), not pytest's traceback around it; a collection error's whole text."""
    crash = getattr(report.longrepr, "reprcrash", None)
    if crash is None or report.when == "collect":
        return report.longreprtext
    return re.sub(r"^(AssertionError|Failed): ?", "", crash.message).strip()


def record(report, when: str) -> dict:
    """A report as one outcome record: {"nodeid", "when", "outcome", "text", "crashed"}."""
    text = "" if report.outcome == "passed" else cut(_message(report), "record")
    crashed = report.failed and (when == "collect" or getattr(report, "crashed", False))
    return {"nodeid": report.nodeid, "when": when, "outcome": report.outcome, "text": text,
            "crashed": bool(crashed)}


def _write(report, when: str) -> None:
    if _log is not None:
        _log.write(json.dumps(record(report, when)) + "\n")


def pytest_collectreport(report):
    if report.failed:
        _write(report, "collect")


def pytest_runtest_logreport(report):
    _write(report, report.when)
