"""The vectorised receding-horizon evaluator (provided/evaluation.py)."""

import numpy as np
import torch

from env.flappy import (DOUBLE_GAP_PIPE, SINGLE_GAP_PIPE, FlappyBirdEnv, double_gap_arrivals,
                        pipe_arrival)
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.evaluation import evaluate_policy, result_row, rollout_batch
from provided.policy import ChunkPolicy
from provided.training import LossCurve


class Wavy(ChunkPolicy):
    """Chunks that depend on the state and on the chunk position, so that the loop's
    re-query points and chunk indices all show in the episodes."""

    def predict(self, states):
        k = torch.arange(ACTION_CHUNK, dtype=torch.float32)
        return (0.5 + 0.3 * torch.sin(states[:, :1] * 40 + k / 3)).clamp(0, 1)


def one_by_one(policy, difficulty, seed):
    """The same loop, one FlappyBirdEnv episode at a time: the states before each step."""
    env = FlappyBirdEnv(difficulty)
    obs, _ = env.reset(seed=seed)
    states, done, t = [], False, 0
    while not done:
        if t % EXECUTE_STEPS == 0:
            chunk = policy.get_action_chunk(torch.as_tensor(obs))
        states.append(obs)
        obs, _, terminated, truncated, _ = env.step(np.array([chunk[t % EXECUTE_STEPS]]))
        done, t = terminated or truncated, t + 1
    return np.array(states)


def test_the_batch_plays_each_episode_as_the_single_env_loop_does():
    for difficulty in ("easy", "hard", "drift"):
        seeds = [11, 12, 13]
        lengths, states = rollout_batch(Wavy(), difficulty, seeds, record_states=True)
        for seed, length, visited in zip(seeds, lengths, states):
            alone = one_by_one(Wavy(), difficulty, seed)
            assert length == len(alone)
            np.testing.assert_array_equal(visited, alone)


class Middle(ChunkPolicy):
    """Aims between the two gaps of a double-gap pipe: into its wall."""

    def predict(self, states):
        return torch.full((len(states), ACTION_CHUNK), 0.5)


def test_evaluate_policy_and_its_row_keep_every_episode_and_the_training_loss():
    result = evaluate_policy(Wavy(), "hard", range(5))
    lengths, ends = rollout_batch(Wavy(), "hard", range(5), record_ends=True)
    assert result["n_episodes"] == 5 and result["mean"] == lengths.mean()
    assert result["std"] == lengths.std()
    np.testing.assert_array_equal(result["lengths"], lengths)
    np.testing.assert_array_equal(result["ends"], ends)
    losses = LossCurve(np.array([2, 4]), np.array([0.5, 0.25]))
    assert result_row(3, result, 1234, losses) == {
        "round": 3, "mean": result["mean"], "std": result["std"], "n_episodes": 5,
        "n_samples": 1234, "lengths": lengths.tolist(), "ends": ends.tolist(),
        "loss_steps": [2, 4], "loss": [0.5, 0.25]}
    assert all(type(v) in (int, float) for key in ("lengths", "ends", "loss_steps", "loss")
               for v in result_row(3, result, 1234, losses)[key]), "plain numbers: a checkpoint holds them"
    assert result_row(1, result, 5)["loss"] == [], "no training, no loss"


def test_evaluation_says_where_each_episode_ended():
    result = evaluate_policy(Middle(), "hard", range(4))
    assert list(result["lengths"]) == [double_gap_arrivals("hard")[0]] * 4
    assert list(result["ends"]) == [DOUBLE_GAP_PIPE] * 4
    lengths, states, ends = rollout_batch(Middle(), "easy", range(2), record_states=True,
                                          record_ends=True)
    assert [len(s) for s in states] == list(lengths) == [pipe_arrival(0)] * 2, "the first pipe"
    assert list(ends) == [SINGLE_GAP_PIPE] * 2, "easy mode has single-gap pipes only"
