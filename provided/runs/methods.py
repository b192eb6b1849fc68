"""The homework methods and the ablations as runnable experiments (provided/settings.py
names them and holds their defaults).

`run_method` is what main.py calls (and what the benchmarks call): it trains, evaluates
on held-out seeds and hands every evaluated row to a callback, so the caller can write the
results file after each DAgger round. With a checkpoint folder it also saves every trained
policy, and for DAgger the aggregated data that `--resume` continues from.
"""

from __future__ import annotations

import sys

import torch

from bc import BCPolicy, train_bc
from dagger import DeterministicExpert
from env.flappy import ACTION_MEANING
from expert import collect_expert_data
from flow import FlowMatchingPolicy, train_flow
from provided.evaluation import evaluate_policy, result_row
from provided.runs.checkpoints import (checkpoint_path, data_path, load_checkpoint, load_data,
                                       remove_rounds, save_checkpoint, save_data, saved_rounds)
from provided.runs.dagger_variants import run_dagger_variant
from provided.seeds import demo_seed, eval_seeds
from provided.settings import DAGGER_VARIANTS, METHODS, DaggerSettings, run_config


def run_method(method: str, difficulty: str, seed: int, settings: dict, device: torch.device,
               pipe_speed: float, on_row=None, progress: bool = False, checkpoint_dir=None,
               resume: bool = False) -> list[dict]:
    """Train and evaluate one method; returns the evaluated rows (see results.COLUMNS).

    Args:
        method: one of METHODS.
        difficulty: "easy", "hard" or "drift".
        seed: the run's seed (env seed ranges derive from it, see seeds.py).
        settings: as returned by `settings_for`.
        device: where to train and evaluate.
        pipe_speed: the env's pipe speed.
        on_row: called with every row as soon as it is evaluated (on a resumed run, first
            with the rows it had already finished).
        progress: show tqdm bars.
        checkpoint_dir: if given, save the trained policies there (checkpoints.py).
        resume: DAgger methods only: continue from the last round saved in checkpoint_dir.

    Raises:
        checkpoints.CheckpointError: a checkpoint to resume from is corrupt or was made
            with other settings.
    """
    on_row = on_row or (lambda row: None)
    config = run_config(method, difficulty, seed, settings, pipe_speed)
    if method in DAGGER_VARIANTS:
        return _run_dagger(method, difficulty, seed, settings, device, pipe_speed, on_row,
                           progress, checkpoint_dir, resume, config)
    expert = DeterministicExpert(command=ACTION_MEANING[difficulty]) if method == "bc_det" else None
    states, actions = collect_expert_data(difficulty, settings["demo_episodes"], demo_seed(seed),
                                          pipe_speed=pipe_speed, expert=expert)
    train_args = dict(steps=settings["steps"], batch_size=settings["batch_size"],
                      lr=settings["lr"], device=device, seed=seed, progress=progress)
    if method in ("bc_reg", "bc_det"):
        policy = BCPolicy().to(device)
        train_bc(policy, states, actions, **train_args)
    elif method == "bc_flow":
        policy = FlowMatchingPolicy().to(device)
        train_flow(policy, states, actions, **train_args)
    else:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    if checkpoint_dir is not None:
        save_checkpoint(checkpoint_path(checkpoint_dir, config["run"], difficulty, seed),
                        {**config, "policy_class": type(policy).__name__}, policy.state_dict())
    result = evaluate_policy(policy, difficulty, eval_seeds(seed, settings["eval_episodes"]),
                             pipe_speed, device, progress=progress)
    row = result_row(1, result, len(states))
    on_row(row)
    return [row]


def _run_dagger(method, difficulty, seed, settings, device, pipe_speed, on_row, progress,
                checkpoint_dir, resume, config) -> list[dict]:
    """run_dagger_variant with this method's variant, saving a checkpoint after every round."""
    name = config["run"]
    snapshot = None
    if resume:
        snapshot = _last_snapshot(checkpoint_dir, name, difficulty, seed, settings["rounds"], config)
        if snapshot is None:
            print(f"{name} {difficulty} seed {seed}: no saved round to resume from; starting at "
                  f"round 1", file=sys.stderr)
    for row in snapshot["rows"] if snapshot else []:
        on_row(row)

    def on_round(row: dict, state: dict) -> None:
        if checkpoint_dir is not None:
            if state["round"] == 1:
                # A fresh run replaces an earlier one once it has a round of its own: drop
                # the earlier rounds, so that none of them can be resumed into.
                remove_rounds(checkpoint_dir, name, difficulty, seed)
            # The data first: a round whose checkpoint exists always has its data too.
            save_data(data_path(checkpoint_dir, name, difficulty, seed), state["states"],
                      state["actions"], state["round"])
            save_checkpoint(checkpoint_path(checkpoint_dir, name, difficulty, seed, state["round"]),
                            {**config, "policy_class": "BCPolicy", "round": state["round"],
                             "rows": state["rows"]}, state["policy"], state["optimizer"])
        on_row(row)

    return run_dagger_variant(difficulty, DaggerSettings(**settings), seed, device, pipe_speed,
                              resume=snapshot, on_round=on_round, progress=progress,
                              **DAGGER_VARIANTS[method])


def _last_snapshot(checkpoint_dir, name, difficulty, seed, rounds, config) -> dict | None:
    """The run_dagger_variant `resume` dict of the last saved round, or None if nothing was saved."""
    if checkpoint_dir is None:
        raise ValueError("resume needs a checkpoint folder")
    paths = saved_rounds(checkpoint_dir, name, difficulty, seed)[:rounds]
    if not paths:
        return None
    dagger_round = len(paths)
    payload = load_checkpoint(paths[-1], {**config, "round": dagger_round})
    states, actions = load_data(data_path(checkpoint_dir, name, difficulty, seed), dagger_round)
    return {"round": dagger_round, "rows": payload["config"]["rows"], "policy": payload["policy"],
            "optimizer": payload["optimizer"], "states": states, "actions": actions}
