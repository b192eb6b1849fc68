"""Autograder for Problem 2 (flow.py): flow_matching_loss and euler_sample.

The student's functions run in a process of its own (tools/sandbox.py, provided/grading/)
with a spy velocity field that logs every call. This file recomputes the loss and the
Euler integration from those logs and the seeded inputs, so a number counts only if it is
the right function of what the spy saw. It never imports flow.py.
"""

import numpy as np
import pytest
import torch

from provided.chunks import ACTION_CHUNK
from tools.sandbox import StudentError, call, prepare, shaped

prepare("flow")  # start the student process before any test's clock runs


def student(task, **args):
    try:
        return call(task, "flow", **args)
    except StudentError as err:
        raise pytest.fail.Exception(str(err), pytrace=False) from None  # said once, unchained


def inputs(seed, rows):
    """The states and actions provided.grading.tasks.flow_loss draws for `seed`."""
    generator = torch.Generator().manual_seed(seed)
    states = torch.rand(rows, 4, generator=generator).double().numpy()
    actions = torch.rand(rows, ACTION_CHUNK, generator=generator).double().numpy()
    return states, actions


def check_flow_loss(answer, seed, rows, velocity, call_index=0):
    """Recompute one logged loss: from x_t and t recover x0, then the MSE to x1 - x0."""
    assert int(answer["calls"]) >= call_index + 1 and "x_t" in answer, (
        "flow_matching_loss must call the model exactly once per loss, on the given device")
    calls = int(answer["calls"])
    try:
        shaped(answer, x_t=(calls, rows, ACTION_CHUNK), t=(calls, rows), states=(calls, rows, 4),
               t_shapes=(calls,), losses=(None,), graphs=(None,), grads=(None,))
    except StudentError as err:
        raise pytest.fail.Exception(str(err), pytrace=False) from None  # said once, unchained
    states, actions = inputs(seed, rows)
    x_t, t = answer["x_t"][call_index], answer["t"][call_index]
    assert bool(answer["t_shapes"][call_index]), "t must be one time per row, shape (B,)"
    np.testing.assert_allclose(answer["states"][call_index], states, rtol=0, atol=1e-7,
                               err_msg="condition the model on the given states")
    x1 = 2 * actions - 1  # to_flow_space
    x0 = (x_t - t[:, None] * x1) / (1 - t[:, None])  # invert x_t = (1 - t) x0 + t x1
    n = x0.size  # the noise's sample mean and std are off by about 1 / sqrt(n)
    assert abs(x0.mean()) < 4 / n ** 0.5 + 0.02 and abs(x0.std() - 1) < 4 / n ** 0.5 + 0.02, (
        "x_t is not (1 - t) * x0 + t * x1 with x0 ~ N(0, I) and x1 = to_flow_space(actions): "
        "check the interpolation direction (t = 0 is noise, t = 1 is data) and the action scaling")
    want = ((velocity - (x1 - x0)) ** 2).mean()
    wrong_sign = ((velocity - (x0 - x1)) ** 2).mean()
    loss = float(answer["losses"][call_index])
    assert loss == pytest.approx(want, rel=1e-4), (
        f"loss {loss:.4f} != mean((v - (x1 - x0))^2) = {want:.4f}"
        + (" (it matches the target x0 - x1: the velocity must point from noise to data)"
           if loss == pytest.approx(wrong_sign, rel=1e-4) else
           "; use the MSE averaged over all entries"))
    return x0, t


def check_euler(answer, num_steps, velocity, rows, chunk=ACTION_CHUNK, call_index=0):
    """Recompute one logged sample of a constant velocity field; returns its noise x0."""
    calls = int(answer["calls"])
    assert calls >= num_steps * (call_index + 1) and "x_t" in answer, (
        f"euler_sample must call the model num_steps={num_steps} times, called it {calls} "
        f"times (on the given device)")
    try:
        shaped(answer, x_t=(calls, rows, chunk), t=(calls, rows), t_shapes=(calls,))
        if "out" in answer:
            shaped(answer, out=(rows, chunk))
    except StudentError as err:
        raise pytest.fail.Exception(str(err), pytrace=False) from None  # said once, unchained
    steps = slice(call_index * num_steps, (call_index + 1) * num_steps)
    times = answer["t"][steps, 0]
    assert times == pytest.approx([i / num_steps for i in range(num_steps)], abs=1e-6), (
        f"the model must be called at t = 0, 1/{num_steps}, ..., {num_steps - 1}/{num_steps} "
        f"(forwards from noise), got {np.round(times, 3)}")
    assert answer["t_shapes"][steps].all(), "pass t as a (B,) tensor"
    x0 = answer["x_t"][steps][0]
    assert x0.shape == (rows, chunk), (
        f"the noise must have shape (B, model.action_chunk) = {(rows, chunk)}, got {x0.shape}")
    assert abs(x0.std() - 1) < 0.5, "start from x ~ N(0, I)"
    for i, x in enumerate(answer["x_t"][steps]):  # each step adds dt * v
        np.testing.assert_allclose(x, x0 + i * velocity / num_steps, atol=1e-5, err_msg=(
            "each Euler step must be x = x + dt * model(x, t, states) with dt = 1 / num_steps"))
    return x0


def test_flow_loss_interpolates_noise_to_data_and_regresses_x1_minus_x0():
    answer = student("flow_loss", seed=0, rows=512, velocity=0.3)
    assert int(answer["calls"]) == 1, "call the model exactly once per loss"
    assert int(answer["dim"]) == 0, "flow_matching_loss must return a scalar tensor"
    check_flow_loss(answer, 0, 512, 0.3)


def test_flow_loss_draws_t_uniformly_on_zero_one():
    answer = student("flow_loss", seed=1, rows=4000)
    _, t = check_flow_loss(answer, 1, 4000, 0.3)
    assert t.min() >= 0 and t.max() <= 1, "t must lie in [0, 1]"
    assert t.min() < 0.02 and t.max() > 0.98 and abs(t.mean() - 0.5) < 0.03, (
        f"t should be uniform on [0, 1] (torch.rand); got min {t.min():.3f}, max {t.max():.3f}, "
        f"mean {t.mean():.3f}")
    assert len(np.unique(t)) > 3000, "draw a fresh t for every row"


def test_flow_loss_is_a_mean_not_a_sum():
    answer = student("flow_loss", seed=2, rows=4000, velocity=0.0)
    loss = float(answer["losses"][0])
    assert 0.5 < loss < 5, (
        f"with a zero velocity the loss should be about E|x1 - x0|^2 per entry (~1.3), got "
        f"{loss:.1f}: average over all entries instead of summing")
    check_flow_loss(answer, 2, 4000, 0.0)


def test_flow_loss_has_gradients():
    answer = student("flow_loss", seed=4, rows=64, velocity=0.3)
    assert answer["graphs"][0], (
        "flow_matching_loss returned a loss with no graph: do not detach the prediction or "
        "compute it under torch.no_grad, or train_flow cannot call loss.backward()")
    x0, _ = check_flow_loss(answer, 4, 64, 0.3)
    x1 = 2 * inputs(4, 64)[1] - 1
    want = 2 * (0.3 - (x1 - x0)).mean()  # d/d offset of mean((0.3 + offset - (x1 - x0))^2)
    assert float(answer["grads"][0]) == pytest.approx(want, rel=1e-3, abs=1e-6), (
        "no gradient, or the wrong one, reached the model's parameters")


def test_euler_sample_integrates_forward_in_num_steps():
    answer = student("euler", seed=3, rows=8, num_steps=7, velocity=0.5)
    assert int(answer["calls"]) == 7, (
        f"euler_sample must call the model num_steps=7 times, called {int(answer['calls'])}")
    x0 = check_euler(answer, 7, 0.5, 8)
    want = np.clip(0.5 * (x0 + 0.5 + 1), 0, 1)  # 7 steps of dt * 0.5 add up to 0.5
    np.testing.assert_allclose(answer["out"], want, atol=1e-5, err_msg=(
        "with a constant velocity v, the sample must be from_flow_space(x0 + v) clamped to "
        "[0, 1]: check dt = 1 / num_steps and the final mapping"))


def test_euler_sample_draws_fresh_noise_for_every_row():
    answer = student("euler", seed=5, rows=16, num_steps=2, velocity=0.0)
    x0 = check_euler(answer, 2, 0.0, 16)
    assert len({row.tobytes() for row in x0}) == 16, (
        "every row of the batch must start from its own noise: draw x with shape "
        "(B, model.action_chunk), do not repeat one row")


def test_euler_sample_clamps_to_the_action_range():
    for velocity in (50.0, -50.0):
        answer = student("euler", seed=6, rows=16, num_steps=3, velocity=velocity)
        x0 = check_euler(answer, 3, velocity, 16)
        out = answer["out"]
        assert out.shape == (16, 20), f"euler_sample must return (B, T) = (16, 20), got {out.shape}"
        assert out.max() <= 1.0 and out.min() >= 0.0, "clamp the chunk to [0, 1]"
        np.testing.assert_allclose(out, np.clip(0.5 * (x0 + velocity + 1), 0, 1), atol=1e-5)


def test_get_action_chunk_returns_one_numpy_chunk():
    answer = student("euler", seed=7, rows=1, num_steps=4, velocity=0.2, through_policy=True)
    kind = str(answer["kinds"][0])
    assert kind == "ndarray (20,)", (
        f"get_action_chunk must return a numpy (20,) chunk, got {kind}: euler_sample returns "
        f"(B, T) and the policy takes row 0")
    x0 = check_euler(answer, 4, 0.2, 1)
    np.testing.assert_allclose(answer["out"], np.clip(0.5 * (x0 + 0.2 + 1), 0, 1), atol=1e-5)


def test_flow_draws_noise_and_time_on_the_states_device():
    # "meta" tensors stand in for a GPU: a tensor drawn without device= lands on the CPU.
    on_cpu = student("flow_loss", seed=8, rows=8)
    check_flow_loss(on_cpu, 8, 8, 0.3)
    answer = student("flow_loss", seed=8, rows=8, device="meta")
    assert list(answer["devices"]) == ["meta", "meta"], (
        f"flow_matching_loss must draw x0 and t on states.device; the model got x_t and t on "
        f"{list(answer['devices'])}")
    on_cpu = student("euler", seed=8, rows=8, num_steps=2, velocity=0.1)
    check_euler(on_cpu, 2, 0.1, 8)
    answer = student("euler", seed=8, rows=8, num_steps=2, velocity=0.1, device="meta")
    assert set(answer["devices"]) == {"meta"}, (
        "euler_sample must draw the noise and build t on states.device")
    assert str(answer["kinds"][0]).endswith("meta"), (
        "euler_sample must return the chunk on states.device")


def test_euler_sample_uses_the_models_chunk_length():
    answer = student("euler", seed=9, rows=3, num_steps=2, velocity=0.1, action_chunk=8)
    x0 = check_euler(answer, 2, 0.1, 3, chunk=8)
    assert answer["out"].shape == (3, 8), (
        f"got shape {answer['out'].shape}: draw the noise with shape (B, model.action_chunk), "
        "not a hard-coded chunk length")
    np.testing.assert_allclose(answer["out"], np.clip(0.5 * (x0 + 0.1 + 1), 0, 1), atol=1e-5)


def test_flow_does_not_reseed_the_global_generator():
    answer = student("flow_loss", seed=10, rows=16, calls=2)
    _, t0 = check_flow_loss(answer, 10, 16, 0.3, call_index=0)
    _, t1 = check_flow_loss(answer, 10, 16, 0.3, call_index=1)
    assert not np.array_equal(t0, t1), (
        "two calls of flow_matching_loss drew the same t: do not call torch.manual_seed inside it")
    answer = student("euler", seed=10, rows=16, num_steps=1, velocity=0.0, calls=2)
    first = check_euler(answer, 1, 0.0, 16, call_index=0)
    second = check_euler(answer, 1, 0.0, 16, call_index=1)
    assert not np.array_equal(first, second), (
        "two calls of euler_sample started from the same noise: do not call torch.manual_seed "
        "inside it")
