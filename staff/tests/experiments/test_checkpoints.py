"""Saved policies are loaded safely, and bad files get one clear error (checkpoints.py)."""

import pickle

import numpy as np
import pytest
import torch

from bc import BCPolicy
from experiments.checkpoints import (CheckpointError, checkpoint_config, last_snapshot,
                                       load_checkpoint, load_data, load_policy, save_checkpoint,
                                       save_data, save_snapshot)
from provided.settings import DAGGER, Run
from provided.training import Snapshot
from flow import FlowMatchingPolicy

CONFIG = {"run": "bc_reg", "env": "hard", "seed": 0, "policy_class": "BCPolicy"}


def test_policy_round_trip(tmp_path):
    policy = BCPolicy()
    path = tmp_path / "bc_reg_hard_seed0.pt"
    save_checkpoint(path, CONFIG, policy.state_dict())
    loaded = load_policy(path, {"run": "bc_reg", "env": "hard"}, "cpu")
    states = torch.rand(5, 4)
    torch.testing.assert_close(loaded(states), policy(states))
    assert not list(tmp_path.glob(".*tmp")), "no temp file is left behind"


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", b"PK\x03\x04garbage"])
def test_corrupt_checkpoint_is_one_clear_error(tmp_path, content):
    path = tmp_path / "dagger_hard_seed0_round2.pt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="dagger_hard_seed0_round2.pt.*delete it"):
        load_checkpoint(path, {})


class Payload:
    def __reduce__(self):
        return (print, ("this ran while loading",))


def test_arbitrary_pickles_are_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"config": {}, "policy": Payload(), "optimizer": {}}, path, pickle_module=pickle)
    with pytest.raises(CheckpointError, match="evil.pt"):
        load_checkpoint(path, {})


def test_checkpoint_of_another_method_or_settings_is_refused(tmp_path):
    path = tmp_path / "x.pt"
    save_checkpoint(path, CONFIG, BCPolicy().state_dict())
    with pytest.raises(CheckpointError, match="run='bc_reg', not 'dagger'"):
        load_checkpoint(path, {"run": "dagger"})


def test_weights_of_the_wrong_shape_are_refused(tmp_path):
    path = tmp_path / "x.pt"
    save_checkpoint(path, CONFIG, BCPolicy(hidden=32).state_dict())
    with pytest.raises(CheckpointError, match="do not fit a BCPolicy"):
        load_policy(path, {}, "cpu")
    save_checkpoint(path, {**CONFIG, "policy_class": "FlowMatchingPolicy"}, BCPolicy().state_dict())
    with pytest.raises(CheckpointError, match="do not fit a FlowMatchingPolicy"):
        load_policy(path, {}, "cpu")
    assert FlowMatchingPolicy  # the class the config names exists


def test_data_round_trip_and_wrong_round(tmp_path):
    path = tmp_path / "d.npz"
    states, actions = np.ones((3, 4), np.float32), np.zeros((3, 20), np.float32)
    save_data(path, states, actions, 2)
    got_states, got_actions = load_data(path, 2)
    np.testing.assert_array_equal(got_states, states)
    with pytest.raises(CheckpointError, match="round 2's data, not round 3's"):
        load_data(path, 3)
    with pytest.raises(CheckpointError, match="missing"):
        load_data(tmp_path / "none.npz", 1)


def test_a_saved_snapshot_comes_back_and_a_fresh_run_drops_the_old_rounds(tmp_path):
    config = checkpoint_config(Run("dagger", DAGGER, "hard", 0.005))
    policy = BCPolicy()
    states, actions = np.ones((3, 4), np.float32), np.zeros((3, 20), np.float32)
    for r in (1, 2, 3):
        rows = [{"round": k, "mean": 10.0 * k} for k in range(1, r + 1)]
        save_snapshot(tmp_path, config, Snapshot(rows, policy.state_dict(), {}, states[:r], actions[:r]))
    back = last_snapshot(tmp_path, config, rounds=5)
    assert back.round == 3 and back.rows[-1] == {"round": 3, "mean": 30.0}
    assert len(back.states) == 3 and torch.equal(back.policy["net.0.weight"],
                                                  policy.state_dict()["net.0.weight"])
    save_snapshot(tmp_path, config, Snapshot([{"round": 1}], policy.state_dict(), {}, states[:1],
                                             actions[:1]))
    assert last_snapshot(tmp_path, config, rounds=5).round == 1, "rounds 2 and 3 are gone"
    other = checkpoint_config(Run("dagger", DAGGER.__class__(steps=7), "hard", 0.005))
    with pytest.raises(CheckpointError, match="settings"):
        last_snapshot(tmp_path, other, rounds=5)
    assert last_snapshot(tmp_path / "none", config, rounds=5) is None
