"""Every figure's palette and names (experiments/palette.py)."""

import matplotlib.colors
import numpy as np
import pytest

from experiments.palette import (COLOURS, CRASH, EXPERT_STYLE, LABELS, MARKS, SETTINGS_COLOUR, colour,
                                 label, round_style, style)
from provided.settings import DAGGER, DAGGER_FLOW_NEAR_DRIFT, METHODS


def test_every_method_has_its_own_colour_and_none_is_the_crash_red():
    colours = [*COLOURS.values(), SETTINGS_COLOUR]
    assert set(COLOURS) == set(LABELS) == set(METHODS)
    assert len(set(colours)) == len(colours)
    crash = np.array(matplotlib.colors.to_rgb(CRASH)) * 255
    for colour_ in colours:
        assert np.linalg.norm(np.array(matplotlib.colors.to_rgb(colour_)) * 255 - crash) > 100, colour_


def test_a_method_with_other_settings_is_named_after_it_and_drawn_in_the_settings_colour():
    assert label("dagger_beta0.5_linear", "dagger") == "DAgger beta0.5 linear"
    assert colour("dagger_beta0.5_linear") == SETTINGS_COLOUR and colour("dagger") == COLOURS["dagger"]


def dash_pattern(linestyle):
    """A matplotlib line style as drawn, (offset, on-off pattern): "solid" and (0, ()) alike."""
    import matplotlib.lines

    return matplotlib.lines.Line2D([], [], linestyle=linestyle)._unscaled_dash_pattern


@pytest.mark.parametrize("rounds", [DAGGER.rounds, DAGGER_FLOW_NEAR_DRIFT.rounds])
def test_every_method_every_round_and_the_expert_have_their_own_colour_and_line_style(rounds):
    looks = {**{method: style(method) for method in METHODS}, "other settings": style("dagger_beta0.5_linear"),
             "expert": EXPERT_STYLE, "marks": MARKS,
             **{f"round {r}": round_style(r, rounds) for r in range(1, rounds)}}
    assert round_style(rounds, rounds) == style("dagger"), "DAgger's last round is DAgger"
    for what, key in (("colour", lambda look: matplotlib.colors.to_hex(look["color"])),
                      ("line style", lambda look: dash_pattern(look["linestyle"]))):
        seen = {}
        for name, look in looks.items():
            assert key(look) not in seen, (f"{name} and {seen[key(look)]} share a {what}: "
                                           f"experiments/palette.py's STYLES, COLOURS or round_style")
            seen[key(look)] = name
    crash = np.array(matplotlib.colors.to_rgb(CRASH)) * 255
    for r in range(1, rounds):
        far = np.linalg.norm(np.array(matplotlib.colors.to_rgb(round_style(r, rounds)["color"])) * 255 - crash)
        assert far > 100, f"round {r} looks like the crash red"


def test_the_expert_is_drawn_above_every_line_band_and_bar_and_under_the_legends():
    import matplotlib.legend
    import matplotlib.lines
    import matplotlib.patches

    above = max(matplotlib.lines.Line2D.zorder, matplotlib.patches.Patch.zorder)
    assert above < EXPERT_STYLE["zorder"] < matplotlib.legend.Legend.zorder, (
        "experiments/palette.py's EXPERT_STYLE: its zorder must lie above the lines' and under the legends'")
