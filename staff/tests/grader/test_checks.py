"""The autograder's goodness-of-fit checks (grader/trusted/checks.py): their statistic is scipy's, a
correct draw fails them at most once in 10 million seeds, and every wrong draw that
tests/test_flow.py names is rejected with the margin staff/SECURITY.md states."""

import ast
import math

import numpy as np
import pytest
from scipy import stats

from grader.trusted.checks import (FALSE_FAILURE, ks_critical, ks_distance, missed_at_most,
                                   noise_words, normal_cdf, time_words, uniform_cdf)
from provided import ROOT

FLOW_TESTS = ROOT / "tests" / "test_flow.py"


def flow_constant(name: str):
    """A constant of tests/test_flow.py, read without importing it (that starts a student
    process)."""
    for node in ast.parse(FLOW_TESTS.read_text()).body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets] == [name]:
            return ast.literal_eval(node.value)
    raise KeyError(name)


NOISE_ROWS = flow_constant("NOISE_ROWS")
NOISE_DRAWS = NOISE_ROWS * 20  # rows of ACTION_CHUNK = 20 entries
# The loss test keeps the rows with t < 0.99, 99% of them on average: 95% at least, but
# for one seed in 10^70 (test_the_loss_keeps_enough_of_its_noise).
LOSS_NOISE_DRAWS = int(NOISE_DRAWS * 0.95)
TIME_DRAWS = flow_constant("TIME_ROWS")
SLACK = flow_constant("RECOVERY_SLACK")
SQRT3 = math.sqrt(3)
# Each wrong draw that tests/test_flow.py and staff/mutation_check.py name: its
# distribution function, how many draws test it, and the chance that they pass, at most,
# as staff/SECURITY.md and test_flow.py state it.
WRONG_NOISE = {
    "U[-sqrt 3, sqrt 3] (unit variance)": (stats.uniform(-SQRT3, 2 * SQRT3).cdf, 2e-143),
    "U[-1, 1]": (stats.uniform(-1, 2).cdf, 1e-300),
    "U[0, 1] (torch.rand)": (stats.uniform(0, 1).cdf, 1e-300),
    "0.55 * N(0, 1)": (stats.norm(0, 0.55).cdf, 1e-300),
    "0.5 * N(0, 1)": (stats.norm(0, 0.5).cdf, 1e-300),
    "N(0.1, 1)": (stats.norm(0.1, 1).cdf, 7e-57),
    "N(-1, 4) (to_flow_space of N(0, 1))": (stats.norm(-1, 2).cdf, 1e-300),
    "0.9 * N(0, 1)": (stats.norm(0, 0.9).cdf, 6e-15),
}
WRONG_TIME = {
    "(rand + rand) / 2 (triangular)": (
        lambda u: np.where(u < 0.5, 2 * u * u, 1 - 2 * (1 - u) ** 2), 6e-60),
    "rand ** 2": (np.sqrt, 1e-300),
    "Beta(2, 2)": (stats.beta(2, 2).cdf, 2e-28),
    "sigmoid(randn) (logit-normal)": (
        lambda u: stats.norm.cdf(np.log(u) - np.log1p(-u)), 2e-50),
    "0.5 * rand": (lambda u: np.clip(2 * u, 0, 1), 1e-300),
}


def distance(cdf, specified, grid) -> float:
    """The Kolmogorov distance between two distribution functions, on a fine grid."""
    with np.errstate(divide="ignore"):
        return float(np.max(np.abs(cdf(grid) - specified(grid))))


def test_the_statistic_is_scipys():
    rng = np.random.default_rng(0)
    for sample, cdf, name in ((rng.normal(size=1000), normal_cdf, "norm"),
                              (rng.uniform(size=1000) ** 1.1, uniform_cdf, "uniform")):
        assert ks_distance(sample, cdf) == pytest.approx(stats.kstest(sample, name).statistic,
                                                         abs=1e-12)


@pytest.mark.parametrize("n", [LOSS_NOISE_DRAWS, NOISE_DRAWS, TIME_DRAWS, 1000])
def test_a_correct_draw_fails_at_most_once_in_ten_million_seeds(n):
    # DKW-Massart bounds the exact Kolmogorov tail from above, for every n.
    assert stats.kstwo.sf(ks_critical(n), n) <= FALSE_FAILURE
    assert stats.kstwo.sf(ks_critical(n) + SLACK, n) <= FALSE_FAILURE


def test_the_loss_keeps_enough_of_its_noise():
    dropped = NOISE_ROWS - LOSS_NOISE_DRAWS // 20  # rows with t >= 0.99, each with chance 0.01
    assert stats.binom.sf(dropped, NOISE_ROWS, 0.01) < 1e-70


@pytest.mark.parametrize("name", WRONG_NOISE)
def test_every_wrong_noise_is_rejected_with_the_stated_margin(name):
    cdf, stated = WRONG_NOISE[name]
    gap = distance(cdf, stats.norm.cdf, np.linspace(-8, 8, 400_001))
    # the loss's recovered noise is tested with the slack, on fewer draws
    assert missed_at_most(LOSS_NOISE_DRAWS, gap, SLACK) <= stated
    assert missed_at_most(NOISE_DRAWS, gap) <= stated


@pytest.mark.parametrize("name", WRONG_TIME)
def test_every_wrong_time_is_rejected_with_the_stated_margin(name):
    cdf, stated = WRONG_TIME[name]
    gap = distance(cdf, uniform_cdf, np.linspace(1e-9, 1 - 1e-9, 200_001))
    assert missed_at_most(TIME_DRAWS, gap) <= stated


def test_the_words_say_what_was_drawn():
    rng = np.random.default_rng(1)
    assert noise_words(rng.uniform(-SQRT3, SQRT3, 80_000)).startswith("looks uniform, not normal")
    assert noise_words(0.55 * rng.normal(size=80_000)).startswith("has std 0.55")
    said = noise_words(rng.normal(0.1, 1, 80_000))
    assert said.startswith("has mean 0.") and said.endswith(", not 0")
    said = noise_words(rng.uniform(size=80_000))
    assert said.startswith("looks uniform") and "mean 0.500" in said and "std 0.289" in said
    assert time_words(rng.uniform(size=(2, 8000)).mean(axis=0)).startswith(
        "it piles up around 0.5")
    assert time_words(rng.uniform(size=8000) ** 2).startswith("it piles up near 0:")
    assert time_words(0.5 * rng.uniform(size=8000)).startswith("it stays in [0.000, 0.500]")


def test_noise_shared_across_a_chunk_is_rejected_whatever_the_seed():
    # check_independent_positions' verdict rests on the correlation between two positions,
    # 1 for one draw per row broadcast over the chunk, whatever the draw's seed.
    from grader.trusted.checks import check_independent_positions

    for seed in range(5):
        rng = np.random.default_rng(seed)
        check_independent_positions(rng.standard_normal((NOISE_ROWS, 20)), "independent")
        shared = rng.standard_normal((NOISE_ROWS, 1))
        for wrong in (np.repeat(shared, 20, axis=1),
                      (shared + rng.standard_normal((NOISE_ROWS, 20))) / math.sqrt(2)):
            with pytest.raises(pytest.fail.Exception, match="positions 0 and 1|correlation"):
                check_independent_positions(wrong, "shared")
