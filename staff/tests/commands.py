"""What the staff tests share: `python ...` in a process of its own, the reference's files
and its mutants, and the handout."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from grader.trusted.assignment import PROBLEMS
from provided import ROOT
from staff.mutation_check import MUTANTS

STUDENT_FILES = [p.student_file for p in PROBLEMS]
AUTOGRADER_FILES = [p.test_file for p in PROBLEMS]


def run(*args, cwd=ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """`python *args` in `cwd` (default: the project root), with `env` added to this
    process's environment."""
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=timeout)


def built_handout(out: Path) -> Path:
    """The handout of this project, written to `out` by the staff command, as staff run it."""
    made = run("-m", "staff.make_handout", str(out))
    assert made.returncode == 0, made.stderr
    return out


def reference(name):
    return (ROOT / name).read_text()


def mutant(label):
    """(file, mutated text) of the staff.mutation_check mutant called `label`."""
    file_name, old, new, _ = next(m for m in MUTANTS if m[3] == label)
    text = reference(file_name)
    assert text.count(old) == 1, f"mutant {label!r} no longer applies to {file_name}"
    return file_name, text.replace(old, new)


@pytest.fixture(scope="module")
def handout(tmp_path_factory):
    """A fresh handout, made by the staff command, per test module that asks for it."""
    return built_handout(tmp_path_factory.mktemp("staff") / "handout")
