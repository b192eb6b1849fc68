"""Every default setting of the methods, the ablations and their evaluation: their one home.

Torch-free, so that `python main.py --help`, which lists them, answers at once. The student
files' signatures take their defaults from here (`steps: int = BC.steps`), and main.py's
options override them per run. Each method's settings are a frozen dataclass; a run's
settings are `settings_for(method, overrides, difficulty)` as a plain dict, the form the
results files and checkpoints record.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

EVAL_EPISODES = 100  # held-out evaluation episodes per evaluated policy, in every method
BETA_SCHEDULES = ("none", "linear", "exponential")  # how beta changes (provided/runs/mixing.py)


@dataclass(frozen=True)
class BCSettings:
    """BC regression (bc_reg) and BC on the deterministic expert (bc_det)."""

    demo_episodes: int = 50   # expert demonstrations
    steps: int = 1500         # optimiser steps: about 8 passes over 50 episodes
    batch_size: int = 256
    lr: float = 3e-3          # Adam's first learning rate, decayed to 0 along a cosine
    eval_episodes: int = EVAL_EPISODES


@dataclass(frozen=True)
class FlowSettings:
    """Flow matching (bc_flow)."""

    demo_episodes: int = 100  # the flow needs more data than the MLP to place both modes
    # 700 steps at 3e-3 hold hard mode's band as 1100 at 2e-3 do, in 0.64x the training
    # time (issue #23, benchmarks/README.md).
    steps: int = 700          # about 2 passes over 100 episodes
    batch_size: int = 256
    lr: float = 3e-3
    eval_episodes: int = EVAL_EPISODES


@dataclass(frozen=True)
class DaggerSettings:
    """DAgger and its ablations (dagger, dagger_stochastic, dagger_noagg, beta mixtures)."""

    rounds: int = 5               # evaluated policies; round 1 is BC on the demonstrations
    demo_episodes: int = 20       # few, so that the relabelled data outweighs them quickly
    episodes_per_round: int = 20  # policy rollouts relabelled per round
    steps: int = 1000             # optimiser steps of round 1
    steps_per_round: int = 300    # optimiser steps after each aggregation (a warm start)
    batch_size: int = 256
    lr: float = 3e-3              # round 1's learning rate
    # Each retraining restarts its cosine at half round 1's rate: the aggregate changes
    # little from round to round, and the full rate sometimes undid a round's gain (one
    # seed fell from 1000 to 918 on SSE4_2; benchmarks/README.md).
    lr_per_round: float = 1.5e-3
    beta: float = 0.0             # probability that the expert drives a rollout step
    beta_schedule: str = "none"   # how beta changes over the rounds (provided/runs/mixing.py)
    eval_episodes: int = EVAL_EPISODES


BC = BCSettings()
FLOW = FlowSettings()
DAGGER = DaggerSettings()
# Drift mode's learner errors grow (its action is a speed in unstable air), and DAgger needs
# more rollouts, more steps and the full rate per round to teach the pull back from every
# state it strays to: with hard's settings it reached 525 at round 5 on seeds 0-4, with
# these at half the rate per round 836 (benchmarks/bench_drift.py).
DAGGER_DRIFT = dataclasses.replace(DAGGER, demo_episodes=50, episodes_per_round=40,
                                   steps=2000, steps_per_round=700, lr_per_round=3e-3)

# What each DAgger-style method changes in provided.runs.dagger_variants.run_dagger_variant.
DAGGER_VARIANTS = {
    "dagger": {},
    "dagger_stochastic": {"labeller": "stochastic"},  # relabel with the multimodal Expert
    "dagger_noagg": {"aggregate": False},             # replace the data each round
}
BASELINES = ("bc_reg", "bc_flow", "dagger")
METHODS = (*BASELINES, "bc_det", "dagger_stochastic", "dagger_noagg")
# `--ablations` runs these: every method, and DAgger with a linearly decaying beta.
ABLATIONS = [(method, {}) for method in METHODS] + [("dagger", {"beta": 0.5, "beta_schedule": "linear"})]


def defaults(method: str, difficulty: str = "hard"):
    """The settings dataclass of `method` on `difficulty`."""
    if method in DAGGER_VARIANTS:
        return DAGGER_DRIFT if difficulty == "drift" else DAGGER
    if method == "bc_flow":
        return FLOW
    if method in ("bc_reg", "bc_det"):
        return BC
    raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def settings_for(method: str, overrides: dict, difficulty: str = "hard") -> dict:
    """The method's settings on `difficulty`, updated with the overrides that are not None
    and that the method has."""
    settings = dataclasses.asdict(defaults(method, difficulty))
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
