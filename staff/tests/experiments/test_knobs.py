"""Where each knob is set (experiments/knobs.py): one line per knob, found by its start; a
row for everything the bands' record rests on; changes named by the knob."""

import dataclasses

import pytest

from experiments import knobs
from provided import ROOT


def test_every_knob_has_a_home_line_that_sets_it():
    for name in knobs.KNOBS:
        path = knobs.KNOBS[name].path
        number = knobs.line_number(name)
        line = (ROOT / path).read_text().splitlines()[number - 1]
        assert knobs.home(name) == f"{path} line {number}"
        assert line.startswith(knobs.KNOBS[name].start), name
        assert name.rsplit(".", 1)[-1] in line, f"{name}'s home line does not name it: {line!r}"


def test_everything_the_bands_rest_on_is_a_knob_with_a_home():
    from experiments.knobs import conditions
    from provided.bands import BANDS
    from provided.settings import defaults

    today = conditions()
    labels = {"DIFFICULTIES", "ACTION_MEANING", "COMMANDS"}  # names, not numbers to turn
    constants = {key.rsplit(".", 1)[-1] for key in today if "." in key} - labels
    experts = set(today["GapTrackingExpert"])
    fields = set()
    for band in BANDS:
        cls = type(defaults(band.method, band.env))
        fields |= {knobs.settings_knob(cls, f.name) for f in dataclasses.fields(cls)}
    missing = sorted((constants | experts | fields) - set(knobs.KNOBS))
    assert not missing, (f"no row in experiments/knobs.py's KNOBS for {', '.join(missing)}: "
                         f"add one (its file, how its line starts, what it sets), and a row in "
                         f"staff/README.md's \"Typical changes\"")


def test_a_changed_knob_is_named_with_its_home_and_both_values():
    from experiments.knobs import conditions
    from provided.settings import BC, to_json

    today = conditions()
    halved = dataclasses.replace(BC, demo_episodes=BC.demo_episodes // 2)
    then = {**today, "settings": {**today["settings"], "bc_reg_hard": to_json(halved)},
            "env.flappy.GUST_STD": today["env.flappy.GUST_STD"] * 2}
    assert knobs.changed_knobs(today, today) == []
    assert knobs.changed_knobs(then, today) == [
        f"GUST_STD ({knobs.home('GUST_STD')}): {then['env.flappy.GUST_STD']!r} then, "
        f"{today['env.flappy.GUST_STD']!r} now",
        f"BCSettings.demo_episodes ({knobs.home('BCSettings.demo_episodes')}): "
        f"{halved.demo_episodes} then, {BC.demo_episodes} now"]


def test_a_knob_whose_line_moved_away_is_named_with_what_to_update(monkeypatch):
    moved = knobs.Knob("provided/chunks.py", "NO SUCH LINE", "")
    monkeypatch.setitem(knobs.KNOBS, "EXECUTE_STEPS", moved)
    with pytest.raises(KeyError, match="update experiments/knobs.py"):
        knobs.home("EXECUTE_STEPS")


def test_a_field_of_several_classes_is_found_in_its_own_class():
    lines = (ROOT / "provided/settings.py").read_text().splitlines()
    flow, dagger = (knobs.line_number(f"{cls}.demo_episodes") for cls in ("FlowSettings",
                                                                          "DaggerSettings"))
    assert lines.index(next(l for l in lines if l.startswith("class FlowSettings"))) < flow - 1
    assert flow < dagger and knobs.line_number("BCSettings.demo_episodes") < flow


def test_line_of_finds_the_first_line_with_the_text():
    assert knobs.line_of("provided/chunks.py", "EXECUTE_STEPS =") == knobs.home("EXECUTE_STEPS")
    assert knobs.line_of("provided/chunks.py", "no such text") == "provided/chunks.py"
