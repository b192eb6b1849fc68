"""The student handout (staff.make_handout, grader/trusted/handout.py): made by the command
course staff run, once, and looked at as a student does: its files, its blanks and their
hints, and what it runs and grades with a solution pasted back.
"""

import json
import re
import shutil
from xml.etree import ElementTree

import pytest

from commands import AUTOGRADER_FILES, STUDENT_FILES, handout, reference, run  # noqa: F401
from support import TINY
from grader.trusted.launch import ROOT_GRADING_MISSING
from grader.trusted.assignment import PROBLEMS, ROOT, handout_files, project_files
from grader.trusted.grades import list_tests
from grader.trusted.handout import (BEGIN, END, HandoutError, Region, placeholder,
                                    shipped_pyproject, solution_regions)
from staff.walk_handout import named_but_missing, readme_commands, unknown_names


def region_lines(text, filename):
    """The stripped, non-empty lines inside the solution regions of `text`."""
    lines = text.split("\n")
    return {lines[i].strip() for r in solution_regions(text, filename)
            for i in range(r.begin + 1, r.end) if lines[i].strip()}


def restore(handout_text, reference_text, filename):
    """Paste the reference's solution regions back over the handout's placeholders."""
    lines = reference_text.split("\n")
    for region in solution_regions(reference_text, filename):
        blank = "\n".join(placeholder(region)) + "\n"
        assert blank in handout_text, f"{filename}: the blank of {region.function} is missing"
        solution = "\n".join(lines[region.begin:region.end + 1]) + "\n"
        handout_text = handout_text.replace(blank, solution, 1)
    return handout_text


def copy_with_solutions(handout, dest, files):
    """A copy of the handout at `dest` with the reference solutions of `files` pasted back."""
    shutil.copytree(handout, dest)
    for name in files:
        (dest / name).write_text(restore((dest / name).read_text(), reference(name), name))
    return dest


def test_make_handout_refuses_a_folder_that_is_not_empty(tmp_path):
    (tmp_path / "notes.txt").write_text("my work")
    out = run("-m", "staff.make_handout", str(tmp_path), cwd=ROOT)
    assert out.returncode == 1
    assert out.stderr.startswith("make_handout: error:") and "not empty" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    assert (tmp_path / "notes.txt").read_text() == "my work"


@pytest.mark.parametrize("text, complaint", [
    ('def f():\n    """To do: f."""\n    # BEGIN SOLUTION\n    return 1\n', "never closed"),
    ("def f():\n    return 1\n    # END SOLUTION\n", "without a"),
    ("def f():\n    # BEGIN SOLUTIONS\n    return 1\n    # END SOLUTION\n", "is not a marker"),
    ("def f():\n    # BEGIN SOLUTION\n    return 1\n  # END SOLUTION\n", "not indented like"),
    ("# BEGIN SOLUTION\nx = 1\n# END SOLUTION\n", "inside a function"),
])
def test_malformed_solution_markers_are_reported_with_their_line(text, complaint):
    with pytest.raises(HandoutError, match=complaint) as err:
        solution_regions(text, "student.py")
    assert str(err.value).startswith("student.py:")


def blanks():
    """Every solution region of the student files."""
    return [r for name in STUDENT_FILES for r in solution_regions(reference(name), name)]


def test_every_student_file_has_a_blank_whose_hint_is_its_docstrings_to_do():
    for name in STUDENT_FILES:
        assert solution_regions(reference(name), name), f"{name} has no blank"
    for region in blanks():
        words = region.hint.split()
        assert len(words) > 8 and "To do: " + " ".join(words[:3]) in reference(
            next(n for n in STUDENT_FILES if region in solution_regions(reference(n), n)))
        message = " ".join(part.strip().strip('"()') for part in placeholder(region)[1:])
        assert " ".join(message.split()).endswith(" ".join(words)), (message, region.hint)


@pytest.mark.parametrize("hint", ['return "ok" or a \\ path', " ".join(['a "quoted" word'] * 12)])
def test_a_hint_with_quotes_or_backslashes_is_valid_python_that_says_it(hint):
    lines = placeholder(Region("f", 0, 1, "    ", hint))
    namespace = {}
    exec("def f():\n" + "\n".join(lines) + "\n", namespace)
    with pytest.raises(NotImplementedError) as err:
        namespace["f"]()
    assert str(err.value) == f"f: {hint}"


def test_a_blank_in_a_function_without_a_to_do_paragraph_is_an_error():
    text = 'def f():\n    """Does f."""\n    # BEGIN SOLUTION\n    return 1\n    # END SOLUTION\n'
    with pytest.raises(HandoutError, match="To do:"):
        solution_regions(text, "student.py")


def test_handout_has_the_project_files_and_nothing_of_the_staffs(handout):
    files = sorted(p.relative_to(handout).as_posix() for p in handout.rglob("*") if p.is_file())
    assert files == handout_files(ROOT)
    assert not any(f.startswith(("results/", ".git/", "staff/")) for f in files)
    assert {"grader/__main__.py", "grader/trusted/grade.py", "grader/sandboxed/server.py",
            *STUDENT_FILES, *AUTOGRADER_FILES, "tests/conftest.py"} <= set(files)
    assert not [f for f in files if f.startswith("tests/") and f.count("/") > 1], (
        "the handout's tests/ is the autograder alone")
    shown = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (handout / "README.md").read_text())
    assert shown and set(shown) <= set(files), "the README shows a figure the handout lacks"


def test_no_shipped_file_names_a_path_or_module_that_the_handout_lacks(handout):
    """A student who follows a comment, a message or a command of the handout finds it."""
    missing = named_but_missing(handout)
    assert not missing, ("shipped files name what the handout lacks (a word that is no path "
                         "belongs in staff/walk_handout.py's NOT_PATHS):\n" + "\n".join(missing))


def test_the_check_of_named_paths_finds_a_staff_file_and_a_missing_module():
    present = {"env", "env/flappy.py", "env/flappy", "grader", "grader/protocol"}
    text = ("see staff/benchmarks/README.md and env/flappy.py; grader/protocol.TEXT_LIMITS; "
            "python -m staff.make_handout; python -m grader")
    assert unknown_names(text, present) == ["staff/benchmarks/README.md", "staff/make_handout"]


def test_the_handouts_pyproject_names_only_the_test_paths_it_has(handout):
    text = (handout / "pyproject.toml").read_text()
    assert 'testpaths = ["tests"]' in text and "staff" not in text
    assert "staff/tests" in reference("pyproject.toml"), "the reference runs the staff's tests"


def test_the_walk_reads_the_student_readmes_own_commands(handout):
    commands = readme_commands((handout / "README.md").read_text())
    assert commands.install.startswith("pip install") and "main.py" in commands.run
    assert all(p.test_file in commands.test for p in PROBLEMS), commands.test


def test_no_solution_line_appears_in_the_handout(handout):
    solution = set().union(*(region_lines(reference(n), n) for n in STUDENT_FILES))
    # What a student sees anyway in the provided code is no leak: expert.py's
    # collect_expert_data, for one, shares loop lines with rollout_episode.
    public = []
    for rel in project_files(ROOT):
        if not rel.endswith(".png"):  # the README's figures hold no code
            text = reference(rel)
            inside = region_lines(text, rel) if rel in STUDENT_FILES else set()
            public += [line.strip() for line in text.split("\n") if line.strip() not in inside]
    secret = solution - set(public)
    # Also looked for inside longer lines, so that a solution quoted in other code is found.
    quoted = {line for line in secret if len(line) >= 12 and line not in "\n".join(public)}
    assert len(secret) >= 20 and len(quoted) >= 20, "too few solution lines: did the regions move?"
    for path in handout.rglob("*"):
        if path.is_file() and path.suffix != ".png":
            text = path.read_text()
            lines = {line.strip() for line in text.split("\n")}
            leaked = sorted(secret & lines) + sorted(line for line in quoted if line in text)
            assert not leaked, f"{path.relative_to(handout)} leaks solution lines: {leaked[:3]}"
            assert not {BEGIN, END} & lines, f"{path.relative_to(handout)} still has markers"


def test_handout_differs_from_the_reference_only_in_its_blanks(handout):
    files = handout_files(ROOT)
    for rel in files:
        if rel in STUDENT_FILES:
            text = (handout / rel).read_text()
            assert text.count("# YOUR CODE HERE") == len(solution_regions(reference(rel), rel))
            assert restore(text, reference(rel), rel) == reference(rel), (
                f"{rel}: with its solutions pasted back the handout is not the reference")
        elif rel == "pyproject.toml":  # less the test paths that do not ship
            assert (handout / rel).read_text() == shipped_pyproject(reference(rel), files), rel
        else:
            assert (handout / rel).read_bytes() == (ROOT / rel).read_bytes(), rel


def test_the_handout_ships_the_short_student_readme_alone(handout):
    readme = (handout / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    assert "## Testing your work" in readme and "## What you fill in" in readme
    for staff_only in ("mutation_check", "build_autograder", "results.json", "bench_bands"):
        assert staff_only not in readme, f"the student README mentions {staff_only!r}"
    assert not (handout / "staff").exists()


def test_handout_main_help_works(handout):
    out = run("main.py", "--help", cwd=handout)
    assert out.returncode == 0 and "--method" in out.stdout, out.stderr


def test_handout_autograder_fails_with_the_blanks_messages_not_import_errors(handout, tmp_path):
    report = tmp_path / "junit.xml"
    out = run("-m", "pytest", "-p", "no:cacheprovider", f"--junitxml={report}", *AUTOGRADER_FILES,
              cwd=handout)
    assert out.returncode == 1, f"pytest exit {out.returncode}, not plain failures:\n{out.stdout}"
    cases = list(ElementTree.parse(report).getroot().iter("testcase"))
    assert not any(case.find("error") is not None for case in cases), out.stdout
    failed = {}
    for case in cases:
        if case.find("failure") is not None:
            test_file = case.get("classname").replace(".", "/") + ".py"
            failed[f"{test_file}::{case.get('name')}"] = case.find("failure").get("message")
    expected = {f"{p.test_file}::{name}" for p in PROBLEMS
                for name in list_tests(handout, p.test_file)}
    assert set(failed) == expected
    blank_errors = tuple(f"raised NotImplementedError: {r.function}: " for r in blanks())
    for test, reason in failed.items():
        assert any(error in reason for error in blank_errors), f"{test} failed with {reason!r}"
    for error in blank_errors:
        assert any(error in reason for reason in failed.values()), (
            f"no test reaches the blank of {error}")


def test_handout_with_a_solution_pasted_back_grades_it_full_marks(handout, tmp_path):
    # One problem: with every solution pasted back the handout is the reference, byte for
    # byte (above), and the bundle tests grade the reference whole.
    tree = copy_with_solutions(handout, tmp_path / "student", ["bc.py"])
    out = run("-m", "grader", "bc", "--gradescope", str(tmp_path / "results.json"), cwd=tree)
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "results.json").read_text())["score"] == 2.0, out.stdout
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00"


def test_the_students_grader_refuses_a_student_user_in_one_line(handout):
    # The handout has no root grading (staff/grading): only the staff copy grades as a user.
    # (A user that does not exist: were the check gone, nothing of anyone's is touched.)
    out = run("-m", "grader", "bc", "--student-user", "flappy-no-such-user", cwd=handout)
    assert out.returncode == 2 and out.stdout == "", out.stdout
    assert out.stderr.splitlines()[-1].endswith(f"--student-user: {ROOT_GRADING_MISSING}"), (
        f"{out.stderr}: see root_grading in grader/trusted/launch.py")


@pytest.mark.parametrize("method, filled, extra", [
    ("bc_reg", ["bc.py"], ["--env", "easy"]),
    ("bc_flow", ["flow.py"], ["--env", "hard"]),
    ("dagger", ["bc.py", "dagger.py"], ["--env", "hard", "--rounds", "2",
                                        "--episodes-per-round", "1"]),
])
def test_handout_runs_each_method_whose_blanks_are_filled(handout, tmp_path, method, filled, extra):
    tree = copy_with_solutions(handout, tmp_path / "student", filled)
    out = run("main.py", "--method", method, *extra, "--results-dir", str(tmp_path / "results"),
              *TINY, cwd=tree)
    assert out.returncode == 0, out.stderr
    assert list((tmp_path / "results").glob(f"{method}_*.txt"))
