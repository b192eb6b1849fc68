"""The autograder's tasks: each calls one student function with spies and returns arrays.

A task runs in the student process (grader/sandboxed/server.py). The trusted side
(grader/trusted/sandbox.py) asks for it by name with JSON arguments and gets back the dict of arrays
as an .npz, or the student code's error in words. Nothing here decides a grade.
"""

from __future__ import annotations

import functools
import io
import traceback

import numpy as np
import torch

import env  # noqa: F401  (preloaded for every task; registers the env)
import expert  # noqa: F401
import provided.evaluation  # noqa: F401  (preloaded for every task, with what they import)
import provided.training  # noqa: F401
# Making an optimiser (the real runs' training) first imports torch._dynamo: 2.6 s here, which
# every task's fork would pay again; preloaded, the server pays it once, before any clock.
import torch._dynamo  # noqa: F401,E402
from env.flappy import ACTION_MEANING, DEFAULT_PIPE_SPEED, FlappyBirdEnv
from grader import protocol
from grader.sandboxed import fake_gpu
from grader.sandboxed.spies import (LinearPolicy, ScriptedPolicy, SpyEnv, SpyVelocity,
                                    log_arrays, new_log, spy_env_factory, stand_in_loss,
                                    tensor)
from provided import tracebacks
from provided.chunks import ACTION_CHUNK, stack_pairs
from provided.patching import patched
from provided.policy import predict_chunks

TASKS = {}
LEARNER_GAP = 2  # run_dagger's learner, in its rollouts, aims at this observation entry


def task(fn):
    """Register a task under its function's name."""
    TASKS[fn.__name__] = fn
    return fn


def as_float_array(values, name: str) -> np.ndarray:
    """Student output as float64 for the trip home (float32 values survive exactly)."""
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} is not a list of numbers or arrays of one shape ({err})")


def _device(device: str, given_as: str = "torch.device"):
    """The device handed to student code, "cpu" or "gpu" (the stand-in GPU,
    grader/sandboxed/fake_gpu.py), given as a caller gives it: a torch.device or a string.
    Called before the student's module is imported: the stand-in must be set up before
    anything in the process runs a backward pass (fake_gpu.device says why)."""
    where = fake_gpu.device() if device == "gpu" else torch.device(device)
    return where if given_as == "torch.device" else str(where)


def error_words(err: BaseException) -> str:
    """What an exception says, "TypeError: ...", cut to what may cross to the trusted side."""
    lines = fake_gpu.plain("".join(traceback.format_exception_only(type(err), err)))
    return lines.strip()[-protocol.STUDENT_TEXT_CHARS:]


def attempt(phase: str, run) -> tuple:
    """A phase of a real run (main.py's code with the student's blanks): (what `run()`
    returned, or None, and the answer's words for the phase: "<phase>_error", the error
    that stopped it ("" if none), and "<phase>_raised_in", the student function it was
    raised in). Only an Exception is caught: exit() and the like end the task as ever."""
    try:
        return run(), {f"{phase}_error": np.array(""), f"{phase}_raised_in": np.array("")}
    except Exception as err:
        return None, {f"{phase}_error": np.array(error_words(err)),
                      f"{phase}_raised_in": np.array(raised_in(err)[:protocol.STUDENT_NAME_CHARS])}


def random_pairs(rows: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded float32 states (rows, 4) and action chunks (rows, ACTION_CHUNK) in [0, 1)."""
    generator = torch.Generator().manual_seed(seed)
    return (torch.rand(rows, 4, generator=generator).numpy(),
            torch.rand(rows, ACTION_CHUNK, generator=generator).numpy())


@task
def preflight(module: str):
    """Import the student's file, so that a broken one is found once."""
    __import__(module)
    return {"ok": np.array(True)}


# ---------------------------------------------------------------------------------------
# Problem 3 (dagger.py)
# ---------------------------------------------------------------------------------------
def _labeller_class(dagger, kind: str, difficulty: str):
    """What `dagger.DeterministicExpert` is replaced with for a task. In drift mode, whose
    action is a speed, it makes experts that command speeds, as main.py's runs do."""
    student_class = dagger.DeterministicExpert
    make = student_class
    if kind == "constant":  # labels that show they came from this name
        class Constant(student_class):
            def act(self, obs):
                return 0.123
        make = Constant
    elif kind == "stale":  # made dirty before the episode: reset() must clean it
        def make(*args, **kwargs):
            labeller = student_class(*args, **kwargs)
            labeller.act(np.array([0.9, 0.72, 0.28, 0.01], np.float32))
            labeller.act(np.array([0.9, 0.95, 0.95, 0.01], np.float32))
            return labeller
    command = ACTION_MEANING[difficulty]
    return make if command == "height" else functools.partial(make, command=command)


def _spies(spies: dict | None) -> dict:
    """A task's spy options: protocol.SPY_DEFAULTS with `spies` in place.

    Raises:
        TypeError: an option that is none of SPY_DEFAULTS' (a staff mistake, said once).
    """
    unknown = set(spies or {}) - set(protocol.SPY_DEFAULTS)
    if unknown:
        raise TypeError(f"unknown spy options {sorted(unknown)}; the options are "
                        f"{sorted(protocol.SPY_DEFAULTS)}")
    return {**protocol.SPY_DEFAULTS, **(spies or {})}


@task
def rollout_episode(difficulty: str, seed: int, spies: dict | None = None, device: str = "cpu",
                    given_as: str = "str", pipe_speed: float = DEFAULT_PIPE_SPEED,
                    action_chunk: int = ACTION_CHUNK, execute_steps: int | None = None):
    """The student's rollout_episode on a spy env with the scripted policy (`spies`: what
    they do, protocol.SPY_DEFAULTS). With `execute_steps`, dagger.EXECUTE_STEPS is that
    while the episode is played, as `--execute-steps` sets it (experiments/ablations.py's
    `replanning`)."""
    where = _device(device, given_as)  # first: see _device
    import dagger

    spy = _spies(spies)
    log = new_log()
    policy = ScriptedPolicy(spy["gap_index"], where, action_chunk, ACTION_MEANING[difficulty])
    interval = {} if execute_steps is None else {"EXECUTE_STEPS": execute_steps}
    with patched(dagger, DeterministicExpert=_labeller_class(dagger, spy["labeller"], difficulty),
                 **interval):
        spy_env = SpyEnv(FlappyBirdEnv(difficulty, pipe_speed), log, spy["reuse_buffer"],
                         spy["max_steps"])
        states, labels = dagger.rollout_episode(spy_env, policy, seed, action_chunk, where)
    kinds = [f"{type(s).__name__} {getattr(s, 'dtype', '')} {getattr(s, 'shape', '')}"
             for s in states]
    return {"states": as_float_array(states, "ep_states"),
            "labels": as_float_array(labels, "ep_expert_actions"),
            "state_kinds": np.array(kinds or [""]), "queries": np.array(policy.queries or [""]),
            **log_arrays(log)}


@task
def rollout_and_relabel(difficulty: str, num_episodes: int, seed: int,
                        spies: dict | None = None, pipe_speed: float = DEFAULT_PIPE_SPEED,
                        action_chunk: int = ACTION_CHUNK, device: str = "cpu",
                        given_as: str = "str"):
    """The student's rollout_and_relabel with the scripted policy, its envs made by
    dagger.FlappyBirdEnv spied on (`spies`: what they do, protocol.SPY_DEFAULTS)."""
    where = _device(device, given_as)  # first: see _device
    import dagger

    spy = _spies(spies)
    log = new_log()
    policy = ScriptedPolicy(spy["gap_index"], where, action_chunk, ACTION_MEANING[difficulty])
    with patched(dagger, FlappyBirdEnv=spy_env_factory(log, spy["reuse_buffer"], spy["max_steps"]),
                 DeterministicExpert=_labeller_class(dagger, spy["labeller"], difficulty)):
        states, actions = dagger.rollout_and_relabel(policy, difficulty, num_episodes,
                                                     pipe_speed, seed, action_chunk, where)
    return {"states": as_float_array(states, "new_states"),
            "actions": as_float_array(actions, "new_actions"),
            "queries": np.array(policy.queries or [""]), **log_arrays(log)}


@task
def deterministic_expert(states: list, smoothing: float | None = None, difficulty: str = "hard"):
    """The labels of one DeterministicExpert, made as in `difficulty`'s runs (in drift mode
    it commands speeds), on the states in order."""
    import dagger

    options = {} if smoothing is None else {"smoothing": smoothing}
    if ACTION_MEANING[difficulty] != "height":
        options["command"] = ACTION_MEANING[difficulty]
    labeller = dagger.DeterministicExpert(**options)
    labels = [labeller.act(np.asarray(s, np.float32)) for s in states]
    return {"labels": as_float_array(labels, "act's return values"),
            "all_floats": np.array(all(type(x) is float for x in labels))}


@task
def run_dagger(rounds: int = 3):
    import bc
    import dagger
    from provided.settings import DaggerSettings

    log = new_log()
    collected = []
    real_relabel = dagger.rollout_and_relabel

    def spy_relabel(policy, *args, **kwargs):
        # The learner handed over flies as the scripted spy does, so that the replay can
        # confirm that rollout_and_relabel played the policy it was given.
        new_states, new_actions = real_relabel(ScriptedPolicy(LEARNER_GAP), *args, **kwargs)
        collected.append((as_float_array(new_states, "new_states").reshape(-1, 4),
                          as_float_array(new_actions, "new_actions").reshape(-1, ACTION_CHUNK)))
        return new_states, new_actions

    with patched(bc, bc_loss=stand_in_loss), \
            patched(dagger, FlappyBirdEnv=spy_env_factory(log), rollout_and_relabel=spy_relabel):
        rows = dagger.run_dagger("hard", DaggerSettings(
            rounds=rounds, demo_episodes=1, episodes_per_round=1, eval_episodes=2, steps=2,
            steps_per_round=2))
    empty = (np.zeros((0, 4)), np.zeros((0, ACTION_CHUNK)))
    return {"rounds": np.array([r["round"] for r in rows], np.int64),
            "n_samples": np.array([r["n_samples"] for r in rows], np.int64),
            "states": np.concatenate([c[0] for c in collected] or [empty[0]]),
            "actions": np.concatenate([c[1] for c in collected] or [empty[1]]),
            **log_arrays(log)}


@task
def run_dagger_real(difficulty: str, rounds: int = 2, steps: int = 10):
    """run_dagger as main.py runs it, at tiny settings: the real BCPolicy, trained with
    the stand-in loss (Problem 3 is graded on its own), playing the student's
    rollout_and_relabel in spied envs, with the labeller main.py's runs use. Returns the
    rounds' rows, every pair rollout_and_relabel returned (stacked as run_dagger stacks
    them) and what the spy envs saw, or the error that stopped the run."""
    import bc
    import dagger
    from provided.settings import DaggerSettings

    log = new_log()
    returned = []
    real_relabel = dagger.rollout_and_relabel

    def spy_relabel(*args, **kwargs):
        # In drift mode main.py's runs make dagger.DeterministicExpert() command speeds
        # (experiments/ablations.py's labeller_class); _labeller_class does the same.
        with patched(dagger, DeterministicExpert=_labeller_class(dagger, "student", difficulty)):
            returned.append(real_relabel(*args, **kwargs))
        return returned[-1]

    settings = DaggerSettings(rounds=rounds, demo_episodes=1, episodes_per_round=1,
                              eval_episodes=1, steps=steps, steps_per_round=steps, batch_size=64)
    with patched(bc, bc_loss=stand_in_loss), \
            patched(dagger, FlappyBirdEnv=spy_env_factory(log), rollout_and_relabel=spy_relabel):
        rows, words = attempt("run", lambda: dagger.run_dagger(difficulty, settings))
    pairs = [stack_pairs(*r) for r in returned] if rows is not None else []
    return {"means": np.array([r["mean"] for r in rows or []], np.float64),
            "rounds": np.array([r["round"] for r in rows or []], np.int64),
            "states": np.concatenate([p[0] for p in pairs] or [np.zeros((0, 4))]),
            "actions": np.concatenate([p[1] for p in pairs] or [np.zeros((0, ACTION_CHUNK))]),
            **words, **log_arrays(log)}


# ---------------------------------------------------------------------------------------
# Problem 1 (bc.py)
# ---------------------------------------------------------------------------------------
@task
def bc_loss(cases: list):
    """Each case: {"weight", "bias", "states", "targets"}. Returns each loss and its
    gradients with respect to the linear policy's weight and bias."""
    import bc

    losses, dims, graphs, weight_grads, bias_grads = [], [], [], [], []
    for case in cases:
        policy = LinearPolicy(case["weight"], case["bias"])
        loss = bc.bc_loss(policy, tensor(case["states"]), tensor(case["targets"]))
        loss = torch.as_tensor(loss)
        dims.append(loss.dim())
        graphs.append(bool(loss.requires_grad))
        if loss.requires_grad and loss.dim() == 0:
            loss.backward()
        grad = policy.weight.grad
        weight_grads.append(np.zeros((4, policy.bias.shape[0])) if grad is None else grad.numpy())
        grad = policy.bias.grad
        bias_grads.append(np.zeros(policy.bias.shape[0]) if grad is None else grad.numpy())
        losses.append(float(loss.detach().reshape(-1)[0]) if loss.numel() else float("nan"))
    return {"losses": np.array(losses), "dims": np.array(dims), "graphs": np.array(graphs),
            "weight_grads": np.array(weight_grads, np.float64),
            "bias_grads": np.array(bias_grads, np.float64)}


@task
def bc_train(rows: int = 64, steps: int = 3):
    """A few steps of the real train_bc with the real BCPolicy on seeded random pairs, as
    main.py's runs train: each step's loss, or the error that stopped the training."""
    import bc

    bc.bc_loss  # noqa: B018  (a missing blank fails here as in every task, AttributeError)
    states, actions = random_pairs(rows)
    curve, words = attempt("train", lambda: bc.train_bc(bc.BCPolicy(), states, actions,
                                                        steps=steps, batch_size=16))
    return {"losses": np.zeros(0) if curve is None else curve.loss, **words}


# ---------------------------------------------------------------------------------------
# Problem 2 (flow.py)
# ---------------------------------------------------------------------------------------
def _calls(spy) -> dict:
    """The spy's log as arrays: x_t (K, B, T), t (K, B), states (K, B, 4), the dtypes of
    each call's x_t and t (K, 2), "float32", and where each call's x_t, t and states were
    ("cpu", "gpu": grader/sandboxed/fake_gpu.py)."""
    devices = np.array([fake_gpu.where(x) for call in spy.calls for x in call] or [""])
    if not spy.calls:
        return {"calls": np.array(0), "devices": devices}
    try:
        return {"calls": np.array(len(spy.calls)), "devices": devices,
                "x_t": np.stack([c[0].detach().cpu().double().numpy() for c in spy.calls]),
                "t": np.stack([c[1].detach().cpu().double().reshape(-1).numpy()
                               for c in spy.calls]),
                "states": np.stack([c[2].detach().cpu().double().numpy() for c in spy.calls]),
                "t_shapes": np.array([list(c[1].shape) == [len(c[2])] for c in spy.calls]),
                "dtypes": np.array([[str(x.dtype).removeprefix("torch.") for x in c[:2]]
                                    for c in spy.calls])}
    except (RuntimeError, ValueError) as err:
        raise TypeError(f"the model was called with tensors of unexpected shapes ({err})")


@task
def flow_loss(seed: int, rows: int, velocity: float = 0.3, calls: int = 1, device: str = "cpu"):
    """`calls` losses on seeded random states and actions, with one spy."""
    where = _device(device)  # first: see _device
    import flow

    generator = torch.Generator().manual_seed(seed)
    states = torch.rand(rows, 4, generator=generator)
    actions = torch.rand(rows, ACTION_CHUNK, generator=generator)
    spy = SpyVelocity(velocity)
    losses, graphs, grads, kinds = [], [], [], []
    for _ in range(calls):
        spy.zero_grad()
        loss = flow.flow_matching_loss(spy, states.to(where), actions.to(where))
        graphs.append(bool(loss.requires_grad))
        kinds.append(fake_gpu.where(loss))
        if loss.requires_grad and loss.dim() == 0:
            loss.backward()
        grads.append(0.0 if spy.offset.grad is None else float(spy.offset.grad))
        losses.append(float(loss.detach().reshape(-1)[0]) if loss.numel() else float("nan"))
        dims = loss.dim()
    return {"losses": np.array(losses), "graphs": np.array(graphs), "grads": np.array(grads),
            "dim": np.array(dims), "loss_devices": np.array(kinds), **_calls(spy)}


@task
def euler(seed: int, rows: int, num_steps: int, velocity: float, action_chunk: int = ACTION_CHUNK,
          calls: int = 1, device: str = "cpu", through_policy: bool = False):
    """`calls` samples of a constant velocity field, directly or via get_action_chunk (asked
    with a (1, 4) state, then with a (4,) one)."""
    where = _device(device)  # first: see _device
    import flow

    states = torch.rand(rows, 4, generator=torch.Generator().manual_seed(seed)).to(where)
    spy = SpyVelocity(velocity, action_chunk)
    outs, kinds = [], []
    for call in range(calls):
        if through_policy:  # the path the policies take: ChunkPolicy.get_action_chunk
            class SpiedPolicy(flow.FlowMatchingPolicy):
                def forward(self, x_t, t, states):  # the U-Net replaced by the spy
                    return spy(x_t, t, states)

            sampler = SpiedPolicy(action_chunk=action_chunk, num_steps=num_steps)
            out = sampler.get_action_chunk(states[0] if call % 2 else states[:1])
            kinds.append(f"{type(out).__name__} {getattr(out, 'dtype', '')} "
                         f"{getattr(out, 'shape', '')}")
            out = torch.as_tensor(out)[None]
        else:
            out = flow.euler_sample(spy, states, num_steps)
            kinds.append(f"{type(out).__name__} {tuple(getattr(out, 'shape', ()))} "
                         f"{fake_gpu.where(out)}")
        outs.append(torch.as_tensor(out).detach().cpu().double().numpy())
    result = {"kinds": np.array(kinds), **_calls(spy)}
    if all(o.shape == outs[0].shape for o in outs):
        result["out"] = np.stack(outs)
    return result


@task
def flow_real(rows: int = 32, steps: int = 2, samples: int = 2):
    """main.py's bc_flow at tiny settings: a few steps of the real train_flow with the
    real FlowMatchingPolicy (its U-Net), then a sample of `samples` chunks through the
    evaluator's path (predict_chunks, which calls the policy's own predict). Returns the
    losses and the chunks, or the error that stopped each phase, and the dtypes of x_t and
    t at every call of the policy ("float32 float32"), the first `train_calls` of them
    training's."""
    import flow

    flow.flow_matching_loss, flow.euler_sample  # noqa: B018  (as in bc_train)
    states, actions = random_pairs(rows)
    policy = flow.FlowMatchingPolicy()
    inputs = []
    policy.register_forward_pre_hook(lambda module, args: inputs.append(" ".join(
        str(getattr(x, "dtype", type(x).__name__)).removeprefix("torch.") for x in args[:2])))
    curve, trained = attempt("train", lambda: flow.train_flow(policy, states, actions,
                                                              steps=steps, batch_size=16))
    train_calls = len(inputs)
    policy.eval()
    out, sampled = attempt("sample", lambda: predict_chunks(policy, states[:samples],
                                                            torch.device("cpu")))
    return {"losses": np.zeros(0) if curve is None else curve.loss,
            "out": np.zeros((0, ACTION_CHUNK)) if out is None else as_float_array(out, "chunks"),
            "inputs": np.array(inputs or [""]), "train_calls": np.array(train_calls),
            **trained, **sampled}


def raised_in(err: BaseException) -> str:
    """The student function an error was raised in, "DeterministicExpert.act", from the
    innermost frame in its traceback of a student file that imported (provided.tracebacks'
    walk); "" if none, as for an error at import. For the messages only."""
    frames = tracebacks.frames_in(err, tracebacks.imported_student_files())
    return frames[-1].function if frames else ""


def answer(request: dict) -> bytes:
    """Run one request {"task", "args", "torch_seed"}; the answer as .npz bytes. An error
    is its words and the student function it was raised in."""
    try:
        torch.manual_seed(request.get("torch_seed", 0))
        data = TASKS[request["task"]](**request["args"])
    except BaseException as err:  # everything the student's code raises goes home as words
        data = {"error": np.array(error_words(err)),
                "raised_in": np.array(raised_in(err)[:protocol.STUDENT_NAME_CHARS])}
    buffer = io.BytesIO()
    np.savez(buffer, **data)
    return buffer.getvalue()
