"""The student side of the autograder: runs a student's function and returns plain data.

The autograder's tests (tests/test_bc.py, test_flow.py, test_dagger.py) never import a
student file. They ask this module, in a process of its own (tools/sandbox.py starts it,
as an unprivileged user on Gradescope), to run one task: call a student function on given
inputs, with spy policies, spy envs and stand-ins put where the study guide's code looks
them up (`dagger.FlappyBirdEnv`, `dagger.DeterministicExpert`, `bc.bc_loss`). What comes
back is arrays: states, labels, executed actions, losses, gradients. The tests decide from
those alone, replaying the env and recomputing every answer themselves, so nothing said
here is believed unless the test can check it.

    python -m provided.harness SOCKET_FD                 # the fork server (Linux)
    python -m provided.harness --once REQUEST ANSWER     # one task (other systems)

Both are started by tools/sandbox.py, never by hand.

It holds no solution of any problem.
"""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import sys
import traceback

import gymnasium as gym
import numpy as np
import torch

import env  # noqa: F401  (preloaded for every task; registers the env)
import expert  # noqa: F401
from env.flappy import FlappyBirdEnv
import provided.evaluation  # noqa: F401  (preloaded for every task, with what they import)
import provided.training  # noqa: F401
from provided.chunks import ACTION_CHUNK
from provided.policy import ChunkPolicy

OUTPUT_LIMIT_BYTES = 1 << 20  # what one task may print; more gets it killed (SIGXFSZ)
TASKS = {}


def task(fn):
    """Register a task under its function's name."""
    TASKS[fn.__name__] = fn
    return fn


# ---------------------------------------------------------------------------------------
# Spies and stand-ins. Whatever they observe is also written into what they do, so that
# the trusted side can confirm it by replaying (the executed actions, say).
# ---------------------------------------------------------------------------------------
RAMP = 1e-4  # chunk position k adds k * RAMP to the action, so executed actions show k


class ScriptedPolicy(ChunkPolicy):
    """Aims at obs[gap_index] for the whole chunk, plus the ramp. With a float32 state on
    `device` it answers as scripted; with anything else it aims at 0.05, which shows in the
    executed actions."""

    def __init__(self, gap_index: int = 2, device: str = "cpu", chunk: int = ACTION_CHUNK):
        super().__init__()
        self.gap_index, self.device, self.chunk = gap_index, device, chunk

    def predict(self, states):
        ramp = torch.arange(self.chunk, dtype=torch.float32) * RAMP
        ok = states.device.type == self.device and states.dtype == torch.float32
        if not ok or states.device.type == "meta":  # a meta tensor has no values to read
            aim = torch.full((len(states), 1), 0.5 if ok else 0.05)
        else:
            aim = states[:, self.gap_index:self.gap_index + 1].cpu()
        return (aim + ramp).clamp(0, 1).to(states.device if states.device.type != "meta" else "cpu")

    def forward(self, states):
        return self.predict(states)

    def get_action_chunk(self, state_tensor):
        return self.predict(state_tensor.reshape(1, -1))[0].numpy()


class SpyEnv(gym.Wrapper):
    """Logs every reset seed and every executed action. With reuse_buffer it returns one
    array object for every observation, as some simulators do; with max_steps it truncates
    every episode after that many steps."""

    def __init__(self, inner, log: dict, reuse_buffer: bool = False, max_steps: int | None = None):
        super().__init__(inner)
        self.log, self.reuse_buffer, self.max_steps = log, reuse_buffer, max_steps
        self.buffer = np.zeros(4, np.float32)
        self.steps = 0

    def _out(self, obs):
        if self.reuse_buffer:
            self.buffer[:] = obs
            return self.buffer
        return obs

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.log["seeds"].append(-1 if seed is None else int(seed))
        self.log["episodes"].append([])
        self.steps = 0
        return self._out(obs), info

    def step(self, action):
        self.log["episodes"][-1].append(float(np.asarray(action).reshape(())))
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        truncated = truncated or (self.max_steps is not None and self.steps >= self.max_steps)
        return self._out(obs), reward, terminated, truncated, info


def new_log() -> dict:
    return {"seeds": [], "episodes": [], "envs": []}


def spy_env_factory(log: dict, reuse_buffer: bool = False, max_steps: int | None = None):
    """A stand-in for `dagger.FlappyBirdEnv` that makes spied envs."""
    def make(difficulty="hard", pipe_speed=None, **kwargs):
        kwargs = kwargs if pipe_speed is None else {**kwargs, "pipe_speed": pipe_speed}
        log["envs"].append(str(difficulty))
        return SpyEnv(FlappyBirdEnv(difficulty, **kwargs), log, reuse_buffer, max_steps)
    return make


def log_arrays(log: dict) -> dict:
    return {"seeds": np.array(log["seeds"], np.int64),
            "lengths": np.array([len(e) for e in log["episodes"]], np.int64),
            "executed": np.array([a for e in log["episodes"] for a in e], np.float64),
            "envs": np.array(log["envs"] or [""])}


def patched(module, **replacements):
    """Set module globals (the names student code looks up); returns an undo function."""
    saved = {name: getattr(module, name) for name in replacements}
    for name, value in replacements.items():
        setattr(module, name, value)
    return lambda: [setattr(module, n, v) for n, v in saved.items()]


def as_float_array(values, name: str) -> np.ndarray:
    """Student output as float64 for the trip home (float32 values survive exactly)."""
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} is not a list of numbers or arrays of one shape ({err})")


def tensor(values) -> torch.Tensor:
    return torch.tensor(np.asarray(values, np.float32))


# ---------------------------------------------------------------------------------------
# Problem 3 (dagger.py)
# ---------------------------------------------------------------------------------------
def _labeller_class(dagger, kind: str):
    """What `dagger.DeterministicExpert` is replaced with for a task."""
    student_class = dagger.DeterministicExpert
    if kind == "constant":  # labels that show they came from this name
        class Constant(student_class):
            def act(self, obs):
                return 0.123
        return Constant
    if kind == "stale":  # made dirty before the episode: reset() must clean it
        def stale(*args, **kwargs):
            labeller = student_class(*args, **kwargs)
            labeller.act(np.array([0.9, 0.72, 0.28, 0.01], np.float32))
            labeller.act(np.array([0.9, 0.95, 0.95, 0.01], np.float32))
            return labeller
        return stale
    return student_class


@task
def rollout_episode(difficulty: str, seed: int, gap_index: int = 2, reuse_buffer: bool = False,
                    labeller: str = "student"):
    import dagger

    log = new_log()
    undo = patched(dagger, DeterministicExpert=_labeller_class(dagger, labeller))
    try:
        env = SpyEnv(FlappyBirdEnv(difficulty), log, reuse_buffer)
        states, labels = dagger.rollout_episode(env, ScriptedPolicy(gap_index), seed,
                                                ACTION_CHUNK, "cpu")
    finally:
        undo()
    kinds = [f"{type(s).__name__} {getattr(s, 'dtype', '')} {getattr(s, 'shape', '')}"
             for s in states]
    return {"states": as_float_array(states, "ep_states"),
            "labels": as_float_array(labels, "ep_expert_actions"),
            "state_kinds": np.array(kinds or [""]), **log_arrays(log)}


@task
def rollout_and_relabel(difficulty: str, num_episodes: int, seed: int,
                        action_chunk: int = ACTION_CHUNK, gap_index: int = 2,
                        max_steps: int | None = None, labeller: str = "student",
                        device: str = "cpu"):
    import dagger

    log = new_log()
    undo = patched(dagger, FlappyBirdEnv=spy_env_factory(log, max_steps=max_steps),
                   DeterministicExpert=_labeller_class(dagger, labeller))
    try:
        states, actions = dagger.rollout_and_relabel(
            ScriptedPolicy(gap_index, device, action_chunk), difficulty, num_episodes,
            0.005, seed, action_chunk, device)
    finally:
        undo()
    return {"states": as_float_array(states, "new_states"),
            "actions": as_float_array(actions, "new_actions"), **log_arrays(log)}


@task
def deterministic_expert(states: list, smoothing: float | None = None):
    import dagger

    labeller = (dagger.DeterministicExpert() if smoothing is None
                else dagger.DeterministicExpert(smoothing=smoothing))
    labels = [labeller.act(np.asarray(s, np.float32)) for s in states]
    return {"labels": as_float_array(labels, "act's return values"),
            "all_floats": np.array(all(type(x) is float for x in labels))}


def stand_in_loss(policy, states, action_chunks):
    """Problem 3 trains with this instead of Problem 1's bc_loss, so that P3 is graded on
    its own. A smooth L1 (Huber) loss: it trains a BCPolicy, and it is not P1's answer."""
    return torch.nn.functional.smooth_l1_loss(policy(states), action_chunks, beta=0.1)


@task
def run_dagger(rounds: int = 3):
    import bc
    import dagger

    log = new_log()
    undo = [patched(bc, bc_loss=stand_in_loss),
            patched(dagger, FlappyBirdEnv=spy_env_factory(log))]
    collected = []
    real_relabel = dagger.rollout_and_relabel

    def spy_relabel(*args, **kwargs):
        new_states, new_actions = real_relabel(*args, **kwargs)
        collected.append((as_float_array(new_states, "new_states").reshape(-1, 4),
                          as_float_array(new_actions, "new_actions").reshape(-1, ACTION_CHUNK)))
        return new_states, new_actions

    undo.append(patched(dagger, rollout_and_relabel=spy_relabel))
    try:
        rows = dagger.run_dagger("hard", rounds=rounds, demo_episodes=1, episodes_per_round=1,
                                 eval_episodes=2, steps=2, steps_per_round=2)
    finally:
        for u in reversed(undo):
            u()
    empty = (np.zeros((0, 4)), np.zeros((0, ACTION_CHUNK)))
    return {"rounds": np.array([r["round"] for r in rows], np.int64),
            "n_samples": np.array([r["n_samples"] for r in rows], np.int64),
            "states": np.concatenate([c[0] for c in collected] or [empty[0]]),
            "actions": np.concatenate([c[1] for c in collected] or [empty[1]]),
            **log_arrays(log)}


# ---------------------------------------------------------------------------------------
# Problem 1 (bc.py)
# ---------------------------------------------------------------------------------------
class LinearPolicy(torch.nn.Module):
    """states (B, 4) @ weight (4, T) + bias (T,): a policy whose gradient the test knows."""

    def __init__(self, weight, bias):
        super().__init__()
        self.weight = torch.nn.Parameter(tensor(weight))
        self.bias = torch.nn.Parameter(tensor(bias))

    def forward(self, states):
        return states @ self.weight + self.bias

    def predict(self, states):
        return self(states)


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


# ---------------------------------------------------------------------------------------
# Problem 2 (flow.py)
# ---------------------------------------------------------------------------------------
class SpyVelocity(torch.nn.Module):
    """Velocity `velocity` + `offset` (a learnable parameter) everywhere; logs its inputs."""

    def __init__(self, velocity: float, action_chunk: int = ACTION_CHUNK):
        super().__init__()
        self.velocity, self.action_chunk = velocity, action_chunk
        self.offset = torch.nn.Parameter(torch.tensor(0.0))
        self.calls = []

    def forward(self, x_t, t, states):
        # copies: the caller may update x in place (x += dt * v) after this call
        self.calls.append((x_t.detach().clone(), t.detach().clone(), states.detach().clone()))
        return torch.zeros_like(x_t) + self.velocity + self.offset.to(x_t.device)


def _calls(spy) -> dict:
    """The spy's log as arrays: x_t (K, B, T), t (K, B), states (K, B, 4), and devices."""
    on_cpu = all(x.device.type == "cpu" for call in spy.calls for x in call)
    if not spy.calls or not on_cpu:
        return {"calls": np.array(len(spy.calls)),
                "devices": np.array([f"{x.device.type}" for call in spy.calls for x in call[:2]]
                                    or [""])}
    try:
        return {"calls": np.array(len(spy.calls)),
                "x_t": np.stack([c[0].detach().double().numpy() for c in spy.calls]),
                "t": np.stack([c[1].detach().double().reshape(-1).numpy() for c in spy.calls]),
                "states": np.stack([c[2].detach().double().numpy() for c in spy.calls]),
                "t_shapes": np.array([list(c[1].shape) == [len(c[2])] for c in spy.calls])}
    except (RuntimeError, ValueError) as err:
        raise TypeError(f"the model was called with tensors of unexpected shapes ({err})")


@task
def flow_loss(seed: int, rows: int, velocity: float = 0.3, calls: int = 1, device: str = "cpu"):
    """`calls` losses on seeded random states and actions, with one spy."""
    import flow

    generator = torch.Generator().manual_seed(seed)
    states = torch.rand(rows, 4, generator=generator)
    actions = torch.rand(rows, ACTION_CHUNK, generator=generator)
    spy = SpyVelocity(velocity)
    losses, graphs, grads = [], [], []
    for _ in range(calls):
        spy.zero_grad()
        loss = flow.flow_matching_loss(spy, states.to(device), actions.to(device))
        graphs.append(bool(loss.requires_grad))
        if loss.requires_grad and loss.dim() == 0 and device == "cpu":
            loss.backward()
        grads.append(0.0 if spy.offset.grad is None else float(spy.offset.grad))
        losses.append(float(loss.detach().reshape(-1)[0]) if device == "cpu" else float("nan"))
        dims = loss.dim()
    return {"losses": np.array(losses), "graphs": np.array(graphs), "grads": np.array(grads),
            "dim": np.array(dims), "actions": actions.double().numpy(), **_calls(spy)}


@task
def euler(seed: int, rows: int, num_steps: int, velocity: float, action_chunk: int = ACTION_CHUNK,
          calls: int = 1, device: str = "cpu", through_policy: bool = False):
    """`calls` samples of a constant velocity field, directly or via get_action_chunk."""
    import flow

    states = torch.rand(rows, 4, generator=torch.Generator().manual_seed(seed)).to(device)
    spy = SpyVelocity(velocity, action_chunk)
    outs = []
    for _ in range(calls):
        if through_policy:  # the path the policies take: ChunkPolicy.get_action_chunk
            class SpiedPolicy(flow.FlowMatchingPolicy):
                def forward(self, x_t, t, states):  # the U-Net replaced by the spy
                    return spy(x_t, t, states)

            sampler = SpiedPolicy(action_chunk=action_chunk, num_steps=num_steps)
            out = sampler.get_action_chunk(states[:1])
            outs.append(f"{type(out).__name__} {getattr(out, 'shape', '')}")
            out = torch.as_tensor(out)[None]
        else:
            out = flow.euler_sample(spy, states, num_steps)
            outs.append(f"{type(out).__name__} {tuple(getattr(out, 'shape', ()))} "
                        f"{getattr(getattr(out, 'device', None), 'type', '')}")
    result = {"kinds": np.array(outs), **_calls(spy)}
    if device == "cpu":
        result["out"] = torch.as_tensor(out).detach().double().numpy()
    return result


# ---------------------------------------------------------------------------------------
# The server: fork one child per task, so that every task starts from a clean process with
# torch already imported (importing it takes seconds; forking takes milliseconds).
# ---------------------------------------------------------------------------------------
@task
def preflight(module: str):
    """Import the student's file, so that a broken one is found once."""
    __import__(module)
    return {"ok": np.array(True)}


def answer(request: dict) -> bytes:
    """Run one request {"task", "args", "torch_seed"}; the answer as .npz bytes."""
    try:
        torch.manual_seed(request.get("torch_seed", 0))
        data = TASKS[request["task"]](**request["args"])
    except BaseException as err:  # everything the student's code raises goes home as words
        lines = traceback.format_exception_only(type(err), err)
        data = {"error": np.array("".join(lines).strip()[-2000:])}
    buffer = io.BytesIO()
    np.savez(buffer, **data)
    return buffer.getvalue()


def _die_with_parent() -> None:
    """Linux: be killed when the parent dies, so that nothing outlives a killed grader."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG


def _run_child(request_fd: int, result_fd: int, output_fd: int, user: tuple | None) -> None:
    """In the forked child: become the student user, limits, the task, the answer. Never
    returns."""
    os.setsid()  # a process group of its own, so the trusted side can kill all of it
    if user is not None:
        os.setgroups([])
        os.setgid(user[1])
        os.setuid(user[0])
    _die_with_parent()
    import resource  # POSIX only, as the fork server is

    os.dup2(output_fd, 1)
    os.dup2(output_fd, 2)
    resource.setrlimit(resource.RLIMIT_FSIZE, (OUTPUT_LIMIT_BYTES, OUTPUT_LIMIT_BYTES))
    with os.fdopen(request_fd, "rb") as f:
        request = json.loads(f.read().decode("utf-8"))
    data = answer(request)
    with os.fdopen(result_fd, "wb") as f:
        f.write(data)
    os._exit(0)


def serve(sock_fd: int, user: tuple | None = None) -> None:
    """Answer the trusted side's requests on the Unix socket `sock_fd`, one at a time.

    Each request is a message "go" carrying three file descriptors: the request (JSON:
    {"task", "args", "torch_seed"}), the pipe for the answer (an .npz), and the file for
    the child's output. The reply is "pid N", then "status S" when the child has ended.

    Args:
        user: (uid, gid) that every child becomes before it reads its task (the server
            then runs as root, and runs no student code itself).
    """
    _die_with_parent()
    sock = socket.socket(fileno=sock_fd)
    while True:
        try:
            msg, fds, _, _ = socket.recv_fds(sock, 64, 3)
        except OSError:
            return
        if not msg or len(fds) != 3:
            return
        pid = os.fork()
        if pid == 0:
            sock.close()
            _run_child(*fds, user)
        for fd in fds:
            os.close(fd)
        sock.sendall(f"pid {pid}\n".encode())
        _, status = os.waitpid(pid, 0)
        sock.sendall(f"status {status}\n".encode())


def run_once(request_path: str, answer_path: str) -> None:
    """Where there is no fork server (not Linux): one request, one fresh interpreter."""
    with open(request_path, "rb") as f:
        request = json.loads(f.read().decode("utf-8"))
    data = answer(request)
    with open(answer_path, "wb") as f:
        f.write(data)


if __name__ == "__main__":
    torch.set_num_threads(1)
    if sys.argv[1] == "--once":
        run_once(sys.argv[2], sys.argv[3])
    else:
        serve(int(sys.argv[1]),
              tuple(int(x) for x in sys.argv[2].split(":")) if len(sys.argv) > 2 else None)
