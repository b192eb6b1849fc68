"""The provided networks of bc.py and flow.py. Not part of the autograder: a blank handout
passes these, so they would give points for nothing."""

import torch

from bc import BCPolicy
from flow import FlowMatchingPolicy
from provided.chunks import ACTION_CHUNK


def test_bc_policy_maps_states_to_chunks_in_the_action_range():
    out = BCPolicy()(torch.rand(6, 4) * 3 - 1)
    assert out.shape == (6, ACTION_CHUNK) and out.dtype == torch.float32
    assert (out >= 0).all() and (out <= 1).all()


def test_velocity_field_depends_on_state_and_on_time():
    torch.manual_seed(4)
    model = FlowMatchingPolicy()
    x, t, s = torch.randn(4, ACTION_CHUNK), torch.full((4,), 0.3), torch.rand(4, 4)
    base = model(x, t, s)
    assert base.shape == (4, ACTION_CHUNK)
    assert not torch.allclose(base, model(x, t, s + 0.1)), "the state must change the velocity"
    assert not torch.allclose(base, model(x, t + 0.2, s)), "the flow time must change the velocity"
