"""Every number the prose states (the README, docstrings) is today's, taken from its home.

A knob's change (experiments/knobs.py) leaves the prose that states its number stale: this
one test then names every such line, the number it says and the number to write, so that
a TA updates them in one pass.
"""

import re
from pathlib import Path

from env.flappy import double_gap_arrivals
from expert import GapTrackingExpert
from experiments.knobs import KNOBS, home
from staff.lesson import timing
from provided import ROOT
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.settings import DAGGER


def prose_numbers() -> list[tuple[str, str, tuple, str]]:
    """(file, a pattern whose groups are numbers, today's numbers, where they come from)."""
    import flow

    now = timing()
    arrivals = tuple(double_gap_arrivals("hard"))
    chunks = f"ACTION_CHUNK, EXECUTE_STEPS ({home('EXECUTE_STEPS')})"
    return [
        ("README.md", r"to a (\d+)-step action chunk", (ACTION_CHUNK,), home("ACTION_CHUNK")),
        ("README.md", r"predict (\d+) actions, execute (\d+) \(`dagger.EXECUTE_STEPS`\)",
         (ACTION_CHUNK, EXECUTE_STEPS), chunks),
        ("README.md", r"sampled with (\d+) Euler steps", (flow.EULER_STEPS,), "flow.EULER_STEPS"),
        ("README.md", r"aggregate, retrain, (\d+) rounds", (DAGGER.rounds,), home("DaggerSettings.rounds")),
        ("README.md", r"Problem 3: (\d+) rounds", (DAGGER.rounds,), home("DaggerSettings.rounds")),
        ("README.md", r"BC's cliff at step (\d+)", arrivals[:1],
         f"double_gap_arrivals, from the pipe speed ({home('DEFAULT_PIPE_SPEED')})"),
        ("env/flappy.py", r"At the default speed: (\d+), (\d+) and (\d+)\.", arrivals[:3],
         f"double_gap_arrivals, from the pipe speed ({home('DEFAULT_PIPE_SPEED')})"),
        ("expert.py", r"double-gap pipe reaches the bird at step (\d+); (\d\.\d+) commits at "
                      r"step (\d+); from a hover at the midpoint the bird needs (\d+) steps to "
                      r"reach either gap, so step (\d+) is the last moment to turn, and the one "
                      r"re-plan from step \d+ to step \d+ is at step (\d+)\.",
         (now.arrival, GapTrackingExpert().commit_dist, now.commit, now.needed,
          now.last_moment, *now.replans[:1]),
         f"staff/lesson.py's timing() and commit_dist ({home('commit_dist')})"),
    ]


def test_every_number_the_prose_states_is_todays():
    stale = []
    for path, pattern, want, source in prose_numbers():
        text = (ROOT / path).read_text(encoding="utf-8")
        said = re.search(pattern.replace(" ", r"\s+"), text)  # prose wraps, and indents
        if said is None:
            stale.append(f"{path} no longer says {pattern!r} (numbers from {source}): say it "
                         f"with today's numbers {want}, or update staff/tests/test_prose.py")
        elif tuple(float(n) for n in said.groups()) != tuple(want):
            line = text.count("\n", 0, said.start()) + 1
            stale.append(f"{path} line {line} says {', '.join(said.groups())} where {source} "
                         f"gives {', '.join(str(w) for w in want)} "
                         f"(\"{' '.join(said[0].split())[:80]}\")")
    assert not stale, "prose that states an old number: " + "; ".join(stale)


def test_the_cookbook_has_a_row_for_every_knob():
    text = (ROOT / "staff/README.md").read_text(encoding="utf-8")
    table = text[text.index("## Typical changes"):].split("\n## ")[0]
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    missing = [name for name in KNOBS if not any(f"`{name}`" in row for row in rows)]
    assert not missing, (f"staff/README.md's \"Typical changes\" table has no row naming "
                         f"{', '.join(missing)} (experiments/knobs.py's KNOBS): add one with "
                         f"its home, the figures measured for it and what the tests say")


def test_no_file_points_outside_the_repository():
    import subprocess

    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    outside = re.compile(r"\.\./|/work/|\bshared/(DESIGN|GUIDE|STYLE)")
    found = []
    for name in tracked:
        path = ROOT / name
        if path.resolve() == Path(__file__).resolve():
            continue  # the pattern above
        if path.suffix in (".py", ".md", ".toml", ".sh", "") and path.is_file():
            for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace")
                                          .splitlines(), start=1):
                if outside.search(line):
                    found.append(f"{name} line {number}: {line.strip()[:100]}")
    assert not found, "these point outside the repository, which a clone does not have: " + \
        "; ".join(found)


def test_the_readmes_figures_were_drawn_under_todays_conditions():
    from staff.make_figures import DRAWN, FIGURES, conditions_hash, drawn_under

    shown = re.findall(r"!\[[^\]]*\]\(provided/figures/([^)]+)\)", (ROOT / "README.md").read_text())
    assert sorted(shown) == sorted(DRAWN), f"README.md shows {shown}; staff/make_figures.py draws {DRAWN}"
    stale = [name for name in DRAWN if drawn_under(FIGURES / name) != conditions_hash()]
    assert not stale, (f"provided/figures/{', '.join(stale)} were drawn under other constants or "
                       f"settings than today's: python -m staff.make_figures draws them again "
                       f"(about 2 minutes)")
