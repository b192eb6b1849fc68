"""Every figure's palette and names (experiments/palette.py)."""

import matplotlib.colors
import numpy as np

from experiments.palette import COLOURS, CRASH, LABELS, SETTINGS_COLOUR, colour, label
from provided.settings import METHODS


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
