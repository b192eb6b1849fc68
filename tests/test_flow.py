"""Autograder for Problem 2 (flow.py): flow_matching_loss and euler_sample."""

import numpy as np
import pytest
import torch

from flow import FlowMatchingPolicy, euler_sample, flow_matching_loss, from_flow_space, to_flow_space


class SpyVelocity(torch.nn.Module):
    """Records every call and returns a fixed velocity, so we can see inside the blanks."""

    def __init__(self, velocity=0.3, action_chunk=20):
        super().__init__()
        self.velocity = velocity
        self.action_chunk = action_chunk
        self.calls = []

    def forward(self, x_t, t, states):
        self.calls.append((x_t.detach().clone(), t.detach().clone(), states.detach().clone()))
        return torch.full_like(x_t, self.velocity)


def test_flow_loss_interpolates_noise_to_data_and_regresses_x1_minus_x0():
    torch.manual_seed(0)
    spy = SpyVelocity(velocity=0.3)
    actions = torch.rand(512, 20)
    states = torch.rand(512, 4)
    loss = flow_matching_loss(spy, states, actions)
    assert len(spy.calls) == 1, "call the model exactly once per loss"
    x_t, t, seen_states = spy.calls[0]
    assert t.shape == (512,), f"t must be one time per row, shape (B,), got {tuple(t.shape)}"
    assert torch.equal(seen_states, states), "condition the model on the given states"
    x1 = to_flow_space(actions)
    x0 = (x_t - t[:, None] * x1) / (1 - t[:, None])  # invert x_t = (1 - t) x0 + t x1
    assert abs(x0.mean()) < 0.1 and abs(x0.std() - 1) < 0.1, (
        "x_t is not (1 - t) * x0 + t * x1 with x0 ~ N(0, I) and x1 = to_flow_space(actions): "
        "check the interpolation direction (t = 0 is noise, t = 1 is data) and the action scaling")
    expected = ((0.3 - (x1 - x0)) ** 2).mean()
    wrong_sign = ((0.3 - (x0 - x1)) ** 2).mean()
    assert torch.allclose(loss, expected, rtol=1e-4), (
        f"loss {loss.item():.4f} != mean((v - (x1 - x0))^2) = {expected.item():.4f}"
        + (" (it matches the target x0 - x1: the velocity must point from noise to data)"
           if torch.allclose(loss, wrong_sign, rtol=1e-4) else
           "; use the MSE averaged over all entries"))


def test_flow_loss_draws_t_uniformly_on_zero_one():
    torch.manual_seed(1)
    spy = SpyVelocity()
    flow_matching_loss(spy, torch.rand(4000, 4), torch.rand(4000, 20))
    t = spy.calls[0][1]
    assert t.min() >= 0 and t.max() <= 1, "t must lie in [0, 1]"
    assert t.min() < 0.02 and t.max() > 0.98 and abs(t.mean() - 0.5) < 0.03, (
        f"t should be uniform on [0, 1] (torch.rand); got min {t.min():.3f}, max {t.max():.3f}, "
        f"mean {t.mean():.3f}")
    assert len(torch.unique(t)) > 3000, "draw a fresh t for every row"


def test_flow_loss_is_a_mean_not_a_sum():
    torch.manual_seed(2)
    small = flow_matching_loss(SpyVelocity(0.0), torch.rand(4000, 4), torch.rand(4000, 20))
    assert 0.5 < small.item() < 5, (
        f"with a zero velocity the loss should be about E|x1 - x0|^2 per entry (~1.3), got "
        f"{small.item():.1f}: average over all entries instead of summing")


def test_euler_sample_integrates_forward_in_num_steps():
    torch.manual_seed(3)
    spy = SpyVelocity(velocity=0.5)
    states = torch.rand(8, 4)
    out = euler_sample(spy, states, num_steps=7)
    assert len(spy.calls) == 7, f"euler_sample must call the model num_steps=7 times, called {len(spy.calls)}"
    times = [float(call[1][0]) for call in spy.calls]
    assert times == pytest.approx([i / 7 for i in range(7)], abs=1e-6), (
        f"the model must be called at t = 0, 1/7, ..., 6/7 (forwards from noise), got {np.round(times, 3)}")
    assert all(call[1].shape == (8,) for call in spy.calls), "pass t as a (B,) tensor"
    x0 = spy.calls[0][0]
    assert abs(x0.std() - 1) < 0.5, "start from x ~ N(0, I)"
    expected = from_flow_space(x0 + 0.5).clamp(0, 1)  # 7 steps of dt * 0.5 add up to 0.5
    assert torch.allclose(out, expected, atol=1e-5), (
        "with a constant velocity v, the sample must be from_flow_space(x0 + v) clamped to [0, 1]: "
        "check dt = 1 / num_steps and the final mapping")


def test_euler_sample_clamps_to_the_action_range():
    out = euler_sample(SpyVelocity(velocity=50.0), torch.rand(16, 4), num_steps=3)
    assert out.shape == (16, 20), f"euler_sample must return (B, T) = (16, 20), got {tuple(out.shape)}"
    assert out.max() <= 1.0 and out.min() >= 0.0, "clamp the chunk to [0, 1]"
    out = euler_sample(SpyVelocity(velocity=-50.0), torch.rand(16, 4), num_steps=3)
    assert out.min() >= 0.0, "clamp the chunk to [0, 1]: a large negative velocity went below 0"


def test_get_action_chunk_returns_one_numpy_chunk():
    chunk = FlowMatchingPolicy().get_action_chunk(torch.rand(1, 4))
    assert isinstance(chunk, np.ndarray) and chunk.shape == (20,), (
        f"get_action_chunk must return a numpy (20,) chunk, got {type(chunk).__name__} "
        f"{getattr(chunk, 'shape', '')}: euler_sample returns (B, T) and the policy takes row 0")
    assert (chunk >= 0).all() and (chunk <= 1).all(), "the sampled chunk must lie in [0, 1]"

class ParamVelocity(torch.nn.Module):
    """A constant velocity with one learnable parameter: shows whether gradients reach the model."""

    def __init__(self, action_chunk=20):
        super().__init__()
        self.action_chunk = action_chunk
        self.offset = torch.nn.Parameter(torch.tensor(0.3))

    def forward(self, x_t, t, states):
        return torch.zeros_like(x_t) + self.offset


def test_flow_loss_has_gradients():
    model = ParamVelocity()
    loss = flow_matching_loss(model, torch.rand(64, 4), torch.rand(64, 20))
    assert loss.requires_grad, (
        "flow_matching_loss returned a loss with no graph: do not detach the prediction or "
        "compute it under torch.no_grad, or train_flow cannot call loss.backward()")
    loss.backward()
    assert model.offset.grad is not None and model.offset.grad.abs() > 0, (
        "no gradient reached the model's parameters")


def test_flow_draws_noise_and_time_on_the_states_device():
    # "meta" tensors stand in for a GPU: a tensor drawn without device= lands on the CPU.
    states, actions = torch.rand(8, 4, device="meta"), torch.rand(8, 20, device="meta")
    spy = SpyVelocity()
    try:
        flow_matching_loss(spy, states, actions)
    except NotImplementedError:
        raise
    except RuntimeError as e:
        pytest.fail(f"flow_matching_loss mixed devices ({e}): draw x0 and t on states.device "
                    "(torch.randn_like, torch.rand(..., device=...))")
    x_t, t, _ = spy.calls[0]
    assert x_t.device == states.device and t.device == states.device, (
        "flow_matching_loss must draw x0 and t on states.device")
    spy = SpyVelocity()
    out = euler_sample(spy, states, num_steps=2)
    assert all(x.device == states.device and tt.device == states.device for x, tt, _ in spy.calls), (
        "euler_sample must draw the noise and build t on states.device")
    assert out.device == states.device, "euler_sample must return the chunk on states.device"


def test_euler_sample_uses_the_models_chunk_length():
    out = euler_sample(SpyVelocity(action_chunk=8), torch.rand(3, 4), num_steps=2)
    assert out.shape == (3, 8), (
        f"got shape {tuple(out.shape)}: draw the noise with shape (B, model.action_chunk), "
        "not a hard-coded chunk length")


def test_flow_does_not_reseed_the_global_generator():
    states, actions = torch.rand(16, 4), torch.rand(16, 20)
    spy = SpyVelocity()
    flow_matching_loss(spy, states, actions)
    flow_matching_loss(spy, states, actions)
    assert not torch.equal(spy.calls[0][1], spy.calls[1][1]), (
        "two calls of flow_matching_loss drew the same t: do not call torch.manual_seed inside it")
    spy = SpyVelocity()
    euler_sample(spy, states, 1)
    euler_sample(spy, states, 1)
    assert not torch.equal(spy.calls[0][0], spy.calls[1][0]), (
        "two calls of euler_sample started from the same noise: do not call torch.manual_seed inside it")
