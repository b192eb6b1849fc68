"""`python main.py --plot` (provided/runs/results_plots.py): what it draws from the results files."""

from conftest import has_colour
from provided.runs.palette import COLOURS, CRASH, VARIANT_COLOUR, colour
from provided.runs.results_plots import RUNS, make_plots
from provided.runs.results import with_episode_ci, write_results
from provided.settings import DAGGER_VARIANTS


def write(tmp_path, method, difficulty, means):
    rows = [with_episode_ci({"round": r + 1, "mean": m, "std": 30.0, "n_episodes": 100,
                             "n_samples": 100 * (r + 1)}, 0) for r, m in enumerate(means)]
    write_results(tmp_path / f"{method}_{difficulty}.txt",
                  {"method": method, "env": difficulty, "seed": "0"}, rows)


def test_the_comparison_draws_each_methods_bar_in_its_colour(tmp_path, capsys):
    write(tmp_path, "bc_reg", "hard", [250])
    write(tmp_path, "bc_flow", "hard", [990])
    write(tmp_path, "dagger", "hard", [250, 600, 990])
    assert make_plots(tmp_path) == 0
    comparison, curve = tmp_path / "comparison_hard.png", tmp_path / "dagger_curve_hard.png"
    for method in ("bc_reg", "bc_flow", "dagger"):
        assert has_colour(comparison, COLOURS[method]), method
    assert has_colour(curve, COLOURS["dagger"]) and has_colour(curve, COLOURS["bc_reg"])
    assert not has_colour(comparison, VARIANT_COLOUR), "no colour for a method that is not there"
    assert not has_colour(comparison, CRASH) and not has_colour(curve, CRASH), "red is for crashes"
    assert str(comparison) in capsys.readouterr().out


def test_the_ablations_draw_every_run_in_its_colour_and_none_in_red(tmp_path):
    for run, method in RUNS.items():
        write(tmp_path, run, "hard", [250, 600, 990] if method in DAGGER_VARIANTS else [250])
    assert make_plots(tmp_path) == 0
    ablations = tmp_path / "ablations_hard.png"
    for run in RUNS:
        assert has_colour(ablations, colour(run)), run
    assert not has_colour(ablations, CRASH), "red is for crashes"


def test_plot_reports_the_files_it_wrote_and_not_the_runs_it_did_not_find(tmp_path, capsys):
    write(tmp_path, "bc_reg", "easy", [990])
    assert make_plots(tmp_path) == 0
    comparison = tmp_path / "comparison_easy.png"
    assert capsys.readouterr().out == f"wrote {comparison}\n"
    assert has_colour(comparison, COLOURS["bc_reg"]), "a success is not drawn in red"
    assert not has_colour(comparison, CRASH)


def test_plot_with_no_results_draws_nothing_and_says_what_to_run(tmp_path, capsys):
    assert make_plots(tmp_path) == 1
    assert "no results" in capsys.readouterr().out and not list(tmp_path.iterdir())
