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
live outside the autograder files (a staff test checks it), so a blank handout scores 0.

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
import signal
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

from grader import protocol
from grader.trusted import pytest_outcomes
from grader.trusted.assignment import (PROBLEM_TIMEOUT_S, PROBLEMS, ROOT, TEST_TIMEOUT_S, Problem,
                                       select_problems)
from grader.trusted.grades import (GradedTest, Unwritable, grade_tests, results_writer, shares,
                                   table)
from grader.trusted.launch import (KILLED_WAIT_S, POSIX, ROOT_GRADING_MISSING, has_root_grading,
                                   pwd, remove_own_folder, root_grading, student_python,
                                   work_folder)
from grader.trusted.submission import find_submitted, student_tree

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
    work = work_folder("flappy-grade-", _base(student_user))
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
        if student_user:  # the student's home, in `work`, too
            notes += root_grading().after_problem(student_user, work)
    finally:
        remove_own_folder(work)  # what is left of it: root's (locally: all of it)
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
        try:  # a process of the user that holds the pipe is killed by the clean-up
            return proc.communicate(timeout=KILLED_WAIT_S)[0], True
        except subprocess.TimeoutExpired:
            return "", True


def _limit_memory() -> None:  # in the pytest process, before it runs Python
    protocol.apply([("RLIMIT_DATA", CHECKING_MEMORY_BYTES)])


def _base(student_user: str | None) -> Path | None:
    """Where the grader's folders go: under a student user root grading's base, outside
    every place that user can write to; else the usual temporary folder."""
    return root_grading().work_base() if student_user else None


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
        parent = work_folder("flappy-student-tree-", _base(student_user))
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
            remove_own_folder(parent)
    return results, notes


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m grader`."""
    parser = argparse.ArgumentParser(
        prog="python -m grader",
        description="Run the autograder: each problem's tests, with partial credit per test.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("problems", nargs="*", metavar="PROBLEM", default=argparse.SUPPRESS,
                        help=f"grade only these, by name or file "
                             f"({', '.join(f'{p.name} or {p.stem}' for p in PROBLEMS)}); "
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
        problems = select_problems(getattr(args, "problems", []))
    except ValueError as err:
        parser.error(str(err))
    if not (args.timeout > 0 and args.problem_timeout > 0):
        parser.error("--timeout and --problem-timeout must be positive")
    if args.submission is not None and not args.submission.is_dir():
        parser.error(f"--submission {args.submission}: no such folder")
    if args.gradescope is not None and not args.gradescope.parent.is_dir():
        parser.error(f"--gradescope {args.gradescope}: its folder does not exist")
    if args.student_user is not None:
        if not has_root_grading():
            parser.error(f"--student-user: {ROOT_GRADING_MISSING}")
        if not POSIX or os.geteuid() != 0:
            parser.error("--student-user: only root can run code as another user")
        if not sys.platform.startswith("linux"):  # its processes and files are found in /proc
            parser.error("--student-user: the clean-up after another user works on Linux only")
        root = root_grading()
        try:
            pwd.getpwnam(args.student_user)
        except KeyError:
            parser.error(f"--student-user {args.student_user}: no such user; create it with "
                         f"useradd (setup.sh does)")
        if root.not_dedicated(args.student_user):
            parser.error(f"--student-user {args.student_user}: a grading kills every process "
                         f"of its user and deletes all it owns; name a user made for grading "
                         f"alone (useradd --system NAME)")
        # Else every test would fail with a "process exited" that hides why: a Python in
        # root's home, say, which the user may not enter. (One that does not exist at all
        # is named by every test, as without a user.)
        python = student_python()
        if os.path.exists(python) and root.cannot_run(args.student_user, python):
            parser.error(f"--student-user {args.student_user}: that user cannot run {python}; "
                         f"name one it can with FLAPPY_STUDENT_PYTHON (a venv outside root's "
                         f"home, built with the system's python3)")
    return problems


def main(argv=None) -> int:
    cli = parser()
    args = cli.parse_args(argv)
    os.umask(0o077)  # whatever the caller's: every file the grader makes is its own alone
    problems = checked_problems(cli, args)
    if importlib.util.find_spec("pytest_timeout") is None:
        print("grade: error: pytest-timeout is not installed; run pip install -e \".[test]\"",
              file=sys.stderr)
        return 1
    before = []
    if args.student_user is not None:  # before any student code can make a place of its own
        before = root_grading().before_grading(args.student_user, problems, ROOT)
    save = results_writer(args.gradescope, before)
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
    print(table(results, [*before, *notes]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
