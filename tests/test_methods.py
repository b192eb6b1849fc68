"""The ablations and checkpoint/resume behaviour of provided/methods.py and dagger_runs.py."""

import numpy as np
import pytest

import torch

import dagger
import main
from dagger import DeterministicExpert
from env.flappy import FlappyBirdEnv
from expert import Expert
from provided import dagger_runs, methods
from provided.mixing import ExpertMixing
from provided.results import read_results
from provided.settings import settings_for

TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "5", "--episodes-per-round", "2", "--rounds", "4"]
TINY_RUN = dict(rounds=3, demo_episodes=2, episodes_per_round=2, eval_episodes=2,
                pipe_speed=0.005, seed=0, device="cpu", steps=5, steps_per_round=5,
                batch_size=256, lr=3e-3, lr_per_round=1.5e-3)


def variant(**kwargs):
    return dagger_runs.run_dagger_variant("hard", **{**TINY_RUN, **kwargs})


@pytest.fixture
def relabel_calls(monkeypatch):
    """Record, for every rollout_and_relabel call, what the student code would find under
    the names it looks up (dagger.DeterministicExpert, dagger.FlappyBirdEnv), and its size."""
    calls = []
    real = dagger.rollout_and_relabel

    def spy(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device):
        result = real(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device)
        calls.append({"env": dagger.FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed),
                      "expert": dagger.DeterministicExpert(), "n": len(result[0])})
        return result

    monkeypatch.setattr(dagger, "rollout_and_relabel", spy)
    return calls


def test_run_dagger_variant_with_no_variant_gives_run_dagger_rows():
    torch.manual_seed(0)
    homework = dagger.run_dagger("hard", **TINY_RUN)
    torch.manual_seed(0)
    assert variant() == homework, "main.py's DAgger loop must give the homework loop's rows"


def test_dagger_relabels_with_the_deterministic_expert_and_aggregates(relabel_calls):
    rows = variant()
    assert all(type(c["expert"]) is DeterministicExpert for c in relabel_calls)
    assert rows[2]["n_samples"] == rows[0]["n_samples"] + sum(c["n"] for c in relabel_calls)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"


def test_dagger_stochastic_relabels_with_the_random_expert(relabel_calls):
    variant(labeller="stochastic")
    assert relabel_calls and all(isinstance(c["expert"], Expert) for c in relabel_calls)


def test_stochastic_labels_do_not_depend_on_how_many_labellers_student_code_makes():
    env = FlappyBirdEnv("hard")
    states = [env.reset(seed=s)[0] for s in range(40)]
    one = dagger_runs.StochasticLabeller(seed=7)
    shared = []
    for s in states:
        one.reset()
        shared.append(one.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    fresh = []
    for s in states:
        labeller = dagger_runs.StochasticLabeller(seed=7)
        labeller.reset()
        fresh.append(labeller.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    assert shared == fresh
    assert len({round(x, 3) for x in shared}) == 2, "the coin still picks either gap"


def test_dagger_noagg_replaces_the_data_each_round(relabel_calls):
    rows = variant(aggregate=False)
    assert [r["n_samples"] for r in rows[1:]] == [c["n"] for c in relabel_calls]


def test_beta_mixes_the_expert_into_rollouts_on_its_schedule(relabel_calls):
    variant(beta=0.8, beta_schedule="linear", rounds=4)
    betas = [c["env"].beta if isinstance(c["env"], ExpertMixing) else 0.0 for c in relabel_calls]
    assert betas == pytest.approx([0.8, 0.8 * 2 / 3, 0.8 / 3])


def test_guide_style_empty_rounds_are_absorbed_where_data_is_aggregated(monkeypatch):
    # The study guide's rollout_and_relabel returns arrays of shape (0,) when no episode is
    # long enough for a window; the framework, not the student, must cope.
    monkeypatch.setattr(dagger, "rollout_and_relabel",
                        lambda *args: (np.array([], np.float32), np.array([], np.float32)))
    rows = variant()
    assert [r["n_samples"] for r in rows] == [rows[0]["n_samples"]] * 3


@pytest.mark.parametrize("difficulty, command", [("hard", "height"), ("drift", "speed")])
def test_bc_det_demonstrations_come_from_the_deterministic_expert(monkeypatch, difficulty,
                                                                   command):
    experts = []
    real = methods.collect_expert_data
    monkeypatch.setattr(methods, "collect_expert_data",
                        lambda *a, expert=None, **k: experts.append(expert) or real(*a, expert=expert, **k))
    settings = settings_for("bc_det", {"demo_episodes": 1, "steps": 2, "eval_episodes": 1})
    methods.run_method("bc_det", difficulty, 0, settings, "cpu", 0.005)
    assert type(experts[0]) is DeterministicExpert and experts[0].command == command


def run_main(tmp_path, *extra):
    return main.main(["--method", "dagger", "--results-dir", str(tmp_path), *TINY_DAGGER, *extra])


def test_resumed_dagger_run_equals_an_uninterrupted_one(tmp_path, monkeypatch):
    real = methods.run_dagger_variant

    def killed_after_round_2(*args, on_round, **kwargs):
        def stop(row, state):
            on_round(row, state)
            if row["round"] == 2:
                raise KeyboardInterrupt
        return real(*args, on_round=stop, **kwargs)

    monkeypatch.setattr(methods, "run_dagger_variant", killed_after_round_2)
    assert run_main(tmp_path / "a") == 130
    assert len(read_results(tmp_path / "a" / "dagger_hard.txt").rows) == 2
    monkeypatch.setattr(methods, "run_dagger_variant", real)
    resumed = []
    monkeypatch.setattr(methods, "run_dagger_variant", lambda *a, resume, **k: resumed.append(resume["round"])
                        or real(*a, resume=resume, **k))
    assert run_main(tmp_path / "a", "--resume") == 0
    assert resumed == [2], "the run continues after round 2, it does not start over"
    monkeypatch.setattr(methods, "run_dagger_variant", real)
    assert run_main(tmp_path / "b") == 0
    a = read_results(tmp_path / "a" / "dagger_hard.txt")
    b = read_results(tmp_path / "b" / "dagger_hard.txt")
    assert list(a.column("round")) == [1, 2, 3, 4]
    np.testing.assert_array_equal(a.rows, b.rows)


def test_resume_with_other_settings_is_a_one_line_error(tmp_path, capsys):
    assert run_main(tmp_path) == 0
    assert run_main(tmp_path, "--resume", "--eval-episodes", "3") == 1
    err = capsys.readouterr().err
    assert "dagger_hard_seed0_round4.pt" in err and "settings" in err and "Traceback" not in err


def test_corrupt_checkpoint_on_resume_is_a_one_line_error(tmp_path, capsys):
    assert run_main(tmp_path) == 0
    (tmp_path / "checkpoints" / "dagger_hard_seed0_round4.pt").write_bytes(b"junk")
    assert run_main(tmp_path, "--resume") == 1
    assert "not a readable checkpoint" in capsys.readouterr().err


def test_fresh_run_drops_the_old_runs_rounds(tmp_path):
    assert run_main(tmp_path) == 0
    assert run_main(tmp_path, "--rounds", "2") == 0
    saved = sorted(p.name for p in (tmp_path / "checkpoints").glob("dagger_hard_seed0_round*.pt"))
    assert saved == ["dagger_hard_seed0_round1.pt", "dagger_hard_seed0_round2.pt"], (
        "rounds 3 and 4 of the earlier run must not survive to be resumed into")


@pytest.mark.parametrize("labeller", ["deterministic", "stochastic"])
def test_drift_labellers_command_speeds_even_when_built_without_arguments(relabel_calls, labeller):
    # The guide's code makes DeterministicExpert() with no arguments inside rollout_episode.
    dagger_runs.run_dagger_variant("drift", **{**TINY_RUN, "rounds": 2}, labeller=labeller)
    experts = [c["expert"] for c in relabel_calls]
    assert experts and all(e.command == "speed" for e in experts), (
        "a DeterministicExpert() made inside student code must command speeds on drift")
    assert all(isinstance(e, DeterministicExpert if labeller == "deterministic" else Expert)
               for e in experts)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"
    assert DeterministicExpert().command == "height", "easy and hard keep height experts"


def test_drift_gives_dagger_its_own_defaults_and_the_command_line_still_wins():
    hard, drift = settings_for("dagger", {}, "hard"), settings_for("dagger", {}, "drift")
    assert drift["episodes_per_round"] > hard["episodes_per_round"]
    assert drift["steps_per_round"] > hard["steps_per_round"]
    assert settings_for("dagger", {"episodes_per_round": 3}, "drift")["episodes_per_round"] == 3
    assert settings_for("bc_reg", {}, "drift") == settings_for("bc_reg", {}, "hard")
