"""A submission: its files found, and the student tree each problem's student code runs in.

With `python -m grader --submission DIR` (run_autograder) each problem's student process runs
in a fresh student tree: the handout (every blank unfilled, no tests, no tools, no trusted
side) plus that one submitted file, so it holds no solution of any problem.
"""

from __future__ import annotations

import itertools
import os
import shutil
from pathlib import Path

from grader.trusted.assignment import PROBLEMS, ROOT, Problem
from grader.trusted.quoting import quoted


SEARCH_DEPTH = 8          # how many folders deep a submitted file is looked for


SEARCH_ENTRIES = 10_000   # how many entries of the submission are looked at, at most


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


def student_tree(dest: Path, problem: Problem, submitted: Path, root: Path = ROOT,
                 group: int | None = None) -> None:
    """Write the tree a problem's student code runs in: the handout of `root` without its
    tests, with `submitted` as the problem's file, holding no solution. With a
    student user's `group` it is root's and readable by that group alone (the submitted
    file is nobody else's to read); else readable by everyone.

    Raises:
        HandoutError: `root` is not the reference (it has no solutions to blank).
    """
    from grader.trusted.handout import make_handout  # only --submission needs it

    make_handout(dest, root)
    for folder in ("tests", "grader/trusted"):
        shutil.rmtree(dest / folder, ignore_errors=True)
    shutil.copyfile(submitted, dest / problem.student_file)
    for path in [dest, *dest.rglob("*")]:
        if group is None:
            path.chmod(0o755 if path.is_dir() else 0o644)
        else:
            os.chown(path, 0, group)
            path.chmod(0o750 if path.is_dir() else 0o640)
