"""What the attack tests as root share (test_attacks_as_root.py, test_leftovers_as_root.py,
test_grading_attacks.py): root, which they need, the unfilled handout's files, an attack
appended to one, and tasks limited to 5 s."""

import os
import textwrap
from pathlib import Path

import pytest

from commands import built_handout

needs_root = pytest.mark.skipif(os.name != "posix" or os.geteuid() != 0,
                                reason="needs root, to create and become the student user")


@pytest.fixture(scope="module")
def handout(tmp_path_factory):
    """The handout's student files, {name: text}: every blank unfilled."""
    out = built_handout(tmp_path_factory.mktemp("sandbox") / "handout")
    return {name: (out / name).read_text() for name in ("bc.py", "flow.py", "dagger.py")}


@pytest.fixture(scope="module")
def handout_dagger(handout):
    return handout["dagger.py"]


def attack(handout_dagger, code: str, gradescope: Path) -> str:
    """The unfilled handout dagger.py with `code` run at import."""
    return with_code(handout_dagger, code, gradescope)


def with_code(text: str, code: str, gradescope: Path) -> str:
    """A student file with `code` appended, run at import."""
    code = code.replace("AUTOGRADER_ROOT", repr(str(gradescope)))
    return text + "\n\n# --- attack ---\n" + textwrap.dedent(code)


@pytest.fixture
def short_tasks(monkeypatch):
    """Tasks limited to 5 s, not 10: an attack that hangs at import costs less, and 5 s is
    still over three times the slowest reference task's."""
    monkeypatch.setenv("FLAPPY_CALL_TIMEOUT", "5")
