from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import env
from env.batch import FlappyBirdBatch
from env.flappy import (BIRD_RADIUS, BIRD_X, DIFFICULTIES, DOUBLE_GAP_CENTRES, DOUBLE_GAP_PIPE,
                        MAX_EPISODE_STEPS, OFF_SCREEN, PIPE_SPACING, SINGLE_GAP_PIPE, SURVIVED,
                        FlappyBirdEnv, double_gap_arrivals, pipe_arrival)


def run_constant(e, target, seed):
    """Play one episode aiming at `target`; return (length, last info, observations)."""
    obs, info = e.reset(seed=seed)
    observations = [obs]
    for t in range(1, 2 * MAX_EPISODE_STEPS):
        obs, reward, terminated, truncated, info = e.step(np.array([target], np.float32))
        observations.append(obs)
        assert reward == 1.0
        if terminated or truncated:
            return t, terminated, truncated, info, np.array(observations)
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_env_passes_gymnasium_checker_including_render(difficulty):
    check_env(gym.make(env.ENV_ID, difficulty=difficulty, render_mode="rgb_array").unwrapped)


def test_make_and_make_vec_use_the_namespaced_id():
    e = gym.make(env.ENV_ID, difficulty="hard")
    assert e.spec.max_episode_steps == MAX_EPISODE_STEPS
    vec = gym.make_vec(env.ENV_ID, num_envs=3, difficulty="hard")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 4) and obs.dtype == np.float32
    vec.step(np.full((3, 1), 0.5, np.float32))
    vec.close()


def test_same_seed_same_episode_and_different_seeds_differ():
    a = run_constant(FlappyBirdEnv("easy"), 0.5, seed=3)[4]
    b = run_constant(FlappyBirdEnv("easy"), 0.5, seed=3)[4]
    c = run_constant(FlappyBirdEnv("easy"), 0.5, seed=4)[4]
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_aiming_at_the_wall_crashes_at_the_first_double_gap_pipe():
    length, terminated, _, info, obs = run_constant(FlappyBirdEnv("hard"), 0.5, seed=0)
    assert terminated, "aiming at y=0.5 must crash into the wall of a double-gap pipe"
    assert info["pipes_passed"] == 1, "the single-gap pipe before it is passable at y=0.5"
    assert tuple(obs[-1, 1:3]) == pytest.approx(DOUBLE_GAP_CENTRES)
    assert abs(obs[-1, 0] - 0.5) < 0.1, "it died at the wall between the gaps"


@pytest.mark.parametrize("gap", [0, 1])
def test_passing_through_either_gap_of_a_double_pipe_survives(gap):
    e = FlappyBirdEnv("hard")
    obs, _ = e.reset(seed=0)
    passed = 0
    while passed < 2:  # single-gap pipe, then the double-gap one
        target = obs[1 + gap] if obs[1] != obs[2] else obs[1]
        obs, _, terminated, _, info = e.step(np.array([target], np.float32))
        assert not terminated, f"flying through gap {gap + 1} must not crash"
        passed = info["pipes_passed"]


def test_leaving_the_screen_terminates():
    length, terminated, _, _, obs = run_constant(FlappyBirdEnv("easy"), 0.0, seed=1)
    assert terminated and obs[-1, 0] < BIRD_RADIUS + 0.05
    assert length < 80, "diving to the floor should end before the first pipe"


def test_episode_truncates_at_1000_steps():
    e = FlappyBirdEnv("easy")
    obs, _ = e.reset(seed=2)
    for t in range(1, MAX_EPISODE_STEPS + 1):
        obs, _, terminated, truncated, _ = e.step(np.array([obs[1]], np.float32))
        assert not terminated, "following the gap centre should never crash"
        if truncated:
            break
    assert t == MAX_EPISODE_STEPS and truncated
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.array([0.5], np.float32))


def test_out_of_range_actions_are_clipped():
    a = run_constant(FlappyBirdEnv("easy"), 1.0, seed=5)[4]
    b = run_constant(FlappyBirdEnv("easy"), 7.0, seed=5)[4]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [np.array([np.nan], np.float32), np.zeros(2, np.float32),
                                 np.zeros((1, 1), np.float32)])
def test_nan_or_wrong_shape_action_raises_value_error(bad):
    e = FlappyBirdEnv("easy")
    e.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        e.step(bad)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        FlappyBirdEnv("easy").step(np.array([0.5], np.float32))


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError):
        FlappyBirdEnv("medium")
    with pytest.raises(ValueError):
        FlappyBirdEnv("easy", pipe_speed=0)


def test_observation_order_and_single_gap_equality():
    obs, info = FlappyBirdEnv("hard").reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (4,)
    assert obs[1] == obs[2] and not info["is_double"], "the first hard pipe has one gap"
    assert obs[3] > 0, "the next pipe is ahead of the bird"


def test_render_draws_the_bird_and_the_pipes():
    e = FlappyBirdEnv("hard", render_mode="rgb_array")
    e.reset(seed=0)
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    from env.render import BIRD, PIPE
    assert (frame == BIRD).all(axis=2).any() and (frame == PIPE).all(axis=2).any()
    col = int(BIRD_X * frame.shape[1])
    assert (frame[:, col] == BIRD).all(axis=1).any()


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_batch_matches_single_env_bit_for_bit(difficulty):
    seeds = [11, 12, 13, 14]
    rng = np.random.default_rng(0)
    targets = rng.uniform(0.3, 0.7, size=(MAX_EPISODE_STEPS, len(seeds)))
    batch = FlappyBirdBatch(difficulty, seeds)
    batch_obs = [batch.obs()]
    while not batch.done.all():
        batch.step(targets[batch.steps.max()])
        batch_obs.append(batch.obs())
    for i, seed in enumerate(seeds):
        e = FlappyBirdEnv(difficulty)
        obs, _ = e.reset(seed=seed)
        for t in range(MAX_EPISODE_STEPS):
            np.testing.assert_array_equal(obs, batch_obs[t][i])
            obs, _, terminated, truncated, _ = e.step(np.array([targets[t, i]]))
            if terminated or truncated:
                break
        assert t + 1 == batch.steps[i], f"episode {seed}: lengths differ"


@pytest.mark.parametrize("difficulty, target, end", [
    ("hard", 0.5, DOUBLE_GAP_PIPE),  # the wall between the two gaps
    ("hard", 0.9, SINGLE_GAP_PIPE),  # above the first pipe's gap, below the ceiling
    ("easy", 0.0, OFF_SCREEN),       # the floor
    ("drift", 0.5, OFF_SCREEN),      # the unstable air
])
def test_the_batch_records_why_each_episode_ended(difficulty, target, end):
    batch = FlappyBirdBatch(difficulty, [0, 1, 2])
    while not batch.done.all():
        batch.step(np.full(3, target))
    assert (batch.ends == end).all() and batch.ends.dtype == np.int8, batch.ends
    for seed, length in zip([0, 1, 2], batch.steps):
        alone = run_constant(FlappyBirdEnv(difficulty), target, seed)
        assert alone[0] == length and alone[1], "the episode the single env plays"


def test_a_survivor_ends_as_survived_and_a_finished_episode_keeps_its_end():
    from expert import Expert

    batch, expert = FlappyBirdBatch("hard", [3, 4]), Expert()
    while not batch.done.all():
        targets = np.array([expert.act(batch.obs()[0]), 0.5])  # episode 1 hits the wall
        batch.step(targets)
    assert list(batch.ends) == [SURVIVED, DOUBLE_GAP_PIPE]
    assert list(batch.steps) == [MAX_EPISODE_STEPS, double_gap_arrivals("hard")[0]]


@pytest.mark.parametrize("pipe_speed", [0.005, 0.004, 0.006, 0.0037])
def test_double_gap_arrivals_are_where_a_flight_into_the_wall_ends(pipe_speed):
    arrivals = double_gap_arrivals("hard", pipe_speed)
    length = run_constant(FlappyBirdEnv("hard", pipe_speed), 0.5, seed=0)[0]
    assert arrivals[0] == length and all(a < MAX_EPISODE_STEPS for a in arrivals)
    np.testing.assert_allclose(np.diff(arrivals) * pipe_speed, 2 * PIPE_SPACING, atol=pipe_speed,
                               err_msg="every second pipe has two gaps")
    assert arrivals == [pipe_arrival(pipe, pipe_speed) for pipe in range(1, 2 * len(arrivals), 2)]
    assert double_gap_arrivals("easy") == []
    easy = run_constant(FlappyBirdEnv("easy", pipe_speed), 0.95, seed=0)[0]
    assert easy == pipe_arrival(0, pipe_speed), "a flight above every gap dies at the first pipe"


def test_batch_frames_match_the_env_render():
    from expert import Expert

    env = FlappyBirdEnv("hard", render_mode="rgb_array")
    obs, _ = env.reset(seed=5)
    batch, expert = FlappyBirdBatch("hard", [5]), Expert()
    for step in range(300):  # past the first pipe, so the passed pipe is drawn too
        if step % 50 == 0:
            np.testing.assert_array_equal(batch.frame(0), env.render(), err_msg=f"step {step}")
        action = expert.act(obs)
        obs, *_ = env.step(np.array([action], np.float32))
        batch.step(np.array([action]))


def test_drift_action_is_a_speed_command_in_unstable_air():
    from env.flappy import DRIFT_INERTIA, DRIFT_MAX_SPEED, drift_dynamics
    assert drift_dynamics(0.5, 0.0, 0.5, 0.0) == (0.5, 0.0), "0.5 hovers where the air is still"
    y, v = drift_dynamics(0.5, 0.0, 1.0, 0.0)
    assert v == pytest.approx(DRIFT_INERTIA * DRIFT_MAX_SPEED) and y > 0.5
    assert drift_dynamics(0.6, 0.0, 0.5, 0.0)[1] > 0 > drift_dynamics(0.4, 0.0, 0.5, 0.0)[1], (
        "away from the balance height the air pushes the bird further away")


def test_drift_holding_the_hover_command_drifts_off_the_screen_before_the_first_pipe():
    """Hard mode flies a constant 0.5 to the first double pipe; drift mode does not get that far."""
    for seed in range(5):
        length, terminated, _, info, obs = run_constant(FlappyBirdEnv("drift"), 0.5, seed=seed)
        assert terminated and info["pipes_passed"] == 0, f"seed {seed}: lasted {length} steps"
        assert min(obs[-1, 0], 1 - obs[-1, 0]) < BIRD_RADIUS + 0.02, "it left the screen"


def test_docstring_follows_cartpole_and_documents_every_constant():
    doc = FlappyBirdEnv.__doc__
    sections = ["## Description", "## Action Space", "## Observation Space", "## Rewards",
                "## Starting State", "## Episode End", "## Arguments", "## Version History"]
    positions = [doc.index(section) for section in sections]
    assert positions == sorted(positions), "sections in cartpole's order"
    for row in ("| 0 ", "| 1 ", "| 2 ", "| 3 "):
        assert row in doc, f"observation table row {row!r}"
    for mode in DIFFICULTIES:
        assert f'`"{mode}"`' in doc, f"mode {mode} is described"
    import env.flappy as flappy
    source = Path(flappy.__file__).read_text().splitlines()
    for name in (n for n in vars(flappy) if n.startswith("DRIFT_")):
        assert name in doc, f"{name} is explained in the docstring"
        line = next(line for line in source if line.startswith(f"{name} = "))
        assert "#" in line, f"{name} has a unit comment"
