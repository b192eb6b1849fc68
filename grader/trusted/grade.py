"""Grade the problems with their autograder files, locally or for Gradescope.

    python -m grader                              # grade this tree, print a table
    python -m grader bc flow                      # only Problems 1 and 2
    python -m grader --gradescope results.json    # also write Gradescope's results file
    python -m grader --submission DIR --gradescope results.json   # run_autograder

Each problem's autograder file runs in a pytest process of its own, with a per-test time
limit (pytest-timeout) and a limit on the whole process, so a file that does not import or
a blank that never returns costs that problem's tests and no others. A problem's points
(grader.trusted.assignment) are split evenly across its tests; a test scores its share when it
passes and 0 otherwise. Tests of provided code live outside the autograder files
(tests/provided/test_networks.py), so a blank handout scores 0.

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
import ast
import importlib.util
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from provided.files import write_atomically
from grader import protocol
from grader.protocol import TEXT_LIMITS
from grader.trusted import pytest_outcomes
from grader.trusted.assignment import PROBLEMS, ROOT, Problem, select_problems
from grader.trusted.cleanup import (Budget, clean_up, namespaces_allowed, remove_tree, work_folder,
                                    writable_places)
from grader.trusted.quoting import cut, quoted, shown
from grader.trusted.sandbox import POSIX, kill_user, pwd

TEST_TIMEOUT_S = 15.0     # per test; the slowest reference test takes under 1 s on 2 cores
PROBLEM_TIMEOUT_S = 150.0  # per autograder file: three of them fit Gradescope's default 10 min
RESULTS_BYTES = 900_000   # results.json stays under 1 MiB: outputs are cut further if needed
OUTPUT_LINES = 60         # of a file that could not be loaded, the last lines of its error
# The line of a collection error that says what went wrong ("E   ModuleNotFoundError: ...").
ERROR_LINE = re.compile(r"^E\s+(\w+(Error|Exception|Exit)|Failed):")
# The checking side's memory (RLIMIT_DATA) for one problem's pytest process: it imports
# torch too, and decodes only bounded answers (protocol.ANSWER_*).
CHECKING_MEMORY_BYTES = 6 << 30
NOT_GRADED = ("not graded: the grading stopped before this problem (a time limit of the "
              "platform?); the problems before it kept their points")
SEARCH_DEPTH = 8          # how many folders deep a submitted file is looked for
SEARCH_ENTRIES = 10_000   # how many entries of the submission are looked at, at most


@dataclass
class GradedTest:
    """The grade of one test function.

    Attributes:
        problem: the problem it belongs to.
        test: its name, "test_..." (or "TestClass::test_...").
        max_score: its share of the problem's points.
        score: max_score if it passed, else 0 (a parametrised test: its passed fraction).
        output: "passed", or what went wrong, for the student.
    """

    problem: Problem
    test: str
    max_score: Fraction
    score: Fraction
    output: str

    @property
    def name(self) -> str:
        return f"{self.problem.name} {self.problem.student_file}: {self.test}"

    @property
    def summary(self) -> str:
        """One line: "passed" or the line of the output that says what is wrong."""
        lines = [line.strip() for line in self.output.splitlines() if line.strip()] or [""]
        errors = [re.sub(r"^E\s+", "", line) for line in lines if ERROR_LINE.match(line)]
        line = (errors or lines)[0]
        return cut(line, "summary")


class Unwritable(Exception):
    """results.json cannot be written; the message says why."""


def list_tests(tree: Path, test_file: str) -> list[str]:
    """The test functions of an autograder file, in file order, read without importing it."""
    module = ast.parse((tree / test_file).read_text(encoding="utf-8"), test_file)
    names = []
    for node in module.body:
        is_function = isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        if is_function and node.name.startswith("test"):
            names.append(node.name)
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            names += [f"{node.name}::{f.name}" for f in node.body
                      if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                      and f.name.startswith("test")]
    return names


def shares(problem: Problem, names: list[str]) -> dict[str, Fraction]:
    """Each test's points: the problem's points split evenly across its tests."""
    return {n: problem.points / len(names) for n in names}


def _tail(text: str, lines: int = OUTPUT_LINES) -> str:
    kept = text.strip("\n").splitlines()
    return "\n".join((["..."] if len(kept) > lines else []) + kept[-lines:])


def run_problem(problem: Problem, tree: Path, test_timeout: float = TEST_TIMEOUT_S,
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
    return _grade_tests(problem, list_tests(tree, problem.test_file), records, pytest_output,
                        stopped, test_timeout, problem_timeout, refused), notes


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
                   "FLAPPY_STUDENT_PYTHON": os.environ.get("FLAPPY_STUDENT_PYTHON",
                                                           sys.executable)}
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


def _grade_tests(problem: Problem, names: list[str], records: list[dict], pytest_output: str,
                 stopped: bool, test_timeout: float, problem_timeout: float,
                 refused: str | None = None) -> list[GradedTest]:
    """Each test's grade from its outcome records; all 0 with `refused` as the output if
    the records cannot be trusted."""
    points = shares(problem, names)
    if refused:
        return [GradedTest(problem, name, points[name], Fraction(0), refused) for name in names]
    collect_errors = [r["text"] for r in records if r["when"] == "collect"]
    cases: dict[str, dict[str, list[dict]]] = {}  # test name -> case nodeid -> its reports
    for r in records:
        if r["when"] != "collect":
            name = re.sub(r"\[.*\]$", "", r["nodeid"].split("::", 1)[1])
            cases.setdefault(name, {}).setdefault(r["nodeid"], []).append(r)
    results = []
    for name in names:
        fraction = Fraction(0)
        if collect_errors:
            output = (f"{problem.test_file} could not be loaded, so none of its tests ran:\n"
                      + _tail("\n".join(collect_errors)))
        elif name in cases:
            fraction, output = _grade_cases(cases[name], test_timeout, problem_timeout, stopped)
        elif stopped:
            output = (f"did not run: the tests of {problem.test_file} were stopped after "
                      f"{problem_timeout:g} s (a blank that never returns?)")
        else:
            output = "did not run; pytest said:\n" + _tail(pytest_output)
        results.append(GradedTest(problem, name, points[name], points[name] * fraction,
                                  cut(shown(output))))
    return results


def _grade_cases(cases: dict[str, list[dict]], test_timeout: float, problem_timeout: float,
                 stopped: bool) -> tuple[Fraction, str]:
    """(fraction of the cases that passed, output) of one test function's reports."""
    passed, problems = 0, []
    for reports in cases.values():
        called = any(r["when"] == "call" and r["outcome"] == "passed" for r in reports)
        bad = [r for r in reports if r["outcome"] != "passed"]
        if called and not bad:
            passed += 1
            continue
        if not bad:  # set up, never finished: the process was stopped inside this test
            problems.append(f"stopped after {problem_timeout:g} s while this test was running "
                            f"(a blank that never returns?)" if stopped else
                            "the test process ended during this test (a crash, or a call to exit?)")
            continue
        for r in bad:
            text = r["text"]
            if r["outcome"] == "skipped":
                problems.append(f"skipped, which scores 0: {text}")
            elif "Timeout (>" in text:
                problems.append(f"timed out after {test_timeout:g} s: a blank that never "
                                f"returns or is far too slow")
            else:
                problems.append(text)
    return Fraction(passed, len(cases)), "passed" if not problems else "\n\n".join(problems)


def session_score(records: list[dict], root: Path = ROOT) -> list[GradedTest]:
    """The grades of the autograder files whose every test ran in one pytest session, from
    its outcome records (tests/conftest.py prints them at the end of a run)."""
    results = []
    for problem in PROBLEMS:
        mine = [r for r in records if r["nodeid"] == problem.test_file
                or r["nodeid"].startswith(problem.test_file + "::")]
        names = list_tests(root, problem.test_file)
        ran = {re.sub(r"\[.*\]$", "", r["nodeid"].split("::", 1)[-1]) for r in mine}
        if mine and (set(names) <= ran or any(r["when"] == "collect" for r in mine)):
            results += _grade_tests(problem, names, mine, "", False, TEST_TIMEOUT_S,
                                    PROBLEM_TIMEOUT_S)
    return results


def find_submitted(submission: Path, file_name: str) -> Path | str:
    """The submitted `file_name`: at the top of `submission`, else its one copy in a
    subfolder at most SEARCH_DEPTH deep. A string saying what is wrong if there is none,
    or several.

    The search is iterative and bounded (SEARCH_ENTRIES), follows no links and never
    raises, so that no submission (a tree thousands of folders deep, say) can stop it.
    """
    top = submission / file_name
    if top.is_symlink():  # a link could point at the reference, which root can read
        return f"{file_name} in the submission is a link; upload the file itself"
    if top.is_file():
        return top
    found, looked, stack = [], 0, [(str(submission), 0)]
    while stack and looked < SEARCH_ENTRIES:
        folder, depth = stack.pop()
        try:
            with os.scandir(folder) as entries:
                for entry in itertools.islice(entries, SEARCH_ENTRIES - looked):
                    looked += 1
                    if entry.is_dir(follow_symlinks=False):
                        if depth < SEARCH_DEPTH and entry.name != "__MACOSX":
                            stack.append((entry.path, depth + 1))
                    elif entry.name == file_name and entry.is_file(follow_symlinks=False):
                        found.append(Path(entry.path))
        except OSError:
            continue
    wanted = ", ".join(p.student_file for p in PROBLEMS)
    if len(found) == 1:
        return found[0]
    if not found:
        return (f"{file_name} is not in the submission (looked {SEARCH_DEPTH} folders deep); "
                f"upload the files {wanted} themselves")
    where = ", ".join(quoted(str(p.relative_to(submission)), "name") for p in sorted(found)[:5])
    return (f"the submission has {len(found)} files named {file_name} ({where}"
            f"{', ...' if len(found) > 5 else ''}); upload one")


def grade_tree(tree: Path, problems: list[Problem], test_timeout: float = TEST_TIMEOUT_S,
               problem_timeout: float = PROBLEM_TIMEOUT_S, student_user: str | None = None,
               progress=None) -> tuple[list[GradedTest], list[str]]:
    """Grade `tree` as it is; (results, notes). `progress`: see grade_submission."""
    results, notes = [], []
    for done, problem in enumerate(problems):
        _report(progress, results, notes, problems[done:])
        graded, problem_notes = run_problem(problem, tree, test_timeout, problem_timeout, None,
                                            student_user)
        results += graded
        notes += [n for n in problem_notes if n not in notes]
    return results, notes


def _report(progress, results: list[GradedTest], notes: list[str], left: list[Problem]) -> None:
    if progress is not None:
        progress(results, notes, left)


def student_tree(dest: Path, problem: Problem, submitted: Path, root: Path = ROOT) -> None:
    """Write the tree a problem's student code runs in: the handout of `root` without its
    tests and tools, with `submitted` as the problem's file, readable by everyone (the
    student user among them) and holding no solution.

    Raises:
        HandoutError: `root` is not the reference (it has no solutions to blank).
    """
    from grader.trusted.handout import make_handout  # only --submission needs it

    make_handout(dest, root)
    for folder in ("tests", "tools", "benchmarks", "grader/trusted"):
        shutil.rmtree(dest / folder, ignore_errors=True)
    shutil.copyfile(submitted, dest / problem.student_file)
    for path in [dest, *dest.rglob("*")]:
        path.chmod(0o755 if path.is_dir() else 0o644)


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
            points = shares(problem, list_tests(root, problem.test_file))
            results += [GradedTest(problem, name, share, Fraction(0), note)
                        for name, share in points.items()]
            continue
        parent = work_folder("flappy-student-tree-", student_user is not None)
        try:
            parent.chmod(0o755)  # the student user must reach the tree inside
            tree = parent / "tree"
            student_tree(tree, problem, found, root)
            graded, problem_notes = run_problem(problem, root, test_timeout, problem_timeout,
                                                tree, student_user)
            results += graded
            notes += [n for n in problem_notes if n not in notes]
        finally:
            shutil.rmtree(parent, ignore_errors=True)
    return results, notes


def gradescope_json(results: list[GradedTest], notes: list[str]) -> dict:
    """Gradescope's results format: the total score, one entry per test, and the notes.

    Every output is plain text, and the whole stays under RESULTS_BYTES: each output is
    already cut to TEXT_LIMITS["output"], and cut further here if the total needs it.
    """
    tests = [{"name": r.name, "score": float(r.score), "max_score": float(r.max_score),
              "status": "passed" if r.score == r.max_score and r.output == "passed" else "failed",
              "output": r.output, "output_format": "text"} for r in results]
    report = {"score": float(sum(r.score for r in results)), "output_format": "text",
              "test_output_format": "text", "tests": tests}
    if notes:
        report["output"] = cut(shown("\n".join(notes)))
    for test in tests:  # already so; again, so that no output holds a line it should not
        test["output"] = cut(shown(test["output"]))
    limit = TEXT_LIMITS["output"]
    while len(json.dumps(report)) > RESULTS_BYTES and limit > 100:
        limit //= 2
        report["output"] = cut(report.get("output", ""), limit=limit)
        for test in tests:
            test["output"] = cut(test["output"], limit=limit)
    return report


def not_graded(problems: list[Problem], root: Path = ROOT) -> list[GradedTest]:
    """The tests of problems not graded yet, at 0 with NOT_GRADED as their output."""
    return [GradedTest(problem, name, share, Fraction(0), NOT_GRADED) for problem in problems
            for name, share in shares(problem, list_tests(root, problem.test_file)).items()]


def results_writer(path: Path | None):
    """The `progress` of grade_submission that writes Gradescope's results to `path` as
    they stand, the problems not graded yet at 0, atomically (None: writes nothing).

    Raises (when called):
        Unwritable: the file cannot be written.
    """
    def save(results: list[GradedTest], notes: list[str], left: list[Problem] = ()) -> None:
        if path is not None:
            text = json.dumps(gradescope_json(results + not_graded(list(left)), notes),
                              indent=2) + "\n"
            try:
                write_atomically(path, lambda f: f.write(text))
            except OSError as err:
                raise Unwritable(f"cannot write {path}: {err.strerror}") from None
    return save


def table(results: list[GradedTest], notes: list[str]) -> str:
    """A readable report: one line per problem, one per failed test, and the total."""
    lines = [shown(note) for note in notes]
    for problem in dict.fromkeys(r.problem for r in results):
        mine = [r for r in results if r.problem == problem]
        ok = sum(r.output == "passed" for r in mine)
        lines.append(f"{problem.name} {problem.student_file:10} "
                     f"{float(sum(r.score for r in mine)):5.2f} / {float(problem.points):.2f}  "
                     f"{ok}/{len(mine)} tests passed ({problem.test_file})")
        lines += [f"    FAILED {r.test}: {shown(r.summary)}" for r in mine if r.output != "passed"]
    total = float(sum(r.score for r in results))
    possible = float(sum(p.points for p in dict.fromkeys(r.problem for r in results)))
    lines.append(f"total {total:.2f} / {possible:.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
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
    args = parser.parse_args(argv)
    os.umask(0o077)  # whatever the caller's: every file the grader makes is its own alone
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
            pwd.getpwnam(args.student_user)
        except KeyError:
            parser.error(f"--student-user {args.student_user}: no such user; create it with "
                         f"useradd (setup.sh does)")
    if importlib.util.find_spec("pytest_timeout") is None:
        print("grade: error: pytest-timeout is not installed; run pip install -e \".[test]\"",
              file=sys.stderr)
        return 1
    if args.student_user is not None:  # before any student code can make a place of its own
        user = pwd.getpwnam(args.student_user)
        writable_places(user.pw_uid, user.pw_gid)
        how = ("in private namespaces" if namespaces_allowed() else
               "without private namespaces; its files are swept after every problem")
        print(f"grade: the student code runs as {args.student_user}, {how}", file=sys.stderr)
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
