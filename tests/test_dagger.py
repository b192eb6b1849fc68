"""Autograder for Problem 3 (dagger.py): DeterministicExpert.act, rollout_episode,
rollout_and_relabel. Spy policies and envs show what the code did, step by step."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import dagger
from provided.chunks import ACTION_CHUNK
from dagger import EXECUTE_STEPS, DeterministicExpert, rollout_and_relabel, rollout_episode
from env.flappy import DOUBLE_GAP_CENTRES, FlappyBirdEnv
from provided.evaluation import rollout_batch
from expert import Expert
from provided.policy import ChunkPolicy

UPPER, LOWER = DOUBLE_GAP_CENTRES


class ScriptedPolicy(ChunkPolicy):
    """Stateless chunk policy: aim at obs[gap_index] for the whole chunk, plus a tiny ramp
    (k * 1e-4 at chunk position k) so the executed actions reveal which position ran.
    Counts its queries."""

    def __init__(self, gap_index=1):
        super().__init__()
        self.gap_index = gap_index
        self.queries = 0

    def predict(self, states):
        self.queries += len(states)
        ramp = torch.arange(ACTION_CHUNK, dtype=torch.float32, device=states.device) * 1e-4
        return (states[:, self.gap_index:self.gap_index + 1] + ramp).clamp(0, 1)

    def forward(self, states):
        return self.predict(states)


class SpyEnv(gym.Wrapper):
    """Records every action it is given and every observation it returns. With
    reuse_buffer=True it returns the *same* array object each time, as some simulators do."""

    def __init__(self, env, reuse_buffer=False):
        super().__init__(env)
        self.reuse_buffer = reuse_buffer
        self.buffer = np.zeros(4, np.float32)
        self.actions, self.observations = [], []

    def _out(self, obs):
        self.observations.append(obs.copy())
        if self.reuse_buffer:
            self.buffer[:] = obs
            return self.buffer
        return obs

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._out(obs), info

    def step(self, action):
        self.actions.append(float(np.asarray(action).reshape(())))
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._out(obs), reward, terminated, truncated, info


def fresh_labels(states):
    """What a freshly reset DeterministicExpert says for these states, in order."""
    expert = DeterministicExpert()
    return [expert.act(s) for s in states]


def play(policy=None, seed=0, difficulty="hard", reuse_buffer=False, expert=None):
    env = SpyEnv(FlappyBirdEnv(difficulty), reuse_buffer=reuse_buffer)
    policy = ScriptedPolicy(gap_index=2) if policy is None else policy
    states, labels = rollout_episode(env, policy, seed, ACTION_CHUNK, "cpu", expert=expert)
    return env, policy, states, labels


def test_rollout_episode_returns_one_state_and_label_per_step():
    env, _, states, labels = play()
    assert len(states) == len(labels) == len(env.actions), (
        f"rollout_episode returned {len(states)} states and {len(labels)} labels for an episode "
        f"of {len(env.actions)} steps; store exactly one (state, expert action) pair per step")
    assert all(np.asarray(s).shape == (4,) for s in states), (
        "each stored state must be one (4,) observation, the one seen before the step")


def test_relabel_uses_expert_not_policy_actions():
    # The policy flies through the lower gap; the deterministic expert would take the upper one.
    env, _, states, labels = play(ScriptedPolicy(gap_index=2))
    expected = fresh_labels(states)
    executed = np.array(env.actions)
    assert not np.allclose(labels, executed, atol=1e-3), (
        "rollout_episode stored the policy's actions as labels; DAgger labels must come from "
        "the expert at the visited state (expert.act(obs))")
    np.testing.assert_allclose(labels, expected, rtol=0, atol=1e-7, err_msg=(
        "the labels are not what a freshly reset DeterministicExpert says at the stored states, "
        "in order: label each state before stepping, reset the expert first, and call "
        "expert.act exactly once per step"))


def test_labels_belong_to_the_state_before_the_step():
    env, _, states, labels = play()
    np.testing.assert_array_equal(states[0], env.observations[0], err_msg=(
        "the first stored state must be the observation returned by env.reset"))
    np.testing.assert_array_equal(np.array(states), np.array(env.observations[:len(states)]), err_msg=(
        "stored states are shifted: store the observation the action was chosen for, "
        "not the one returned after env.step"))


def test_states_are_copied_when_the_env_reuses_its_observation_buffer():
    env, _, states, _ = play(reuse_buffer=True)
    stored = np.array(states)
    assert len({s.tobytes() for s in stored}) > len(stored) // 2, (
        "all stored states are the same array: the env reuses its observation buffer, so "
        "append obs.copy(), not obs")
    np.testing.assert_array_equal(stored, np.array(env.observations[:len(states)]))


def test_policy_actions_are_executed_and_requeried_every_execute_steps():
    policy = ScriptedPolicy(gap_index=1)
    env, policy, states, _ = play(policy)
    T = len(env.actions)
    expected_queries = -(-T // EXECUTE_STEPS)
    assert policy.queries == expected_queries, (
        f"the policy was queried {policy.queries} times in {T} steps; re-query every "
        f"EXECUTE_STEPS={EXECUTE_STEPS} steps (at t % EXECUTE_STEPS == 0), which is "
        f"{expected_queries} queries")
    for t, action in enumerate(env.actions):
        query_state = states[t - t % EXECUTE_STEPS]
        expected = min(float(query_state[1]) + (t % EXECUTE_STEPS) * 1e-4, 1.0)
        assert action == pytest.approx(expected, abs=1e-6), (
            f"step {t} executed {action:.5f}, expected chunk[{t % EXECUTE_STEPS}] = {expected:.5f} "
            f"of the chunk queried at step {t - t % EXECUTE_STEPS}: execute the policy's chunk "
            f"position t % EXECUTE_STEPS (not the expert's action)")


def test_expert_is_reset_at_the_start_of_each_episode():
    stale = DeterministicExpert()
    stale.act(np.array([0.9, UPPER, LOWER, 0.01], np.float32))  # committed, smoothed towards 0.72
    stale.act(np.array([0.9, 0.95, 0.95, 0.01], np.float32))
    _, _, states, labels = play(expert=stale)
    np.testing.assert_allclose(labels, fresh_labels(states), rtol=0, atol=1e-7, err_msg=(
        "labels depend on what the expert saw before this episode: call expert.reset() "
        "at the start of rollout_episode"))


def test_rollout_episode_runs_until_the_episode_ends():
    _, _, states, _ = play(ScriptedPolicy(gap_index=1), difficulty="easy")
    assert len(states) == 1000, "a policy that follows the gap should survive to truncation"


def test_rollout_episode_matches_the_vectorised_evaluator():
    for seed in (3, 4):
        _, _, states, _ = play(ScriptedPolicy(gap_index=2), seed=seed)
        lengths, batch_states = rollout_batch(ScriptedPolicy(gap_index=2), "hard", [seed],
                                              record_states=True)
        assert len(states) == lengths[0], "rollout_episode and the evaluator disagree on the episode length"
        np.testing.assert_array_equal(np.array(states), batch_states[0])


def test_rollout_and_relabel_windows_each_episode_separately():
    policy = ScriptedPolicy(gap_index=2)
    states, actions = rollout_and_relabel(policy, "hard", 2, seed=10)
    episodes = [play(ScriptedPolicy(gap_index=2), seed=10 + ep)[2:] for ep in range(2)]
    expected_states, expected_actions = [], []
    for ep_states, ep_labels in episodes:
        for i in range(len(ep_states) - ACTION_CHUNK + 1):
            expected_states.append(ep_states[i])
            expected_actions.append(ep_labels[i:i + ACTION_CHUNK])
    assert states.shape == (len(expected_states), 4), (
        f"expected {len(expected_states)} windows (T - {ACTION_CHUNK} + 1 per episode), got "
        f"{states.shape[0]}: window each episode separately, dropping the last "
        f"{ACTION_CHUNK - 1} states")
    assert actions.shape == (len(expected_states), ACTION_CHUNK), (
        f"expected actions of shape {(len(expected_states), ACTION_CHUNK)}, got {actions.shape}: "
        f"one chunk of {ACTION_CHUNK} labels per window")
    np.testing.assert_array_equal(states, np.array(expected_states, np.float32), err_msg=(
        "window i must start at state i of its episode, episodes in order with seeds seed + ep"))
    np.testing.assert_allclose(actions, np.array(expected_actions, np.float32), rtol=0, atol=1e-7,
                               err_msg="chunk i must be the labels i .. i + action_chunk - 1 of the same episode")


def test_rollout_and_relabel_returns_float32_arrays():
    states, actions = rollout_and_relabel(ScriptedPolicy(), "hard", 1, seed=0)
    assert isinstance(states, np.ndarray) and isinstance(actions, np.ndarray), (
        f"rollout_and_relabel must return numpy arrays, got {type(states).__name__} and "
        f"{type(actions).__name__} (chunks.stack_pairs makes them)")
    assert states.dtype == np.float32 and actions.dtype == np.float32, (
        f"got {states.dtype} and {actions.dtype}; return float32 arrays")
    assert states.ndim == 2 and states.shape[1] == 4 and actions.shape[1:] == (ACTION_CHUNK,), (
        f"expected shapes (N, 4) and (N, {ACTION_CHUNK}), got {states.shape} and {actions.shape}")


def test_rollout_and_relabel_uses_seed_plus_episode_index():
    states, _ = rollout_and_relabel(ScriptedPolicy(), "hard", 3, seed=20)
    starts = [np.flatnonzero((states == FlappyBirdEnv("hard").reset(seed=20 + ep)[0]).all(axis=1))
              for ep in range(3)]
    assert all(len(s) >= 1 for s in starts), (
        "each episode ep must start from env.reset(seed=seed + ep)")
    assert starts[0][0] < starts[1][0] < starts[2][0], "episodes must be played in order"
    other, _ = rollout_and_relabel(ScriptedPolicy(), "hard", 1, seed=21)
    assert not np.array_equal(other[0], states[0]), "the seed argument must change the episodes"


def test_rollout_and_relabel_resets_the_expert_between_episodes():
    states, actions = rollout_and_relabel(ScriptedPolicy(), "hard", 2, seed=0)
    episode_two = play(ScriptedPolicy(), seed=1)[2:]
    n = len(episode_two[0]) - ACTION_CHUNK + 1
    np.testing.assert_allclose(actions[-n:][0], fresh_labels(episode_two[0])[:ACTION_CHUNK], atol=1e-7,
                               err_msg="episode 2's labels depend on episode 1: reset the expert per episode")


def test_deterministic_expert_commits_to_gap_one_every_time():
    for _ in range(50):
        expert = DeterministicExpert(smoothing=0.0)
        far = expert.act(np.array([0.5, UPPER, LOWER, expert.commit_dist + 0.05], np.float32))
        assert far == pytest.approx(0.5 * (UPPER + LOWER), abs=1e-6), "far from the pipe, hover at the midpoint"
        near = expert.act(np.array([0.5, UPPER, LOWER, expert.commit_dist - 0.05], np.float32))
        assert near == pytest.approx(UPPER, abs=1e-6), (
            f"once committed the DeterministicExpert must target gap 1 ({UPPER}), got {near:.3f}: "
            f"the raw target is the upper gap on every pipe, never gap 2, a random gap or the midpoint")
        assert isinstance(near, float), f"act must return a Python float, got {type(near).__name__}"


def test_run_dagger_aggregates_every_round(monkeypatch):
    # Problem 1's bc_loss is replaced by a plain MSE, so this grades Problem 3 alone.
    import bc
    monkeypatch.setattr(bc, "bc_loss", lambda policy, s, a: ((policy(s) - a) ** 2).mean())
    rows = dagger.run_dagger("hard", rounds=3, demo_episodes=1, episodes_per_round=1, eval_episodes=2,
                             steps=2, steps_per_round=2)
    assert [r["round"] for r in rows] == [1, 2, 3], "run_dagger must evaluate every round"
    samples = [r["n_samples"] for r in rows]
    assert samples[0] < samples[1] < samples[2], "each round adds data and keeps the old"


class ConstantExpert(DeterministicExpert):
    """Labels every state 0.123, so its labels are recognisable."""

    def act(self, obs):
        return 0.123


class ShortEnv(gym.Wrapper):
    """Truncates every episode after n steps."""

    def __init__(self, env, n):
        super().__init__(env)
        self.n, self.k = n, 0

    def reset(self, **kwargs):
        self.k = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.k += 1
        return obs, reward, terminated, truncated or self.k >= self.n, info


class DeviceSpyPolicy(ChunkPolicy):
    """Records the device and dtype of every state tensor it is queried with."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def get_action_chunk(self, state_tensor):
        self.seen.append((state_tensor.device.type, state_tensor.dtype))
        return np.full(ACTION_CHUNK, 0.5, np.float32)


def test_rollout_episode_stores_float32_arrays():
    _, _, states, _ = play()
    bad = [type(s).__name__ + str(getattr(s, "dtype", "")) for s in states
           if not (isinstance(s, np.ndarray) and s.dtype == np.float32 and s.shape == (4,))]
    assert not bad, f"stored states must be float32 (4,) arrays (obs.copy()), got {bad[0]}"


def test_rollout_and_relabel_uses_the_given_env_and_expert():
    env = SpyEnv(FlappyBirdEnv("hard"))
    states, actions = rollout_and_relabel(ScriptedPolicy(), "hard", 2, seed=0, env=env,
                                          expert=ConstantExpert())
    assert len(env.actions) > 0, (
        "rollout_and_relabel did not play in the env it was given (the beta ablation passes a "
        "wrapped one): pass env on to rollout_episode")
    np.testing.assert_allclose(actions, 0.123, rtol=0, atol=1e-7, err_msg=(
        "the labels are not the given expert's (the dagger_stochastic ablation passes "
        "expert.Expert): pass expert=expert on to rollout_episode"))


def test_rollout_and_relabel_puts_float32_states_on_the_device():
    policy = DeviceSpyPolicy()
    rollout_and_relabel(policy, "hard", 1, seed=0, device="meta")
    assert policy.seen and all(seen == ("meta", torch.float32) for seen in policy.seen), (
        f"the policy was queried with {policy.seen[0]}: pass device on to rollout_episode and "
        "make the state a float32 tensor on it")


def test_rollout_and_relabel_windows_with_the_given_chunk_length():
    states, actions = rollout_and_relabel(ScriptedPolicy(gap_index=2), "hard", 1, seed=10,
                                          action_chunk=10)
    _, _, ep_states, ep_labels = play(ScriptedPolicy(gap_index=2), seed=10)
    assert actions.shape == (len(ep_states) - 10 + 1, 10), (
        f"with action_chunk=10 expected {len(ep_states) - 9} chunks of 10, got {actions.shape}: "
        "pass action_chunk on to window_chunks")
    np.testing.assert_allclose(actions[-1], ep_labels[-10:], rtol=0, atol=1e-7)


def test_rollout_and_relabel_drops_episodes_shorter_than_a_chunk():
    states, actions = rollout_and_relabel(ScriptedPolicy(), "hard", 2, seed=0,
                                          env=ShortEnv(FlappyBirdEnv("hard"), 5))
    assert states.shape == (0, 4) and actions.shape == (0, ACTION_CHUNK), (
        f"episodes of 5 steps give no windows; expected shapes (0, 4) and (0, {ACTION_CHUNK}), "
        f"got {states.shape} and {actions.shape}")
    states, actions = rollout_and_relabel(ScriptedPolicy(), "hard", 2, seed=0,
                                          env=ShortEnv(FlappyBirdEnv("hard"), 25))
    assert states.shape == (12, 4) and actions.shape == (12, ACTION_CHUNK), (
        "two 25-step episodes give 6 windows each")


def test_deterministic_expert_is_expert_always_choosing_gap_one():
    class GapOneCoin:  # expert.Expert picks gap 1 when rng.random() < 0.5
        def random(self):
            return 0.0

    # States from the provided evaluator, so that this grades DeterministicExpert.act alone.
    states = rollout_batch(ScriptedPolicy(gap_index=2), "hard", [0], record_states=True)[1][0]
    reference = Expert()
    reference.rng = GapOneCoin()
    deterministic = DeterministicExpert()
    np.testing.assert_allclose([deterministic.act(s) for s in states],
                               [reference.act(s) for s in states], rtol=0, atol=1e-9, err_msg=(
        "DeterministicExpert must act exactly like expert.Expert with a coin that always says "
        "gap 1: set raw_target and let the given _smooth_target line smooth it"))
    expert = DeterministicExpert()  # default smoothing 0.2
    expert.act(np.array([0.5, UPPER, LOWER, expert.commit_dist + 0.05], np.float32))
    near = expert.act(np.array([0.5, UPPER, LOWER, expert.commit_dist - 0.05], np.float32))
    assert near == pytest.approx(0.2 * 0.5 * (UPPER + LOWER) + 0.8 * UPPER, abs=1e-6), (
        "the committed target must still be smoothed (EMA) like Expert's")
