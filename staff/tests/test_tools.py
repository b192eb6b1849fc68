"""The staff's commands: every `python -m staff.<name>` and `python -m staff.benchmarks.<name>`
answers --help with its usage, and runs nothing (a benchmark runs for minutes).

The handout, the grader and the Gradescope bundle that staff/ makes have test files of
their own: test_handout.py, test_grade.py, test_bundle.py.
"""

import ast
import subprocess
from concurrent.futures import ThreadPoolExecutor

from commands import run
from provided import ROOT

COMMAND_FOLDERS = ("staff", "staff/benchmarks")
# The modules of those folders that are no command: the lesson's runs and legs (its test's).
NOT_COMMANDS = {"staff.lesson"}
HELP_TIMEOUT_S = 60  # imports, torch among them, on a loaded machine: under 10 s here


def modules() -> list[str]:
    return [f"{folder.replace('/', '.')}.{path.stem}" for folder in COMMAND_FOLDERS
            for path in sorted((ROOT / folder).glob("*.py")) if path.stem != "__init__"]


def is_command(module: str) -> bool:
    """Whether `module` runs as `python -m module` (an `if __name__ == "__main__":`)."""
    tree = ast.parse((ROOT / module.replace(".", "/")).with_suffix(".py").read_text())
    return any(isinstance(node, ast.If) and ast.unparse(node.test) == "__name__ == '__main__'"
               for node in tree.body)


def test_the_modules_that_are_no_command_are_the_known_ones():
    assert {module for module in modules() if not is_command(module)} == NOT_COMMANDS


def help_problem(module: str) -> str | None:
    """What is wrong with `python -m module --help`; None if it prints its usage, at once."""
    try:
        out = run("-m", module, "--help", timeout=HELP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"{module}: still running after {HELP_TIMEOUT_S} s"
    if out.returncode != 0 or not out.stdout.startswith(f"usage: python -m {module} "):
        return f"{module}: exit {out.returncode}, {(out.stdout + out.stderr)[:200]!r}"
    return None


def test_every_command_answers_help_with_its_usage_and_runs_nothing():
    commands = [module for module in modules() if module not in NOT_COMMANDS]
    with ThreadPoolExecutor(4) as pool:  # side by side: each is mostly its imports' time
        wrong = [problem for problem in pool.map(help_problem, commands) if problem]
    assert not wrong, "\n".join(wrong)
