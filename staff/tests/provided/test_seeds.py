"""Seeding and the disjoint env seed ranges (provided/seeds.py)."""

import pytest
import torch

from provided.seeds import (DEFAULT_THREADS, check_budget, demo_seed, eval_seeds, rollout_seed,
                            seed_everything, seed_ranges)


def test_demos_rollouts_and_evaluation_never_share_a_seed():
    for seed in (0, 1, 7):
        demos = set(range(demo_seed(seed), demo_seed(seed) + 1000))
        rollouts = {rollout_seed(seed, r) + k for r in range(2, 6) for k in range(1000)}
        evaluation = set(eval_seeds(seed, 1000))
        others = set(eval_seeds(seed + 1, 1000)) | {demo_seed(seed + 1)}
        assert not demos & rollouts and not demos & evaluation and not rollouts & evaluation
        assert not (demos | rollouts | evaluation) & others, "runs of other seeds are apart too"


def test_check_budget_refuses_counts_that_overflow_their_ranges():
    check_budget(1_000_000, 100_000, 1_000_000, 80)
    for args in ((1_000_001, 1, 1, 1), (1, 100_001, 1, 1), (1, 1, 1_000_001, 1), (1, 1, 1, 81)):
        with pytest.raises(ValueError, match="at most"):
            check_budget(*args)


def test_seed_ranges_name_every_range_a_run_uses():
    ranges = seed_ranges(2, demo_episodes=20, eval_episodes=100, rounds=3, episodes_per_round=5)
    assert ranges == {"demo_seeds": "20000000-20000019",
                      "rollout_seeds": "21200000-21200004, 21300000-21300004",
                      "eval_seeds": "29000000-29000099"}
    assert "rollout_seeds" not in seed_ranges(0, 50, 100)


def test_seed_everything_repeats_torch_and_sets_the_thread_count():
    seed_everything(3, num_threads=2)  # not the count conftest sets for every test
    first = torch.rand(3)
    assert torch.get_num_threads() == 2
    seed_everything(3)
    assert torch.equal(first, torch.rand(3)) and torch.get_num_threads() == DEFAULT_THREADS
