"""The beta-mixture of DAgger rollouts (mixing.py)."""

import numpy as np
import pytest

from dagger import DeterministicExpert
from env.flappy import FlappyBirdEnv
from experiments.mixing import ExpertMixing, beta_for_round


def test_beta_schedules():
    assert [beta_for_round(0.5, "none", k, 4) for k in range(4)] == [0.5] * 4
    assert [beta_for_round(0.8, "linear", k, 4) for k in range(4)] == pytest.approx([0.8, 0.6, 0.4, 0.2])
    assert [beta_for_round(0.5, "exponential", k, 4) for k in range(4)] == pytest.approx(
        [0.5, 0.25, 0.125, 0.0625])
    with pytest.raises(ValueError, match="schedule"):
        beta_for_round(0.5, "cosine", 0, 4)


def play(env, action=0.0, seed=3):
    obs, _ = env.reset(seed=seed)
    states, done = [obs], False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.array([action], np.float32))
        states.append(obs)
        done = terminated or truncated
    return np.array(states)


def test_beta_one_executes_the_expert_and_beta_zero_the_agent():
    expert_run = play(ExpertMixing(FlappyBirdEnv("hard"), DeterministicExpert(), 1.0))
    assert len(expert_run) == 1001, "with beta = 1 the expert drives and survives"
    agent_run = play(ExpertMixing(FlappyBirdEnv("hard"), DeterministicExpert(), 0.0))
    np.testing.assert_array_equal(agent_run, play(FlappyBirdEnv("hard")))


def test_mixing_is_reproducible_per_episode_seed():
    env = ExpertMixing(FlappyBirdEnv("hard"), DeterministicExpert(), 0.5)
    first = play(env, action=0.5, seed=7)
    play(env, action=0.5, seed=8)
    np.testing.assert_array_equal(play(env, action=0.5, seed=7), first)


def test_beta_outside_zero_one_is_refused():
    with pytest.raises(ValueError, match="beta"):
        ExpertMixing(FlappyBirdEnv("hard"), DeterministicExpert(), 1.5)
