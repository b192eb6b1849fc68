"""The score at the end of every pytest run of the autograder files, as `python -m grader`
counts it: a pytest plugin that tests/conftest.py loads.

It keeps every test report of the session, as grader/trusted/pytest_outcomes.py logs them,
and after pytest's own summary prints the score of each autograder file that ran whole, so
that the student README's test command shows it last whether tests fail or not.
"""

from __future__ import annotations

# The grader is imported only when a report comes: loading this plugin costs nothing, and
# a staff test that pretends to be Windows takes the POSIX pieces away before the grader
# looks for them.
HEADING = "score, as python -m grader counts it:"
_records = []  # every test report of this session


def pytest_collectreport(report):
    if report.failed:
        from grader.trusted.pytest_outcomes import record

        _records.append(record(report, "collect"))


def pytest_runtest_logreport(report):
    from grader.trusted.pytest_outcomes import record

    _records.append(record(report, report.when))


def pytest_unconfigure(config):
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None or not _records:
        return
    from grader.trusted.grades import session_score, table

    results = session_score(_records)
    if results:
        reporter.write_line(HEADING)
        for line in table(results, []).splitlines():
            reporter.write_line(line)
