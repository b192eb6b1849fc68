"""The ablations and checkpoint/resume behaviour of methods.py and run_dagger."""

import numpy as np
import pytest

import dagger
import main
from provided import methods
from dagger import DeterministicExpert
from expert import Expert
from provided.mixing import ExpertMixing
from provided.results import read_results

TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "5", "--episodes-per-round", "2", "--rounds", "4"]
TINY_RUN = dict(rounds=3, demo_episodes=2, episodes_per_round=2, eval_episodes=2, steps=5,
                steps_per_round=5)


@pytest.fixture
def relabel_calls(monkeypatch):
    """Record the env, expert and result of every rollout_and_relabel call of run_dagger."""
    calls = []

    def spy(*args, **kwargs):
        result = dagger.__dict__["_real_relabel"](*args, **kwargs)
        calls.append({"env": kwargs["env"], "expert": kwargs["expert"], "n": len(result[0])})
        return result

    monkeypatch.setitem(dagger.__dict__, "_real_relabel", dagger.rollout_and_relabel)
    monkeypatch.setattr(dagger, "rollout_and_relabel", spy)
    return calls


def test_dagger_relabels_with_the_deterministic_expert_and_aggregates(relabel_calls):
    rows = dagger.run_dagger("hard", **TINY_RUN)
    assert all(type(c["expert"]) is DeterministicExpert for c in relabel_calls)
    assert rows[2]["n_samples"] == rows[0]["n_samples"] + sum(c["n"] for c in relabel_calls)


def test_dagger_stochastic_relabels_with_the_random_expert(relabel_calls):
    dagger.run_dagger("hard", labeller="stochastic", **TINY_RUN)
    assert relabel_calls and all(type(c["expert"]) is Expert for c in relabel_calls)


def test_dagger_noagg_replaces_the_data_each_round(relabel_calls):
    rows = dagger.run_dagger("hard", aggregate=False, **TINY_RUN)
    assert [r["n_samples"] for r in rows[1:]] == [c["n"] for c in relabel_calls]


def test_beta_mixes_the_expert_into_rollouts_on_its_schedule(relabel_calls):
    dagger.run_dagger("hard", beta=0.8, beta_schedule="linear", **{**TINY_RUN, "rounds": 4})
    betas = [c["env"].beta if isinstance(c["env"], ExpertMixing) else 0.0 for c in relabel_calls]
    assert betas == pytest.approx([0.8, 0.8 * 2 / 3, 0.8 / 3])
    assert all(c["env"].expert is not c["expert"] for c in relabel_calls), (
        "the driving expert must be its own instance, not the labeller")


def test_bc_det_demonstrations_come_from_the_deterministic_expert(monkeypatch):
    experts = []
    real = methods.collect_expert_data
    monkeypatch.setattr(methods, "collect_expert_data",
                        lambda *a, expert=None, **k: experts.append(expert) or real(*a, expert=expert, **k))
    settings = methods.settings_for("bc_det", {"demo_episodes": 1, "steps": 2, "eval_episodes": 1})
    methods.run_method("bc_det", "hard", 0, settings, "cpu", 0.005)
    assert type(experts[0]) is DeterministicExpert


def run_main(tmp_path, *extra):
    return main.main(["--method", "dagger", "--results-dir", str(tmp_path), *TINY_DAGGER, *extra])


def test_resumed_dagger_run_equals_an_uninterrupted_one(tmp_path, monkeypatch):
    real = methods.run_dagger

    def killed_after_round_2(*args, on_round, **kwargs):
        def stop(row, state):
            on_round(row, state)
            if row["round"] == 2:
                raise KeyboardInterrupt
        return real(*args, on_round=stop, **kwargs)

    monkeypatch.setattr(methods, "run_dagger", killed_after_round_2)
    assert run_main(tmp_path / "a") == 130
    assert len(read_results(tmp_path / "a" / "dagger_hard.txt").rows) == 2
    monkeypatch.setattr(methods, "run_dagger", real)
    resumed = []
    monkeypatch.setattr(methods, "run_dagger", lambda *a, resume, **k: resumed.append(resume["round"])
                        or real(*a, resume=resume, **k))
    assert run_main(tmp_path / "a", "--resume") == 0
    assert resumed == [2], "the run continues after round 2, it does not start over"
    monkeypatch.setattr(methods, "run_dagger", real)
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


def guide_rollout_and_relabel(policy, difficulty, num_episodes, pipe_speed=0.005, seed=0,
                              action_chunk=20, device="cpu", **ignored):
    """The study guide's shape: its own env and a DeterministicExpert() built with no arguments."""
    env = dagger.FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed)
    det_expert = dagger.DeterministicExpert()
    guide_experts.append(det_expert)
    return dagger.__dict__["_real_relabel"](policy, difficulty, num_episodes, pipe_speed, seed,
                                            action_chunk, device, env=env, expert=det_expert)


guide_experts = []


@pytest.mark.parametrize("method", ["dagger", "dagger_stochastic"])
def test_drift_dagger_experts_command_speeds_even_when_built_without_arguments(monkeypatch, method):
    guide_experts.clear()
    monkeypatch.setitem(dagger.__dict__, "_real_relabel", dagger.rollout_and_relabel)
    monkeypatch.setattr(dagger, "rollout_and_relabel", guide_rollout_and_relabel)
    demo_experts = []
    real_collect = dagger.collect_expert_data
    monkeypatch.setattr(dagger, "collect_expert_data", lambda *a, **k: demo_experts.append(
        k.get("expert")) or real_collect(*a, **k))
    settings = methods.settings_for(method, {**TINY_RUN, "rounds": 2})
    methods.run_method(method, "drift", 0, settings, "cpu", 0.005)
    assert guide_experts and all(e.command == "speed" for e in guide_experts), (
        "a DeterministicExpert() made inside student code must command speeds on drift")
    assert isinstance(guide_experts[0], DeterministicExpert)
    assert demo_experts == [None], "the demos use collect_expert_data's drift-aware default"
    assert dagger.DeterministicExpert is DeterministicExpert and dagger.Expert is Expert, (
        "the drift patch is undone after the run")
    assert DeterministicExpert().command == "height", "easy and hard keep height experts"


def test_drift_dagger_relabels_with_speed_commands(relabel_calls):
    with methods.experts_for("drift"):
        dagger.run_dagger("drift", **TINY_RUN)
    assert relabel_calls and all(c["expert"].command == "speed" for c in relabel_calls)
    assert all(type(c["expert"]) is DeterministicExpert for c in relabel_calls)


def test_bc_det_on_drift_learns_from_speed_commands(monkeypatch):
    experts = []
    real = methods.collect_expert_data
    monkeypatch.setattr(methods, "collect_expert_data",
                        lambda *a, expert=None, **k: experts.append(expert) or real(*a, expert=expert, **k))
    settings = methods.settings_for("bc_det", {"demo_episodes": 1, "steps": 2, "eval_episodes": 1})
    methods.run_method("bc_det", "drift", 0, settings, "cpu", 0.005)
    assert type(experts[0]) is DeterministicExpert and experts[0].command == "speed"
