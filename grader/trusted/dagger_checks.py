"""Problem 3's checks, the trusted side of tests/test_dagger.py: what the student's
rollout_episode and rollout_and_relabel are asked (`play`, `relabel`), and what the trusted
side computes to check what came back. It believes only what it can check: it replays the
env on the executed actions and seeds that came back (`episodes`), and computes the expected
states, labels (`reference_labels`) and windows (`expected_windows`) itself.

The tests register with `blame` (grader/trusted/blame.py), which names, when a test fails,
the earlier piece to fix first. Like every module of grader/trusted/ it never imports a
student file: the student's code runs in the student process, with the spies of
grader/sandboxed/spies.py, whose scripted policy this side plays again
(`scripted_actions`) to know what it must have done.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from env.flappy import ACTION_MEANING, DEFAULT_PIPE_SPEED, FlappyBirdEnv
from expert import Expert
from grader.protocol import SPY_DEFAULTS
from grader.sandboxed.spies import ScriptedPolicy
from grader.trusted.blame import Blame
from grader.trusted.checks import check, check_close, cut, fail, number_words, student_answer
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS, window_chunks

# A re-plan interval other than EXECUTE_STEPS, for the tests of another interval (the
# autograder's and the staff's): half of it, or one more where that is 0.
OTHER_INTERVAL = EXECUTE_STEPS // 2 or EXECUTE_STEPS + 1

ACT = "DeterministicExpert.act"
RUN_DAGGER = "run_dagger (provided)"
BLANK = {"deterministic_expert": ACT, "rollout_episode": "rollout_episode",
         "rollout_and_relabel": "rollout_and_relabel", "run_dagger": RUN_DAGGER,
         "run_dagger_real": RUN_DAGGER}  # task -> blank
# What a failure blames: the first earlier piece that is wrong. tests/test_dagger.py's tests
# register with it (`blame.needs`), in the file's order.
blame = Blame()


def student(task, shapes: dict, **args):
    """Run a task on dagger.py in the student process and check the shapes of its answer;
    a failure there fails the test, with the function it ran as the message's first word.
    The spies' options among `args` (protocol.SPY_DEFAULTS: gap_index, labeller, ...) go to
    the task as its `spies`."""
    spies = {name: args.pop(name) for name in SPY_DEFAULTS if name in args}
    return student_answer(task, "dagger", BLANK[task], shapes, **args,
                          **({"spies": spies} if spies else {}))


LOG = {"seeds": (None,), "lengths": (None,), "executed": (None,)}  # what the spy env saw


class GapOneCoin:
    """expert.Expert picks gap 1 when rng.random() < 0.5: this coin always says gap 1."""

    def random(self):
        return 0.0


def reference_labels(states, difficulty="hard") -> np.ndarray:
    """What the DeterministicExpert must say for one episode's states: expert.Expert, freshly
    reset, with a coin that always picks gap 1 (in drift mode commanding speeds, as the
    DeterministicExpert that main.py's runs make there does)."""
    reference = Expert(command=ACTION_MEANING[difficulty])
    reference.rng = GapOneCoin()
    return np.array([reference.act(np.asarray(s, np.float32)) for s in states])


def replay(difficulty, seed, executed, max_steps=None, blank="rollout_episode",
           pipe_speed=DEFAULT_PIPE_SPEED) -> np.ndarray:
    """Play `executed` in a fresh env from `seed`; the (T, 4) observations before each action.

    Fails unless the episode was reset with a seed and ends exactly after the last action,
    as a rollout must.
    """
    if seed < 0:  # how the spy env logs env.reset() without a seed, which replays nothing
        fail(f"{blank}: an episode was played from env.reset() without a seed, which no replay "
             f"can follow: reset every episode with env.reset(seed=...), the seed it is given")
    env = FlappyBirdEnv(difficulty, pipe_speed)
    obs, _ = env.reset(seed=int(seed))
    seen, done = [], False
    for t, action in enumerate(executed):
        if done:
            fail(f"{blank}: the episode went on after it had ended (step {t}): stop on "
                 f"terminated or truncated")
        seen.append(obs)
        obs, _, terminated, truncated, _ = env.step(np.array([action]))
        done = terminated or truncated or (max_steps is not None and t + 1 >= max_steps)
    if not done:
        fail(f"{blank}: the episode was stopped after {len(executed)} steps although it had not "
             f"ended: play until terminated or truncated")
    return np.array(seen, np.float64).reshape(-1, 4)


def every(interval):
    """The receding horizon of one re-plan interval: for step t, (the step the chunk
    executed at t was asked at, the position of that chunk executed)."""
    return lambda t: (t - t % interval, t % interval)


every_execute_steps = every(EXECUTE_STEPS)


def scripted_actions(observations, gap_index=2, chunk=ACTION_CHUNK, difficulty="hard",
                     schedule=every_execute_steps) -> np.ndarray:
    """The actions the spy policy's chunks give when asked and executed on `schedule`."""
    policy = ScriptedPolicy(gap_index, chunk=chunk, command=ACTION_MEANING[difficulty])
    chunks = {}
    actions = []
    for t in range(len(observations)):
        asked_at, position = schedule(t)
        if asked_at not in chunks:
            chunks[asked_at] = policy.get_action_chunk(
                torch.tensor(observations[asked_at], dtype=torch.float32))
        actions.append(float(chunks[asked_at][min(position, chunk - 1)]))
    return np.array(actions)


PLAY_THE_POLICY = (f"query the policy every EXECUTE_STEPS={EXECUTE_STEPS} steps (at "
                   f"t % EXECUTE_STEPS == 0) and execute position t % EXECUTE_STEPS of its "
                   f"chunk (the policy's action, not the expert's)")


def check_executed(executed, wanted, blank, episode, hint, labels=None, interval=EXECUTE_STEPS):
    """The executed actions of one episode against the policy's, re-planned every
    `interval` steps, said at the first step that differs; `labels`, the expert's, if
    executing them is the mistake to look for."""
    wrong = np.flatnonzero(~(np.abs(executed - wanted) <= 1e-6))
    if wrong.size and labels is not None and len(labels) == len(executed) and np.allclose(
            executed, labels, rtol=0, atol=1e-6):
        fail(f"{blank}: the executed actions are the expert's labels: execute the policy's "
             f"chunk, chunk[t % EXECUTE_STEPS], and store the expert's action as the label")
    if wrong.size:
        t = int(wrong[0])
        fail(f"{blank}: step {t} of episode {episode + 1} executed "
             f"{number_words(executed[t], wanted[t])}, but position {t % interval} of the "
             f"policy's chunk queried at step {t - t % interval} is "
             f"{number_words(wanted[t], executed[t])} ({wrong.size} of {len(executed)} steps "
             f"differ): {hint}")


def episodes(answer, difficulty="hard", max_steps=None, policy=None, blank="rollout_episode",
             hint=PLAY_THE_POLICY, labels=None, pipe_speed=DEFAULT_PIPE_SPEED,
             interval=EXECUTE_STEPS) -> list[np.ndarray]:
    """The student's episodes as the spy env logged them, each replayed here in the env
    asked for; with `policy` (observations -> actions, re-planned every `interval`
    steps), each must have executed exactly that policy's actions."""
    bounds = np.cumsum([0, *answer["lengths"]])
    if bounds[-1] != len(answer["executed"]) or len(answer["seeds"]) != len(answer["lengths"]):
        fail(f"{blank}: the spy env's log does not add up")
    replayed = []
    for episode, (seed, a, b) in enumerate(zip(answer["seeds"], bounds[:-1], bounds[1:])):
        observations = replay(difficulty, seed, answer["executed"][a:b], max_steps, blank,
                              pipe_speed)
        if policy is not None:
            check_executed(answer["executed"][a:b], policy(observations), blank, episode, hint,
                           None if labels is None else labels[a:b], interval)
        replayed.append(observations)
    return replayed


def expected_windows(replayed, chunk=ACTION_CHUNK, difficulty="hard"):
    states, actions = [], []
    for observations in replayed:
        ep_states, ep_actions = window_chunks(list(observations),
                                              list(reference_labels(observations, difficulty)),
                                              chunk)
        states += ep_states
        actions += ep_actions
    return (np.array(states, np.float64).reshape(-1, 4),
            np.array(actions, np.float64).reshape(-1, chunk))


def lengths(replayed) -> str:
    """The episodes' lengths in words: "2 episodes of 1000 and 238 steps"."""
    steps = [str(len(r)) for r in replayed]
    if len(steps) == 1:
        return f"1 episode of {steps[0]} steps"
    listed = ", ".join(steps[:-1]) if len(steps) <= 6 else ", ".join(steps[:5]) + ", ..."
    return f"{len(steps)} episodes of {listed} and {steps[-1]} steps"


def window_hint(count, replayed, chunk=ACTION_CHUNK) -> str:
    """What a wrong number of windows shows, in words."""
    if count == sum(max(len(r) - chunk, 0) for r in replayed):
        return (f"each episode gave one window too few: an episode of T steps gives "
                f"T - {chunk} + 1 windows (range(T - action_chunk + 1))")
    if count == max(sum(len(r) for r in replayed) - chunk + 1, 0) and len(replayed) > 1:
        return "the episodes were windowed as one: window each episode separately"
    return (f"window each episode separately, with window_chunks(ep_states, ep_expert_actions, "
            f"action_chunk): T - {chunk} + 1 windows per episode of T steps, dropping the last "
            f"{chunk - 1} states, and none for an episode shorter than a chunk")


def as_windows(answer, chunk=ACTION_CHUNK, replayed=None):
    """The returned (new_states, new_actions) as (N, 4) and (N, chunk) arrays; with the
    `replayed` episodes, as many windows as they give."""
    states, actions = answer.get("states"), answer.get("actions")
    check(states is not None and actions is not None
          and {states.dtype.kind, actions.dtype.kind} <= set("iuf"),
          "rollout_and_relabel: must return numbers: states and chunks of actions")
    if states.size == 0 and actions.size == 0:
        states, actions = states.reshape(0, 4), actions.reshape(0, chunk)
    check(states.ndim == 2 and states.shape[1] == 4,
          f"rollout_and_relabel: new_states must hold one (4,) state per window, got shape "
          f"{states.shape}")
    check(actions.shape == (len(states), chunk),
          f"rollout_and_relabel: new_actions must hold one ({chunk},) chunk of expert actions "
          f"per state, got shape {actions.shape} for {len(states)} states")
    if replayed is not None:
        want = sum(max(len(r) - chunk + 1, 0) for r in replayed)
        check(len(states) == want,
              f"rollout_and_relabel: expected {want} windows from {lengths(replayed)} "
              f"(T - {chunk} + 1 per episode of T steps), got {len(states)}: "
              f"{window_hint(len(states), replayed, chunk)}")
    return states, actions


@functools.cache
def _act_on(states: bytes):
    rows = np.frombuffer(states).reshape(-1, 4)
    return student("deterministic_expert", {"labels": (len(rows),)},
                   states=rows.tolist())["labels"]


def blame_act(states, what="rollout_episode's labels"):
    """Fail, saying so, if the student's DeterministicExpert.act, freshly made, is wrong on
    these states: `what` comes from it. Each episode's states are asked about once."""
    def attributed(message):  # not `blame`: that is the module's Blame, used below
        failure = pytest.fail.Exception(cut(message), pytrace=False)
        failure.attributed = True  # needs() says it as it is
        raise failure from None

    try:
        labels = _act_on(np.ascontiguousarray(states, np.float64).tobytes())
    except pytest.fail.Exception as err:
        attributed(f"{what} come from {ACT}, which fails on this episode's states ({err.msg})")
    want = reference_labels(states)
    wrong = np.flatnonzero(~(np.abs(labels - want) <= 1e-7))
    if wrong.size:
        t = int(wrong[0])
        see = next((name for name in blame.group(ACT) if blame.verdict(name) is not None),
                   None)
        attributed(f"{what} come from {ACT}, which is wrong: at step {t} of this episode a "
                   f"freshly made DeterministicExpert says {number_words(labels[t], want[t])} "
                   f"where it must say {number_words(want[t], labels[t])}, as expert.Expert "
                   f"choosing gap 1 does; fix {ACT} first" + (f": see {see}" if see else ""))


def check_labels(labels, executed, replayed, expected, after_reset=""):
    """rollout_episode's labels against the expected ones; when they differ, the first
    explanation that fits: DeterministicExpert.act, the policy's actions, a shift."""
    if labels.shape == expected.shape and np.allclose(labels, expected, rtol=0, atol=1e-7):
        return
    blame_act(replayed)
    check(labels.shape == expected.shape,
          f"rollout_episode: returned {len(labels)} labels for an episode of {len(expected)} "
          f"steps; store one expert action per step")
    check(not np.allclose(labels, executed, atol=1e-3),
          "rollout_episode: stored the policy's actions as labels; DAgger labels must come "
          "from the expert at the visited state (expert.act(obs))")
    if len(labels) > 1 and np.allclose(labels[:-1], reference_labels(replayed[1:]), atol=1e-7):
        fail("rollout_episode: label t is the expert's action for the observation after step "
             "t: call expert.act(obs) on the observation the policy acts on, before env.step")
    check_close(labels, expected, after_reset or (
        "rollout_episode: the labels are not what a freshly reset DeterministicExpert says at "
        "the visited states, in order: label each state before stepping, reset the expert "
        "first, and call expert.act exactly once per step"), atol=1e-7, at="step", of="labels")


# How the devices are given, as callers give them, and said in a message.
GIVEN = {"torch.device": "torch.device(<a GPU>)", "str": "'<a GPU>' (a string)"}
MAKE_THE_STATE = ("make the state tensor with torch.as_tensor(obs, dtype=torch.float32, "
                  "device=device)")
ON_THE_DEVICE = f"{MAKE_THE_STATE}, with the device as it is given (a torch.device or a string)"


def check_queries(answer, blank, given_as=None, hint=ON_THE_DEVICE):
    """Every query of the spy policy, as it logged it, was a float32 state, on the GPU if
    the device was one (given as `given_as`), else on the CPU; the replay of the actions,
    which show the spy's verdict, confirms it."""
    queries = [str(q) for q in answer.get("queries", []) if str(q)]
    check(queries, f"{blank}: the policy was never asked for a chunk: ask it with "
          f"policy.get_action_chunk(state_tensor) every EXECUTE_STEPS steps")
    check(not any(q.startswith("forward") for q in queries),
          f"{blank}: the policy was called as policy(state_tensor), its forward, which is not a "
          f"chunk query (a FlowMatchingPolicy's forward is its velocity field): ask for a chunk "
          f"with policy.get_action_chunk(state_tensor)")
    on_gpu = given_as is not None
    for query in queries:
        where, dtype, shape = query.split(" ", 2)
        check(where == ("gpu" if on_gpu else "cpu") and dtype == "float32"
              and shape in ("(1, 4)", "(4,)"),
              f"{blank}: {f'with device={GIVEN[given_as]} ' if on_gpu else ''}the policy must "
              f"be asked with a float32 (1, 4) state tensor{' on that device' if on_gpu else ''}, "
              f"but it was asked with a {dtype} {shape} tensor on the {where}: {hint}")


def play(difficulty="hard", seed=0, gap_index=2, pipe_speed=DEFAULT_PIPE_SPEED,
         hint=PLAY_THE_POLICY, **args):
    """rollout_episode in the student process; (answer, the replayed states). The episode
    must be a whole one, played with the given policy (on the GPU, if asked: `device`,
    `given_as`), re-planned every EXECUTE_STEPS (or every `execute_steps`, which the task
    sets as dagger.EXECUTE_STEPS)."""
    interval = args.get("execute_steps", EXECUTE_STEPS)
    answer = student("rollout_episode", {**LOG, "states": (None, 4), "labels": (None,)},
                     difficulty=difficulty, seed=seed, gap_index=gap_index,
                     pipe_speed=pipe_speed, **args)
    check(list(answer["seeds"]) == [seed],
          f"rollout_episode: reset the env with seeds {[int(x) for x in answer['seeds'][:5]]}; "
          f"reset it once, with env.reset(seed=seed)")
    check_queries(answer, "rollout_episode", args.get("given_as"),
                  ON_THE_DEVICE if args.get("device") == "gpu" else MAKE_THE_STATE)
    return answer, episodes(
        answer, difficulty, args.get("max_steps"),
        policy=lambda obs: scripted_actions(obs, gap_index, difficulty=difficulty,
                                            schedule=every(interval)),
        labels=answer["labels"], pipe_speed=pipe_speed, hint=hint, interval=interval)[0]


# A wrong receding horizon, as the executed actions show it: (words, schedule).
WRONG_SCHEDULES = (
    ("the policy was asked for a new chunk at every step", lambda t: (t, t % EXECUTE_STEPS)),
    ("the policy was asked for a new chunk at every step", lambda t: (t, 0)),
    (f"a chunk was asked for every action_chunk={ACTION_CHUNK} steps, not every "
     f"EXECUTE_STEPS={EXECUTE_STEPS}", lambda t: (t - t % ACTION_CHUNK, t % EXECUTE_STEPS)),
    (f"a chunk was asked for every action_chunk={ACTION_CHUNK} steps and executed whole, not "
     f"every EXECUTE_STEPS={EXECUTE_STEPS}", lambda t: (t - t % ACTION_CHUNK, t % ACTION_CHUNK)),
    ("the policy was asked for a chunk only once, at the start",
     lambda t: (0, t % EXECUTE_STEPS)),
    ("the policy was asked for a chunk only once, at the start", lambda t: (0, t)),
)


def check_env(answer, difficulty, pipe_speed):
    """Every env the student's rollout_and_relabel made with dagger.FlappyBirdEnv (the spy
    env logs how) is the one asked for; the replay in that env confirms it."""
    for made, speed in zip(answer.get("envs", []), answer["pipe_speeds"]):
        check((str(made), float(speed)) == (difficulty, float(pipe_speed)),
              f"rollout_and_relabel: asked for difficulty={difficulty!r} and "
              f"pipe_speed={pipe_speed:g}, it played in an env made as "
              f"FlappyBirdEnv(difficulty={str(made)!r}, pipe_speed={float(speed):g}): make the "
              f"env with the given line, FlappyBirdEnv(difficulty=difficulty, "
              f"pipe_speed=pipe_speed)")


def relabel(num_episodes=2, seed=10, hint=None, difficulty="hard", pipe_speed=DEFAULT_PIPE_SPEED,
            **args):
    """rollout_and_relabel in the student process; (answer, its replayed episodes). Every
    episode must be a whole one, played with the given policy, in the env asked for (on the
    GPU, if asked: `device`, `given_as`)."""
    answer = student("rollout_and_relabel", {**LOG, "pipe_speeds": (None,)},
                     difficulty=difficulty, num_episodes=num_episodes, seed=seed,
                     pipe_speed=pipe_speed, **args)
    check(len(answer["seeds"]) == num_episodes,
          f"rollout_and_relabel: {num_episodes} episodes were asked for, {len(answer['seeds'])} "
          f"were played in the env that dagger.FlappyBirdEnv(difficulty=..., pipe_speed=...) "
          f"made: make the env with it and play every episode with rollout_episode")
    check_env(answer, difficulty, pipe_speed)
    hint = hint or ("play every episode with rollout_episode(env, policy, ...), passing on the "
                    "policy rollout_and_relabel is given")
    check_queries(answer, "rollout_and_relabel", args.get("given_as"), hint)
    chunk = args.get("action_chunk", ACTION_CHUNK)

    def policy(obs):
        return scripted_actions(obs, args.get("gap_index", 2), chunk, difficulty)
    return answer, episodes(answer, difficulty, max_steps=args.get("max_steps"), policy=policy,
                            blank="rollout_and_relabel", hint=hint, pipe_speed=pipe_speed)


@functools.cache
def episode_problem(labeller: str = "student") -> str | None:
    """What is wrong with the student's rollout_episode on one episode with this labeller,
    as a later test says it; None if nothing."""
    try:
        answer = student("rollout_episode", {**LOG, "states": (None, 4), "labels": (None,)},
                         difficulty="hard", seed=0, gap_index=2, labeller=labeller)
        episodes(answer, policy=scripted_actions)
        if labeller == "constant":
            check(np.allclose(answer["labels"], 0.123, rtol=0, atol=1e-7),
                  "rollout_episode: the labels are not those of the DeterministicExpert class as "
                  "dagger.py names it: make the expert with DeterministicExpert() in "
                  "rollout_episode (the ablations put another labeller there)")
    except pytest.fail.Exception as err:
        return (f"rollout_and_relabel's labels come from rollout_episode, which is wrong: "
                f"{cut(err.msg, 'prerequisite')}")
    return None


# A chunk length other than ACTION_CHUNK and still at least EXECUTE_STEPS (a rollout
# executes that many actions of each chunk): half of it, where that is enough.
OTHER_CHUNK = (ACTION_CHUNK // 2 if ACTION_CHUNK // 2 >= EXECUTE_STEPS
               else ACTION_CHUNK + EXECUTE_STEPS)
