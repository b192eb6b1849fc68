"""Autograder for Problem 3 (dagger.py): DeterministicExpert.act, rollout_episode,
rollout_and_relabel, and the provided run_dagger with them.

The student's code runs in a process of its own (grader/trusted/sandbox.py, grader/sandboxed/),
with spy policies and envs put where the study guide's code looks them up:
`dagger.FlappyBirdEnv`, `dagger.DeterministicExpert`. This file never imports dagger.py.
It believes only what it can check (grader/trusted/dagger_checks.py): it replays the env on
the executed actions and seeds that came back, and computes the expected states, labels
and windows itself.

The tests come in the order the pieces build on each other: DeterministicExpert.act, then
rollout_episode (whose labels come from act), then rollout_and_relabel (whose episodes come
from rollout_episode), then run_dagger (which aggregates what rollout_and_relabel returns),
and last run_dagger as main.py runs it, with the real BCPolicy, in hard and drift mode.
Every failure message starts with the function it blames. When a test of a later piece
fails while a piece it builds on is wrong, the message says so and names that piece's
failing test, instead of blaming the later function (`needs`). That changes only what a
failure says, never whether a test passes.
"""

import numpy as np
import pytest

from env.flappy import ACTION_MEANING, DOUBLE_GAP_CENTRES, FlappyBirdEnv
from expert import Expert, collect_expert_data
from grader.sandboxed.spies import ScriptedPolicy
from grader.sandboxed.tasks import LEARNER_GAP
from grader.trusted.checks import check, check_close, fail, number_words, raised_words
from grader.trusted.dagger_checks import (ACT, GIVEN, LOG, MAKE_THE_STATE, ON_THE_DEVICE,
                                          OTHER_CHUNK, OTHER_INTERVAL, PLAY_THE_POLICY, RUN_DAGGER,
                                          WRONG_SCHEDULES, as_windows, blame, check_executed,
                                          check_labels, check_queries, episode_problem,
                                          episodes, expected_windows, play, reference_labels,
                                          relabel, scripted_actions, student)
from grader.trusted.session import prepare
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.evaluation import rollout_batch
from provided.seeds import demo_seed

prepare("dagger")  # start the student process before any test's clock runs

UPPER, LOWER = DOUBLE_GAP_CENTRES
COMMIT_DIST = Expert().commit_dist  # the experts commit to a gap closer than this

# ---- what a failure blames ------------------------------------------------------------

# What a failure blames (grader/trusted/blame.py): the first earlier piece that is wrong, a
# group of the tests registered before: a blank's (all of ACT's), one test's, or one the
# tests join: the rollout_episode tests of what rollout_and_relabel takes from it (whole
# episodes played with the policy, the states seen before each step, the expert's labels
# for them), and the rollout_and_relabel tests of the windows run_dagger aggregates.
needs = blame.needs
EPISODES = "rollout_episode's episodes"
WINDOWS = "rollout_and_relabel's windows"

EPISODE_NEEDS_ACT = (f"rollout_episode's labels come from {ACT}, which is wrong", ACT)
RELABEL_NEEDS_ACT = (f"rollout_and_relabel's labels come from rollout_episode, whose labels come "
                     f"from {ACT}, which is wrong", ACT)
RELABEL_NEEDS_EPISODE = ("rollout_and_relabel's episodes come from rollout_episode, which is "
                         "wrong", EPISODES)
DAGGER_NEEDS = (
    (f"{RUN_DAGGER} aggregates what rollout_and_relabel returns, whose labels come from {ACT}, "
     f"which is wrong", ACT),
    (f"{RUN_DAGGER} aggregates what rollout_and_relabel returns, whose episodes come from "
     f"rollout_episode, which is wrong", EPISODES),
    (f"{RUN_DAGGER} aggregates what rollout_and_relabel returns, which is wrong", WINDOWS))


# ---- DeterministicExpert.act ----------------------------------------------------------

@needs(ACT)
def test_deterministic_expert_commits_to_gap_one_every_time():
    far = [0.5, UPPER, LOWER, COMMIT_DIST + 0.05]
    near = [0.5, UPPER, LOWER, COMMIT_DIST - 0.05]
    answer = student("deterministic_expert", {"labels": (50,)}, states=[far, near] * 25,
                     smoothing=0.0)
    labels = answer["labels"]
    check(labels[0] == pytest.approx(0.5 * (UPPER + LOWER), abs=1e-6),
          f"{ACT}: far from the pipe the target must be the midpoint between the gaps "
          f"({0.5 * (UPPER + LOWER):.3f}), got {number_words(labels[0])}")
    check(labels[1] == pytest.approx(UPPER, abs=1e-6),
          f"{ACT}: once committed the DeterministicExpert must target gap 1 ({UPPER}), got "
          f"{number_words(labels[1], UPPER)}: the raw target is the upper gap on every pipe, never "
          f"gap 2, a random gap or the midpoint")
    check_close(labels[1::2], np.full(25, UPPER), f"{ACT}: the committed target must be gap 1 "
         f"({UPPER}) every time, never a random gap", atol=1e-6, rtol=1e-7, at="commitment",
         of="committed targets")
    check(bool(answer["all_floats"]), f"{ACT}: act must return a Python float")


@needs(ACT)
def test_deterministic_expert_is_expert_always_choosing_gap_one():
    # States from the provided evaluator, so that this grades DeterministicExpert.act alone.
    states = rollout_batch(ScriptedPolicy(2), "hard", [0], record_states=True)[1][0]
    answer = student("deterministic_expert", {"labels": (len(states),)}, states=states.tolist())
    check_close(answer["labels"], reference_labels(states), f"{ACT}: it must act exactly like "
         f"expert.Expert with a coin that always says gap 1, step by step through an episode: "
         f"set raw_target and let the given _smooth_target line smooth it", atol=1e-9,
         at="step", of="labels")
    far = [0.5, UPPER, LOWER, COMMIT_DIST + 0.05]
    near = [0.5, UPPER, LOWER, COMMIT_DIST - 0.05]
    smoothed = student("deterministic_expert", {"labels": (2,)}, states=[far, near])["labels"][1]
    want = 0.2 * 0.5 * (UPPER + LOWER) + 0.8 * UPPER
    check(smoothed == pytest.approx(want, abs=1e-6),
          f"{ACT}: the committed target must still be smoothed (EMA) like Expert's: after the "
          f"midpoint, then gap 1, it must say {number_words(want, smoothed)}, got "
          f"{number_words(smoothed, want)}; return self._smooth_target(raw_target)")


def drift_states():
    """One drift episode's states, from the provided evaluator with the scripted policy
    commanding speeds: 151 steps, 53 of them committed to a pipe's gap."""
    policy = ScriptedPolicy(2, command=ACTION_MEANING["drift"])
    return rollout_batch(policy, "drift", [0], record_states=True)[1][0]


def check_drift_labels():
    """DeterministicExpert.act, made as drift mode's runs make it, against the reference
    over a whole drift episode."""
    states = drift_states()
    answer = student("deterministic_expert", {"labels": (len(states),)}, states=states.tolist(),
                     difficulty="drift")
    check_close(answer["labels"], reference_labels(states, "drift"), f"{ACT}: in drift mode "
         f"(DeterministicExpert(command=\"speed\"), which turns the smoothed target into a speed "
         f"command) it must act exactly like expert.Expert with a coin that always says gap 1: "
         f"set raw_target and let the given return line smooth it, once (smoothing the speed "
         f"command again, as if it were a height, steers the bird wrong)", atol=1e-9,
         at="step", of="labels")


@needs(ACT)
def test_deterministic_expert_commands_speeds_in_drift_mode():
    check_drift_labels()


# ---- rollout_episode ------------------------------------------------------------------

@needs("rollout_episode", joins=EPISODES)
def test_policy_actions_are_executed_and_requeried_every_execute_steps():
    # The spy adds the asked state's pipe distance (spies.STAMP), which changes every step,
    # and the chunk position (spies.RAMP) to its actions: the executed actions show at which
    # step each chunk was asked for and which position of it was executed.
    answer = student("rollout_episode", {**LOG, "states": (None, 4), "labels": (None,)},
                     difficulty="hard", seed=0, gap_index=1)
    check(list(answer["seeds"]) == [0], f"rollout_episode: reset the env with seeds "
          f"{[int(x) for x in answer['seeds'][:5]]}; reset it once, with env.reset(seed=seed)")
    check_queries(answer, "rollout_episode", hint=MAKE_THE_STATE)
    observations = episodes(answer)[0]
    executed = answer["executed"]
    if not np.allclose(executed, scripted_actions(observations, 1), rtol=0, atol=1e-6):
        for words, schedule in WRONG_SCHEDULES:
            if np.allclose(executed, scripted_actions(observations, 1, schedule=schedule),
                           rtol=0, atol=1e-6):
                fail(f"rollout_episode: the executed actions show that {words}: ask the policy "
                     f"for a chunk at t = 0, {EXECUTE_STEPS}, {2 * EXECUTE_STEPS}, ... (t % "
                     f"EXECUTE_STEPS == 0) and execute position t % EXECUTE_STEPS of the chunk "
                     f"asked last")
        check_executed(executed, scripted_actions(observations, 1), "rollout_episode", 0,
                       PLAY_THE_POLICY, answer["labels"])
    asked = len([q for q in answer.get("queries", []) if str(q)])
    want = -(-len(observations) // EXECUTE_STEPS)
    check(asked == want, f"rollout_episode: the policy must be asked for a chunk once every "
          f"EXECUTE_STEPS={EXECUTE_STEPS} steps, {want} times in this episode of "
          f"{len(observations)} steps, but it was asked {asked} times")


@needs("rollout_episode", joins=EPISODES)
def test_rollout_episode_replans_every_dagger_execute_steps_as_it_is_set():
    # --execute-steps (guide Q7) sets dagger.EXECUTE_STEPS: a rollout that re-plans by a
    # literal equal to today's value plays the default alone.
    interval = OTHER_INTERVAL
    answer, replayed = play(seed=2, gap_index=1, execute_steps=interval, hint=(
        f"with dagger.EXECUTE_STEPS set to {interval}, query the policy at t % EXECUTE_STEPS "
        f"== 0 and execute chunk[t % EXECUTE_STEPS]: read EXECUTE_STEPS, do not write its "
        f"value {EXECUTE_STEPS}"))
    asked = len([q for q in answer.get("queries", []) if str(q)])
    want = -(-len(replayed) // interval)
    check(asked == want, f"rollout_episode: with dagger.EXECUTE_STEPS set to {interval} the "
          f"policy must be asked {want} times in this episode of {len(replayed)} steps, once "
          f"every EXECUTE_STEPS steps, but it was asked {asked} times")


@needs("rollout_episode")
def test_rollout_episode_queries_the_policy_on_the_given_device():
    # On the stand-in GPU (grader/sandboxed/fake_gpu.py), which holds values as a GPU does,
    # the spy answers a float32 state as scripted and anything else with 0.05, which the
    # replay shows; the device is given as run_dagger's callers give it.
    for given_as in GIVEN:  # 150 steps (the spy env truncates them): 15 queries
        play(seed=1, device="gpu", given_as=given_as, hint=ON_THE_DEVICE, max_steps=150)


@needs("rollout_episode", joins=EPISODES)
def test_rollout_episode_returns_one_state_and_label_per_step():
    answer, replayed = play()
    states, labels = answer["states"], answer["labels"]
    check(len(states) == len(labels) == len(replayed),
          f"rollout_episode: returned {len(states)} states and {len(labels)} labels for an "
          f"episode of {len(replayed)} steps; store exactly one (state, expert action) pair "
          f"per step")


@needs("rollout_episode", joins=EPISODES)
def test_rollout_episode_runs_until_the_episode_ends():
    answer, replayed = play(difficulty="easy", gap_index=1)
    check(len(replayed) == 1000 and len(answer["states"]) == 1000,
          f"rollout_episode: a policy that follows the gap survives to truncation at 1000 "
          f"steps, but the episode had {len(replayed)} steps and {len(answer['states'])} "
          f"stored states; play until terminated or truncated")


@needs("rollout_episode", joins=EPISODES)
def test_labels_belong_to_the_state_before_the_step():
    answer, replayed = play()
    states = answer["states"]
    check(len(states) > 0 and np.array_equal(states[0], replayed[0]),
          "rollout_episode: the first stored state must be the observation returned by "
          "env.reset")
    check_close(states, replayed, "rollout_episode: stored states are shifted: store the observation "
         "the action was chosen for, not the one returned after env.step", rows="states",
         at="step")


@needs("rollout_episode", EPISODE_NEEDS_ACT, joins=EPISODES)
def test_relabel_uses_expert_not_policy_actions():
    # The policy flies through the lower gap; the deterministic expert would take the upper one.
    answer, replayed = play(gap_index=2)
    check_labels(answer["labels"], answer["executed"], replayed, reference_labels(replayed))


@needs("rollout_episode", EPISODE_NEEDS_ACT,
       ("rollout_episode: its labels are wrong even with a freshly made expert",
        "test_relabel_uses_expert_not_policy_actions"))
def test_expert_is_reset_at_the_start_of_each_episode():
    # dagger.DeterministicExpert() hands out an expert that has already seen a pipe.
    answer, replayed = play(labeller="stale")
    check_labels(answer["labels"], answer["executed"], replayed, reference_labels(replayed),
                 after_reset="rollout_episode: labels depend on what the expert saw before "
                             "this episode: call expert.reset() before the episode")


@needs("rollout_episode")
def test_states_are_copied_when_the_env_reuses_its_observation_buffer():
    answer, replayed = play(reuse_buffer=True)
    stored = answer["states"]
    check(len({s.tobytes() for s in stored}) > len(stored) // 2,
          "rollout_episode: all stored states are the same array: the env reuses its "
          "observation buffer, so append obs.copy(), not obs")
    check_close(stored, replayed, "rollout_episode: the stored states are not the observations seen "
         "before each step: append obs.copy() before env.step", rows="states", at="step")


@needs("rollout_episode", joins=EPISODES)
def test_rollout_episode_matches_the_vectorised_evaluator():
    for seed in (3, 4):
        answer, _ = play(seed=seed, gap_index=2)
        lengths, batch_states = rollout_batch(ScriptedPolicy(2), "hard", [seed], record_states=True)
        check(len(answer["states"]) == lengths[0],
              f"rollout_episode: the episode on seed {seed} stored {len(answer['states'])} "
              f"states where the provided evaluator plays {lengths[0]} steps with the same "
              f"policy")
        check_close(answer["states"], batch_states[0], f"rollout_episode: on seed {seed} the stored "
             f"states are not those the provided evaluator sees with the same policy",
             rows="states", at="step")


@needs("rollout_episode")
def test_rollout_episode_stores_float32_arrays():
    answer, replayed = play()
    check_close(answer["states"], replayed, "rollout_episode: the stored states are not the "
         "observations seen before each step", rows="states", at="step")
    bad = [k for k in answer["state_kinds"] if str(k) != "ndarray float32 (4,)"]
    check(not bad, f"rollout_episode: stored states must be float32 (4,) arrays (obs.copy()), "
          f"got {str(bad[0])[:100] if bad else ''}")


# ---- rollout_and_relabel --------------------------------------------------------------

@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE, joins=WINDOWS)
def test_rollout_and_relabel_windows_each_episode_separately():
    answer, replayed = relabel(2, seed=10)
    states, actions = as_windows(answer, replayed=replayed)
    want_states, want_actions = expected_windows(replayed)
    check_close(states, want_states, "rollout_and_relabel: window i must start at state i of its "
         "episode, episodes in order with seeds seed + ep", rows="windows", at="window")
    check_close(actions, want_actions, f"rollout_and_relabel: chunk i must be the expert labels "
         f"i .. i + action_chunk - 1 of the same episode, for the window that starts at "
         f"state i", atol=1e-7, rows="windows", at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE, joins=WINDOWS)
def test_rollout_and_relabel_plays_the_policy_it_is_given():
    answer, replayed = relabel(2, seed=30)  # relabel() checks every executed action
    states, _ = as_windows(answer, replayed=replayed)
    check_close(states, expected_windows(replayed)[0], "rollout_and_relabel: the windows are not "
         "those of the episodes played: window each episode's states with window_chunks",
         rows="windows", at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE, joins=WINDOWS)
def test_rollout_and_relabel_uses_seed_plus_episode_index():
    answer, replayed = relabel(3, seed=20)
    check(list(answer["seeds"]) == [20, 21, 22],
          f"rollout_and_relabel: episodes were played on env seeds "
          f"{[int(x) for x in answer['seeds'][:5]]}, "
          f"not [20, 21, 22] for seed=20; episode ep must start from env.reset(seed=seed + ep), "
          f"in order (pass seed + ep to rollout_episode)")
    states, _ = as_windows(answer, replayed=replayed)
    starts = [FlappyBirdEnv("hard").reset(seed=20 + ep)[0] for ep in range(3)]
    check(all((states == start).all(axis=1).any() for start in starts),
          "rollout_and_relabel: the returned windows must come from the episodes played, "
          "each starting with its first state")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE)
def test_rollout_and_relabel_plays_in_the_env_it_is_asked_for():
    # Easy mode, and drift, whose action is a speed (dagger.DeterministicExpert() then makes
    # experts that command speeds, as in main.py's runs), at pipe speeds other than the
    # default: the replay in the env asked for checks every state and label.
    for difficulty, pipe_speed, seed in (("easy", 0.007, 40), ("drift", 0.004, 50)):
        answer, replayed = relabel(2, seed=seed, difficulty=difficulty, pipe_speed=pipe_speed)
        states, actions = as_windows(answer, replayed=replayed)
        want_states, want_actions = expected_windows(replayed, difficulty=difficulty)
        mode = f"in {difficulty} mode at pipe_speed={pipe_speed:g}"
        check_close(states, want_states, f"rollout_and_relabel: {mode} the windows are not those of "
             f"the episodes played", rows="windows", at="window")
        check_close(actions, want_actions, f"rollout_and_relabel: {mode} the chunks are not the labels "
             f"of a DeterministicExpert() made as dagger.py names it (in drift mode it commands "
             f"speeds): let rollout_episode make it", atol=1e-7, rows="windows", at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE,
       ("rollout_and_relabel's labels come from rollout_episode, which does not reset its "
        "expert", "test_expert_is_reset_at_the_start_of_each_episode"))
def test_rollout_and_relabel_resets_the_expert_between_episodes():
    answer, replayed = relabel(2, seed=0, labeller="stale")
    _, actions = as_windows(answer, replayed=replayed)
    want = expected_windows(replayed[1:])[1]
    check_close(actions[len(actions) - len(want):], want, "rollout_and_relabel: episode 2's labels "
         "depend on episode 1 or on what the expert saw before: every episode needs a freshly "
         "reset expert (rollout_episode makes one)", atol=1e-7, rtol=1e-7, rows="windows",
         at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE,
       lambda: episode_problem(labeller="constant"))
def test_rollout_and_relabel_labels_with_the_deterministic_expert_class():
    # The dagger_stochastic ablation swaps dagger.DeterministicExpert for another labeller.
    answer, replayed = relabel(2, seed=0, labeller="constant")
    states, actions = as_windows(answer, replayed=replayed)
    check_close(states, expected_windows(replayed)[0], "rollout_and_relabel: the windows are not those "
         "of the episodes played", rows="windows", at="window")
    check_close(actions, np.full(actions.shape, 0.123), "rollout_and_relabel: the labels are not those "
         "of the DeterministicExpert class as dagger.py names it (the test put one there that "
         "always says 0.123): make the expert with DeterministicExpert(), as rollout_episode "
         "does (the ablations put another labeller there)", atol=1e-7, at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE,
       ("rollout_and_relabel's policy queries come from rollout_episode, which is wrong on a "
        "GPU", "test_rollout_episode_queries_the_policy_on_the_given_device"))
def test_rollout_and_relabel_puts_float32_states_on_the_device():
    # On the stand-in GPU, as in test_rollout_episode_queries_the_policy_on_the_given_device:
    # every query must be a float32 state there, and the replay confirms what the spy saw.
    for given_as in GIVEN:
        answer, replayed = relabel(1, seed=0, device="gpu", given_as=given_as, max_steps=150, hint=(
            "the policy was not asked with a float32 state tensor on the given device: pass "
            "device on to rollout_episode as it is given, which makes the state a float32 "
            "tensor there"))
        states, actions = as_windows(answer, replayed=replayed)
        want_states, want_actions = expected_windows(replayed)
        check_close(states, want_states, "rollout_and_relabel: the windows are not those of the "
             "episodes played", rows="windows", at="window")
        check_close(actions, want_actions, "rollout_and_relabel: chunk i must be the expert labels "
             "i .. i + action_chunk - 1 of the same episode", atol=1e-7, rows="windows",
             at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE)
def test_rollout_and_relabel_windows_with_the_given_chunk_length():
    chunk = OTHER_CHUNK
    answer, replayed = relabel(1, seed=10, action_chunk=chunk)
    given = answer.get("actions")
    if given is not None and given.ndim == 2 and given.size:
        check(given.shape[1] == chunk,
              f"rollout_and_relabel: with action_chunk={chunk} the chunks have {given.shape[1]} "
              f"actions: pass action_chunk on to the windowing, window_chunks(ep_states, "
              f"ep_expert_actions, action_chunk)")
    states, actions = as_windows(answer, chunk=chunk, replayed=replayed)
    want_states, want_actions = expected_windows(replayed, chunk=chunk)
    check(actions.shape == want_actions.shape,
          f"rollout_and_relabel: with action_chunk={chunk} expected {len(want_actions)} chunks of "
          f"{chunk}, got shape {actions.shape}: pass action_chunk on to the windowing")
    check_close(actions, want_actions, f"rollout_and_relabel: with action_chunk={chunk}, chunk i must "
         f"be the expert labels i .. i + {chunk - 1}: pass action_chunk on to the windowing",
         atol=1e-7, rows="windows", at="window")


@needs("rollout_and_relabel", RELABEL_NEEDS_ACT, RELABEL_NEEDS_EPISODE)
def test_rollout_and_relabel_drops_episodes_shorter_than_a_chunk():
    short, longer = ACTION_CHUNK - 1, ACTION_CHUNK + 5  # steps: no window, and 6 windows
    answer, _ = relabel(2, seed=0, max_steps=short)
    check(answer["states"].size == 0 and answer["actions"].size == 0,
          f"rollout_and_relabel: episodes of {short} steps give no windows (T < action_chunk = "
          f"{ACTION_CHUNK}), got states of shape {answer['states'].shape} and actions of shape "
          f"{answer['actions'].shape}")
    answer, replayed = relabel(2, seed=0, max_steps=longer)
    states, actions = as_windows(answer, replayed=replayed)
    each = longer - ACTION_CHUNK + 1
    check(states.shape == (2 * each, 4) and actions.shape == (2 * each, ACTION_CHUNK),
          f"rollout_and_relabel: two {longer}-step episodes give {each} windows each ({longer} - "
          f"{ACTION_CHUNK} + 1), got states of shape {states.shape} and chunks of shape "
          f"{actions.shape}")
    check_close(actions, expected_windows(replayed)[1], f"rollout_and_relabel: chunk i must be the "
         f"expert labels i .. i + action_chunk - 1 of the same {longer}-step episode", atol=1e-7,
         rows="windows", at="window")


# ---- run_dagger (provided), with the student's rollout_and_relabel --------------------

@needs(None, *DAGGER_NEEDS)
def test_run_dagger_aggregates_every_round():
    # Problem 1's bc_loss is replaced by a stand-in loss, so this grades Problem 3 alone.
    answer = student("run_dagger", {**LOG, "rounds": (3,), "n_samples": (3,),
                                    "states": (None, 4), "actions": (None, ACTION_CHUNK)},
                     rounds=3)
    check(list(answer["rounds"]) == [1, 2, 3],
          f"{RUN_DAGGER}: must evaluate every round, got rounds "
          f"{[int(x) for x in answer['rounds'][:5]]}")
    # The learner handed to rollout_and_relabel flies as the scripted spy does: playing it
    # is what DAgger's rollouts are for.
    replayed = episodes(answer, policy=lambda obs: scripted_actions(obs, LEARNER_GAP),
                        blank=RUN_DAGGER, hint="rollout_and_relabel must play the policy it "
                                               "is given, with rollout_episode")
    check(len(replayed) == 2, f"{RUN_DAGGER}: expected one rollout_and_relabel episode per "
          f"round after the first (2), got {len(replayed)}")
    states, actions = expected_windows(replayed)
    check_close(answer["states"], states, f"{RUN_DAGGER}: the data rollout_and_relabel returned is not "
         f"the windows of the episodes it played", rows="windows", at="window")
    check_close(answer["actions"], actions, f"{RUN_DAGGER}: the chunks rollout_and_relabel returned "
         f"are not the expert labels of the episodes it played", atol=1e-7, rows="windows",
         at="window")
    demos = len(collect_expert_data("hard", 1, demo_seed(0))[0])
    per_round = [len(expected_windows([r])[0]) for r in replayed]
    want = [demos, demos + per_round[0], demos + sum(per_round)]
    check(list(answer["n_samples"]) == want,
          f"{RUN_DAGGER}: each round must add the new windows to the data and keep the old: "
          f"expected {want} samples per round, got {[int(x) for x in answer['n_samples']]}")


# ---- run_dagger as main.py runs it, with the real BCPolicy -----------------------------

REAL_ROUNDS = 2  # round 1's BC, then one rollout_and_relabel of the real learner
REAL_ENVS = ("hard", "drift")
RAISED_IN = {"act": ACT, "DeterministicExpert.act": ACT, "rollout_episode": "rollout_episode"}


@pytest.mark.whole_run
@needs(None, *DAGGER_NEEDS)
def test_dagger_runs_as_main_py_runs_it_with_the_real_policy():
    # run_dagger at tiny settings with the real BCPolicy (trained with the stand-in loss),
    # which main.py's dagger runs: every pair rollout_and_relabel returned must be the
    # replayed episode's window with the expert's label, in the env of the run.
    for difficulty in REAL_ENVS:
        answer = student("run_dagger_real", {**LOG, "means": (None,), "rounds": (None,),
                                             "states": (None, 4),
                                             "actions": (None, ACTION_CHUNK)},
                         difficulty=difficulty, rounds=REAL_ROUNDS)
        mode = (f"run_dagger (provided), as main.py runs it with the real BCPolicy in "
                f"{difficulty} mode")
        error = str(answer["run_error"])
        if error:
            fail(f"{RAISED_IN.get(str(answer['run_raised_in']), 'rollout_and_relabel')}: {mode}, "
                 f"failed: {raised_words(error)}")
        check(list(answer["rounds"]) == list(range(1, REAL_ROUNDS + 1))
              and np.isfinite(answer["means"]).all(),
              f"{RUN_DAGGER}: {mode}, evaluated rounds {[int(r) for r in answer['rounds']]} with "
              f"means {[float(m) for m in answer['means']]}")
        replayed = episodes(answer, difficulty, blank="rollout_and_relabel")
        states, actions = expected_windows(replayed, difficulty=difficulty)
        check_close(answer["states"], states, f"rollout_and_relabel: {mode}, returned windows "
             f"that are not those of the episodes it played", rows="windows", at="window")
        check_close(answer["actions"], actions, f"rollout_and_relabel: {mode}, returned chunks "
             f"that are not the DeterministicExpert's labels of the episodes it played",
             atol=1e-6, rows="windows", at="window")
    # The tiny run's learner dies before drift's first pipe: the labels DAgger trains on
    # there, committed to a gap, are checked over a whole episode that reaches it.
    check_drift_labels()
