"""DAgger's ablations as main.py runs them: dagger.run_dagger with stand-ins where the
student's code looks names up (provided/runs/ablations.py)."""

import dataclasses

import numpy as np
import pytest

import dagger
from dagger import DeterministicExpert
from env.flappy import FlappyBirdEnv
from expert import Expert
from provided.runs import ablations
from provided.runs.methods import train_and_evaluate
from provided.runs.mixing import ExpertMixing
from provided.settings import DAGGER

TINY_SETTINGS = dataclasses.replace(DAGGER, rounds=3, demo_episodes=2, episodes_per_round=2,
                                    eval_episodes=2, steps=5, steps_per_round=5)


def variant(method="dagger", difficulty="hard", settings=TINY_SETTINGS):
    return train_and_evaluate(method, difficulty, 0, settings, "cpu", 0.005)


class Calls(list):
    spy = None  # the recording stand-in for the student's rollout_and_relabel


@pytest.fixture
def relabel_calls(monkeypatch):
    """Record, for every rollout_and_relabel call, what the student code would find under
    the names it looks up (dagger.DeterministicExpert, dagger.FlappyBirdEnv), and its size."""
    calls = Calls()
    real = dagger.rollout_and_relabel

    def spy(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device):
        result = real(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device)
        calls.append({"env": dagger.FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed),
                      "expert": dagger.DeterministicExpert(), "n": len(result[0])})
        return result

    monkeypatch.setattr(dagger, "rollout_and_relabel", spy)
    calls.spy = spy
    return calls


def test_the_homeworks_dagger_runs_the_students_code_as_it_stands(relabel_calls):
    rows = variant()
    assert all(type(c["expert"]) is DeterministicExpert for c in relabel_calls)
    assert all(type(c["env"]) is FlappyBirdEnv for c in relabel_calls)
    assert rows[2]["n_samples"] == rows[0]["n_samples"] + sum(c["n"] for c in relabel_calls)
    with ablations.ablation("dagger", "hard", TINY_SETTINGS):
        assert dagger.rollout_and_relabel is relabel_calls.spy, "nothing stands in"


def test_dagger_stochastic_relabels_with_the_random_expert(relabel_calls):
    variant("dagger_stochastic")
    assert relabel_calls and all(isinstance(c["expert"], Expert) for c in relabel_calls)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"
    assert dagger.rollout_and_relabel is relabel_calls.spy


def test_stochastic_labels_do_not_depend_on_how_many_labellers_student_code_makes():
    env = FlappyBirdEnv("hard")
    states = [env.reset(seed=s)[0] for s in range(40)]
    one = ablations.StochasticLabeller(seed=7)
    shared = []
    for s in states:
        one.reset()
        shared.append(one.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    fresh = []
    for s in states:
        labeller = ablations.StochasticLabeller(seed=7)
        labeller.reset()
        fresh.append(labeller.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    assert shared == fresh
    assert len({round(x, 3) for x in shared}) == 2, "the coin still picks either gap"


def test_dagger_noagg_replaces_the_data_each_round(relabel_calls):
    rows = variant("dagger_noagg")
    assert [r["n_samples"] for r in rows[1:]] == [c["n"] for c in relabel_calls]


def test_beta_mixes_the_expert_into_rollouts_on_its_schedule(relabel_calls):
    variant(settings=dataclasses.replace(TINY_SETTINGS, beta=0.8, beta_schedule="linear",
                                         rounds=4))
    betas = [c["env"].beta if isinstance(c["env"], ExpertMixing) else 0.0 for c in relabel_calls]
    assert betas == pytest.approx([0.8, 0.8 * 2 / 3, 0.8 / 3])


def test_a_resumed_beta_run_mixes_with_the_beta_of_the_round_it_continues_with(relabel_calls):
    settings = dataclasses.replace(TINY_SETTINGS, beta=0.8, beta_schedule="linear", rounds=4)
    with ablations.ablation("dagger", "hard", settings, first_round=3):
        dagger.rollout_and_relabel(dagger.BCPolicy(), "hard", 1, 0.005, 0, 20, "cpu")
        dagger.rollout_and_relabel(dagger.BCPolicy(), "hard", 1, 0.005, 0, 20, "cpu")
    assert [c["env"].beta for c in relabel_calls] == pytest.approx([0.8 * 2 / 3, 0.8 / 3])


def test_guide_style_empty_rounds_are_absorbed_where_data_is_aggregated(monkeypatch):
    # The study guide's rollout_and_relabel returns arrays of shape (0,) when no episode is
    # long enough for a window; the framework, not the student, must cope.
    monkeypatch.setattr(dagger, "rollout_and_relabel",
                        lambda *args: (np.array([], np.float32), np.array([], np.float32)))
    rows = variant()
    assert [r["n_samples"] for r in rows] == [rows[0]["n_samples"]] * 3
    rows = variant("dagger_noagg")  # nothing new to train on: it keeps the last data
    assert [r["n_samples"] for r in rows] == [rows[0]["n_samples"]] * 3


@pytest.mark.parametrize("labeller", ["deterministic", "stochastic"])
def test_drift_labellers_command_speeds_even_when_built_without_arguments(relabel_calls, labeller):
    # The guide's code makes DeterministicExpert() with no arguments inside rollout_episode.
    variant("dagger" if labeller == "deterministic" else "dagger_stochastic", "drift",
            dataclasses.replace(TINY_SETTINGS, rounds=2))
    experts = [c["expert"] for c in relabel_calls]
    assert experts and all(e.command == "speed" for e in experts), (
        "a DeterministicExpert() made inside student code must command speeds on drift")
    assert all(isinstance(e, DeterministicExpert if labeller == "deterministic" else Expert)
               for e in experts)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"
    assert DeterministicExpert().command == "height", "easy and hard keep height experts"
