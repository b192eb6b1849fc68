"""Autograder for Problem 3 (dagger.py): DeterministicExpert.act, rollout_episode,
rollout_and_relabel.

The student's code runs in a process of its own (tools/sandbox.py, provided/grading/),
with spy policies and envs put where the study guide's code looks them up:
`dagger.FlappyBirdEnv`, `dagger.DeterministicExpert`. This file never imports dagger.py.
It believes only what it can check: it replays the env on the executed actions and seeds
that came back, and computes the expected states, labels and windows itself.
"""

import numpy as np
import pytest
import torch

from env.flappy import DOUBLE_GAP_CENTRES, FlappyBirdEnv
from expert import Expert, collect_expert_data
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS, window_chunks
from provided.evaluation import rollout_batch
from provided.grading.spies import RAMP, ScriptedPolicy
from provided.grading.tasks import LEARNER_GAP
from provided.seeds import demo_seed
from tools.sandbox import StudentError, call, prepare, shaped

prepare("dagger")  # start the student process before any test's clock runs

UPPER, LOWER = DOUBLE_GAP_CENTRES
COMMIT_DIST = Expert().commit_dist  # the experts commit to a gap closer than this


def student(task, shapes: dict, **args):
    """Run a task on dagger.py in the student process and check the shapes of its answer;
    a failure there fails the test."""
    try:
        return shaped(call(task, "dagger", **args), **shapes)
    except StudentError as err:
        raise pytest.fail.Exception(str(err), pytrace=False) from None  # said once, unchained


LOG = {"seeds": (None,), "lengths": (None,), "executed": (None,)}  # what the spy env saw


class GapOneCoin:
    """expert.Expert picks gap 1 when rng.random() < 0.5: this coin always says gap 1."""

    def random(self):
        return 0.0


def reference_labels(states) -> np.ndarray:
    """What the DeterministicExpert must say for one episode's states: expert.Expert, freshly
    reset, with a coin that always picks gap 1."""
    reference = Expert()
    reference.rng = GapOneCoin()
    return np.array([reference.act(np.asarray(s, np.float32)) for s in states])


def replay(difficulty, seed, executed, max_steps=None) -> np.ndarray:
    """Play `executed` in a fresh env from `seed`; the (T, 4) observations before each action.

    Fails unless the episode ends exactly after the last action, as a rollout must.
    """
    env = FlappyBirdEnv(difficulty)
    obs, _ = env.reset(seed=int(seed))
    seen, done = [], False
    for t, action in enumerate(executed):
        if done:
            pytest.fail(f"the episode went on after it had ended (step {t}): stop on "
                        f"terminated or truncated", pytrace=False)
        seen.append(obs)
        obs, _, terminated, truncated, _ = env.step(np.array([action]))
        done = terminated or truncated or (max_steps is not None and t + 1 >= max_steps)
    if not done:
        pytest.fail(f"the episode was stopped after {len(executed)} steps although it had not "
                    f"ended: play until terminated or truncated", pytrace=False)
    return np.array(seen, np.float64).reshape(-1, 4)


def scripted_actions(observations, gap_index=2, chunk=ACTION_CHUNK) -> np.ndarray:
    """The actions the spy policy's chunks give when queried every EXECUTE_STEPS steps."""
    policy = ScriptedPolicy(gap_index, chunk=chunk)
    actions = []
    for t in range(len(observations)):
        if t % EXECUTE_STEPS == 0:
            chunk_t = policy.get_action_chunk(torch.tensor(observations[t], dtype=torch.float32))
        actions.append(float(chunk_t[t % EXECUTE_STEPS]))
    return np.array(actions)


def episodes(answer, difficulty="hard", max_steps=None, policy=None) -> list[np.ndarray]:
    """The student's episodes as the spy env logged them, each replayed here; with `policy`
    (observations -> actions), each must have executed exactly that policy's actions."""
    bounds = np.cumsum([0, *answer["lengths"]])
    if bounds[-1] != len(answer["executed"]) or len(answer["seeds"]) != len(answer["lengths"]):
        pytest.fail("the spy env's log does not add up", pytrace=False)
    replayed = []
    for seed, a, b in zip(answer["seeds"], bounds[:-1], bounds[1:]):
        observations = replay(difficulty, seed, answer["executed"][a:b], max_steps)
        if policy is not None:
            np.testing.assert_allclose(answer["executed"][a:b], policy(observations), rtol=0,
                                       atol=1e-6, err_msg=(
                "the executed actions are not the given policy's chunks, queried every "
                "EXECUTE_STEPS steps: pass policy on to rollout_episode and execute what it "
                "returns"))
        replayed.append(observations)
    return replayed


def expected_windows(replayed, chunk=ACTION_CHUNK, labels=reference_labels):
    states, actions = [], []
    for observations in replayed:
        ep_states, ep_actions = window_chunks(list(observations), list(labels(observations)), chunk)
        states += ep_states
        actions += ep_actions
    return (np.array(states, np.float64).reshape(-1, 4),
            np.array(actions, np.float64).reshape(-1, chunk))


def as_windows(answer, chunk=ACTION_CHUNK):
    """The returned (new_states, new_actions) as (N, 4) and (N, chunk) arrays."""
    states, actions = answer.get("states"), answer.get("actions")
    if states is None or actions is None or not {states.dtype.kind, actions.dtype.kind} <= set("iuf"):
        pytest.fail("rollout_and_relabel must return numbers: states and chunks of actions",
                    pytrace=False)
    if states.size == 0 and actions.size == 0:
        return states.reshape(0, 4), actions.reshape(0, chunk)
    if states.ndim != 2 or states.shape[1] != 4:
        pytest.fail(f"new_states must hold one (4,) state per window, got shape {states.shape}",
                    pytrace=False)
    if actions.shape != (len(states), chunk):
        pytest.fail(f"new_actions must hold one ({chunk},) chunk of expert actions per state, "
                    f"got shape {actions.shape} for {len(states)} states", pytrace=False)
    return states, actions


def play(difficulty="hard", seed=0, gap_index=2, **args):
    """rollout_episode in the student process; (answer, the replayed states). The episode
    must be a whole one, played with the given policy."""
    answer = student("rollout_episode", {**LOG, "states": (None, 4), "labels": (None,)},
                     difficulty=difficulty, seed=seed, gap_index=gap_index, **args)
    assert list(answer["seeds"]) == [seed], (
        f"rollout_episode reset the env with seeds {list(answer['seeds'])}; reset it once, "
        f"with env.reset(seed=seed)")
    return answer, episodes(answer, difficulty,
                            policy=lambda obs: scripted_actions(obs, gap_index))[0]


def test_rollout_episode_returns_one_state_and_label_per_step():
    answer, replayed = play()
    states, labels = answer["states"], answer["labels"]
    assert len(states) == len(labels) == len(replayed), (
        f"rollout_episode returned {len(states)} states and {len(labels)} labels for an episode "
        f"of {len(replayed)} steps; store exactly one (state, expert action) pair per step")
    assert states.shape == (len(replayed), 4), (
        "each stored state must be one (4,) observation, the one seen before the step")


def test_relabel_uses_expert_not_policy_actions():
    # The policy flies through the lower gap; the deterministic expert would take the upper one.
    answer, replayed = play(gap_index=2)
    labels = answer["labels"]
    assert labels.shape == (len(replayed),), "one label per step"
    assert not np.allclose(labels, answer["executed"], atol=1e-3), (
        "rollout_episode stored the policy's actions as labels; DAgger labels must come from "
        "the expert at the visited state (expert.act(obs))")
    np.testing.assert_allclose(labels, reference_labels(replayed), rtol=0, atol=1e-7, err_msg=(
        "the labels are not what a freshly reset DeterministicExpert says at the visited states, "
        "in order: label each state before stepping, reset the expert first, and call "
        "expert.act exactly once per step"))


def test_labels_belong_to_the_state_before_the_step():
    answer, replayed = play()
    states = answer["states"]
    assert states.shape == replayed.shape, "one stored state per step"
    np.testing.assert_array_equal(states[0], replayed[0], err_msg=(
        "the first stored state must be the observation returned by env.reset"))
    np.testing.assert_array_equal(states, replayed, err_msg=(
        "stored states are shifted: store the observation the action was chosen for, "
        "not the one returned after env.step"))


def test_states_are_copied_when_the_env_reuses_its_observation_buffer():
    answer, replayed = play(reuse_buffer=True)
    stored = answer["states"]
    assert len({s.tobytes() for s in stored}) > len(stored) // 2, (
        "all stored states are the same array: the env reuses its observation buffer, so "
        "append obs.copy(), not obs")
    np.testing.assert_array_equal(stored, replayed)


def test_policy_actions_are_executed_and_requeried_every_execute_steps():
    answer, replayed = play(gap_index=1)
    expected = scripted_actions(replayed, gap_index=1)
    for t, (action, wanted) in enumerate(zip(answer["executed"], expected)):
        assert action == pytest.approx(wanted, abs=1e-6), (
            f"step {t} executed {action:.5f}, expected chunk[{t % EXECUTE_STEPS}] = {wanted:.5f} "
            f"of the chunk queried at step {t - t % EXECUTE_STEPS}: query the policy every "
            f"EXECUTE_STEPS={EXECUTE_STEPS} steps (at t % EXECUTE_STEPS == 0) and execute its "
            f"chunk position t % EXECUTE_STEPS (not the expert's action)")


def test_expert_is_reset_at_the_start_of_each_episode():
    # dagger.DeterministicExpert() hands out an expert that has already seen a pipe.
    answer, replayed = play(labeller="stale")
    np.testing.assert_allclose(answer["labels"], reference_labels(replayed), rtol=0, atol=1e-7,
                               err_msg=("labels depend on what the expert saw before this "
                                        "episode: call expert.reset() before the episode"))


def test_rollout_episode_runs_until_the_episode_ends():
    answer, replayed = play(difficulty="easy", gap_index=1)
    assert len(replayed) == 1000 and len(answer["states"]) == 1000, (
        "a policy that follows the gap survives to truncation at 1000 steps; play until "
        "terminated or truncated")


def test_rollout_episode_matches_the_vectorised_evaluator():
    for seed in (3, 4):
        answer, _ = play(seed=seed, gap_index=2)
        lengths, batch_states = rollout_batch(ScriptedPolicy(2), "hard", [seed], record_states=True)
        assert len(answer["states"]) == lengths[0], (
            "rollout_episode and the evaluator disagree on the episode length")
        np.testing.assert_array_equal(answer["states"], batch_states[0])


def test_rollout_episode_stores_float32_arrays():
    answer, replayed = play()
    np.testing.assert_array_equal(answer["states"], replayed)
    bad = [k for k in answer["state_kinds"] if str(k) != "ndarray float32 (4,)"]
    assert not bad, f"stored states must be float32 (4,) arrays (obs.copy()), got {bad[0]}"


def relabel(num_episodes=2, seed=10, **args):
    """rollout_and_relabel in the student process; (answer, its replayed episodes). Every
    episode must be a whole one, played with the given policy."""
    answer = student("rollout_and_relabel", LOG, difficulty="hard", num_episodes=num_episodes,
                     seed=seed, **args)
    assert len(answer["seeds"]) == num_episodes, (
        f"{num_episodes} episodes were asked for, {len(answer['seeds'])} were played in the env "
        f"that dagger.FlappyBirdEnv(difficulty=..., pipe_speed=...) made: make the env with "
        f"it and play every episode with rollout_episode")
    chunk = args.get("action_chunk", ACTION_CHUNK)
    if args.get("device", "cpu") == "meta":  # the spy answers 0.5 (+ ramp) to a right query
        def policy(obs):
            return np.array([0.5 + (t % EXECUTE_STEPS) * RAMP for t in range(len(obs))])
    else:
        def policy(obs):
            return scripted_actions(obs, args.get("gap_index", 2), chunk)
    return answer, episodes(answer, max_steps=args.get("max_steps"), policy=policy)


def test_rollout_and_relabel_windows_each_episode_separately():
    answer, replayed = relabel(2, seed=10)
    states, actions = as_windows(answer)
    want_states, want_actions = expected_windows(replayed)
    assert states.shape == want_states.shape, (
        f"expected {len(want_states)} windows (T - {ACTION_CHUNK} + 1 per episode), got "
        f"{len(states)}: window each episode separately, dropping the last "
        f"{ACTION_CHUNK - 1} states")
    np.testing.assert_array_equal(states, want_states, err_msg=(
        "window i must start at state i of its episode, episodes in order with seeds seed + ep"))
    np.testing.assert_allclose(actions, want_actions, rtol=0, atol=1e-7, err_msg=(
        "chunk i must be the expert labels i .. i + action_chunk - 1 of the same episode"))


def test_rollout_and_relabel_plays_the_policy_it_is_given():
    answer, replayed = relabel(2, seed=30)  # relabel() checks every executed action
    states, _ = as_windows(answer)
    np.testing.assert_array_equal(states, expected_windows(replayed)[0])


def test_rollout_and_relabel_uses_seed_plus_episode_index():
    answer, _ = relabel(3, seed=20)
    assert list(answer["seeds"]) == [20, 21, 22], (
        f"episodes were played on env seeds {list(answer['seeds'])}; episode ep must start "
        f"from env.reset(seed=seed + ep), in order")
    states, _ = as_windows(answer)
    starts = [FlappyBirdEnv("hard").reset(seed=20 + ep)[0] for ep in range(3)]
    assert all((states == start).all(axis=1).any() for start in starts), (
        "the returned windows must come from the episodes played")


def test_rollout_and_relabel_resets_the_expert_between_episodes():
    answer, replayed = relabel(2, seed=0, labeller="stale")
    _, actions = as_windows(answer)
    n = len(replayed[1]) - ACTION_CHUNK + 1
    np.testing.assert_allclose(actions[-n:], expected_windows(replayed[1:])[1], atol=1e-7,
                               err_msg="episode 2's labels depend on episode 1 or on what the "
                                       "expert saw before: reset the expert per episode")


def test_rollout_and_relabel_labels_with_the_deterministic_expert_class():
    # The dagger_stochastic ablation swaps dagger.DeterministicExpert for another labeller.
    answer, replayed = relabel(2, seed=0, labeller="constant")
    states, actions = as_windows(answer)
    np.testing.assert_array_equal(states, expected_windows(replayed)[0])
    np.testing.assert_allclose(actions, 0.123, rtol=0, atol=1e-7, err_msg=(
        "the labels are not those of the DeterministicExpert class as dagger.py names it: "
        "make the expert with DeterministicExpert() (the ablations put another labeller there)"))


def test_rollout_and_relabel_puts_float32_states_on_the_device():
    # The spy policy on "meta" answers 0.5 (+ ramp) to a float32 state on "meta" and 0.05 to
    # anything else; the executed actions, checked by replaying, show which it got.
    try:
        answer, replayed = relabel(1, seed=0, device="meta")
    except AssertionError:
        pytest.fail("the policy was not queried with a float32 state tensor on the given "
                    "device: pass device on to rollout_episode and make the state a float32 "
                    "tensor on it", pytrace=False)
    states, _ = as_windows(answer)
    np.testing.assert_array_equal(states, expected_windows(replayed)[0])


def test_rollout_and_relabel_windows_with_the_given_chunk_length():
    answer, replayed = relabel(1, seed=10, action_chunk=10)
    states, actions = as_windows(answer, chunk=10)
    want_states, want_actions = expected_windows(replayed, chunk=10)
    assert actions.shape == want_actions.shape, (
        f"with action_chunk=10 expected {len(want_actions)} chunks of 10, got {actions.shape}: "
        "pass action_chunk on to the windowing")
    np.testing.assert_allclose(actions, want_actions, rtol=0, atol=1e-7)


def test_rollout_and_relabel_drops_episodes_shorter_than_a_chunk():
    answer, _ = relabel(2, seed=0, max_steps=5)
    assert answer["states"].size == 0 and answer["actions"].size == 0, (
        f"episodes of 5 steps give no windows, got {answer['states'].shape} and "
        f"{answer['actions'].shape}")
    answer, replayed = relabel(2, seed=0, max_steps=25)
    states, actions = as_windows(answer)
    assert states.shape == (12, 4) and actions.shape == (12, ACTION_CHUNK), (
        "two 25-step episodes give 6 windows each")
    np.testing.assert_allclose(actions, expected_windows(replayed)[1], rtol=0, atol=1e-7)


def test_deterministic_expert_commits_to_gap_one_every_time():
    far = [0.5, UPPER, LOWER, COMMIT_DIST + 0.05]
    near = [0.5, UPPER, LOWER, COMMIT_DIST - 0.05]
    answer = student("deterministic_expert", {"labels": (50,)}, states=[far, near] * 25,
                     smoothing=0.0)
    labels = answer["labels"]
    assert labels[0] == pytest.approx(0.5 * (UPPER + LOWER), abs=1e-6), (
        "far from the pipe, hover at the midpoint")
    assert labels[1] == pytest.approx(UPPER, abs=1e-6), (
        f"once committed the DeterministicExpert must target gap 1 ({UPPER}), got "
        f"{labels[1]:.3f}: the raw target is the upper gap on every pipe, never gap 2, a "
        f"random gap or the midpoint")
    np.testing.assert_allclose(labels[1::2], UPPER, atol=1e-6, err_msg=(
        "the committed target must be gap 1 every time, never a random gap"))
    assert bool(answer["all_floats"]), "act must return a Python float"


def test_deterministic_expert_is_expert_always_choosing_gap_one():
    # States from the provided evaluator, so that this grades DeterministicExpert.act alone.
    states = rollout_batch(ScriptedPolicy(2), "hard", [0], record_states=True)[1][0]
    answer = student("deterministic_expert", {"labels": (len(states),)}, states=states.tolist())
    np.testing.assert_allclose(answer["labels"], reference_labels(states), rtol=0, atol=1e-9,
                               err_msg=(
        "DeterministicExpert must act exactly like expert.Expert with a coin that always says "
        "gap 1: set raw_target and let the given _smooth_target line smooth it"))
    far = [0.5, UPPER, LOWER, COMMIT_DIST + 0.05]
    near = [0.5, UPPER, LOWER, COMMIT_DIST - 0.05]
    smoothed = student("deterministic_expert", {"labels": (2,)}, states=[far, near])["labels"][1]
    assert smoothed == pytest.approx(0.2 * 0.5 * (UPPER + LOWER) + 0.8 * UPPER, abs=1e-6), (
        "the committed target must still be smoothed (EMA) like Expert's")


def test_run_dagger_aggregates_every_round():
    # Problem 1's bc_loss is replaced by a stand-in loss, so this grades Problem 3 alone.
    answer = student("run_dagger", {**LOG, "rounds": (3,), "n_samples": (3,),
                                    "states": (None, 4), "actions": (None, ACTION_CHUNK)},
                     rounds=3)
    assert list(answer["rounds"]) == [1, 2, 3], "run_dagger must evaluate every round"
    # The learner handed to rollout_and_relabel flies as the scripted spy does: playing it
    # is what DAgger's rollouts are for.
    replayed = episodes(answer, policy=lambda obs: scripted_actions(obs, LEARNER_GAP))
    assert len(replayed) == 2, "one rollout episode per round after the first"
    states, actions = expected_windows(replayed)
    np.testing.assert_array_equal(answer["states"], states, err_msg=(
        "the data rollout_and_relabel returned is not the windows of the episodes it played"))
    np.testing.assert_allclose(answer["actions"], actions, rtol=0, atol=1e-7)
    demos = len(collect_expert_data("hard", 1, demo_seed(0))[0])
    per_round = [len(expected_windows([r])[0]) for r in replayed]
    assert list(answer["n_samples"]) == [demos, demos + per_round[0], demos + sum(per_round)], (
        "each round adds the new windows to the data and keeps the old")
