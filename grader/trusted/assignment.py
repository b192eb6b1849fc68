"""What the assignment is: its problems, their files and points, and which project files
travel to students and to the grader.

One home for these facts: the grader (`python -m grader`), `tools.make_handout`,
`tools.build_autograder` and `tools.mutation_check` all read them here.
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

# The project files, as glob patterns relative to the root. Students get these (with the
# blanks) and the grader runs on these (with the reference). Not the staff commands of
# tools/: tools/mutation_check.py spells out the reference lines it mutates.
PROJECT_FILES = ("*.py", "pyproject.toml", "README.md", ".gitignore", "env/*.py", "provided/*.py",
                 "experiments/*.py", "grader/*.py", "grader/*/*.py", "tests/*.py", "tests/*/*.py",
                 "benchmarks/*.py", "provided/figures/*.png")  # the figures README.md shows
# The folder of the staff's own tests (the grader's attacks as root, the staff commands',
# the house's layers), which test what neither the handout nor the bundle carries: they stay
# out of both. Every other test ships: the autograder files at the top of tests/, the tests
# of the code students build on in its subfolders.
STAFF_TESTS = "tests/staff"


def select_problems(stems: list[str]) -> list[Problem]:
    """The problems named by their module names ("bc", "flow", "dagger"); all if none.

    Raises:
        ValueError: a name that is no problem's, with the valid names.
    """
    known = {p.stem: p for p in PROBLEMS}
    unknown = [s for s in stems if s not in known]
    if unknown:
        raise ValueError(f"unknown problem {unknown[0]!r}; choose from {', '.join(known)}")
    return [p for p in PROBLEMS if not stems or p.stem in stems]


def project_files(root: Path = ROOT) -> list[str]:
    """The PROJECT_FILES present under `root`, but for STAFF_TESTS, as sorted relative paths."""
    found = set()
    for pattern in PROJECT_FILES:
        for path in root.glob(pattern):
            rel = path.relative_to(root).as_posix()
            if path.is_file() and not rel.startswith(STAFF_TESTS + "/"):
                found.add(rel)
    return sorted(found)


def copy_project(dest: Path, root: Path = ROOT) -> None:
    """Copy the project files from `root` into `dest` (created if needed), keeping their paths."""
    for rel in project_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)


TEST_TIMEOUT_S = 15.0     # per test; the slowest reference test takes under 1 s on 2 cores


PROBLEM_TIMEOUT_S = 150.0  # per autograder file: three of them fit Gradescope's default 10 min
