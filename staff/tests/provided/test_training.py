"""The minibatch loop shared by BC and flow matching (provided/training.py)."""

import math

import numpy as np
import pytest
import torch

from provided.chunks import ACTION_CHUNK
from provided.training import LOSS_POINTS, LossCurve, Schedule, fit, iterate_minibatches


def data(n=10):
    return np.arange(n * 4, dtype=np.float32).reshape(n, 4), np.zeros((n, 3), np.float32)


def test_minibatches_count_steps_and_cover_every_row_once_per_epoch():
    states, actions = data(10)
    batches = list(iterate_minibatches(states, actions, steps=7, batch_size=4, device="cpu", seed=0))
    assert [len(s) for s, _ in batches] == [4, 4, 2, 4, 4, 2, 4], "an epoch ends with what is left"
    first_epoch = torch.cat([s[:, 0] for s, _ in batches[:3]])
    assert sorted(first_epoch.tolist()) == sorted(states[:, 0].tolist())


def test_minibatches_repeat_for_a_seed_and_differ_for_another():
    states, actions = data(10)
    def order(seed):
        return [s[:, 0].tolist() for s, _ in iterate_minibatches(states, actions, 3, 4, "cpu", seed)]
    assert order(1) == order(1) and order(1) != order(2)


def test_minibatches_refuse_empty_or_unpaired_data():
    states, actions = data(3)
    with pytest.raises(ValueError, match="at least one"):
        next(iterate_minibatches(states[:0], actions[:0], 1, 4, "cpu", 0))
    with pytest.raises(ValueError, match="as many"):
        next(iterate_minibatches(states, actions[:2], 1, 4, "cpu", 0))


def test_fit_decays_the_rate_to_zero_learns_and_leaves_eval_mode():
    torch.manual_seed(0)
    states = np.random.default_rng(0).uniform(size=(64, 4)).astype(np.float32)
    actions = states[:, :2] * 2
    policy = torch.nn.Linear(4, 2)
    optimizer = torch.optim.Adam(policy.parameters(), lr=0.05)
    rates = []

    def loss_fn(model, mb_states, mb_actions):
        assert model.training, "the policy trains in train mode"
        rates.append(optimizer.param_groups[0]["lr"])
        return ((model(mb_states) - mb_actions) ** 2).mean()

    before = loss_fn(policy, torch.tensor(states), torch.tensor(actions)).item()
    rates.clear()
    fit(policy, loss_fn, states, actions, optimizer,
        Schedule(steps=200, lr=0.05, batch_size=16, seed=0), "cpu")
    after = ((policy(torch.tensor(states)) - torch.tensor(actions)) ** 2).mean().item()
    assert after < before / 10 and not policy.training
    assert rates[0] == 0.05 and rates[100] == pytest.approx(0.025, rel=0.05)
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0, abs=1e-12)
    rates.clear()
    fit(policy, loss_fn, states, actions, optimizer,
        Schedule(steps=10, lr=0.01, batch_size=16, seed=1), "cpu")
    assert rates[0] == 0.01, "a warm start restarts the cosine from its own rate"
    assert rates[5] == pytest.approx(0.005 * (1 + math.cos(math.pi / 2)), rel=1e-6)


def linear_problem(steps):
    """A policy, its optimiser, data and a loss that logs the value of every step."""
    torch.manual_seed(0)
    states = np.random.default_rng(0).uniform(size=(64, 4)).astype(np.float32)
    policy = torch.nn.Linear(4, 2)
    logged = []

    def loss_fn(model, mb_states, mb_actions):
        loss = ((model(mb_states) - mb_actions) ** 2).mean()
        logged.append(loss.item())
        return loss

    optimizer = torch.optim.Adam(policy.parameters(), lr=0.05)
    return policy, optimizer, states, states[:, :2] * 2, loss_fn, logged


@pytest.mark.parametrize("steps, block", [(101, 3), (120, 3), (1500, 30), (7, 1)])
def test_fit_returns_the_mean_loss_of_every_block_of_steps(steps, block):
    policy, optimizer, states, actions, loss_fn, logged = linear_problem(steps)
    curve = fit(policy, loss_fn, states, actions, optimizer,
                Schedule(steps=steps, lr=0.05, batch_size=16, seed=0), "cpu")
    assert len(curve.steps) == -(-steps // block) <= LOSS_POINTS
    assert curve.steps[0] == block and curve.steps[-1] == steps, "each block's last step"
    assert curve.steps.dtype == np.int64 and curve.loss.dtype == np.float64
    starts = [0, *curve.steps[:-1]]
    expected = [np.mean(logged[a:b]) for a, b in zip(starts, curve.steps)]
    np.testing.assert_allclose(curve.loss, expected, rtol=1e-6)  # float32 losses, summed in float64
    assert curve.loss[-1] < curve.loss[0] / 3, "it learns"


def test_recording_the_loss_does_not_change_training():
    policy, optimizer, states, actions, loss_fn, _ = linear_problem(30)
    fit(policy, loss_fn, states, actions, optimizer,
        Schedule(steps=30, lr=0.05, batch_size=16, seed=0), "cpu")
    # The same steps by hand, without the curve: the weights must come out bit for bit equal.
    alone, alone_optimizer, *_ = linear_problem(30)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(alone_optimizer, T_max=30)
    for mb_states, mb_actions in iterate_minibatches(states, actions, 30, 16, "cpu", 0):
        loss = ((alone(mb_states) - mb_actions) ** 2).mean()
        alone_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        alone_optimizer.step()
        scheduler.step()
    for mine, theirs in zip(policy.parameters(), alone.parameters()):
        assert torch.equal(mine, theirs)


def test_a_nan_loss_shows_in_its_block():
    step_losses = np.linspace(1, 0.1, 100)
    step_losses[57] = np.nan
    curve = LossCurve.of_steps(step_losses)
    assert list(np.flatnonzero(np.isnan(curve.loss))) == [28], "steps 57 and 58, 1-based"
    assert len(LossCurve.of_steps(np.zeros(0)).steps) == 0


def test_a_snapshot_restores_the_weights_the_optimiser_and_the_data():
    from bc import BCPolicy, make_optimizer, train_bc
    from provided.training import Snapshot

    states, actions = np.random.default_rng(0).random((8, 4), np.float32), np.zeros((8, ACTION_CHUNK), np.float32)
    policy = BCPolicy()
    optimizer = make_optimizer(policy)
    train_bc(policy, states, actions, steps=2, batch_size=4, optimizer=optimizer)
    snapshot = Snapshot([{"round": 1}], policy.state_dict(), optimizer.state_dict(), states, actions)
    fresh = BCPolicy()
    fresh_optimizer = make_optimizer(fresh)
    got_states, got_actions, rows = snapshot.restore(fresh, fresh_optimizer)
    assert snapshot.round == 1 and rows == [{"round": 1}] and rows is not snapshot.rows
    assert got_states is states and got_actions is actions
    for name, weights in policy.state_dict().items():
        assert torch.equal(fresh.state_dict()[name], weights), name
    assert fresh_optimizer.state_dict()["state"][0]["step"] == 2, "Adam's state comes back"
