"""How flow.FlowMatchingPolicy answers queries (provided/sampling.py): `predict` runs a frozen
copy of the U-Net (`Sampling.query_unet`) that must compute what the U-Net does, follow its
weights, and stay out of training and of subclasses; and the temperature. Not part of the autograder: a blank handout passes these, so
`predict` samples here with the Euler loop of euler_sample's docstring, not the blank."""

import pickle

import pytest
import torch

import flow
from flow import FlowMatchingPolicy
from provided.chunks import ACTION_CHUNK

ATOL = 1e-5


@torch.inference_mode()
def docstring_euler(model, states, num_steps):
    """euler_sample as its docstring specifies it."""
    dt = 1.0 / num_steps
    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)
    for i in range(num_steps):
        x = x + dt * model(x, torch.full((states.shape[0],), i * dt, device=states.device), states)
    return flow.from_flow_space(x).clamp(0.0, 1.0)


@pytest.fixture
def policy(monkeypatch):
    """An untrained policy in eval mode, as queries find it, sampling with `docstring_euler`."""
    monkeypatch.setattr(flow, "euler_sample", docstring_euler)
    return FlowMatchingPolicy().eval()


def sample(policy, states, seed=1, plain=False):
    """`policy.predict(states)` from torch seed `seed`; with `plain`, in training mode, where
    the policy runs its U-Net itself."""
    policy.train(plain)
    torch.manual_seed(seed)
    try:
        return policy.predict(states)
    finally:
        policy.eval()


def query_unet(policy, rows=1):
    """The U-Net that a query of `policy` runs."""
    example = torch.zeros(rows, ACTION_CHUNK), torch.zeros(rows), torch.zeros(rows, 4)
    return policy.sampling.query_unet(policy.unet, example)


def unet_calls(policy) -> list:
    """A list that grows by one at every call of `policy.unet` itself."""
    calls = []
    policy.unet.register_forward_hook(lambda *_: calls.append(1))
    return calls


@pytest.mark.parametrize("rows", [1, 100])
def test_the_inference_unet_computes_the_unets_velocity(policy, rows):
    x, t, states = torch.randn(rows, ACTION_CHUNK), torch.rand(rows), torch.rand(rows, 4)
    with torch.inference_mode():
        fast = query_unet(policy, rows)
        assert fast is not policy.unet, "on the CPU in eval mode, queries run the frozen copy"
        assert torch.allclose(fast(x, t, states), policy.unet(x, t, states), atol=ATOL)


@pytest.mark.parametrize("rows", [1, 100])
def test_a_query_samples_the_chunks_of_the_plain_unet(policy, rows):
    states = torch.rand(rows, 4)
    query_unet(policy)  # frozen now: tracing runs the U-Net once
    calls = unet_calls(policy)
    fast = sample(policy, states)
    assert not calls, "the frozen copy, not the U-Net, answers a query in eval mode"
    plain = sample(policy, states, plain=True)
    assert len(calls) == policy.num_steps
    assert fast.shape == (rows, ACTION_CHUNK) and torch.allclose(fast, plain, atol=ATOL)


def test_an_optimiser_step_between_two_queries_reaches_the_second(policy):
    """No train()/eval() around the step: the weights' version counters alone must tell."""
    states = torch.rand(3, 4)
    before = sample(policy, states)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-2)
    loss = policy(torch.randn(8, ACTION_CHUNK), torch.rand(8), torch.rand(8, 4)).pow(2).mean()
    loss.backward()
    optimizer.step()
    after = sample(policy, states)
    assert not torch.allclose(after, before, atol=1e-3), "the step must change the samples"
    assert torch.allclose(after, sample(policy, states, plain=True), atol=ATOL)


def test_loaded_weights_reach_the_next_query(policy):
    states = torch.rand(3, 4)
    sample(policy, states)
    other = FlowMatchingPolicy()
    policy.load_state_dict(other.state_dict())
    assert torch.allclose(sample(policy, states), sample(other, states, plain=True), atol=ATOL)


def test_training_gets_gradients_through_the_plain_unet_after_a_query(policy):
    sample(policy, torch.rand(3, 4))
    calls = unet_calls(policy)
    policy(torch.randn(8, ACTION_CHUNK), torch.rand(8), torch.rand(8, 4)).pow(2).mean().backward()
    assert calls, "a call with gradients runs the U-Net"
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.parameters())


def test_another_device_runs_the_plain_unet(policy):
    policy.to("meta")
    assert query_unet(policy) is policy.unet
    assert sample(policy, torch.rand(2, 4, device="meta")).shape == (2, ACTION_CHUNK)


def test_a_subclass_with_its_own_forward_is_called_at_every_step(monkeypatch):
    """As the autograder's spy is: nothing is frozen for it, and its forward answers."""
    monkeypatch.setattr(flow, "euler_sample", docstring_euler)
    seen = []

    class Constant(FlowMatchingPolicy):
        def forward(self, x_t, t, states):
            seen.append(float(t[0]))
            return torch.ones_like(x_t)

    spy = Constant(num_steps=4).eval()
    torch.manual_seed(1)
    chunk = spy.predict(torch.rand(1, 4))
    assert seen == [0.0, 0.25, 0.5, 0.75]
    assert spy.sampling._frozen is None, "nothing was traced for it"
    torch.manual_seed(1)
    torch.rand(1, 4)
    assert torch.allclose(chunk, flow.from_flow_space(torch.randn(1, ACTION_CHUNK) + 1.0).clamp(0, 1))


def test_tracing_silences_only_the_deprecation_and_the_traces_own_note(policy, recwarn):
    """A warning the U-Net itself raises reaches whoever runs it."""
    import warnings

    def warn(module, inputs):
        warnings.warn("the U-Net's own warning", UserWarning)

    policy.unet.register_forward_pre_hook(warn)
    query_unet(policy)
    assert [str(w.message) for w in recwarn] == ["the U-Net's own warning"]


def test_a_policy_pickles_after_a_query(policy):
    states = torch.rand(3, 4)
    chunk = sample(policy, states)
    copy = pickle.loads(pickle.dumps(policy))
    assert torch.allclose(sample(copy, states), chunk, atol=ATOL)


def euler_from(unet, start, states, num_steps):
    """The chunks of Euler steps along `unet` from `start` (B, T), by hand."""
    dt = 1.0 / num_steps
    x = start
    with torch.inference_mode():
        for i in range(num_steps):
            x = x + dt * unet(x, torch.full((len(x),), i * dt), states)
    return flow.from_flow_space(x).clamp(0.0, 1.0)


def test_temperature_0_starts_every_sample_at_zero(policy):
    policy.sampling.temperature = 0.0
    states = torch.rand(5, 4)
    chunk = sample(policy, states, seed=1)
    assert torch.allclose(sample(policy, states, seed=2), chunk, atol=ATOL), "whatever the noise"
    by_hand = euler_from(policy.unet, torch.zeros(5, ACTION_CHUNK), states, policy.num_steps)
    assert torch.allclose(chunk, by_hand, atol=ATOL)


@pytest.mark.parametrize("temperature", [0.5, 1.0])
def test_a_temperature_scales_the_starting_noise(monkeypatch, temperature):
    monkeypatch.setattr(flow, "euler_sample", docstring_euler)
    policy = FlowMatchingPolicy(temperature=temperature).eval()
    states = torch.rand(5, 4)
    chunk = sample(policy, states, seed=1)
    torch.manual_seed(1)
    start = temperature * torch.randn(5, ACTION_CHUNK)
    assert torch.allclose(chunk, euler_from(policy.unet, start, states, policy.num_steps),
                          atol=ATOL)


def test_the_temperature_leaves_calls_outside_predict_alone(policy):
    """flow_matching_loss calls the policy with gradients, at t = 0 among other times."""
    policy.sampling.temperature = 0.0
    x, t, states = torch.randn(4, ACTION_CHUNK), torch.zeros(4), torch.rand(4, 4)
    assert torch.equal(policy(x, t, states), policy.unet(x, t, states))
