"""Saved policies, and the DAgger Snapshot that `--resume` continues from.

    results/checkpoints/<run name>_<env>_seed<k>.pt            BC / flow policy
    results/checkpoints/<run name>_<env>_seed<k>_round<r>.pt   DAgger policy after round r
    results/checkpoints/<run name>_<env>_seed<k>_data.npz      DAgger's aggregated data, last round

A checkpoint is a dict of tensors, numbers and strings: {"config", "policy", "optimizer"},
where config (`checkpoint_config`) records the run, its settings as JSON among them, and
loading checks it against the run that wants it. It is loaded with `torch.load(..., weights_only=True)` only, which refuses to unpickle
arbitrary objects, so a checkpoint from elsewhere cannot run code. Every write is atomic.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import torch

from bc import BCPolicy
from flow import FlowMatchingPolicy
from provided.files import write_atomically
from provided.settings import Run, to_json
from provided.training import Snapshot

POLICIES = {"BCPolicy": BCPolicy, "FlowMatchingPolicy": FlowMatchingPolicy}


class CheckpointError(Exception):
    """A checkpoint that cannot be used; the message names the file and what to do."""


def checkpoint_config(run: Run) -> dict:
    """What a checkpoint records about its run, and what loading it checks (the re-plan
    interval is in the run's name)."""
    return {"run": run.name, "env": run.difficulty, "seed": run.seed,
            "pipe_speed": run.pipe_speed, "settings": to_json(run.settings)}


def checkpoint_path(checkpoint_dir, run_name: str, difficulty: str, seed: int,
                    dagger_round: int | None = None) -> Path:
    suffix = "" if dagger_round is None else f"_round{dagger_round}"
    return Path(checkpoint_dir) / f"{run_name}_{difficulty}_seed{seed}{suffix}.pt"


def data_path(checkpoint_dir, run_name: str, difficulty: str, seed: int) -> Path:
    return Path(checkpoint_dir) / f"{run_name}_{difficulty}_seed{seed}_data.npz"


def _round_name(run_name: str, difficulty: str, seed: str = r"(\d+)") -> re.Pattern:
    return re.compile(rf"{re.escape(run_name)}_{re.escape(difficulty)}_seed{seed}"
                      rf"_round(\d+)\.pt")


def saved_rounds(checkpoint_dir, run_name: str, difficulty: str, seed: int) -> list[Path]:
    """A DAgger run's round checkpoints, rounds 1, 2, ... up to the first one missing."""
    paths = []
    while (path := checkpoint_path(checkpoint_dir, run_name, difficulty, seed,
                                   len(paths) + 1)).exists():
        paths.append(path)
    return paths


def saved_seeds(checkpoint_dir, run_name: str, difficulty: str) -> list[int]:
    """The seeds of the DAgger runs whose round 1 is saved, in order."""
    names = _round_name(run_name, difficulty)
    found = (names.fullmatch(p.name) for p in Path(checkpoint_dir).glob("*_round1.pt"))
    return sorted(int(m.group(1)) for m in found if m)


def remove_rounds(checkpoint_dir, run_name: str, difficulty: str, seed: int) -> None:
    """Delete every round checkpoint of a DAgger run, so that none can be resumed into."""
    names = _round_name(run_name, difficulty, str(seed))
    for path in Path(checkpoint_dir).glob("*.pt"):
        if names.fullmatch(path.name):
            path.unlink()


def save_checkpoint(path, config: dict, policy_state: dict, optimizer_state: dict | None = None,
                    torch_rng: torch.Tensor | None = None) -> None:
    """Save a policy's weights (and its optimiser's state) with `config`.

    Args:
        config: numbers, strings, lists and dicts only, with "policy_class" (a key of
            POLICIES) among them.
        policy_state, optimizer_state: `state_dict()`s.
        torch_rng: a DAgger round's torch generator state (training.Snapshot).
    """
    payload = {"config": config, "policy": policy_state, "optimizer": optimizer_state or {}}
    if torch_rng is not None:
        payload["torch_rng"] = torch_rng
    write_atomically(path, lambda f: torch.save(payload, f), binary=True)


def load_checkpoint(path, expected: dict) -> dict:
    """Load a checkpoint and check that its config matches `expected`.

    Returns:
        {"config", "policy", "optimizer"}.

    Raises:
        CheckpointError: unreadable, not a checkpoint, or made for other settings.
    """
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint; train the method first")
    except Exception as err:  # torch raises many types for a corrupt or unsafe file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(err).__name__}); "
                              f"delete it and rerun the method")
    if not isinstance(payload, dict) or not {"config", "policy", "optimizer"} <= set(payload):
        raise CheckpointError(f"{path}: not a flappy-dagger checkpoint; delete it and rerun the method")
    config = payload["config"]
    for key, value in expected.items():
        if config.get(key) != value:
            raise CheckpointError(f"{path}: made with {key}={config.get(key)!r}, not {value!r}; "
                                  f"delete it or rerun with the settings it was made with")
    return payload


def load_policy(path, expected: dict, device) -> torch.nn.Module:
    """Load a checkpoint into a new policy of the class it records, on `device`."""
    payload = load_checkpoint(path, expected)
    policy_class = POLICIES.get(payload["config"].get("policy_class"))
    if policy_class is None:
        raise CheckpointError(f"{path}: unknown policy class; delete it and rerun the method")
    policy = policy_class()
    if isinstance(policy, FlowMatchingPolicy):  # how it samples is a setting, not a weight
        policy.sampling.temperature = json.loads(payload["config"].get("settings", "{}")).get(
            "temperature", policy.sampling.temperature)
    try:
        policy.load_state_dict(payload["policy"])
    except RuntimeError:  # missing keys or wrong shapes
        raise CheckpointError(f"{path}: its weights do not fit a {policy_class.__name__}; "
                              f"delete it and rerun the method")
    return policy.to(device).eval()


def save_data(path, states: np.ndarray, actions: np.ndarray, dagger_round: int) -> None:
    """Save DAgger's aggregated data after `dagger_round` (atomically)."""
    write_atomically(path, lambda f: np.savez(f, states=states, actions=actions,
                                              round=np.int64(dagger_round)), binary=True)


def load_data(path, dagger_round: int) -> tuple[np.ndarray, np.ndarray]:
    """Load the data saved after `dagger_round`, or raise CheckpointError."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            states, actions, saved_round = data["states"], data["actions"], int(data["round"])
    except FileNotFoundError:
        raise CheckpointError(f"{path}: missing, so round {dagger_round} cannot be resumed; "
                              f"rerun without --resume")
    except Exception as err:
        raise CheckpointError(f"{path}: not readable ({type(err).__name__}); rerun without --resume")
    if saved_round != dagger_round or len(states) != len(actions):
        raise CheckpointError(f"{path}: holds round {saved_round}'s data, not round {dagger_round}'s; "
                              f"rerun without --resume")
    return states, actions


def save_snapshot(checkpoint_dir, config: dict, snapshot: Snapshot,
                  policy_class: str = "BCPolicy") -> None:
    """Save a DAgger round: its data, then its policy (so a round whose checkpoint exists
    always has its data too). Round 1 of a fresh run first drops every round of an earlier
    run, so that none of them can be resumed into.

    Args:
        config: the run's `checkpoint_config`.
        policy_class: the learner's class, a key of POLICIES (the flow DAggers':
            "FlowMatchingPolicy").
    """
    where = (checkpoint_dir, config["run"], config["env"], config["seed"])
    if snapshot.round == 1:
        remove_rounds(*where)
    save_data(data_path(*where), snapshot.states, snapshot.actions, snapshot.round)
    # on_round runs as the round ends, so the generator is the one the next round starts with
    save_checkpoint(checkpoint_path(*where, snapshot.round),
                    {**config, "policy_class": policy_class, "round": snapshot.round,
                     "rows": snapshot.rows}, snapshot.policy, snapshot.optimizer,
                    snapshot.torch_rng if snapshot.torch_rng is not None else torch.get_rng_state())


def last_snapshot(checkpoint_dir, config: dict, rounds: int) -> Snapshot | None:
    """The Snapshot of the last saved round (at most `rounds`), or None if none was saved.

    Raises:
        CheckpointError: it is corrupt or was made with other settings.
    """
    where = (checkpoint_dir, config["run"], config["env"], config["seed"])
    paths = saved_rounds(*where)[:rounds]
    if not paths:
        return None
    payload = load_checkpoint(paths[-1], {**config, "round": len(paths)})
    states, actions = load_data(data_path(*where), len(paths))
    rng = payload.get("torch_rng")  # none in checkpoints saved before it was kept
    return Snapshot(payload["config"]["rows"], payload["policy"], payload["optimizer"], states,
                    actions, rng if isinstance(rng, torch.Tensor) and rng.dtype == torch.uint8
                    else None)
