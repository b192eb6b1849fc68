"""Walk the handout as a student does, in a fresh virtualenv (CI runs it on every submission).

    python -m staff.walk_handout [--keep DIR]

1. Build the handout (grader.trusted.handout.make_handout), and a virtualenv beside it.
2. Install it with the student README's own command, read from its "Two commands" section,
   so that the two cannot drift apart.
3. With every blank empty: the README's run command stops with one line and no traceback,
   and its test command scores 0.
4. With the reference's student files copied in: the test command scores full marks, the
   run command writes its results, and `python main.py --plot` draws.
5. Every shipped module imports in that virtualenv; and (checked first) no shipped file
   names a path or a `python -m` module that the handout lacks.

Each step prints one line; the first that fails prints what it ran and what came back,
and the command exits 1. About 3 minutes on 2 cores, most of it the install and the run.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from grader.trusted.assignment import PROBLEMS, ROOT, ROOT_GRADING, handout_files
from grader.trusted.handout import make_handout
from grader.trusted.score import HEADING

SECTION = "## Set up"  # the README's section that holds the commands, as code lines
STEP_TIMEOUT_S = 1200        # one command; the install takes minutes where torch downloads


class WalkError(Exception):
    """A step of the walk failed; the message says which, with what it ran and printed."""


@dataclass(frozen=True)
class Commands:
    """The student README's commands, as it gives them."""

    install: str  # "pip install -e ".[test]""
    run: str      # "python main.py --method dagger --env hard"
    test: str     # "python -m pytest tests/test_bc.py ..."


def readme_commands(readme: str) -> Commands:
    """The install, run and test commands of `readme`'s SECTION: its code line that starts
    with `pip install` (the install, then `&&` and the run) and the one that starts with
    `python -m pytest`.

    Raises:
        WalkError: the section or a command is missing.
    """
    if SECTION not in readme:
        raise WalkError(f"the README has no {SECTION!r} section; the walk reads its commands there")
    section = readme.split(SECTION, 1)[1].split("\n## ", 1)[0]
    code = [line.strip() for line in section.splitlines() if line.startswith("    ")]
    setup = [line for line in code if line.startswith("pip install")]
    tests = [line for line in code if line.startswith("python -m pytest")]
    if not setup or "&&" not in setup[0] or not tests:
        raise WalkError(f"the README's {SECTION!r} section must give `INSTALL && RUN` and a "
                        f"pytest command as indented code lines; it gives {code}")
    install, run = (part.strip() for part in setup[0].split("&&", 1))
    return Commands(install, run, tests[0])


# A path or module named in a shipped file: a relative path with a folder ("env/flappy.py",
# "provided/"), or the module of `python -m NAME`.
NAMED_PATH = re.compile(r"(?<![\w/.~$-])((?:[A-Za-z_][\w-]*/)+[\w.-]*\w)(?![\w{])")
NAMED_MODULE = re.compile(r"python -m ([A-Za-z_][\w.]*)")
# What a run, the user or another machine has: named in shipped files, shipped by none.
ELSEWHERE = ("results/", "build/", "autograder/", "dev/", "proc/", "usr/", "tmp/", "etc/")
# Words with a slash that are no path, and the modules of other packages.
NOT_PATHS = {"flappy_dagger/FlappyBird-v0", "units/step", "ci95_low/high", "low/high",
             "mean/std", "nbgrader/otter", "setup/call/teardown", "None/False", "d/d", "pip",
             "pytest", "venv"}


def unknown_names(text: str, present: set[str]) -> list[str]:
    """The paths and `python -m` modules that `text` names and `present` lacks
    ("grader/protocol.TEXT_LIMITS" names grader/protocol.py, which it has).

    Args:
        text: a shipped file's text.
        present: the handout's files and folders as relative paths, and its modules as
            paths without ".py" ("grader/protocol", "grader" for grader/__init__.py).
    """
    names = {m for m in NAMED_PATH.findall(text) if "://" not in m and not m.startswith(ELSEWHERE)}
    names |= {m.replace(".", "/") for m in NAMED_MODULE.findall(text)}
    unknown = []
    for name in sorted(names - NOT_PATHS):
        found = name
        while found.rstrip("/") not in present and "." in found.split("/")[-1]:
            found = found.rsplit(".", 1)[0]
        if found.rstrip("/") not in present:
            unknown.append(name)
    return unknown


def named_but_missing(handout: Path) -> list[str]:
    """"file: name" for every path or module a shipped file names and the handout lacks, but
    for the files it withholds on purpose (ROOT_GRADING's, which the grader must name)."""
    shipped = handout_files(handout)
    present = {"/".join(f.split("/")[:k]) for f in shipped for k in range(1, f.count("/") + 2)}
    present |= {p.removesuffix(".py").removesuffix("/__init__") for p in present}
    present |= {p.removesuffix("/*.py") for p in ROOT_GRADING}  # "staff/__init__.py", "staff/grading"
    return [f"{rel}: {name}" for rel in shipped if not rel.endswith(".png")
            for name in unknown_names((handout / rel).read_text(encoding="utf-8"), present)]


class Walk:
    """The handout at `tree`, with the virtualenv at `venv`, driven as a student's shell."""

    def __init__(self, tree: Path, venv: Path):
        self.tree, self.venv = tree, venv
        bin_dir = venv / ("Scripts" if os.name == "nt" else "bin")
        # The student's shell: the venv's python and pip first, nothing of this process's.
        self.env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
                    "VIRTUAL_ENV": str(venv)}
        for name in ("PYTHONPATH", "PYTHONHOME", "FLAPPY_STUDENT_PYTHON"):
            self.env.pop(name, None)

    def sh(self, command: str, step: str, want_status: int | None = 0) -> subprocess.CompletedProcess:
        """Run `command` as the student's shell would, in the handout; a WalkError unless it
        exits `want_status` (None: any)."""
        out = subprocess.run(shlex.split(command), cwd=self.tree, env=self.env, text=True,
                             capture_output=True, timeout=STEP_TIMEOUT_S)
        if want_status is not None and out.returncode != want_status:
            raise WalkError(f"{step}: `{command}` exited {out.returncode}, not {want_status}:\n"
                            f"{out.stdout[-3000:]}\n{out.stderr[-3000:]}")
        return out


def score_line(out: subprocess.CompletedProcess) -> str:
    """The last line of a test run's score (after HEADING): "total 6.00 / 6.00"."""
    if HEADING not in out.stdout:
        raise WalkError(f"the test run printed no score:\n{out.stdout[-3000:]}")
    return out.stdout.rsplit(HEADING, 1)[1].strip().splitlines()[-1]


def walk(tree: Path, venv: Path, say=print) -> None:
    """Every step of the module docstring, on a handout built at `tree` (which must not
    exist yet) with a virtualenv at `venv`.

    Raises:
        WalkError: the first step that fails.
    """
    blanks = make_handout(tree)
    say(f"built the handout: {len(handout_files(tree))} files, blanks {', '.join(blanks)}")
    missing = named_but_missing(tree)
    if missing:
        raise WalkError("shipped files name what the handout lacks:\n" + "\n".join(missing))
    say("no shipped file names a path or module that the handout lacks")
    commands = readme_commands((tree / "README.md").read_text(encoding="utf-8"))
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    student = Walk(tree, venv)
    started = time.perf_counter()
    student.sh(commands.install, "the README's install")
    say(f"installed with `{commands.install}` in {time.perf_counter() - started:.0f} s")

    out = student.sh(commands.run, "the run with every blank empty", want_status=1)
    lines = out.stderr.strip().splitlines()
    if len(lines) != 1 or "Traceback" in out.stderr or "not implemented yet" not in lines[0]:
        raise WalkError(f"with every blank empty, `{commands.run}` must stop with one line "
                        f"that says what is not implemented yet; it printed:\n{out.stderr}")
    say(f"empty blanks: `{commands.run}` stops with: {lines[0][:90]}")
    total = float(sum(p.points for p in PROBLEMS))
    expect_score(student.sh(commands.test, "the tests", want_status=None), f"0.00 / {total:.2f}",
                 say)

    for problem in PROBLEMS:
        shutil.copyfile(ROOT / problem.student_file, tree / problem.student_file)
    expect_score(student.sh(commands.test, "the tests of the reference"),
                 f"{total:.2f} / {total:.2f}", say)
    student.sh(commands.run, "the run of the reference")
    method, env = re.search(r"--method (\S+) --env (\S+)", commands.run).groups()
    if not (tree / "results" / f"{method}_{env}.txt").is_file():
        raise WalkError(f"`{commands.run}` wrote no results/{method}_{env}.txt")
    say(f"the reference: `{commands.run}` wrote results/{method}_{env}.txt")
    student.sh("python main.py --plot", "the plot")
    drawn = sorted(p.name for p in (tree / "results").glob("*.png"))
    if not drawn:
        raise WalkError("`python main.py --plot` drew nothing into results/")
    say(f"`python main.py --plot` drew {', '.join(drawn)}")

    student.sh(f"python -c {shlex.quote(import_all(tree))}", "importing every shipped module")
    say("every shipped module imports")


def expect_score(out: subprocess.CompletedProcess, score: str, say) -> None:
    line = score_line(out)
    if line != f"total {score}":
        raise WalkError(f"the test run scored `{line}`, not `total {score}`:\n{out.stdout[-3000:]}")
    say(f"the README's test command: {line}")


def import_all(tree: Path) -> str:
    """Python code that imports every shipped module of `tree` but the `__main__`s (which
    run their command) and the test files (pytest's to import)."""
    modules = sorted(rel.removesuffix(".py").removesuffix("/__init__").replace("/", ".")
                     for rel in handout_files(tree) if rel.endswith(".py")
                     and not rel.endswith("__main__.py") and not rel.startswith("tests/"))
    return "import importlib\nfor name in %r:\n    importlib.import_module(name)\n" % modules


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m staff.walk_handout",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="walk in DIR (new or empty) and keep it; default: a temporary folder")
    args = parser.parse_args(argv)
    base = args.keep or Path(tempfile.mkdtemp(prefix="walk_handout."))
    try:
        walk(base / "handout", base / "venv")
    except WalkError as err:
        print(f"walk_handout: error: {err}", file=sys.stderr)
        return 1
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)
    print("walk_handout: the handout installs, runs and grades as the README says")
    return 0


if __name__ == "__main__":
    sys.exit(main())
