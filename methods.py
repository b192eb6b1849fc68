"""The three homework methods as runnable experiments, with their default settings.

`run_method` is what `main.py` calls (and what the benchmarks call): it trains, evaluates
on held-out seeds and hands every evaluated row to a callback, so the caller can write the
results file after each DAgger round.
"""

from __future__ import annotations

import inspect

import torch

from bc import BCPolicy, train_bc
from dagger import run_dagger
from evaluation import evaluate_policy
from expert import collect_expert_data
from flow import FlowMatchingPolicy, train_flow
from seeds import demo_seed, eval_seeds

METHODS = ("bc_reg", "bc_flow", "dagger")



def _defaults(fn, **names) -> dict:
    """Read defaults from a function's signature, so each default has one home.

    Args:
        names: setting name -> parameter name of `fn`.
    """
    params = inspect.signature(fn).parameters
    return {setting: params[param].default for setting, param in names.items()}


_TRAINING = dict(steps="steps", batch_size="batch_size", lr="lr")
# Defaults per method. Every one can be overridden from the command line.
DEFAULTS = {
    "bc_reg": {"demo_episodes": 50, **_defaults(train_bc, **_TRAINING)},
    "bc_flow": {"demo_episodes": 100, **_defaults(train_flow, **_TRAINING)},
    "dagger": _defaults(run_dagger, demo_episodes="demo_episodes", steps="steps",
                        steps_per_round="steps_per_round", batch_size="batch_size", lr="lr",
                        rounds="rounds", episodes_per_round="episodes_per_round"),
}
COMMON = {"eval_episodes": 100}


def settings_for(method: str, overrides: dict) -> dict:
    """The method's defaults, updated with the overrides that are not None."""
    settings = {**COMMON, **DEFAULTS[method]}
    settings.update({k: v for k, v in overrides.items() if v is not None and k in settings})
    return settings


def run_method(method: str, difficulty: str, seed: int, settings: dict, device: torch.device,
               pipe_speed: float, on_row=None, progress: bool = False) -> list[dict]:
    """Train and evaluate one method; returns the evaluated rows (see results.COLUMNS).

    Args:
        method: one of METHODS.
        difficulty: "easy" or "hard".
        seed: the run's seed (env seed ranges derive from it, see seeds.py).
        settings: as returned by `settings_for`.
        device: where to train and evaluate.
        pipe_speed: the env's pipe speed.
        on_row: called with every row as soon as it is evaluated.
        progress: show tqdm bars.
    """
    if method == "dagger":
        return run_dagger(difficulty, rounds=settings["rounds"],
                          demo_episodes=settings["demo_episodes"],
                          episodes_per_round=settings["episodes_per_round"],
                          eval_episodes=settings["eval_episodes"], pipe_speed=pipe_speed,
                          seed=seed, device=device, steps=settings["steps"],
                          steps_per_round=settings["steps_per_round"],
                          batch_size=settings["batch_size"], lr=settings["lr"],
                          on_round=on_row, progress=progress)
    states, actions = collect_expert_data(difficulty, settings["demo_episodes"], demo_seed(seed),
                                          pipe_speed=pipe_speed)
    train_args = dict(steps=settings["steps"], batch_size=settings["batch_size"],
                      lr=settings["lr"], device=device, seed=seed, progress=progress)
    if method == "bc_reg":
        policy = BCPolicy().to(device)
        train_bc(policy, states, actions, **train_args)
    elif method == "bc_flow":
        policy = FlowMatchingPolicy().to(device)
        train_flow(policy, states, actions, **train_args)
    else:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    result = evaluate_policy(policy, difficulty, eval_seeds(seed, settings["eval_episodes"]),
                             pipe_speed, device, progress=progress)
    row = {"round": 1, "mean": result["mean"], "std": result["std"],
           "n_episodes": result["n_episodes"], "n_samples": len(states)}
    if on_row is not None:
        on_row(row)
    return [row]
