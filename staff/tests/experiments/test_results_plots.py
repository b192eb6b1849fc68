"""`python main.py --plot` (experiments/results_plots.py): what it draws from the results files."""

from support import figure_faults, has_colour, keep_figures
from experiments.palette import COLOURS, CRASH, SETTINGS_COLOUR, colour
from experiments.results_plots import ABLATION_RUN_NAMES, make_plots
from experiments.results import with_episode_ci, write_results
from provided.settings import DAGGER_METHODS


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
    assert not has_colour(comparison, SETTINGS_COLOUR), "no colour for a method that is not there"
    assert not has_colour(comparison, CRASH) and not has_colour(curve, CRASH), "red is for crashes"
    assert str(comparison) in capsys.readouterr().out


def test_the_ablations_draw_every_run_in_its_colour_and_none_in_red(tmp_path):
    for run_name, method in ABLATION_RUN_NAMES.items():
        write(tmp_path, run_name, "hard", [250, 600, 990] if method in DAGGER_METHODS else [250])
    assert make_plots(tmp_path) == 0
    ablations = tmp_path / "ablations_hard.png"
    for run_name in ABLATION_RUN_NAMES:
        assert has_colour(ablations, colour(run_name)), run_name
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


def test_the_axes_stop_at_1000_and_the_labels_say_what_is_clipped_and_what_bc_is(tmp_path,
                                                                               monkeypatch):
    import experiments.results_plots as results_plots
    from provided.settings import to_json, settings_for

    figures = {}
    monkeypatch.setattr(results_plots, "save_figure",
                        lambda fig, path: figures.setdefault(path.name, fig))
    write(tmp_path, "dagger", "hard", [250, 600, 990])
    rows = [with_episode_ci({"round": 1, "mean": 250.0, "std": 30.0, "n_episodes": 100,
                             "n_samples": 100}, 0)]
    bc = settings_for("bc_reg", {"steps": 700}, "hard")
    write_results(tmp_path / "bc_reg_hard.txt",
                  {"method": "bc_reg", "env": "hard", "seed": "0", "settings": to_json(bc)}, rows)
    assert make_plots(tmp_path) == 0
    assert figures["comparison_hard.png"].axes[0].get_ylim()[1] == 1000
    labels = [" ".join(t.get_text().split())  # one line, however it is broken
              for t in figures["dagger_curve_hard.png"].axes[0].get_legend().get_texts()]
    assert any("clipped at 1000" in t for t in labels), labels
    assert any(f"bc_reg run ({bc.demo_episodes} demonstrations, {bc.steps} steps)" in t
               for t in labels), labels
