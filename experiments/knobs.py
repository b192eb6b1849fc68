"""Where each knob of the homework is set: its one home, by file and line.

A test that fails after a knob is changed says, by this table, which line to change back
or which figure to measure again; so do the lesson's checks (experiments/lesson.py). The
staff's cookbook names the same homes. Torch-free.
"""

from __future__ import annotations

from provided import ROOT

# name -> (file, how its line starts, what it sets)
KNOBS = {
    "ACTION_CHUNK": ("provided/chunks.py", "ACTION_CHUNK =", "actions per predicted chunk"),
    "EXECUTE_STEPS": ("provided/chunks.py", "EXECUTE_STEPS =",
                      "actions of each chunk executed before re-planning"),
    "DEFAULT_PIPE_SPEED": ("env/flappy.py", "DEFAULT_PIPE_SPEED =", "the pipes' speed"),
    "FIRST_PIPE_X": ("env/flappy.py", "FIRST_PIPE_X =", "where the first pipe starts"),
    "PIPE_SPACING": ("env/flappy.py", "PIPE_SPACING =", "the distance between pipes"),
    "commit_dist": ("expert.py", "    def __init__(self, commit_dist",
                    "the distance at which the experts pick a gap"),
    "rounds": ("provided/settings.py", "    rounds: int", "DAgger's rounds"),
}


def home(name: str) -> str:
    """Where knob `name` is set, in words: "provided/chunks.py line 11".

    Raises:
        KeyError: no such knob, or its line is no longer in its file (then KNOBS needs the
            new wording).
    """
    path, start, _ = KNOBS[name]
    lines = (ROOT / path).read_text(encoding="utf-8").splitlines()
    found = [number for number, line in enumerate(lines, start=1) if line.startswith(start)]
    if len(found) != 1:
        raise KeyError(f"{name}: no single line of {path} starts with {start!r}; update "
                       f"experiments/knobs.py")
    return f"{path} line {found[0]}"


def line_of(path: str, text: str) -> str:
    """Where `text` first appears in the project file `path`: "README.md line 17" (or the
    file alone if it is not there)."""
    lines = (ROOT / path).read_text(encoding="utf-8").splitlines()
    found = next((n for n, line in enumerate(lines, start=1) if text in line), None)
    return f"{path} line {found}" if found else path
