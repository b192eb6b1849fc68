"""The student handout: the project with every solution region blanked.

    the staff's make_handout command writes it

A solution region is the code between a `# BEGIN SOLUTION` line and an `# END SOLUTION`
line (the nbgrader/otter convention). In the handout each region becomes

    # YOUR CODE HERE
    raise NotImplementedError("<function>: <the To do: paragraph of its docstring>")

at the region's indentation; everything else, docstrings included, is copied unchanged.
The handout holds the project files of `grader.trusted.assignment` (the public tests among them),
not the development tools, and refuses to write into a folder that is not empty.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

from grader.trusted.assignment import PROBLEMS, ROOT, handout_files

BEGIN, END = "# BEGIN SOLUTION", "# END SOLUTION"
PLACEHOLDER = "# YOUR CODE HERE"
MAX_LINE = 100  # the project's line length; longer placeholder messages are wrapped
# A comment that looks like a marker but is not one exactly (a typo would leak a solution).
MARKER_LIKE = re.compile(r"^#+\s*(BEGIN|END)\s+SOLUTION", re.IGNORECASE)

# The paragraph of a blank's docstring that its NotImplementedError repeats, so that the
# two can never disagree.
HINT = "To do:"


class HandoutError(Exception):
    """The handout cannot be written; the message says where and what to fix."""


@dataclass(frozen=True)
class Region:
    """One solution region of a file.

    Attributes:
        function: qualified name of the function it sits in ("DeterministicExpert.act").
        begin: 0-based line index of its BEGIN line.
        end: 0-based line index of its END line.
        indent: the BEGIN line's indentation, which the placeholder takes.
        hint: the "To do:" paragraph of the function's docstring, on one line.
    """

    function: str
    begin: int
    end: int
    indent: str
    hint: str


def _functions(text: str, filename: str) -> list[tuple[str, int, int, str]]:
    """(qualified name, first line, last line, docstring) of every function, 1-based lines,
    outer first."""
    try:
        tree = ast.parse(text, filename)
    except SyntaxError as err:
        raise HandoutError(f"{filename}:{err.lineno}: {err.msg}; the reference must parse")
    found = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                found.append((prefix + child.name, child.lineno, child.end_lineno,
                              ast.get_docstring(child) or ""))
                visit(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")

    visit(tree, "")
    return found


def hint(docstring: str, function: str, filename: str) -> str:
    """The docstring's paragraph that starts with HINT, without HINT, on one line.

    Raises:
        HandoutError: there is none.
    """
    for paragraph in docstring.split("\n\n"):
        if paragraph.strip().startswith(HINT):
            return " ".join(paragraph.strip()[len(HINT):].split())
    raise HandoutError(f"{filename}: the docstring of {function}, which holds a blank, has no "
                       f"paragraph that starts with {HINT!r}; write what to implement there")


def solution_regions(text: str, filename: str) -> list[Region]:
    """The solution regions of a Python file's text, in order.

    Raises:
        HandoutError: nested, unclosed, unopened, empty or misindented markers, a
            marker-like comment that is not exactly a marker, or a region outside a function.
    """
    lines = text.split("\n")
    functions = _functions(text, filename)
    regions, opened = [], None
    for i, line in enumerate(lines):
        stripped = line.strip()
        where = f"{filename}:{i + 1}"
        if stripped not in (BEGIN, END):
            if MARKER_LIKE.match(stripped):
                raise HandoutError(f"{where}: {stripped!r} is not a marker; write exactly "
                                   f"{BEGIN!r} or {END!r}")
            continue
        if stripped == BEGIN:
            if opened is not None:
                raise HandoutError(f"{where}: {BEGIN} inside the region opened at line "
                                   f"{opened + 1}; close that one first")
            opened = i
            continue
        if opened is None:
            raise HandoutError(f"{where}: {END} without a {BEGIN} before it")
        indent = lines[opened][:len(lines[opened]) - len(lines[opened].lstrip())]
        if line.rstrip() != indent + END:
            raise HandoutError(f"{where}: {END} is not indented like its {BEGIN} "
                               f"(line {opened + 1})")
        if i == opened + 1:
            raise HandoutError(f"{where}: the region opened at line {opened + 1} is empty")
        body_line = opened + 2  # 1-based number of the region's first line of code
        enclosing = [f for f in functions if f[1] < body_line <= f[2]]
        if not enclosing:
            raise HandoutError(f"{filename}:{opened + 1}: a solution region must sit inside "
                               f"a function")
        function, _, _, docstring = enclosing[-1]
        regions.append(Region(function, opened, i, indent, hint(docstring, function, filename)))
        opened = None
    if opened is not None:
        raise HandoutError(f"{filename}:{opened + 1}: {BEGIN} is never closed with {END}")
    return regions


def placeholder(region: Region) -> list[str]:
    """The lines that replace `region` in the handout."""
    # Inside "..." in the handout: a docstring's quote or backslash must stay text.
    message = f"{region.function}: {region.hint}".replace("\\", "\\\\").replace('"', '\\"')
    lines = [region.indent + PLACEHOLDER]
    one_line = f'{region.indent}raise NotImplementedError("{message}")'
    if len(one_line) <= MAX_LINE:
        return lines + [one_line]
    parts = textwrap.wrap(message, MAX_LINE - len(region.indent) - 8,
                          break_long_words=False)  # never between \ and what it escapes
    lines.append(f"{region.indent}raise NotImplementedError(")
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        lines.append(f'{region.indent}    "{part}{"" if last else " "}"{")" if last else ""}')
    return lines


def blank(text: str, filename: str) -> tuple[str, list[Region]]:
    """`text` with every solution region replaced by its placeholder, and the regions."""
    regions = solution_regions(text, filename)
    lines = text.split("\n")
    out, start = [], 0
    for region in regions:
        out += lines[start:region.begin] + placeholder(region)
        start = region.end + 1
    return "\n".join(out + lines[start:]), regions


def shipped_pyproject(text: str, shipped: list[str]) -> str:
    """pyproject.toml as the handout has it: pytest's `testpaths` without the folders that do
    not ship (the staff's tests), so that it names nothing the handout lacks.

    Args:
        text: the reference's pyproject.toml.
        shipped: the handout's files, as relative paths.
    """
    def kept(match: re.Match) -> str:
        paths = [p for p in json.loads(match.group(1))
                 if any(f.startswith(p.rstrip("/") + "/") for f in shipped)]
        return f"testpaths = {json.dumps(paths)}"

    return re.sub(r"^testpaths = (\[.*?\])$", kept, text, flags=re.MULTILINE)


def make_handout(out_dir: Path, root: Path = ROOT) -> list[str]:
    """Write the handout of the project at `root` into `out_dir`.

    The whole handout is built in a temporary folder beside `out_dir` and renamed into
    place, so an error leaves nothing half-written.

    Args:
        out_dir: a folder that does not exist yet, or an empty one.
        root: the reference project.

    Returns:
        The qualified names of the functions that were blanked, in file order.

    Raises:
        HandoutError: `out_dir` is not empty, a student file has no solution region, or a
            region is malformed (see `solution_regions`) or has no hint.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise HandoutError(f"{out_dir} exists and is not empty; give a new or empty folder "
                           f"(nothing was written)")
    contents, blanked = {}, {}
    for rel in handout_files(root):
        data = (root / rel).read_bytes()
        if rel.endswith(".py"):
            text, regions = blank(data.decode("utf-8"), rel)
            if regions:
                data = text.encode("utf-8")
                blanked[rel] = [r.function for r in regions]
        contents[rel] = data
    if "pyproject.toml" in contents:
        contents["pyproject.toml"] = shipped_pyproject(
            contents["pyproject.toml"].decode("utf-8"), list(contents)).encode("utf-8")
    for problem in PROBLEMS:
        if problem.student_file not in blanked:
            raise HandoutError(f"{problem.student_file} has no {BEGIN} region; make the "
                               f"handout from the reference solution, not from a handout")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}."))
    try:
        for rel, data in contents.items():
            target = staging / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
            shutil.copymode(root / rel, target)
        staging.chmod(0o755)
        if out_dir.exists():
            out_dir.rmdir()
        os.rename(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return [f for functions in blanked.values() for f in functions]
