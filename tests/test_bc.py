"""Autograder for Problem 1 (bc.py): bc_loss.

The student's bc_loss runs in a process of its own (grader/trusted/sandbox.py, grader/sandboxed/)
on a linear policy whose weights this file chooses, so this file can compute the loss and
its gradients itself and compare; the last test trains the real BCPolicy with it, as
main.py does. It never imports bc.py.
"""

import numpy as np
import pytest
import torch

from grader.trusted.checks import (check, check_close, fail, number_words, raised_words,
                                   student_answer)
from grader.trusted.session import prepare
from provided.chunks import ACTION_CHUNK

prepare("bc")  # start the student process before any test's clock runs


def student(cases):
    """Each case's loss, its dimension, whether it has a graph, and the policy's gradients."""
    n, chunk = len(cases), len(cases[0]["bias"])
    return student_answer("bc_loss", "bc", "bc_loss", dict(
        losses=(n,), dims=(n,), graphs=(n,), weight_grads=(n, 4, chunk), bias_grads=(n, chunk)),
        cases=cases)


def make_case(seed, batch=7, chunk=ACTION_CHUNK):
    rng = np.random.default_rng(seed)
    return {"weight": rng.normal(0, 0.3, (4, chunk)).astype(np.float32).tolist(),
            "bias": rng.normal(0, 0.3, chunk).astype(np.float32).tolist(),
            "states": rng.uniform(0, 1, (batch, 4)).astype(np.float32).tolist(),
            "targets": rng.uniform(0, 1, (batch, chunk)).astype(np.float32).tolist()}


def expected(case):
    """The mean squared error of the linear policy on the case, and its gradients."""
    weight = torch.tensor(case["weight"], requires_grad=True)
    bias = torch.tensor(case["bias"], requires_grad=True)
    predicted = torch.tensor(case["states"]) @ weight + bias
    loss = ((predicted - torch.tensor(case["targets"])) ** 2).mean()
    loss.backward()
    return loss.item(), weight.grad.numpy(), bias.grad.numpy()


def broadcast_words(case, loss) -> str:
    """If `loss` is what a difference of two shapes gives, (B, T) against (B, 1, T)
    (`action_chunks[:, None]`: every prediction against every target chunk, a (B, B, T)
    difference), the words that name both shapes; else "". Words only: the grade is the
    check's."""
    predicted = torch.tensor(case["states"]) @ torch.tensor(case["weight"]) + torch.tensor(case["bias"])
    targets = torch.tensor(case["targets"])
    if float(loss) != pytest.approx(((predicted - targets[:, None]) ** 2).mean().item(), rel=1e-6):
        return ""
    (b, t), paired = predicted.shape, (predicted - targets[:, None]).shape
    return (f": that is the mean over a {tuple(paired)} difference, which is what one operand "
            f"of shape ({b}, {t}) and the other of shape ({b}, 1, {t}) (as action_chunks[:, "
            f"None] makes) broadcast to, every prediction against every target chunk; "
            f"subtract two tensors of the same shape (B, T) = ({b}, {t})")


def test_bc_loss_is_the_mean_squared_error():
    # A full training batch (BCSettings.batch_size), not only the small ones below: a loss
    # over the first few rows must not pass.
    case = make_case(0, batch=256)
    answer = student([case])
    check(answer["dims"][0] == 0, f"bc_loss: returned a tensor of {int(answer['dims'][0])} "
          f"dimension(s), not a scalar: reduce with .mean() over all entries")
    want = expected(case)[0]
    broadcast = broadcast_words(case, answer["losses"][0])
    check(float(answer["losses"][0]) == pytest.approx(want, rel=1e-6),
          f"bc_loss: returned {answer['losses'][0]:.6f}, but the mean squared error over all "
          f"B*T entries is {want:.6f}" + (broadcast or "; check the square, the reduction "
                                                       "(mean, not sum) and the order"))


def test_bc_loss_does_not_depend_on_batch_size_or_chunk_length():
    small = make_case(1, batch=4)
    big = {**small, "states": small["states"] * 3, "targets": small["targets"] * 3}
    short = make_case(2, batch=4, chunk=5)
    answer = student([small, big])
    check(float(answer["losses"][0]) == pytest.approx(float(answer["losses"][1]), rel=1e-6),
          f"bc_loss: repeating the batch 3 times changed the loss from "
          f"{number_words(answer['losses'][0])} to {number_words(answer['losses'][1])}: use the mean over "
          f"all entries, not a sum")
    losses = [*answer["losses"], *student([short])["losses"]]
    for loss, case in zip(losses, (small, big, short)):
        check(float(loss) == pytest.approx(expected(case)[0], rel=1e-6),
              f"bc_loss: returned {loss:.6f} where the mean over all B*T entries is "
              f"{expected(case)[0]:.6f} (B={len(case['states'])}, T={len(case['bias'])})")


def test_bc_loss_calls_the_policy_on_the_given_states_and_has_gradients():
    case = make_case(3, batch=5)
    answer = student([case])
    check(answer["graphs"][0],
          "bc_loss: returned a loss with no graph: do not detach, call .item() or use "
          "torch.no_grad, or training cannot call loss.backward()")
    loss, weight_grad, bias_grad = expected(case)
    check(float(answer["losses"][0]) == pytest.approx(loss, rel=1e-6),
          f"bc_loss: returned {answer['losses'][0]:.6f}, but the mean squared error of "
          f"policy(states) against action_chunks is {loss:.6f}")
    check(np.abs(answer["weight_grads"][0]).sum() > 0,
          "bc_loss: no gradient reached the policy: do not detach or convert to numpy inside "
          "bc_loss")
    check_close(answer["weight_grads"][0], weight_grad, "bc_loss: the gradient of the loss with "
         "respect to the policy's weights is not that of the mean squared error of "
         "policy(states) against action_chunks", rtol=1e-4, atol=1e-7, at="weight row")
    check_close(answer["bias_grads"][0], bias_grad, "bc_loss: the gradient of the loss with respect "
         "to the policy's bias is not that of the mean squared error of policy(states) against "
         "action_chunks", rtol=1e-4, atol=1e-7, at="bias entry")


TRAIN_STEPS = 3  # of the real training below: enough for a backward and two updates


@pytest.mark.whole_run
def test_bc_loss_trains_the_real_bc_policy():
    # train_bc as main.py runs it, with the real BCPolicy: its sigmoid's backward needs the
    # policy's output, which the linear policy of the tests above does not, so an in-place
    # operation on policy(states) fails here only.
    answer = student_answer("bc_train", "bc", "bc_loss", {"losses": (None,)}, steps=TRAIN_STEPS)
    error = str(answer["train_error"])
    if error:
        hint = ("an in-place operation (-=, .sub_(), .pow_(), ...) changed policy(states), "
                "which the policy's sigmoid needs for backward: compute new tensors, as "
                "(policy(states) - action_chunks) ** 2 does" if "inplace" in error else "")
        fail(f"bc_loss: train_bc with the real BCPolicy (as main.py trains it) failed: "
             f"{raised_words(error, hint)}")
    losses = answer["losses"]
    check(len(losses) == TRAIN_STEPS and np.isfinite(losses).all(),
          f"bc_loss: {TRAIN_STEPS} steps of train_bc with the real BCPolicy gave the losses "
          f"{', '.join(number_words(x) for x in losses[:TRAIN_STEPS])}: every step's loss must "
          f"be a finite number")
