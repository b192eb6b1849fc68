"""The grades: each test's from its outcome records, and how they are shown.

A problem's points (grader.trusted.assignment) are split across its tests: its whole-run
tests share WHOLE_RUN_SHARE of them, the others the rest, evenly; a test scores its share
when it passes and 0 otherwise (a parametrised test: its passed fraction).
`python -m grader` writes them as Gradescope's results.json and prints them as a table;
tests/conftest.py prints the table at the end of a pytest run (grader/trusted/score.py).
"""

from __future__ import annotations

import ast
import json
import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from grader.protocol import TEXT_LIMITS
from grader.trusted.assignment import (PROBLEM_TIMEOUT_S, PROBLEMS, ROOT, TEST_TIMEOUT_S,
                                       WHOLE_RUN_MARK, WHOLE_RUN_SHARE, Problem)
from grader.trusted.quoting import cut, shown
from provided.files import write_atomically


RESULTS_BYTES = 900_000   # results.json stays under 1 MiB: outputs are cut further if needed


OUTPUT_LINES = 60         # of a file that could not be loaded, the last lines of its error


# The line of a collection error that says what went wrong ("E   ModuleNotFoundError: ...").
ERROR_LINE = re.compile(r"^E\s+(\w+(Error|Exception|Exit)|Failed):")


NOT_GRADED = ("not graded: the grading stopped before this problem (a time limit of the "
              "platform?); the problems before it kept their points")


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
        """One line, whole: "passed" or the line of the output that says what is wrong (the
        output is cut where it is made, so a line is never cut mid-sentence here)."""
        lines = [line.strip() for line in self.output.splitlines() if line.strip()] or [""]
        errors = [re.sub(r"^E\s+", "", line) for line in lines if ERROR_LINE.match(line)]
        return (errors or lines)[0]


class Unwritable(Exception):
    """results.json cannot be written; the message says why."""


def _test_functions(tree: Path, test_file: str) -> list[tuple[str, ast.AST]]:
    """(name, function node) of each test of an autograder file, in file order, read
    without importing it."""
    module = ast.parse((tree / test_file).read_text(encoding="utf-8"), test_file)
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    found = []
    for node in module.body:
        if isinstance(node, functions) and node.name.startswith("test"):
            found.append((node.name, node))
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            found += [(f"{node.name}::{f.name}", f) for f in node.body
                      if isinstance(f, functions) and f.name.startswith("test")]
    return found


def list_tests(tree: Path, test_file: str) -> list[str]:
    """The test functions of an autograder file, in file order, read without importing it."""
    return [name for name, _ in _test_functions(tree, test_file)]


def whole_run_tests(problem: Problem, tree: Path = ROOT) -> list[str]:
    """The tests of the problem's autograder file marked @pytest.mark.whole_run
    (WHOLE_RUN_MARK), in file order."""
    mark = f"pytest.mark.{WHOLE_RUN_MARK}"
    return [name for name, function in _test_functions(tree, problem.test_file)
            if any(ast.unparse(d) == mark for d in function.decorator_list)]


def shares(problem: Problem, tree: Path = ROOT) -> dict[str, Fraction]:
    """Each test's points, in file order: the whole-run tests share WHOLE_RUN_SHARE of the
    problem's points, the other tests the rest, evenly (all of it, if none is whole-run)."""
    tests = list_tests(tree, problem.test_file)
    whole = whole_run_tests(problem, tree)
    others = [name for name in tests if name not in whole]
    whole_points = problem.points * WHOLE_RUN_SHARE if whole and others else (
        problem.points if whole else Fraction(0))
    return {name: (whole_points / len(whole) if name in whole
                   else (problem.points - whole_points) / len(others)) for name in tests}


def _tail(text: str, lines: int = OUTPUT_LINES) -> str:
    kept = text.strip("\n").splitlines()
    return "\n".join((["..."] if len(kept) > lines else []) + kept[-lines:])


def grade_tests(problem: Problem, points: dict[str, Fraction], records: list[dict],
                pytest_output: str, stopped: bool, test_timeout: float, problem_timeout: float,
                refused: str | None = None) -> list[GradedTest]:
    """Each test's grade from its outcome records, for the tests and shares of `points`
    (`shares`); all 0 with `refused` as the output if the records cannot be trusted."""
    names = list(points)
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
        points = shares(problem, root)
        ran = {re.sub(r"\[.*\]$", "", r["nodeid"].split("::", 1)[-1]) for r in mine}
        if mine and (set(points) <= ran or any(r["when"] == "collect" for r in mine)):
            results += grade_tests(problem, points, mine, "", False, TEST_TIMEOUT_S,
                                   PROBLEM_TIMEOUT_S)
    return results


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
            for name, share in shares(problem, root).items()]


# results.json is its owner's alone: on a machine that grades many students, another
# student's code that finds its path (in a command line, say) must not read it.
RESULTS_MODE = 0o600


def results_writer(path: Path | None, notes_before: list[str] = ()):
    """The `progress` of grade_submission that writes Gradescope's results to `path` as
    they stand, the problems not graded yet at 0, atomically and RESULTS_MODE (None:
    writes nothing), `notes_before` (what was found before grading) first among the notes.

    Raises (when called):
        Unwritable: the file cannot be written.
    """
    def save(results: list[GradedTest], notes: list[str], left: list[Problem] = ()) -> None:
        if path is not None:
            text = json.dumps(gradescope_json(results + not_graded(list(left)),
                                              [*notes_before, *notes]),
                              indent=2) + "\n"
            try:
                write_atomically(path, lambda f: f.write(text), mode=RESULTS_MODE)
            except OSError as err:
                raise Unwritable(f"cannot write {path}: {err.strerror}") from None
    return save


# A blank not filled in yet, as a test says it ("bc_loss: the student code raised
# NotImplementedError: bc_loss: <its To do: line> (in bc_loss)"), and a test that refers to
# an earlier one ("..., which is wrong: see test_x (<what test_x said>)").
UNFILLED = re.compile(r"raised NotImplementedError: (?P<blank>[\w.]+): (?P<hint>.*?)"
                      r"(?: \(in [\w.]+\))?$")
REFERRAL = re.compile(r"^(?P<said>.*: see (?P<test>test_\w+)) \(.*\)$")


def failure_lines(problem: Problem, mine: list[GradedTest]) -> list[str]:
    """The table's lines of one problem's failed tests: one per blank not filled in yet,
    with its To do: line once; one per other failed test, whole; and for a test that fails
    as an earlier one did, or refers to one listed here, one line that names it."""
    failed = [r for r in mine if r.output != "passed"]
    listed = {r.test for r in failed}
    unfilled: dict[str, list] = {}  # blank -> [its To do: line, how many tests it fails]
    lines, first_to_say = [], {}
    for r in failed:
        said = shown(r.summary)
        blank, referral = UNFILLED.search(said), REFERRAL.match(said)
        if blank:
            unfilled.setdefault(blank["blank"], [blank["hint"], 0])[1] += 1
        elif said in first_to_say:
            lines.append(f"    FAILED {r.test}: fails as {first_to_say[said]} does, above")
        else:
            first_to_say[said] = r.test
            short = referral["said"] if referral and referral["test"] in listed else said
            lines.append(f"    FAILED {r.test}: {short}")
    blanks = [f"    {problem.student_file} {blank}: not filled in yet "
              f"({count} test{'s' * (count > 1)}). To do: {hint}"
              for blank, (hint, count) in unfilled.items()]
    return blanks + lines


def table(results: list[GradedTest], notes: list[str]) -> str:
    """A readable report: one line per problem, its failures (`failure_lines`), and the
    total."""
    lines = [shown(note) for note in notes]
    for problem in dict.fromkeys(r.problem for r in results):
        mine = [r for r in results if r.problem == problem]
        ok = sum(r.output == "passed" for r in mine)
        lines.append(f"{problem.name} {problem.student_file:10} "
                     f"{float(sum(r.score for r in mine)):5.2f} / {float(problem.points):.2f}  "
                     f"{ok}/{len(mine)} tests passed ({problem.test_file})")
        lines += failure_lines(problem, mine)
    total = float(sum(r.score for r in results))
    possible = float(sum(p.points for p in dict.fromkeys(r.problem for r in results)))
    lines.append(f"total {total:.2f} / {possible:.2f}")
    return "\n".join(lines)
