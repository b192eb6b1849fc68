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

from provided import ROOT



@dataclass(frozen=True)
class Problem:
    """One graded problem.

    Attributes:
        name: what students and Gradescope call it ("P1").
        student_file: the file students edit and submit, relative to the project root.
        test_file: its autograder file, relative to the project root.
        points: the problem's points, split evenly across its graded tests (CS224R's scheme).
    """

    name: str
    student_file: str
    test_file: str
    points: Fraction = Fraction(2)

    @property
    def stem(self) -> str:
        """The student file's module name ("bc"), how the command lines select a problem."""
        return Path(self.student_file).stem


PROBLEMS = (
    Problem("P1", "bc.py", "tests/test_bc.py"),
    Problem("P2", "flow.py", "tests/test_flow.py"),
    Problem("P3", "dagger.py", "tests/test_dagger.py"),
)
AUTOGRADER = {p.student_file: p.test_file for p in PROBLEMS}

# The project files, as glob patterns relative to the root. Students get these (with the
# blanks) and the grader runs on these (with the reference). Not the staff commands of
# tools/: tools/mutation_check.py spells out the reference lines it mutates.
PROJECT_FILES = ("*.py", "pyproject.toml", "README.md", ".gitignore", "env/*.py", "provided/*.py",
                 "provided/*/*.py", "grader/*.py", "grader/*/*.py", "tests/*.py",
                 "benchmarks/*.py")
# A file with this line (on its own) is for course staff and stays out of the handout and
# the Gradescope bundle: tests/test_tools.py, which tests tools that neither carries.
STAFF_ONLY = "# STAFF ONLY: tools.make_handout leaves this file out of the student handout."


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
    """The PROJECT_FILES present under `root`, minus STAFF_ONLY files, as sorted relative paths."""
    found = set()
    for pattern in PROJECT_FILES:
        for path in root.glob(pattern):
            if path.is_file() and STAFF_ONLY not in _stripped_lines(path):
                found.add(path.relative_to(root).as_posix())
    return sorted(found)


def _stripped_lines(path: Path) -> set[str]:
    return {line.strip() for line in path.read_text(encoding="utf-8").splitlines()}


def copy_project(dest: Path, root: Path = ROOT) -> None:
    """Copy the project files from `root` into `dest` (created if needed), keeping their paths."""
    for rel in project_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
