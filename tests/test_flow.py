"""Autograder for Problem 2 (flow.py): flow_matching_loss and euler_sample.

The student's functions run in a process of its own (grader/trusted/sandbox.py, grader/sandboxed/)
with a spy velocity field that logs every call. This file recomputes the loss and the
Euler integration from those logs and the seeded inputs, so a number counts only if it is
the right function of what the spy saw; the noise and the times the student drew are
recovered from the logs and tested against the distributions the docstrings specify
(grader/trusted/checks.py). The last test trains and samples the real FlowMatchingPolicy
with them, as main.py does. It never imports flow.py.
"""

from fractions import Fraction

import numpy as np
import pytest
import torch

from grader.trusted.checks import (check, check_close, check_fits, check_independent_positions,
                                   fail, noise_words, normal_cdf, number_words, raised_words,
                                   student_answer, time_words, uniform_cdf, values_words)
from grader.trusted.answers import StudentError, shaped
from grader.trusted.session import call, prepare
from provided.chunks import ACTION_CHUNK

prepare("flow")  # start the student process before any test's clock runs

FUNCTION = {"flow_loss": "flow_matching_loss", "euler": "euler_sample",  # task -> its blank
            "flow_real": "flow_matching_loss"}


def student(task, **args):
    return student_answer(task, "flow", FUNCTION[task], **args)


def answer_shapes(got, blank, **shapes):
    try:
        shaped(got, **shapes)
    except StudentError as err:
        fail(f"{blank}: {err.reason}")  # said once, unchained


def inputs(seed, rows):
    """The states and actions grader.sandboxed.tasks.flow_loss draws for `seed`."""
    generator = torch.Generator().manual_seed(seed)
    states = torch.rand(rows, 4, generator=generator).double().numpy()
    actions = torch.rand(rows, ACTION_CHUNK, generator=generator).double().numpy()
    return states, actions


# Draws for the goodness-of-fit tests (grader/trusted/checks.py): a correct solution fails each with
# probability at most FALSE_FAILURE = 1e-7, whatever its seed. A wrong draw passes with
# probability at most (DKW-Massart; a staff test recomputes these, the staff's security notes
# lists them): noise, 80,000 draws (4000 rows of 20; the loss test keeps the rows with
# t < 0.99, 76,000 or more but for one seed in 10^70): U[-sqrt 3, sqrt 3] (unit variance)
# 2e-143, N(0.1, 1) 7e-57, 0.9 * N(0, 1) 6e-15, U[-1, 1], U[0, 1] (torch.rand),
# 0.55 * N(0, 1) and N(-1, 4) below 1e-300; t, 8000 draws: (rand + rand) / 2 6e-60,
# Beta(2, 2) 2e-28, sigmoid(randn) 2e-50, rand ** 2 and 0.5 * rand below 1e-300.
NOISE_ROWS = 4000
TIME_ROWS = 8000
# x0 is recovered as (x_t - t x1) / (1 - t) from a float32 x_t: at most ~1e-4 off where
# 1 - t >= 0.01, which moves the distance by at most 0.4e-4 (N(0, 1)'s density is <= 0.4).
RECOVERY_SLACK = 1e-4


def recovered_noise(x_t, t, x1):
    """x0 from x_t = (1 - t) x0 + t x1, and how far off float32 rounding of x_t may make it:
    a few ulp of its terms, amplified by the division (infinitely at t = 1, where x_t = x1
    says nothing of x0, which is then taken as 0)."""
    gap = (1 - t)[:, None]
    known = gap != 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x0 = np.where(known, (x_t - t[:, None] * x1) / gap, 0.0)
        error = np.where(known, 1e-6 * (np.abs(x_t) + np.abs(x1) + 1) / np.abs(gap), np.inf)
    return x0, error


def interpolation_hint(loss, x_t, t, actions, velocity) -> str | None:
    """What a loss that is wrong for x_t = (1 - t) x0 + t x1 is right for, in words."""
    with np.errstate(divide="ignore", invalid="ignore"):
        unscaled = (x_t - t[:, None] * actions) / (1 - t[:, None])
        if loss == pytest.approx(((velocity - (actions - unscaled)) ** 2).mean(), rel=1e-4):
            return ("x1 must be to_flow_space(action_chunks) = 2 * actions - 1, in [-1, 1]; "
                    "x_t and the target were built from the actions in [0, 1] as they are")
        x1 = 2 * actions - 1
        backwards = (x_t - (1 - t[:, None]) * x1) / t[:, None]
        if loss == pytest.approx(((velocity - (x1 - backwards)) ** 2).mean(), rel=1e-4):
            return ("the interpolation runs the wrong way: x_t = (1 - t) * x0 + t * x1, so "
                    "that t = 0 is the noise and t = 1 the data")
    return None


def check_flow_loss(answer, seed, rows, velocity, call_index=0):
    """Recompute one logged loss: from x_t and t recover x0, then the MSE to x1 - x0.

    Whatever distribution x0 was drawn from: the tests of the draws check that. Returns
    (x0, t, how far off x0 may be through rounding)."""
    calls = int(answer["calls"])
    check(calls >= call_index + 1 and "x_t" in answer,
          f"flow_matching_loss: must call the model exactly once per loss, with tensors on the "
          f"given device; it called it {calls} times for {call_index + 1} losses")
    answer_shapes(answer, "flow_matching_loss", x_t=(calls, rows, ACTION_CHUNK), t=(calls, rows),
                  states=(calls, rows, 4), t_shapes=(calls,), losses=(None,), graphs=(None,),
                  grads=(None,))
    states, actions = inputs(seed, rows)
    x_t, t = answer["x_t"][call_index], answer["t"][call_index]
    check(bool(answer["t_shapes"][call_index]),
          "flow_matching_loss: pass the model t as one time per row, shape (B,)")
    check_close(answer["states"][call_index], states, "flow_matching_loss: the model was not given the "
         "states: condition it on the given states, as they are", atol=1e-7, rows="states")
    near_one = np.abs(1 - t) <= 1e-3  # x0 is recovered by dividing by 1 - t
    check(near_one.sum() <= 0.1 * rows + 2,
          f"flow_matching_loss: t must be drawn uniformly from [0, 1) for every row "
          f"(torch.rand(B)); got t = {values_words(t, with_count=False)}{', ...' * (rows > 8)} "
          f"with {len(np.unique(t))} distinct values among {rows} rows")
    x1 = 2 * actions - 1  # to_flow_space
    x0, error = recovered_noise(x_t, t, x1)
    want = ((velocity - (x1 - x0)) ** 2).mean()
    # the rounding of x_t, through x0, into the mean squared error
    slack = float((2 * np.abs(velocity - (x1 - x0)) * error + error ** 2).mean())
    loss = float(answer["losses"][call_index])
    if not abs(loss - want) <= 1e-4 * abs(want) + slack:
        hint = interpolation_hint(loss, x_t, t, actions, velocity)
        if hint:
            fail(f"flow_matching_loss: x_t is not (1 - t) * x0 + t * x1 with "
                 f"x1 = to_flow_space(actions): {hint}")
        if loss == pytest.approx(((velocity - (x0 - x1)) ** 2).mean(), rel=1e-4):
            hint = ("it is the error to x0 - x1: the target velocity is x1 - x0, from the noise "
                    "towards the data")
        elif loss == pytest.approx(want * x0.size, rel=1e-4):
            hint = "it is the sum over all entries: average them with .mean()"
        else:
            hint = ("check the interpolation x_t = (1 - t) * x0 + t * x1 (t = 0 is the noise, "
                    "t = 1 the data) with x1 = to_flow_space(action_chunks), the target x1 - x0 "
                    "and the mean squared error over all B * T entries of model(x_t, t, states)")
        fail(f"flow_matching_loss: returned {number_words(loss, want)}, but the mean of "
             f"(model(x_t, t, states) - (x1 - x0))^2 over what the model was given is "
             f"{number_words(want, loss)}; {hint}")
    return x0, t, error


def fraction_list(n: int) -> str:
    """The times an n-step Euler sampler calls the model at: "0, 1/7, 2/7, ..., 6/7"."""
    times = [str(Fraction(i, n)) for i in range(n)]
    return ", ".join(times) if n <= 4 else ", ".join(times[:3] + ["..."] + times[-1:])


def times_hint(times, n: int) -> str:
    """What a wrong list of model times shows, in words."""
    def like(candidate):
        return len(times) == n and np.allclose(times, candidate, atol=1e-6)

    i = np.arange(n)
    if like(1 - i / n) or like(1 - (i + 1) / n):
        return "the times run backwards: integrate forwards, from the noise at t = 0"
    if like((i + 1) / n):
        return "the first call must be at t = 0 (t = i * dt, then step), not at dt"
    if n > 1 and like(i / (n - 1)):
        return "that is t = i / (num_steps - 1): with dt = 1 / num_steps, t = i * dt"
    if like(i / (n + 1)):
        return f"that is dt = 1 / (num_steps + 1): use dt = 1 / num_steps = 1/{n}"
    return "use t = i * dt with dt = 1 / num_steps, for i = 0, ..., num_steps - 1"


def euler_states(seed, rows):
    """The states grader.sandboxed.tasks.euler samples for, (rows, 4)."""
    return torch.rand(rows, 4, generator=torch.Generator().manual_seed(seed)).double().numpy()


def check_euler(answer, seed, num_steps, velocity, rows, chunk=ACTION_CHUNK, call_index=0):
    """Recompute one logged sample of a constant velocity field for the states of `seed`;
    returns its noise x0."""
    calls = int(answer["calls"])
    check(calls >= num_steps * (call_index + 1) and "x_t" in answer,
          f"euler_sample: must call the model num_steps={num_steps} times, with tensors on the "
          f"given device; called it {calls} times")
    answer_shapes(answer, "euler_sample", x_t=(calls, rows, chunk), t=(calls, rows),
                  t_shapes=(calls,), states=(calls, rows, 4))
    if "out" in answer:
        answer_shapes(answer, "euler_sample", out=(None, rows, chunk))
    steps = slice(call_index * num_steps, (call_index + 1) * num_steps)
    times = answer["t"][steps, 0]
    check(times == pytest.approx([i / num_steps for i in range(num_steps)], abs=1e-6),
          f"euler_sample: with num_steps={num_steps} the model must be called at "
          f"t = {fraction_list(num_steps)}, that is t = i * dt with dt = 1/{num_steps}, "
          f"forwards from the noise at t = 0; the last call is at t = 1 - dt = "
          f"{Fraction(num_steps - 1, num_steps)}, not 1. It was called at t = {values_words(times)}: "
          f"{times_hint(times, num_steps)}")
    every_row = answer["t"][steps] - answer["t"][steps, :1]  # (num_steps, rows): all 0
    check(np.abs(every_row).max() <= 1e-6,
          f"euler_sample: every row of a step must get the same time t = i * dt, but at model "
          f"call {int(np.abs(every_row).max(axis=1).argmax()) + 1} the rows got t = "
          f"{values_words(answer['t'][steps][np.abs(every_row).max(axis=1).argmax()])}: "
          f"t = torch.full((B,), i * dt)")
    check(answer["t_shapes"][steps].all(),
          "euler_sample: pass t to the model as a (B,) tensor, one time per row")
    given = euler_states(seed, rows)
    for i, seen in enumerate(answer["states"][steps]):
        check_close(seen, given, f"euler_sample: model call {i + 1} was not given the states to "
             f"sample for: call model(x, t, states) with the given states, as they are, at every "
             f"step", atol=1e-7, rows="states")
    x0 = answer["x_t"][steps][0]  # whatever it was drawn from: a test of the draws checks that
    for i, x in enumerate(answer["x_t"][steps]):  # each step adds dt * v
        check_close(x, x0 + i * velocity / num_steps, f"euler_sample: the x of model call {i + 1} is not "
             f"the noise plus {i} Euler steps of a constant velocity {velocity}; each step must "
             f"be x = x + dt * model(x, t, states) with dt = 1 / num_steps", atol=1e-5,
             rtol=1e-7)
    return x0


def check_sample(answer, x0, velocity, call_index=0):
    """The sample returned by call `call_index` of a constant velocity field, from its noise
    x0."""
    check("out" in answer and len(answer["out"]) > call_index,
          "euler_sample: must return one (B, T) tensor per call, of the same shape every time")
    out = answer["out"][call_index]
    want = np.clip(0.5 * (x0 + velocity + 1), 0, 1)
    hint = "check dt = 1 / num_steps and the final mapping from_flow_space(x).clamp(0, 1)"
    if out.shape == want.shape:
        if np.allclose(out, 0.5 * (x0 + velocity + 1), atol=1e-5):
            hint = "it is not clamped: return from_flow_space(x).clamp(0, 1)"
        elif np.allclose(out, np.clip(x0 + velocity, 0, 1), atol=1e-5):
            hint = "x was not mapped back: return from_flow_space(x), clamped to [0, 1]"
    check_close(out, want, f"euler_sample: with a constant velocity v the sample must be "
         f"from_flow_space(x0 + v) clamped to [0, 1]; {hint}", atol=1e-5, rtol=1e-7)


def float32_hint(blank: str, x_dtype: str, t_dtype: str) -> str:
    """What to change when the model was given x_t (x_dtype) or t (t_dtype) not as
    float32, the dtype of the U-Net's weights: in words, "" if both were float32."""
    if t_dtype != "float32":
        made = ("draw it with torch.rand(B, device=...)" if blank == "flow_matching_loss"
                else "build it with torch.full(..., device=states.device)")
        return f"t is {t_dtype}; {made}, as float32 (numpy makes float64)"
    if x_dtype != "float32":
        made = ("torch.randn_like(x1)" if blank == "flow_matching_loss"
                else "torch.randn(B, model.action_chunk, device=states.device)")
        return (f"the noise is {x_dtype}; draw it with torch ({made}), as float32 (numpy "
                f"makes float64)")
    return ""


def on_the_gpu(task, blank, hint, **args):
    """The task with its states on the stand-in GPU (grader/sandboxed/fake_gpu.py); an error
    there is said with what to check."""
    try:
        return call(task, "flow", device="gpu", **args)
    except StudentError as err:
        fail(f"{blank}: with the states on a GPU (a stand-in for one) {err.reason}: {hint}")


def test_flow_loss_interpolates_noise_to_data_and_regresses_x1_minus_x0():
    answer = student("flow_loss", seed=0, rows=512, velocity=0.3)
    check(int(answer["calls"]) == 1, f"flow_matching_loss: call the model exactly once per loss; "
          f"it called it {int(answer['calls'])} times")
    check(int(answer["dim"]) == 0, f"flow_matching_loss: must return a scalar tensor (the mean "
          f"over all entries), got one of {int(answer['dim'])} dimension(s)")
    check_flow_loss(answer, 0, 512, 0.3)


def test_flow_loss_draws_t_uniformly_on_zero_one():
    answer = student("flow_loss", seed=1, rows=TIME_ROWS)
    _, t, _ = check_flow_loss(answer, 1, TIME_ROWS, 0.3)
    check(t.min() >= 0 and t.max() <= 1, f"flow_matching_loss: t must lie in [0, 1], got values "
          f"from {number_words(t.min())} to {number_words(t.max())}")
    distinct = len(np.unique(t))
    check(distinct > 0.75 * TIME_ROWS, f"flow_matching_loss: draw a fresh t for every row "
          f"(torch.rand(B)); {TIME_ROWS} rows got {distinct} distinct values of t")
    check_fits(t, uniform_cdf, f"flow_matching_loss: t should be uniform on [0, 1] "
               f"(torch.rand(B)), but it is not: {time_words(t)}; draw t = torch.rand(B, "
               f"device=...) as it comes: not scaled, summed, raised to a power or squashed")


def test_flow_loss_is_a_mean_not_a_sum():
    # With a zero velocity the loss is the mean of |x1 - x0|^2 over the B * T entries; a sum
    # is B * T times that, which check_flow_loss says in words.
    answer = student("flow_loss", seed=2, rows=4000, velocity=0.0)
    check_flow_loss(answer, 2, 4000, 0.0)


def test_flow_loss_has_gradients():
    answer = student("flow_loss", seed=4, rows=64, velocity=0.3)
    check(answer["graphs"][0],
          "flow_matching_loss: returned a loss with no graph: do not detach the prediction or "
          "compute it under torch.no_grad, or train_flow cannot call loss.backward()")
    x0, _, error = check_flow_loss(answer, 4, 64, 0.3)
    x1 = 2 * inputs(4, 64)[1] - 1
    want = 2 * (0.3 - (x1 - x0)).mean()  # d/d offset of mean((0.3 + offset - (x1 - x0))^2)
    got = float(answer["grads"][0])
    check(abs(got - want) <= 1e-3 * abs(want) + 1e-6 + 2 * error.mean(),
          f"flow_matching_loss: the gradient that reached the model is {number_words(got, want)}, "
          f"where that of the mean squared error to x1 - x0 is {number_words(want, got)}: compute the "
          f"loss from model(x_t, t, states) itself, without detaching it")


def test_flow_loss_draws_x0_from_a_standard_normal():
    answer = student("flow_loss", seed=11, rows=NOISE_ROWS)
    x0, t, _ = check_flow_loss(answer, 11, NOISE_ROWS, 0.3)
    kept = x0[np.abs(1 - t) >= 0.01]  # recovered to within RECOVERY_SLACK
    check_independent_positions(kept, "flow_matching_loss: the noise x0 must be drawn "
                                "independently for every entry of the chunk, N(0, I) with x1's "
                                "shape (torch.randn_like(x1)), not once per row and broadcast")
    check_fits(kept, normal_cdf, f"flow_matching_loss: the noise x0 (recovered from x_t, t and "
               f"x1) should be drawn from N(0, I), but it {noise_words(kept)}: draw it with "
               f"torch.randn_like(x1), neither scaled nor shifted", slack=RECOVERY_SLACK)


def test_euler_sample_integrates_forward_in_num_steps():
    answer = student("euler", seed=3, rows=8, num_steps=7, velocity=0.5)
    check(int(answer["calls"]) == 7, f"euler_sample: must call the model num_steps=7 times, "
          f"called it {int(answer['calls'])} times")
    x0 = check_euler(answer, 3, 7, 0.5, 8)
    check_sample(answer, x0, 0.5)  # 7 steps of dt * 0.5 add up to 0.5


def test_euler_sample_draws_fresh_noise_for_every_row():
    answer = student("euler", seed=5, rows=16, num_steps=2, velocity=0.0)
    x0 = check_euler(answer, 5, 2, 0.0, 16)
    check(len({row.tobytes() for row in x0}) == 16,
          f"euler_sample: every row of the batch must start from its own noise, but the 16 "
          f"rows started from only {len({row.tobytes() for row in x0})} distinct ones: draw x "
          f"with shape (B, model.action_chunk), do not repeat one row")


def test_euler_sample_starts_from_standard_normal_noise():
    answer = student("euler", seed=12, rows=NOISE_ROWS, num_steps=1, velocity=0.0)
    x0 = check_euler(answer, 12, 1, 0.0, NOISE_ROWS)
    check_independent_positions(x0, "euler_sample: the noise must be drawn independently for "
                                "every entry of the chunk, (B, model.action_chunk) draws of "
                                "N(0, 1), not once per row and broadcast")
    check_fits(x0, normal_cdf, f"euler_sample: the noise it starts from (the x of the model's "
               f"first call) should be drawn from N(0, I), but it {noise_words(x0)}: start from "
               f"torch.randn(B, model.action_chunk, device=states.device), neither scaled nor "
               f"shifted")


def test_euler_sample_clamps_to_the_action_range():
    for velocity in (50.0, -50.0):
        answer = student("euler", seed=6, rows=16, num_steps=3, velocity=velocity)
        x0 = check_euler(answer, 6, 3, velocity, 16)
        out = answer.get("out")
        check(out is not None and out.shape == (1, 16, ACTION_CHUNK),
              f"euler_sample: must return (B, T) = (16, {ACTION_CHUNK}), got "
              f"{None if out is None else out.shape[1:]}")
        out = out[0]
        check(out.max() <= 1.0 and out.min() >= 0.0,
              f"euler_sample: clamp the chunk to [0, 1]; with velocity {velocity:g} it returned "
              f"values from {number_words(out.min())} to {number_words(out.max())}")
        check_sample(answer, x0, velocity)


def test_euler_sample_uses_the_models_chunk_length():
    answer = student("euler", seed=9, rows=3, num_steps=2, velocity=0.1, action_chunk=8)
    if "x_t" in answer and answer["x_t"].ndim == 3:
        check(answer["x_t"].shape[2] == 8,
              f"euler_sample: the model's action_chunk is 8, but the noise had "
              f"{answer['x_t'].shape[2]} entries per row: draw it with shape "
              f"(B, model.action_chunk), not a hard-coded chunk length")
    x0 = check_euler(answer, 9, 2, 0.1, 3, chunk=8)
    out_shape = answer["out"].shape[1:] if "out" in answer else None
    check(out_shape == (3, 8),
          f"euler_sample: got shape {out_shape} for a model with action_chunk 8: "
          f"draw the noise with shape (B, model.action_chunk), not a hard-coded chunk length")
    check_sample(answer, x0, 0.1)


def test_get_action_chunk_returns_one_numpy_chunk():
    # FlowMatchingPolicy.get_action_chunk (provided) samples a batch of one with euler_sample
    # and returns its row 0 as numpy float32 (T,): asked with a (1, 4) state, then a (4,) one.
    answer = student("euler", seed=7, rows=1, num_steps=4, velocity=0.2, through_policy=True,
                     calls=2)
    kinds = [str(k) for k in answer.get("kinds", [])]
    check(len(kinds) == 2, "euler_sample: FlowMatchingPolicy.get_action_chunk (provided) was "
          "asked twice and must answer twice")
    for call_index, kind in enumerate(kinds):
        check(kind == f"ndarray float32 ({ACTION_CHUNK},)",
              f"euler_sample: FlowMatchingPolicy.get_action_chunk (provided) must return a numpy "
              f"float32 ({ACTION_CHUNK},) chunk, got {str(kind)[:100]}: euler_sample must return a float "
              f"(B, T) tensor, of which the policy takes row 0")
        x0 = check_euler(answer, 7, 4, 0.2, 1, call_index=call_index)
        check_sample(answer, x0, 0.2, call_index=call_index)


def test_flow_draws_noise_and_time_on_the_states_device():
    # The stand-in GPU holds values, like a GPU, and a tensor made without device= lands on
    # the CPU and cannot be mixed with the states there, as on a GPU.
    on_cpu = student("flow_loss", seed=8, rows=16)
    check_flow_loss(on_cpu, 8, 16, 0.3)
    answer = on_the_gpu("flow_loss", "flow_matching_loss", "draw x0 and t on states.device "
                        "(torch.randn_like(x1), torch.rand(B, device=states.device))", seed=8,
                        rows=16)
    check(list(answer.get("devices", [])) == ["gpu", "gpu", "gpu"],
          f"flow_matching_loss: must draw x0 and t on states.device (torch.randn_like(x1), "
          f"torch.rand(B, device=states.device)); with the states on a GPU the model got "
          f"{where(answer.get('devices', []))}")
    loss_devices = list(answer.get("loss_devices", ["nowhere"]))
    check(loss_devices == ["gpu"], f"flow_matching_loss: with the states on a GPU the loss must "
          f"be there too, got it on the {loss_devices[0]}")
    check_flow_loss(answer, 8, 16, 0.3)
    on_cpu = student("euler", seed=8, rows=8, num_steps=2, velocity=0.1)
    check_euler(on_cpu, 8, 2, 0.1, 8)
    answer = on_the_gpu("euler", "euler_sample", "draw the noise and build t on "
                        "states.device", seed=8, rows=8, num_steps=2, velocity=0.1)
    check(set(answer.get("devices", [])) == {"gpu"},
          f"euler_sample: must draw the noise and build t on states.device; with the states on "
          f"a GPU the model got {where(answer.get('devices', []))}")
    kind = str(answer.get("kinds", ["nothing"])[0])
    check(kind.endswith(" gpu"), f"euler_sample: must return the chunk on states.device, "
          f"returned {kind[:100]}")
    check_sample(answer, check_euler(answer, 8, 2, 0.1, 8), 0.1)


def where(devices) -> str:
    """Where the model's inputs were, per call: "x_t on cpu, t on cpu, states on gpu"."""
    devices = [str(d) for d in devices]
    said = [f"{name} on {d}" for name, d in zip(("x_t", "t", "states"), devices[:3])]
    return ", ".join(said) + (f" (first of {len(devices) // 3} calls)" if len(devices) > 3 else "")


def test_flow_does_not_reseed_the_global_generator():
    answer = student("flow_loss", seed=10, rows=16, calls=2)
    _, t0, _ = check_flow_loss(answer, 10, 16, 0.3, call_index=0)
    _, t1, _ = check_flow_loss(answer, 10, 16, 0.3, call_index=1)
    check(not np.array_equal(t0, t1), "flow_matching_loss: two calls drew the same t: do not "
          "call torch.manual_seed inside it")
    answer = student("euler", seed=10, rows=16, num_steps=1, velocity=0.0, calls=2)
    first = check_euler(answer, 10, 1, 0.0, 16, call_index=0)
    second = check_euler(answer, 10, 1, 0.0, 16, call_index=1)
    check(not np.array_equal(first, second), "euler_sample: two calls started from the same "
          "noise: do not call torch.manual_seed inside it")



def test_flow_gives_the_model_float32_x_t_and_t():
    # The U-Net's weights are float32: a float64 x_t or t (noise or times drawn with numpy)
    # fails its first layer, which the spy of these tests would not notice.
    for task, args in (("flow_loss", dict(seed=13, rows=16)),
                       ("euler", dict(seed=13, rows=4, num_steps=2, velocity=0.1))):
        answer = student(task, **args)
        blank = FUNCTION[task]
        check("dtypes" in answer, f"{blank}: must call the model, with x_t and t tensors")
        for x_dtype, t_dtype in answer["dtypes"]:
            hint = float32_hint(blank, str(x_dtype), str(t_dtype))
            check(not hint, f"{blank}: the model must be given float32 x_t and t, the dtype of "
                  f"its weights; it was given x_t as {x_dtype} and t as {t_dtype}: {hint}")

REAL_STEPS, REAL_SAMPLES = 2, 2  # of the real training and sampling below


@pytest.mark.whole_run
def test_flow_trains_and_samples_with_the_real_unet():
    # main.py's bc_flow at tiny settings: train_flow with the real FlowMatchingPolicy, then
    # chunks through its own predict (euler_sample, on the U-Net the evaluator runs).
    answer = student("flow_real", steps=REAL_STEPS, samples=REAL_SAMPLES)
    inputs = [str(i).split() for i in answer["inputs"] if str(i)]
    calls = int(answer["train_calls"])
    for phase, blank, given, what in (
            ("train", "flow_matching_loss", inputs[:calls], "training step (train_flow)"),
            ("sample", "euler_sample", inputs[calls:], "sample (FlowMatchingPolicy.predict, as "
                                                       "main.py's evaluation calls it)")):
        error = str(answer[f"{phase}_error"])
        if error:
            hint = next((float32_hint(blank, *dtypes) for dtypes in given
                         if float32_hint(blank, *dtypes)), "")
            fail(f"{blank}: the real U-Net's {what} failed: {raised_words(error, hint)}")
    losses = answer["losses"]
    check(len(losses) == REAL_STEPS and np.isfinite(losses).all(),
          f"flow_matching_loss: {REAL_STEPS} steps of train_flow with the real U-Net gave the "
          f"losses {values_words(losses)}: every step's loss must be a finite number")
    out = answer["out"]
    check(out.shape == (REAL_SAMPLES, ACTION_CHUNK) and np.isfinite(out).all()
          and out.min() >= 0 and out.max() <= 1,
          f"euler_sample: FlowMatchingPolicy.predict with the real U-Net must return "
          f"({REAL_SAMPLES}, {ACTION_CHUNK}) chunks in [0, 1], got shape {out.shape} with values "
          f"{values_words(out)}")
