"""Where each knob is set (experiments/knobs.py): one line per knob, found by its start."""

import pytest

from experiments import knobs
from provided import ROOT


def test_every_knob_has_exactly_one_home_line_that_sets_it():
    for name, (path, start, _) in knobs.KNOBS.items():
        where = knobs.home(name)
        number = int(where.rsplit(" ", 1)[1])
        line = (ROOT / path).read_text().splitlines()[number - 1]
        assert where == f"{path} line {number}" and line.startswith(start), name
        assert name in line, f"{name}'s home line does not name it: {line!r}"


def test_a_knob_whose_line_moved_away_is_named_with_what_to_update(monkeypatch):
    monkeypatch.setitem(knobs.KNOBS, "EXECUTE_STEPS", ("provided/chunks.py", "NO SUCH LINE", ""))
    with pytest.raises(KeyError, match="update experiments/knobs.py"):
        knobs.home("EXECUTE_STEPS")


def test_line_of_finds_the_first_line_with_the_text():
    assert knobs.line_of("provided/chunks.py", "EXECUTE_STEPS =") == knobs.home("EXECUTE_STEPS")
    assert knobs.line_of("provided/chunks.py", "no such text") == "provided/chunks.py"
