"""`python main.py --plot` (provided/runs/plots.py): what it draws from the results files."""

import imageio.v3 as iio
import matplotlib.colors
import numpy as np

from provided.runs.plots import COLOURS, make_plots
from provided.runs.results import with_episode_ci, write_results


def write(tmp_path, method, difficulty, means):
    rows = [with_episode_ci({"round": r + 1, "mean": m, "std": 30.0, "n_episodes": 100,
                             "n_samples": 100 * (r + 1)}, 0) for r, m in enumerate(means)]
    write_results(tmp_path / f"{method}_{difficulty}.txt",
                  {"method": method, "env": difficulty, "seed": "0"}, rows)


def has_colour(path, colour, tolerance=12) -> bool:
    """Whether the PNG has pixels of this matplotlib colour (bars and lines are solid)."""
    image = iio.imread(path)[..., :3].astype(int)
    want = np.array(matplotlib.colors.to_rgb(colour)) * 255
    return bool((np.abs(image - want).max(axis=-1) <= tolerance).any())


def test_the_comparison_draws_each_methods_bar_in_its_colour(tmp_path, capsys):
    write(tmp_path, "bc_reg", "hard", [250])
    write(tmp_path, "bc_flow", "hard", [990])
    write(tmp_path, "dagger", "hard", [250, 600, 990])
    assert make_plots(tmp_path) == 0
    comparison, curve = tmp_path / "comparison_hard.png", tmp_path / "dagger_curve_hard.png"
    for method in ("bc_reg", "bc_flow", "dagger"):
        assert has_colour(comparison, COLOURS[method]), method
    assert has_colour(curve, COLOURS["dagger"])
    assert not has_colour(comparison, "tab:olive"), "no colour for a method that is not there"
    assert str(comparison) in capsys.readouterr().out


def test_plot_with_no_results_draws_nothing_and_says_what_to_run(tmp_path, capsys):
    assert make_plots(tmp_path) == 1
    assert "no results" in capsys.readouterr().out and not list(tmp_path.iterdir())


def test_plot_reports_the_files_it_wrote_and_not_the_runs_it_did_not_find(tmp_path, capsys):
    write(tmp_path, "bc_reg", "easy", [990])
    assert make_plots(tmp_path) == 0
    assert capsys.readouterr().out == f"wrote {tmp_path / 'comparison_easy.png'}\n"
