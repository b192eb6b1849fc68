"""Every figure's palette, line styles and names: a method has one colour and one line
style everywhere, DAgger's rounds one each too, the expert is black and drawn on top of
everything else, and red means a crash. Read by every figure (results_plots.py,
records_plots.py, questions.py) and the replays (replays.py: its figures and the GIF).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.colors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from provided.files import write_atomically  # noqa: E402

LABELS = {"bc_reg": "BC regression", "bc_flow": "flow matching", "dagger": "DAgger",
          "bc_det": "BC, deterministic expert", "dagger_stochastic": "DAgger, random expert",
          "dagger_noagg": "DAgger, no aggregation", "dagger_flow": "flow DAgger, random expert",
          "dagger_flow_det": "flow DAgger, deterministic expert",
          "dagger_flow_near": "flow DAgger, nearer gap"}
# One colour per method in every figure: Okabe and Ito's colour-blind-safe palette without
# its vermilion (red marks crashes, nothing else), its black (the expert's) and its yellow
# (faint on white), and indigo, olive, teal, purple and sand from Paul Tol's to make up the
# number. The three baselines, side by side in the README's figures, take three hues that
# no one confuses: orange, green and blue.
COLOURS = {"bc_reg": "#E69F00", "bc_flow": "#009E73", "dagger": "#0072B2",
           "bc_det": "#CC79A7", "dagger_stochastic": "#56B4E9", "dagger_noagg": "#332288",
           "dagger_flow": "#44AA99", "dagger_flow_det": "#AA4499", "dagger_flow_near": "#DDCC77"}
# And one line style per method, so that a line is told apart without its colour: DAgger's
# solid, every other one a dash pattern (matplotlib's (offset, (on, off, ...)), in line
# widths), none of them a long dash and dots, which DAgger's earlier rounds are (round_style).
STYLES = {"bc_reg": (0, (1, 1)), "bc_flow": (0, (6, 2)), "dagger": "solid",
          "bc_det": (0, (10, 2, 3, 2)), "dagger_stochastic": (0, (2.5, 1)),
          "dagger_noagg": (0, (10, 3)), "dagger_flow": (0, (4, 1.5, 4, 5)),
          "dagger_flow_det": (0, (1, 1, 1, 4)), "dagger_flow_near": (0, (10, 2, 3, 2, 3, 2))}
SETTINGS_COLOUR = "#999933"  # a method run with other settings (DAgger with beta)
SETTINGS_STYLE = (0, (6, 6))
EXPERT = "black"            # the expert, and the 1000 steps it survives, in every figure
CRASH = "#D62728"           # crash marks, and nothing else
# The expert's lines: black short dashes above every other line and band (matplotlib draws
# lines at zorder 2, its legends at 5), so the others show through the gaps where they
# reach the expert's 1000 steps.
EXPERT_STYLE = {"color": EXPERT, "linestyle": (0, (2, 2)), "zorder": 4}
# Grey dots mark where something happens along the x-axis (a DAgger round starts, a
# double-gap pipe arrives), behind the data.
MARKS = {"color": "grey", "linestyle": (0, (1, 3)), "linewidth": 1}
# How pale DAgger's first round is (its share of white); the later rounds darken evenly to
# DAgger's own colour in its last.
FIRST_ROUND_WHITE = 0.6


def style(run_name: str) -> dict:
    """A run name's colour and line style, as matplotlib keywords: its method's, or the
    SETTINGS ones where it adds to it (other settings, as DAgger with beta, or another
    re-plan interval)."""
    return {"color": colour(run_name), "linestyle": STYLES.get(run_name, SETTINGS_STYLE)}


def round_style(dagger_round: int, rounds: int) -> dict:
    """DAgger's round `dagger_round` of `rounds`: its colour and line style, as matplotlib
    keywords. The last round is DAgger's (style("dagger")); an earlier one is a paler blue,
    the paler the earlier, drawn as a dash and one dot per round ("-.", "-..", ...)."""
    if dagger_round == rounds:
        return style("dagger")
    white = FIRST_ROUND_WHITE * (rounds - dagger_round) / (rounds - 1)
    blue = np.array(matplotlib.colors.to_rgb(COLOURS["dagger"]))
    return {"color": matplotlib.colors.to_hex(blue + (1 - blue) * white),
            "linestyle": (0, (4, 1.5) + (1, 1.5) * dagger_round)}


def label(run_name: str, method: str) -> str:
    """A run name in figures: its method's, plus what the run name adds to it ("DAgger
    beta0.5 linear")."""
    return LABELS[method] + run_name[len(method):].replace("_", " ")


def colour(run_name: str) -> str:
    """A run name's colour (style's)."""
    return COLOURS.get(run_name, SETTINGS_COLOUR)


def legend_outside(ax, **kwargs):
    """`ax`'s legend right of its axes, off the data, each line in it opaque (a faded line's
    colour is hard to match) and long enough to show its dash pattern; `kwargs` go to
    ax.legend."""
    legend = ax.legend(**{"loc": "upper left", "bbox_to_anchor": (1.02, 1), "borderaxespad": 0,
                          "fontsize": "x-small", "handlelength": 5, **kwargs})
    for line in legend.get_lines():
        line.set_alpha(1)
    return legend


def save_figure(fig, path: Path, tight: bool = True) -> None:
    """Save a figure as a PNG, atomically, and close it (laid out tight unless it was made
    with layout="constrained": colourbars, which tight_layout cannot place, or panels whose
    legends differ in width, to which tight_layout gives the same space)."""
    if tight:
        fig.tight_layout()
    write_atomically(path, lambda f: fig.savefig(f, format="png", dpi=100), binary=True)
    plt.close(fig)
