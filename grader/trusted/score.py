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


def pytest_collection_finish(session):
    """When the run is whole autograder files and nothing else, the score's table says every
    failure (one line each, a blank not filled in yet once): pytest's own failure sections
    and summary lines, which would repeat each message, are left out. A --tb or -r of one's
    own is kept."""
    from grader.trusted.assignment import PROBLEMS
    from grader.trusted.grades import list_tests
    from provided import ROOT

    ran: dict[str, set] = {}
    for item in session.items:
        ran.setdefault(item.nodeid.split("::")[0], set()).add(
            item.nodeid.split("::", 1)[-1].split("[")[0])
    whole = {p.test_file: set(list_tests(ROOT, p.test_file)) for p in PROBLEMS}
    option = session.config.option
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if ran and all(f in whole and tests == whole[f] for f, tests in ran.items()) \
            and option.tbstyle == "auto" and option.reportchars == "fE" and reporter is not None:
        # The reporter read -r at its start: its failures and errors ("fE") go, its warnings stay.
        option.tbstyle = "no"
        reporter.reportchars = reporter.reportchars.replace("f", "").replace("E", "")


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
