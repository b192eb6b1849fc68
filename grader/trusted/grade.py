"""Grade the problems with their autograder files, locally or for Gradescope.

    python -m grader                              # grade this tree, print a table
    python -m grader bc flow                      # only Problems 1 and 2
    python -m grader --gradescope results.json    # also write Gradescope's results file
    python -m grader --submission DIR --gradescope results.json   # run_autograder

Each problem's autograder file runs in a pytest process of its own, with a per-test time
limit (pytest-timeout) and a limit on the whole process, so a file that does not import or
a blank that never returns costs that problem's tests and no others. A problem's points
(grader.trusted.assignment) are split across its tests (grader/trusted/grades.py's
`shares`); a test scores its share when it passes and 0 otherwise. Tests of provided code
live outside the autograder files (tests/provided/test_networks.py), so a blank handout
scores 0.

The pytest process is the trusted side: it never imports a student file. The student's
code runs in a student process (grader/trusted/sandbox.py) that returns plain data, and the tests
decide from what they can check themselves. With --submission, each problem's student
process runs in a fresh *student tree*: the handout (every blank unfilled, no tests, no
tools) plus that one submitted file, so it holds no solution of any problem, and a broken
bc.py costs Problem 1 alone. The trusted side grades against this tree, which is never
modified. With --student-user (root only, as on Gradescope) the student process runs as
that unprivileged user, and every process of that user is killed after each problem,
before any result is written. Without --submission the tree is graded as it is: in a
student's own copy, dagger.py then runs with their bc.py.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

from grader import protocol
from grader.trusted import pytest_outcomes
from grader.trusted.assignment import (PROBLEM_TIMEOUT_S, PROBLEMS, ROOT, TEST_TIMEOUT_S, Problem,
                                       select_problems)
from grader.trusted.cleanup import Budget, clean_up, remove_tree
from grader.trusted.places import (namespaces_allowed, stale_folders, work_base, work_folder,
                                   writable_places)
from grader.trusted.grades import (GradedTest, Unwritable, grade_tests, results_writer, shares,
                                   table)
from grader.trusted.quoting import quoted
from grader.trusted.launch import POSIX, pwd, student_python
from grader.trusted.submission import find_submitted, student_tree
from grader.trusted.users import as_user, kill_user, readable_by

# The checking side's memory (RLIMIT_DATA) for one problem's pytest process: it imports
# torch too, and decodes only bounded answers (protocol.ANSWER_*).
CHECKING_MEMORY_BYTES = 6 << 30


def grade_problem(problem: Problem, tree: Path, test_timeout: float = TEST_TIMEOUT_S,
                problem_timeout: float = PROBLEM_TIMEOUT_S, student_tree: Path | None = None,
                student_user: str | None = None) -> tuple[list[GradedTest], list[str]]:
    """Run one problem's autograder file in `tree`, clean up after its student code, and
    grade each of its tests.

    Args:
        student_tree: where the student code runs (default: `tree`).
        student_user: run the student code as this user (root only).

    Returns:
        (one GradedTest per test, notes on the clean-up for the results).
    """
    work = work_folder("flappy-grade-", student_user is not None)
    work.chmod(0o711)  # the student user passes through to its home inside, lists nothing
    refused = None
    try:
        log = pytest_outcomes.create(work / "outcomes.jsonl")
        pytest_output, stopped = _run_pytest(problem, tree, log, test_timeout, problem_timeout,
                                             student_tree or tree, student_user, work)
        notes = []
        try:  # before the clean-up, which deletes `work`; no student process can write it
            records = pytest_outcomes.read(log)
        except pytest_outcomes.UntrustedLog as err:
            records, refused = [], f"{problem.name} scores 0: {err}"
            notes.append(refused)
        notes += _clean_up_after(student_user, work)  # the student's home, in `work`, too
    finally:
        notes_of_removal = remove_tree(work)  # what is left of it (locally: all of it)
    notes += [n for n in notes_of_removal if n not in notes]
    return grade_tests(problem, shares(problem, tree), records, pytest_output, stopped,
                       test_timeout, problem_timeout, refused), notes


def _run_pytest(problem: Problem, tree: Path, log: Path, test_timeout: float,
                problem_timeout: float, student_tree: Path, student_user: str | None,
                work: Path):
    """The problem's autograder file in a pytest process of its own, stopped after
    `problem_timeout`, with its folders in `work`; (what pytest printed, whether it had to
    be stopped)."""
    # signal: a timed-out test fails and the rest go on. Windows has no SIGALRM; there
    # pytest-timeout's thread method ends the run, and the log keeps what finished.
    method = "signal" if hasattr(signal, "SIGALRM") else "thread"
    command = pytest_outcomes.command(log, "--tb=short", f"--timeout={test_timeout:g}",
                                      f"--timeout-method={method}", problem.test_file)
    environment = {**os.environ, **pytest_outcomes.ENVIRONMENT,
                   "FLAPPY_STUDENT_TREE": str(student_tree),
                   "FLAPPY_WORK_DIR": str(work),
                   "FLAPPY_STUDENT_PYTHON": student_python()}
    environment.pop("FLAPPY_STUDENT_USER", None)
    if student_user:
        environment["FLAPPY_STUDENT_USER"] = student_user
    # On POSIX a session of its own, so a hung run is killed with all it started, and a
    # memory limit: whatever the answers, the checking side cannot take the machine.
    proc = subprocess.Popen(command, cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, errors="replace", env=environment,
                            start_new_session=POSIX, preexec_fn=_limit_memory if POSIX else None)
    try:
        return proc.communicate(timeout=problem_timeout)[0], False
    except subprocess.TimeoutExpired:
        if POSIX:
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
        return proc.communicate()[0], True


def _limit_memory() -> None:  # in the pytest process, before it runs Python
    protocol.apply([("RLIMIT_DATA", CHECKING_MEMORY_BYTES)])


def _clean_up_after(student_user: str | None, work: Path) -> list[str]:
    """Under a student user: kill all its processes, detached or not, then delete what it
    left and the problem's folder `work`, within one clean-up's time (grader/trusted/cleanup.py).
    Never raises: what goes wrong becomes a note."""
    if not student_user:
        return []
    try:
        student = pwd.getpwnam(student_user)
        kill_user(student.pw_uid, student.pw_gid)
        return clean_up(student.pw_uid, student.pw_gid, [work], Budget())
    except Exception as err:  # the results must be written whatever happened here
        return [f"the clean-up after the student code failed ({type(err).__name__}: "
                f"{quoted(str(err), 'error')}); grading went on"]


def grade_tree(tree: Path, problems: list[Problem], test_timeout: float = TEST_TIMEOUT_S,
               problem_timeout: float = PROBLEM_TIMEOUT_S, student_user: str | None = None,
               progress=None) -> tuple[list[GradedTest], list[str]]:
    """Grade `tree` as it is; (results, notes). `progress`: see grade_submission."""
    results, notes = [], []
    for done, problem in enumerate(problems):
        _report(progress, results, notes, problems[done:])
        graded, problem_notes = grade_problem(problem, tree, test_timeout, problem_timeout, None,
                                            student_user)
        results += graded
        notes += [n for n in problem_notes if n not in notes]
    return results, notes


def _report(progress, results: list[GradedTest], notes: list[str], left: list[Problem]) -> None:
    if progress is not None:
        progress(results, notes, left)


def grade_submission(submission: Path, problems: list[Problem], root: Path = ROOT,
                     test_timeout: float = TEST_TIMEOUT_S,
                     problem_timeout: float = PROBLEM_TIMEOUT_S,
                     student_user: str | None = None,
                     progress=None) -> tuple[list[GradedTest], list[str]]:
    """Grade each problem's submitted file, in a student tree of its own, against `root`.

    Args:
        progress: called as progress(results, notes, problems not graded yet) before each
            problem, so that the problems graded so far keep their points whatever stops
            the grading later (python -m grader writes results.json with it).

    Returns:
        (results, notes): notes say which files were missing (their tests score 0) and
        what went wrong in a clean-up.
    """
    results, notes = [], []
    for done, problem in enumerate(problems):
        _report(progress, results, notes, problems[done:])
        found = find_submitted(submission, problem.student_file)
        if isinstance(found, str):
            note = f"{found}. {problem.name} scores 0."
            notes.append(note)
            points = shares(problem, root)
            results += [GradedTest(problem, name, share, Fraction(0), note)
                        for name, share in points.items()]
            continue
        parent = work_folder("flappy-student-tree-", student_user is not None)
        try:
            parent.chmod(0o711)  # the student user must reach the tree inside, and list nothing
            tree = parent / "tree"
            student_tree(tree, problem, found, root,
                         pwd.getpwnam(student_user).pw_gid if student_user else None)
            graded, problem_notes = grade_problem(problem, root, test_timeout, problem_timeout,
                                                tree, student_user)
            results += graded
            notes += [n for n in problem_notes if n not in notes]
        finally:
            shutil.rmtree(parent, ignore_errors=True)
    return results, notes


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m grader`."""
    parser = argparse.ArgumentParser(
        prog="python -m grader",
        description="Run the autograder: each problem's tests, with partial credit per test.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("problems", nargs="*", metavar="PROBLEM",
                        help=f"grade only these ({', '.join(p.stem for p in PROBLEMS)}); "
                             f"default: all")
    parser.add_argument("--gradescope", type=Path, metavar="RESULTS_JSON",
                        help="also write Gradescope's results format to this file")
    parser.add_argument("--submission", type=Path, metavar="DIR",
                        help="grade the student files in DIR against this tree's other files")
    parser.add_argument("--timeout", type=float, default=TEST_TIMEOUT_S,
                        help="seconds one test may run")
    parser.add_argument("--problem-timeout", type=float, default=PROBLEM_TIMEOUT_S,
                        help="seconds one problem's whole test file may run")
    parser.add_argument("--student-user", metavar="USER",
                        help="run the student code as this unprivileged user (root only; "
                             "run_autograder passes 'student')")
    return parser


def checked_problems(parser: argparse.ArgumentParser, args) -> list[Problem]:
    """The problems `args` names, once every argument is checked; a wrong one ends the
    command with its one-line error (parser.error)."""
    try:
        problems = select_problems(args.problems)
    except ValueError as err:
        parser.error(str(err))
    if not (args.timeout > 0 and args.problem_timeout > 0):
        parser.error("--timeout and --problem-timeout must be positive")
    if args.submission is not None and not args.submission.is_dir():
        parser.error(f"--submission {args.submission}: no such folder")
    if args.gradescope is not None and not args.gradescope.parent.is_dir():
        parser.error(f"--gradescope {args.gradescope}: its folder does not exist")
    if args.student_user is not None:
        if not POSIX or os.geteuid() != 0:
            parser.error("--student-user: only root can run code as another user")
        if not sys.platform.startswith("linux"):  # its processes and files are found in /proc
            parser.error("--student-user: the clean-up after another user works on Linux only")
        try:
            user = pwd.getpwnam(args.student_user)
        except KeyError:
            parser.error(f"--student-user {args.student_user}: no such user; create it with "
                         f"useradd (setup.sh does)")
        # Else every test would fail with a "process exited" that hides why: a Python in
        # root's home, say, which the user may not enter. (One that does not exist at all
        # is named by every test, as without a user.)
        python = student_python()
        if os.path.exists(python) and not as_user(user.pw_uid, user.pw_gid,
                                                   lambda: _exec_quietly(python)):
            parser.error(f"--student-user {args.student_user}: that user cannot run {python}; "
                         f"name one it can with FLAPPY_STUDENT_PYTHON (a venv outside root's "
                         f"home, built with the system's python3)")
    return problems


def _exec_quietly(python: str) -> None:  # in a child that has become the user
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # a Python that starts but finds no standard library says so at
    os.dup2(devnull, 2)  # length: the one-line refusal says it instead
    os.execv(python, [python, "-S", "-E", "-c", ""])


def remove_stale_gradings() -> None:
    """Delete the folders that killed gradings left in the grader's base (`work_base`):
    their work folders and student trees, the submitted files among them, which the next
    student's code must not find. Says on stderr what it removed."""
    base = work_base()
    stale = stale_folders(base) if base is not None else []
    for folder in stale:
        for note in remove_tree(folder):
            print(f"grade: {note}", file=sys.stderr)
    if stale:
        print(f"grade: removed {len(stale)} folder(s) that an earlier grading, killed, left in "
              f"{base}", file=sys.stderr)


def announce_student_user(name: str, problems) -> None:
    """Note the student user's places before any student code runs, and say on stderr how
    its code runs, and whether it could read the reference solution."""
    user = pwd.getpwnam(name)
    writable_places(user.pw_uid, user.pw_gid)
    private = namespaces_allowed()
    how = ("in private namespaces" if private else
           "without private namespaces; its files are swept after every problem")
    print(f"grade: the student code runs as {name}, {how}", file=sys.stderr)
    # In its namespaces the reference is an empty folder (grader/trusted/sandbox.py); without
    # them, only its permissions keep the student code from running the solution.
    readable = [p.student_file for p in problems if not private
                and readable_by(user.pw_uid, user.pw_gid, ROOT / p.student_file)]
    if readable:
        print(f"grade: warning: {name} can read the reference solution "
              f"({', '.join(readable)} in {ROOT}), and so can the student code; make it "
              f"readable by root alone (chmod 700 {ROOT}), as run_autograder does",
              file=sys.stderr)


def main(argv=None) -> int:
    cli = parser()
    args = cli.parse_args(argv)
    os.umask(0o077)  # whatever the caller's: every file the grader makes is its own alone
    problems = checked_problems(cli, args)
    if importlib.util.find_spec("pytest_timeout") is None:
        print("grade: error: pytest-timeout is not installed; run pip install -e \".[test]\"",
              file=sys.stderr)
        return 1
    if args.student_user is not None:  # before any student code can make a place of its own
        remove_stale_gradings()
        announce_student_user(args.student_user, problems)
    save = results_writer(args.gradescope)
    try:
        if args.submission is None:
            results, notes = grade_tree(ROOT, problems, args.timeout, args.problem_timeout,
                                        args.student_user, save)
        else:
            from grader.trusted.handout import HandoutError

            try:
                results, notes = grade_submission(args.submission, problems, ROOT, args.timeout,
                                                  args.problem_timeout, args.student_user, save)
            except HandoutError as err:
                print(f"grade: error: --submission grades against the reference solution, and "
                      f"this tree is not one ({err})", file=sys.stderr)
                return 1
        save(results, notes)  # first: the results must not depend on the terminal
    except Unwritable as err:
        print(f"grade: error: {err}", file=sys.stderr)
        return 1
    # Test output quotes student code, which may hold text a terminal cannot encode.
    sys.stdout.reconfigure(errors="backslashreplace")
    print(table(results, notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
