"""The outcomes log that decides a grade (grader/trusted/pytest_outcomes.py): made the grader's
alone whatever the umask, and refused when anyone else could have written it."""

import json
import os
import subprocess
import sys

import pytest

from grader.trusted import pytest_outcomes
from grader.trusted.pytest_outcomes import UntrustedLog, create, read

posix_only = pytest.mark.skipif(os.name != "posix", reason="POSIX owners and modes")


def record(nodeid, when="call", outcome="passed"):
    return json.dumps({"nodeid": nodeid, "when": when, "outcome": outcome, "text": ""}) + "\n"


@posix_only
def test_the_log_is_made_the_graders_alone_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        log = create(tmp_path / "outcomes.jsonl")
    finally:
        os.umask(old)
    assert oct(log.stat().st_mode & 0o777) == "0o600"
    with pytest.raises(FileExistsError):  # never one that someone made before
        create(log)


def test_a_log_cut_short_by_a_kill_keeps_its_finished_records(tmp_path):
    log = create(tmp_path / "outcomes.jsonl")
    with open(log, "a") as f:
        f.write(record("t::a") + record("t::b", "setup") + '{"nodeid": "t::b", "wh')
    assert [r["nodeid"] for r in read(log)] == ["t::a", "t::b"]
    assert read(tmp_path / "none.jsonl") == []


def give_away(log):
    if os.geteuid() != 0:
        pytest.skip("needs root, to give a file away")
    os.chown(log, 65534, -1)


@posix_only
@pytest.mark.parametrize("change, why", [
    (lambda log: log.chmod(0o666), "could be written by others"),
    (lambda log: log.chmod(0o620), "could be written by others"),
    (give_away, "belongs to another user"),
    (lambda log: os.link(log, log.with_name("link")), "not a plain file"),
])
def test_a_log_that_others_could_write_is_refused(tmp_path, change, why):
    log = create(tmp_path / "outcomes.jsonl")
    log.write_text(record("t::a"))
    change(log)
    with pytest.raises(UntrustedLog, match=why):
        read(log)


@pytest.mark.parametrize("forged", [
    # fake records, then an unfinished line that swallows the grader's next record
    record("t::a") + '{"unfinished',
    # a report of a test given twice
    record("t::a"),
])
def test_a_log_with_lines_the_grader_did_not_write_is_refused(tmp_path, forged):
    log = create(tmp_path / "outcomes.jsonl")
    with open(log, "a") as f:
        f.write(record("t::a", "setup") + forged)
        f.write(record("t::a", "call", "failed"))  # the grader's own, after the forger's
    with pytest.raises(UntrustedLog, match="line [23] of its outcomes log"):
        read(log)


@posix_only
def test_the_plugin_writes_through_no_link_it_did_not_make(tmp_path):
    target = tmp_path / "elsewhere.txt"
    target.write_text("")
    (tmp_path / "outcomes.jsonl").symlink_to(target)
    (tmp_path / "test_x.py").write_text("def test_x():\n    pass\n")
    out = subprocess.run(pytest_outcomes.command(tmp_path / "outcomes.jsonl", "-q", str(tmp_path / "test_x.py")),
              cwd=tmp_path, capture_output=True, text=True,
              env={**os.environ, **pytest_outcomes.ENVIRONMENT,
                   "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.returncode != 0 and target.read_text() == "", out.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is Linux's")
@pytest.mark.parametrize("body, status", [("pass", 0), ("assert False, 'no'", 1)])
def test_a_graded_run_ends_with_pytest_s_status_and_its_student_process_stopped(tmp_path, body,
                                                                                status):
    # The plugin ends a graded run at once (os._exit): the log, the status and the stop of
    # the student process must not depend on the teardown it skips.
    pids = tmp_path / "server_pid"
    (tmp_path / "test_x.py").write_text(
        "from grader.trusted import session\n\n\ndef test_x():\n"
        f"    open({str(pids)!r}, 'w').write(str(session.student_process().server.process.pid))\n"
        f"    {body}\n")
    log = create(tmp_path / "outcomes.jsonl")
    out = subprocess.run(pytest_outcomes.command(log, "-q", str(tmp_path / "test_x.py")),
                         cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={**os.environ, **pytest_outcomes.ENVIRONMENT,
                              "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.returncode == status, out.stdout
    assert [(r["when"], r["outcome"]) for r in read(log) if r["when"] == "call"] == [
        ("call", "passed" if status == 0 else "failed")]
    assert "1 passed" in out.stdout if status == 0 else "1 failed" in out.stdout, out.stdout
    pid = int(pids.read_text())
    with pytest.raises(ProcessLookupError):  # stopped and reaped, not left running
        os.kill(pid, 0)


def test_a_failure_is_a_verdict_and_any_other_exception_a_crash(tmp_path):
    # mutation_check fails a mutant for which a test crashed: an exception of the grader's
    # own code, not a check's verdict (pytest.fail, an assert).
    (tmp_path / "test_x.py").write_text(
        "import pytest\n\n\ndef test_verdict():\n    pytest.fail('no', pytrace=False)\n\n\n"
        "def test_assert():\n    assert 1 == 2\n\n\ndef test_crash():\n    {}['key']\n\n\n"
        "def test_passes():\n    pass\n")
    log = create(tmp_path / "outcomes.jsonl")
    subprocess.run(pytest_outcomes.command(log, "-q", str(tmp_path / "test_x.py")),
                   cwd=tmp_path, capture_output=True, text=True, timeout=120,
                   env={**os.environ, **pytest_outcomes.ENVIRONMENT,
                        "PYTHONPATH": os.pathsep.join(sys.path)})
    calls = {r["nodeid"].split("::")[-1]: r["crashed"] for r in read(log) if r["when"] == "call"}
    assert calls == {"test_verdict": False, "test_assert": False, "test_crash": True,
                     "test_passes": False}
