"""`python main.py --plot`'s figures of the runs' records (experiments/records_plots.py):
the training loss and the survival curve, drawn from what the results files record."""

import numpy as np

from support import figure_faults, has_colour, keep_figures
from env.flappy import DOUBLE_GAP_PIPE, OFF_SCREEN, SURVIVED
from experiments.palette import COLOURS, CRASH
from experiments.records_plots import ROUND_STARTS, episodes, loss_curve, still_flying
from experiments.results import read_results, with_episode_ci, write_results
from experiments.results_plots import make_plots
from provided.settings import DAGGER


def recorded_row(seed, dagger_round, lengths, ends, loss_steps, loss):
    lengths = np.asarray(lengths, dtype=float)
    row = {"round": dagger_round, "mean": lengths.mean(), "std": lengths.std(),
           "n_episodes": len(lengths), "n_samples": 100 * dagger_round}
    return {**with_episode_ci(row, seed), "lengths": list(lengths), "ends": list(ends),
            "loss_steps": loss_steps, "loss": loss}


def write_results_files(tmp_path):
    """bc_reg (one round, all at the wall) and dagger (round 1 at the wall, round 2 safe)."""
    wall = ([238, 238, 238, 600], [DOUBLE_GAP_PIPE] * 3 + [OFF_SCREEN])
    safe = ([1000] * 4, [SURVIVED] * 4)
    write_results(tmp_path / "bc_reg_hard.txt", {"method": "bc_reg", "env": "hard", "seed": "0"},
                  [recorded_row(0, 1, *wall, [10, 20], [0.6, 0.1])])
    write_results(tmp_path / "dagger_hard.txt", {"method": "dagger", "env": "hard", "seed": "0"},
                  [recorded_row(0, 1, *wall, [10, 20], [0.5, 0.25]),
                   recorded_row(0, 2, *safe, [5, 10], [0.3, 0.2])])


def test_dagger_s_trainings_are_drawn_one_after_another_from_their_records(tmp_path):
    write_results_files(tmp_path)
    steps, loss, starts = loss_curve(read_results(tmp_path / "dagger_hard.txt"), 0)
    assert steps.tolist() == [10, 20, 25, 30] and loss.tolist() == [0.5, 0.25, 0.3, 0.2]
    assert starts == [20], "round 2's retraining starts where round 1's training ended"


def test_the_survival_curve_counts_crashes_and_never_survivors():
    flying = still_flying(np.array([238.0, 238, 600, 1000]),
                          np.array([DOUBLE_GAP_PIPE, DOUBLE_GAP_PIPE, OFF_SCREEN, SURVIVED]))
    assert flying[0] == flying[237] == 1 and flying[238] == flying[599] == 0.5
    assert flying[600] == flying[1000] == 0.25


def test_the_plots_draw_each_method_in_its_colour_from_the_recorded_episodes(tmp_path):
    write_results_files(tmp_path)
    assert make_plots(tmp_path) == 0
    lengths, ends = episodes(read_results(tmp_path / "dagger_hard.txt"), 2)
    assert lengths.tolist() == [1000] * 4 and set(ends) == {SURVIVED}
    for name in ("training_hard.png", "survival_hard.png"):
        assert has_colour(tmp_path / name, COLOURS["bc_reg"]), name
        assert has_colour(tmp_path / name, COLOURS["dagger"]), name
        assert not has_colour(tmp_path / name, CRASH), "red is for crash marks"


def test_files_without_records_get_no_training_or_survival_figure(tmp_path):
    write_results(tmp_path / "bc_reg_hard.txt", {"method": "bc_reg", "env": "hard", "seed": "0"},
                  [with_episode_ci({"round": 1, "mean": 240.0, "std": 3.0, "n_episodes": 100,
                                    "n_samples": 100}, 0)])
    assert make_plots(tmp_path) == 0
    assert not (tmp_path / "training_hard.png").exists()
    assert not (tmp_path / "survival_hard.png").exists()


def test_every_round_is_named_the_jump_explained_the_legends_off_the_data_the_expert_on_top(
        tmp_path, monkeypatch):
    figures = keep_figures(monkeypatch)
    write_results_files(tmp_path)
    wall = ([238, 238, 238, 600], [DOUBLE_GAP_PIPE] * 3 + [OFF_SCREEN])
    write_results(tmp_path / "dagger_hard.txt", {"method": "dagger", "env": "hard", "seed": "0"},
                  [recorded_row(0, r, *wall, [10, 20], [0.5 / r, 0.25 / r])
                   for r in range(1, DAGGER.rounds + 1)])
    write_results(tmp_path / "bc_flow_hard.txt", {"method": "bc_flow", "env": "hard", "seed": "0"},
                  [recorded_row(0, 1, *wall, [10, 20], [0.6, 0.1])])
    assert make_plots(tmp_path) == 0
    for name in ("training_hard.png", "survival_hard.png"):
        assert not figure_faults(figures[name]), (f"{name}: {figure_faults(figures[name])}: "
                                                  f"experiments/records_plots.py")
    legend = [t.get_text() for t in figures["survival_hard.png"].axes[0].get_legend().get_texts()]
    for r in range(1, DAGGER.rounds + 1):
        assert any(f"DAgger round {r}" in text for text in legend), (r, legend)
    training = [t.get_text() for t in figures["training_hard.png"].axes[0].get_legend().get_texts()]
    assert ROUND_STARTS in training, "the loss plot's legend says why DAgger's loss jumps"
