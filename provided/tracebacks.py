"""Which student function an error was raised in: the one walker over a traceback.

main.py's one-line error names the student file to fix, and the grader's messages name the
function. Both read the innermost frame in a student file (provided.STUDENT_MODULES) that
the error passed through. An error from a pool worker reaches its parent only with the
worker's traceback as text (multiprocessing's RemoteTraceback, the error's __cause__), so
that text is read too.
"""

from __future__ import annotations

import re
import sys
import traceback
from pathlib import Path
from typing import NamedTuple

from provided import ROOT, STUDENT_MODULES

# A frame line of a formatted traceback: File "/path/bc.py", line 12, in bc_loss
FRAME_LINE = re.compile(r'File "([^"]+)", line \d+, in (\S+)')


class StudentFrame(NamedTuple):
    module: str    # "dagger"
    function: str  # "DeterministicExpert.act" (from text: "act", a traceback prints no class)


def imported_student_files() -> dict[Path, str]:
    """The student files imported in this process, resolved, with their module names (a
    file whose import failed is not among them)."""
    files = {}
    for module in STUDENT_MODULES:
        path = getattr(sys.modules.get(module), "__file__", None)
        if path is not None:
            files[Path(path).resolve()] = module
    return files


def student_files() -> dict[Path, str]:
    """Every student file, resolved, with its module name: where it was imported from, and
    where it lies in the project."""
    return {**{(ROOT / f"{module}.py").resolve(): module for module in STUDENT_MODULES},
            **imported_student_files()}


def frames_in(err: BaseException, files: dict[Path, str]) -> list[StudentFrame]:
    """The frames of `err`'s traceback that lie in `files`, outermost first: the one walk."""
    found = []
    for frame, _ in traceback.walk_tb(err.__traceback__):
        path = Path(frame.f_code.co_filename).resolve()
        if path in files:
            found.append(StudentFrame(files[path], getattr(frame.f_code, "co_qualname",
                                                           frame.f_code.co_name)))
    return found


def raised_in(err: BaseException) -> StudentFrame | None:
    """The innermost frame in a student file that `err` (or, as text, its cause) passed
    through; None if it passed through none."""
    files = student_files()
    found = frames_in(err, files)
    if err.__cause__ is not None:
        found += [StudentFrame(files[Path(f).resolve()], name)
                  for f, name in FRAME_LINE.findall(str(err.__cause__))
                  if Path(f).resolve() in files]
    return found[-1] if found else None
