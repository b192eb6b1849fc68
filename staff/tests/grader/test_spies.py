"""The autograder's spies (grader/sandboxed/spies.py): what they observe shows in what they do."""

import inspect

import numpy as np
import torch

from env.flappy import DEFAULT_PIPE_SPEED, FlappyBirdEnv
from expert import speed_command
from provided.chunks import ACTION_CHUNK
from grader.sandboxed import fake_gpu
from grader.sandboxed.spies import (RAMP, STAMP, ScriptedPolicy, SpyEnv, SpyVelocity, log_arrays,
                                    new_log, spy_env_factory)


def test_the_scripted_policy_aims_at_a_gap_and_stamps_the_state_and_the_chunk_position():
    chunk = ScriptedPolicy(gap_index=1).get_action_chunk(torch.tensor([0.5, 0.7, 0.3, 0.1]))
    np.testing.assert_allclose(chunk, 0.7 + STAMP * 0.1 + RAMP * np.arange(ACTION_CHUNK),
                               rtol=0, atol=1e-6)
    drift = ScriptedPolicy(gap_index=1, command="speed").get_action_chunk(
        torch.tensor([0.5, 0.7, 0.3, 0.1]))
    np.testing.assert_allclose(drift[0], speed_command(0.7 + STAMP * 0.1, 0.5), atol=1e-6)


def test_the_scripted_policy_shows_a_state_of_the_wrong_kind_in_its_answer():
    policy = ScriptedPolicy(gap_index=1)
    wrong = policy.get_action_chunk(torch.tensor([0.5, 0.7, 0.3, 0.1], dtype=torch.float64))
    assert wrong[0] == np.float32(0.05), "a float64 state gets the tell-tale 0.05"
    gpu = fake_gpu.device()
    on_gpu = ScriptedPolicy(gap_index=1, device=gpu)
    right = on_gpu.predict(torch.tensor([[0.5, 0.7, 0.3, 0.1]], device=gpu))
    assert fake_gpu.where(right) == "gpu" and float(right.cpu()[0, 0]) == np.float32(0.701)
    assert on_gpu.get_action_chunk(torch.zeros(4))[0] == np.float32(0.05), "a CPU state"
    assert on_gpu.queries == ["gpu float32 (1, 4)", "cpu float32 (1, 4)"]


def test_calling_the_scripted_policy_is_not_a_chunk_query_and_shows():
    policy = ScriptedPolicy(gap_index=1)
    called = policy(torch.tensor([[0.5, 0.7, 0.3, 0.1]]))
    assert called.shape == (1, ACTION_CHUNK) and (called == 0.05).all(), "the tell-tale 0.05"
    assert policy.queries == ["forward (1, 4)"]


def test_the_spy_env_factory_takes_flappybirdenvs_arguments_and_defaults():
    assert inspect.signature(spy_env_factory(new_log())) == inspect.signature(FlappyBirdEnv)
    log = new_log()
    make = spy_env_factory(log)
    assert make().unwrapped.difficulty == "easy"
    assert make("drift", 0.004).unwrapped.pipe_speed == 0.004
    arrays = log_arrays(log)
    assert list(arrays["envs"]) == ["easy", "drift"]
    assert list(arrays["pipe_speeds"]) == [DEFAULT_PIPE_SPEED, 0.004]


def test_the_spy_env_logs_seeds_and_actions_truncates_and_can_reuse_its_buffer():
    log = new_log()
    env = SpyEnv(FlappyBirdEnv("hard"), log, reuse_buffer=True, max_steps=3)
    first, _ = env.reset(seed=4)
    done, steps = False, 0
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.array([0.5 + steps / 100]))
        assert obs is first, "one buffer for every observation"
        done, steps = terminated or truncated, steps + 1
    arrays = log_arrays(log)
    assert list(arrays["seeds"]) == [4] and list(arrays["lengths"]) == [3]
    np.testing.assert_allclose(arrays["executed"], [0.5, 0.51, 0.52])


def test_the_spy_velocity_logs_copies_of_its_inputs():
    spy = SpyVelocity(0.3)
    x = torch.zeros(2, ACTION_CHUNK)
    velocity = spy(x, torch.zeros(2), torch.ones(2, 4))
    x += 1.0  # an in-place Euler update must not rewrite the log
    assert float(spy.calls[0][0].sum()) == 0.0 and torch.allclose(velocity, torch.full_like(x, 0.3))
