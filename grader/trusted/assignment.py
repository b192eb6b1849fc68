"""What the assignment is: its problems, their files and points, and which project files
travel to students and to the grader.

One home for these facts: the grader (`python -m grader`) and the staff's commands (the
handout, the Gradescope bundle, the mutation check) all read them here.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from provided import ROOT, STUDENT_MODULES



@dataclass(frozen=True)
class Problem:
    """One graded problem.

    Attributes:
        name: what students and Gradescope call it ("P1").
        student_file: the file students edit and submit, relative to the project root.
        test_file: its autograder file, relative to the project root.
        points: the problem's points, split across its graded tests (`WHOLE_RUN_SHARE`).
    """

    name: str
    student_file: str
    test_file: str
    points: Fraction = Fraction(2)

    @property
    def stem(self) -> str:
        """The student file's module name ("bc"), how the command lines select a problem."""
        return Path(self.student_file).stem


# The tests marked @pytest.mark.whole_run (WHOLE_RUN_MARK) run a problem's blanks through
# main.py's own code, the real models and training at tiny settings: together they carry
# WHOLE_RUN_SHARE of the problem's points, split evenly among them, and the problem's other
# tests split the rest evenly (a problem without such a test splits all of it evenly). A
# blank that crashes or corrupts a whole run so loses at least that share, however few of
# the other tests it fails (grader/trusted/grades.py's `shares`).
WHOLE_RUN_MARK = "whole_run"
WHOLE_RUN_SHARE = Fraction(1, 4)

# One problem per student file of provided.STUDENT_MODULES, in order: P1 bc.py, graded by
# tests/test_bc.py, and so on.
PROBLEMS = tuple(Problem(f"P{number}", f"{module}.py", f"tests/test_{module}.py")
                 for number, module in enumerate(STUDENT_MODULES, start=1))
AUTOGRADER = {p.student_file: p.test_file for p in PROBLEMS}

# The project files, as glob patterns relative to the root: everything but the staff's own
# folder (its commands, benchmarks, tests and documents), which ships nowhere. Students get
# these (with the blanks) and the grader runs on these (with the reference).
PROJECT_FILES = ("*.py", "pyproject.toml", "README.md", ".gitignore", "env/*.py", "provided/*.py",
                 "experiments/*.py", "grader/*.py", "grader/*/*.py", "tests/*.py",
                 "provided/figures/*.png")  # the figures README.md shows
# Root grading (launch.ROOT_GRADING_PACKAGE): what grading as another user on a shared
# machine needs. It is the staff's: the grader and the Gradescope bundle carry it
# (`project_files`), the handout does not (`handout_files`), and the students' grader runs
# without it and says so if asked for --student-user.
ROOT_GRADING = ("staff/__init__.py", "staff/grading/*.py")


def select_problems(names: list[str]) -> list[Problem]:
    """The problems named by their names ("P1", any case) or module names ("bc"); all if none.

    Raises:
        ValueError: a name that is no problem's, with the valid names.
    """
    known = {key: p for p in PROBLEMS for key in (p.name.lower(), p.stem)}
    unknown = [n for n in names if n.lower() not in known]
    if unknown:
        valid = ", ".join(f"{p.name} or {p.stem}" for p in PROBLEMS)
        raise ValueError(f"unknown problem {unknown[0]!r}; choose from {valid}")
    chosen = {known[n.lower()].name for n in names}
    return [p for p in PROBLEMS if not names or p.name in chosen]


def project_files(root: Path = ROOT) -> list[str]:
    """The files of PROJECT_FILES and ROOT_GRADING present under `root`, as sorted relative
    paths: what the grader runs on."""
    return sorted({path.relative_to(root).as_posix() for pattern in PROJECT_FILES + ROOT_GRADING
                   for path in root.glob(pattern) if path.is_file()})


def handout_files(root: Path = ROOT) -> list[str]:
    """The files students get: PROJECT_FILES' alone, nothing of staff/."""
    return [rel for rel in project_files(root) if not rel.startswith("staff/")]


def copy_project(dest: Path, root: Path = ROOT) -> None:
    """Copy the project files from `root` into `dest` (created if needed), keeping their paths."""
    for rel in project_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)


TEST_TIMEOUT_S = 15.0     # per test; the slowest reference test takes under 1 s on 2 cores


PROBLEM_TIMEOUT_S = 150.0  # per autograder file: three of them fit Gradescope's default 10 min
