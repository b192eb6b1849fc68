"""The vectorised receding-horizon evaluator (provided/evaluation.py)."""

import numpy as np
import torch

from env.flappy import FlappyBirdEnv
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.evaluation import evaluate_policy, result_row, rollout_batch
from provided.policy import ChunkPolicy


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


def test_evaluate_policy_and_its_row():
    result = evaluate_policy(Wavy(), "hard", range(5))
    lengths = rollout_batch(Wavy(), "hard", range(5))
    assert result["n_episodes"] == 5 and result["mean"] == lengths.mean()
    assert result["std"] == lengths.std()
    assert result_row(3, result, 1234) == {"round": 3, "mean": result["mean"],
                                           "std": result["std"], "n_episodes": 5,
                                           "n_samples": 1234}
