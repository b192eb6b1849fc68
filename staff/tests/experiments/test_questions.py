"""The study guide's questions, measured (experiments/questions.py): the figures --plot
draws from what bench_questions recorded, and the measures themselves on tiny inputs."""

import json

import numpy as np
import pytest

from support import has_colour
from experiments import questions
from experiments.palette import COLOURS, CRASH
from experiments.results import summarise, with_episode_ci, write_results
from experiments.results_plots import make_plots
from provided.chunks import ACTION_CHUNK
from provided.settings import DAGGER, FLOW, Run


def write(tmp_path, run_name, difficulty, means_by_seed, rounds=1):
    rows = [with_episode_ci({"round": rounds, "mean": m, "std": 30.0, "n_episodes": 100,
                             "n_samples": 0}, seed) for seed, m in enumerate(means_by_seed)]
    write_results(tmp_path / f"{run_name}_{difficulty}.txt",
                  {"method": run_name, "env": difficulty, "seed": "0 1"}, rows + summarise(rows))


def test_plot_draws_the_replan_sweep_of_each_run_from_its_results_files(tmp_path, capsys):
    means = [400 + 100 * i for i in range(len(questions.REPLAN_INTERVALS))]
    for k, mean in zip(questions.REPLAN_INTERVALS, means):
        # At EXECUTE_STEPS the run's own file, named as its results are (Run.name).
        write(tmp_path, Run("bc_flow", FLOW, execute_steps=k).name, "hard", [mean, mean - 10])
        write(tmp_path, Run("dagger", DAGGER, execute_steps=k).name, "drift", [mean, mean + 5],
              rounds=5)
    assert make_plots(tmp_path) == 0
    out = capsys.readouterr().out
    hard, drift = tmp_path / "replan_hard.png", tmp_path / "replan_drift.png"
    assert str(hard) in out and str(drift) in out
    assert has_colour(hard, COLOURS["bc_flow"]) and has_colour(drift, COLOURS["dagger"])
    assert not has_colour(drift, COLOURS["bc_det"]), "a run with no sweep is not drawn"
    assert not has_colour(hard, CRASH)
    curves = questions.replan_curves(tmp_path, "drift")
    assert list(curves["dagger"][0]) == list(questions.REPLAN_INTERVALS)
    assert list(curves["dagger"][1]) == [mean + 2.5 for mean in means]


def curve(eps, alive=None):
    t = list(range(0, questions.TIME_BIN * len(eps), questions.TIME_BIN))
    return {"t": t, "eps": list(eps), "dist": [0.01 * i for i in range(len(eps))],
            "alive": alive or [1.0] * len(eps)}


def test_the_growth_exponent_is_1_for_a_flat_error_and_2_for_a_linear_one():
    assert questions.growth_exponent(curve([0.01] * 40)) == pytest.approx(1, abs=1e-9)
    assert questions.growth_exponent(curve([0.01 * (i + 0.5) for i in range(40)])) \
        == pytest.approx(2, abs=0.05)
    assert questions.growth_exponent(curve([0.01] * 40, [1.0] * 2 + [0.1] * 38)) is None, \
        "bins with under a fifth of the episodes alive do not count"


def test_plot_draws_the_compounding_record_and_names_a_corrupt_one(tmp_path, capsys):
    record = {"env": "drift", "seed": 0, "episodes": 20,
              "runs": {"bc_det": curve([0.01 * i for i in range(30)]),
                       "dagger round 5": curve([0.01] * 30)}}
    questions.write_compounding(tmp_path, "drift", record)
    write(tmp_path, "bc_reg", "drift", [250])  # --plot needs one results file to start
    assert make_plots(tmp_path) == 0
    figure = tmp_path / "compounding_drift.png"
    assert str(figure) in capsys.readouterr().out
    assert has_colour(figure, COLOURS["bc_det"]) and has_colour(figure, COLOURS["dagger"])
    (tmp_path / "compounding_drift.json").write_text("{not json")
    figure.unlink()
    assert make_plots(tmp_path) == 0
    assert "skipping the compounding figure" in capsys.readouterr().err and not figure.exists()


def test_the_compounding_curves_measure_against_the_deterministic_expert():
    from provided.policy import ChunkPolicy
    import torch

    class Still(ChunkPolicy):
        def predict(self, states):
            return torch.full((len(states), ACTION_CHUNK), 0.5)

    measured = questions.compounding(Still(), "hard", range(2), 0.005, "cpu")
    states, actions = questions.executed_episodes(Still(), "hard", range(2), 0.005, "cpu")
    assert [len(s) for s in states] == [238, 238] and (np.concatenate(actions) == 0.5).all()
    det, _ = questions.expert_along(states[0], "hard")
    first = ((0.5 - det[:questions.TIME_BIN]) ** 2).mean()
    other, _ = questions.expert_along(states[1], "hard")
    both = (first + ((0.5 - other[:questions.TIME_BIN]) ** 2).mean()) / 2
    assert measured["eps"][0] == pytest.approx(both)
    assert measured["alive"][0] == 1.0 and measured["t"][-1] == 220
    json.dumps(measured)  # recorded as JSON


def test_label_sides_tell_the_coin_from_a_label_that_follows_the_state():
    rng = np.random.default_rng(0)
    y = rng.uniform(0.3, 0.7, 400).astype(np.float32)
    states = np.stack([y, np.full(400, 0.72), np.full(400, 0.28), np.full(400, 0.1)], 1)
    coin = np.where(rng.random(400) < 0.5, 0.72, 0.28)[:, None].repeat(20, 1)
    near = np.where(y > 0.5, 0.72, 0.28)[:, None].repeat(20, 1)
    upper = np.full((400, 20), 0.72)
    sides = {name: questions.label_sides(states, labels)
             for name, labels in (("coin", coin), ("near", near), ("upper", upper))}
    assert sides["near"]["up_if_high"] == 1 and sides["near"]["up_if_low"] == 0
    assert sides["near"]["unreachable"] == 0
    assert 0.35 < sides["coin"]["up_if_high"] < 0.65 and 0.35 < sides["coin"]["up_if_low"] < 0.65
    assert sides["upper"]["up_if_low"] == 1 and sides["upper"]["unreachable"] > 0.2
    far = states.copy()
    far[:, 3] = 0.5
    assert questions.label_sides(far, upper) is None, "nothing committed"
