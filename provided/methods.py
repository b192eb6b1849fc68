"""The homework methods and the ablations as runnable experiments, with their defaults.

`run_method` is what `main.py` calls (and what the benchmarks call): it trains, evaluates
on held-out seeds and hands every evaluated row to a callback, so the caller can write the
results file after each DAgger round. With a checkpoint folder it also saves every trained
policy, and for DAgger the aggregated data that `--resume` continues from.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import sys
from unittest import mock

import torch

import dagger

from bc import BCPolicy, train_bc
from provided.checkpoints import (checkpoint_path, data_path, load_checkpoint, load_data, save_checkpoint,
                         save_data)
from dagger import DeterministicExpert, run_dagger
from env.flappy import ACTION_MEANING
from provided.evaluation import evaluate_policy
from expert import collect_expert_data
from flow import FlowMatchingPolicy, train_flow
from provided.seeds import demo_seed, eval_seeds

# What each DAgger-style method changes in run_dagger.
DAGGER_VARIANTS = {
    "dagger": {},
    "dagger_stochastic": {"labeller": "stochastic"},  # relabel with the multimodal Expert
    "dagger_noagg": {"aggregate": False},             # replace the data each round
}
BASELINES = ("bc_reg", "bc_flow", "dagger")
METHODS = (*BASELINES, "bc_det", "dagger_stochastic", "dagger_noagg")
# `--ablations` runs these: every method, and DAgger with a linearly decaying beta.
ABLATIONS = [(method, {}) for method in METHODS] + [("dagger", {"beta": 0.5, "beta_schedule": "linear"})]


def _defaults(fn, **names) -> dict:
    """Read defaults from a function's signature, so each default has one home.

    Args:
        names: setting name -> parameter name of `fn`.
    """
    params = inspect.signature(fn).parameters
    return {setting: params[param].default for setting, param in names.items()}


_TRAINING = dict(steps="steps", batch_size="batch_size", lr="lr")
_BC = {"demo_episodes": 50, **_defaults(train_bc, **_TRAINING)}
_DAGGER = _defaults(run_dagger, demo_episodes="demo_episodes", steps="steps",
                    steps_per_round="steps_per_round", batch_size="batch_size", lr="lr",
                    rounds="rounds", episodes_per_round="episodes_per_round", beta="beta",
                    beta_schedule="beta_schedule")
# Defaults per method. Every one can be overridden from the command line.
DEFAULTS = {
    "bc_reg": _BC,
    "bc_flow": {"demo_episodes": 100, **_defaults(train_flow, **_TRAINING)},
    "bc_det": _BC,
    **{method: _DAGGER for method in DAGGER_VARIANTS},
}
COMMON = {"eval_episodes": 100}


def settings_for(method: str, overrides: dict) -> dict:
    """The method's defaults, updated with the overrides that are not None."""
    settings = {**COMMON, **DEFAULTS[method]}
    settings.update({k: v for k, v in overrides.items() if v is not None and k in settings})
    return settings


def run_name(method: str, settings: dict) -> str:
    """The name results and checkpoints are filed under: the method, plus beta if used."""
    if settings.get("beta", 0) > 0:
        return f"{method}_beta{settings['beta']:g}_{settings['beta_schedule']}"
    return method


def run_config(method: str, difficulty: str, seed: int, settings: dict, pipe_speed: float) -> dict:
    """What a checkpoint records about its run, and what loading it checks."""
    return {"run": run_name(method, settings), "env": difficulty, "seed": seed,
            "pipe_speed": pipe_speed, "settings": json.dumps(settings, sort_keys=True)}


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
    name = config["run"]
    if method in DAGGER_VARIANTS:
        return _run_dagger(method, difficulty, seed, settings, device, pipe_speed, on_row,
                           progress, checkpoint_dir, resume, config)
    command = ACTION_MEANING[difficulty]
    expert = DeterministicExpert(command=command) if method == "bc_det" else None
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
        save_checkpoint(checkpoint_path(checkpoint_dir, name, difficulty, seed),
                        {**config, "policy_class": type(policy).__name__}, policy.state_dict())
    result = evaluate_policy(policy, difficulty, eval_seeds(seed, settings["eval_episodes"]),
                             pipe_speed, device, progress=progress)
    row = {"round": 1, "mean": result["mean"], "std": result["std"],
           "n_episodes": result["n_episodes"], "n_samples": len(states)}
    on_row(row)
    return [row]


@contextlib.contextmanager
def experts_for(difficulty: str):
    """Make `dagger`'s experts output the action `difficulty` needs while the block runs.

    The study guide's `rollout_episode` builds its own `DeterministicExpert()` with no
    arguments, so the drift command cannot be passed in: instead the module globals
    `dagger.DeterministicExpert` and `dagger.Expert` (which `run_dagger` also looks up) are
    replaced by factories with `command` set. Easy and hard change nothing.
    """
    command = ACTION_MEANING[difficulty]
    if command == "height":
        yield
        return
    with mock.patch.object(dagger, "DeterministicExpert",
                           functools.partial(dagger.DeterministicExpert, command=command)), \
            mock.patch.object(dagger, "Expert", functools.partial(dagger.Expert, command=command)):
        yield


def _run_dagger(method, difficulty, seed, settings, device, pipe_speed, on_row, progress,
                checkpoint_dir, resume, config) -> list[dict]:
    """run_dagger with this method's variant, saving a checkpoint after every round."""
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
                first = checkpoint_path(checkpoint_dir, name, difficulty, seed, 1)
                for stale in first.parent.glob(first.name.replace("_round1.pt", "_round*.pt")):
                    stale.unlink()
            # The data first: a round whose checkpoint exists always has its data too.
            save_data(data_path(checkpoint_dir, name, difficulty, seed), state["states"],
                      state["actions"], state["round"])
            save_checkpoint(checkpoint_path(checkpoint_dir, name, difficulty, seed, state["round"]),
                            {**config, "policy_class": "BCPolicy", "round": state["round"],
                             "rows": state["rows"]}, state["policy"], state["optimizer"])
        on_row(row)

    with experts_for(difficulty):
        return run_dagger(difficulty, rounds=settings["rounds"],
                          demo_episodes=settings["demo_episodes"],
                          episodes_per_round=settings["episodes_per_round"],
                          eval_episodes=settings["eval_episodes"], pipe_speed=pipe_speed, seed=seed,
                          device=device, steps=settings["steps"],
                          steps_per_round=settings["steps_per_round"],
                          batch_size=settings["batch_size"], lr=settings["lr"],
                          beta=settings["beta"], beta_schedule=settings["beta_schedule"],
                          resume=snapshot, on_round=on_round, progress=progress,
                          **DAGGER_VARIANTS[method])


def _last_snapshot(checkpoint_dir, name, difficulty, seed, rounds, config) -> dict | None:
    """The run_dagger `resume` dict of the last saved round, or None if nothing was saved."""
    if checkpoint_dir is None:
        raise ValueError("resume needs a checkpoint folder")
    for dagger_round in range(rounds, 0, -1):
        path = checkpoint_path(checkpoint_dir, name, difficulty, seed, dagger_round)
        if path.exists():
            break
    else:
        return None
    payload = load_checkpoint(path, {**config, "round": dagger_round})
    states, actions = load_data(data_path(checkpoint_dir, name, difficulty, seed), dagger_round)
    return {"round": dagger_round, "rows": payload["config"]["rows"], "policy": payload["policy"],
            "optimizer": payload["optimizer"], "states": states, "actions": actions}
