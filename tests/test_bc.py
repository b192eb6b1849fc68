"""Autograder for Problem 1 (bc.py): bc_loss."""

import numpy as np
import pytest
import torch

from bc import BCPolicy, bc_loss, train_bc


class FixedPolicy(torch.nn.Module):
    """Returns a fixed chunk per row, whatever the state: lets us know the exact loss."""

    def __init__(self, chunks):
        super().__init__()
        self.chunks = chunks

    def forward(self, states):
        return self.chunks[: len(states)]

    def predict(self, states):  # BCPolicy.predict is forward too; either call is right
        return self(states)


def test_bc_loss_is_the_mean_squared_error():
    torch.manual_seed(0)
    predicted, target = torch.rand(7, 20), torch.rand(7, 20)
    loss = bc_loss(FixedPolicy(predicted), torch.rand(7, 4), target)
    expected = ((predicted - target) ** 2).mean()
    assert loss.dim() == 0, "bc_loss must return a scalar tensor (reduce with .mean())"
    assert torch.allclose(loss, expected, rtol=1e-6, atol=0), (
        f"bc_loss returned {loss.item():.6f}, but the mean squared error over all B*T entries "
        f"is {expected.item():.6f}; check the square, the reduction (mean, not sum) and the order")


def test_bc_loss_does_not_depend_on_batch_size_or_chunk_length():
    torch.manual_seed(1)
    predicted, target = torch.rand(4, 20), torch.rand(4, 20)
    small = bc_loss(FixedPolicy(predicted), torch.rand(4, 4), target)
    big = bc_loss(FixedPolicy(predicted.repeat(3, 1)), torch.rand(12, 4), target.repeat(3, 1))
    assert torch.allclose(small, big, rtol=1e-6), (
        "repeating the batch 3 times changed the loss: use the mean over all entries, not a sum")


def test_bc_loss_calls_the_policy_on_the_given_states_and_has_gradients():
    policy = BCPolicy()
    states, target = torch.rand(5, 4), torch.rand(5, 20)
    loss = bc_loss(policy, states, target)
    assert isinstance(loss, torch.Tensor) and loss.requires_grad, (
        "bc_loss returned a loss with no graph: do not detach, call .item() or use "
        "torch.no_grad, or training cannot call loss.backward()")
    loss.backward()
    expected = ((policy(states) - target) ** 2).mean()
    assert torch.allclose(loss, expected, rtol=1e-6), (
        f"bc_loss returned {float(loss):.6f} for a real BCPolicy, but the mean squared error of "
        f"policy(states) against action_chunks is {float(expected):.6f}")
    assert policy.net[0].weight.grad is not None and policy.net[0].weight.grad.abs().sum() > 0, (
        "no gradient reached the policy: do not detach or convert to numpy inside bc_loss")


def test_train_bc_fits_a_simple_mapping():
    rng = np.random.default_rng(0)
    states = rng.uniform(0, 1, (512, 4)).astype(np.float32)
    actions = np.repeat(states[:, :1], 20, axis=1)  # "aim at your own height"
    policy = BCPolicy(hidden=64)
    before = bc_loss(policy, torch.from_numpy(states), torch.from_numpy(actions)).item()
    train_bc(policy, states, actions, steps=300, batch_size=64)
    after = bc_loss(policy, torch.from_numpy(states), torch.from_numpy(actions)).item()
    assert after < 0.05 * before, f"training reduced the loss only from {before:.4f} to {after:.4f}"
