"""The homework methods and the ablations as runnable experiments (provided/settings.py
names them and holds their defaults).

`train_and_evaluate` is what main.py calls (and what the staff's benchmarks call): it trains,
evaluates on held-out seeds and hands every evaluated row to a callback, so the caller can
write the results file after each DAgger round. The DAgger methods run `dagger.run_dagger`,
the loop the student reads, with their ablation in place (ablations.py). With a checkpoint
folder it also saves every trained policy, and for DAgger the aggregated data that
`--resume` continues from.
"""

from __future__ import annotations

import sys

import torch

import dagger
from bc import BCPolicy, train_bc
from env.flappy import ACTION_MEANING
from expert import collect_expert_data
from flow import FlowMatchingPolicy, train_flow
from provided.evaluation import evaluate_policy, result_row
from experiments.ablations import ablation, learner_class, replanning
from experiments.health import sample_reading
from experiments.checkpoints import (checkpoint_config, checkpoint_path, last_snapshot,
                                       save_checkpoint, save_snapshot)
from provided.seeds import demo_seed, eval_seeds
from provided.settings import DAGGER_METHODS, METHODS, Run


def train_and_evaluate(run: Run, on_row=None, progress: bool = False, checkpoint_dir=None,
                       resume: bool = False) -> list[dict]:
    """Train and evaluate one run; returns the evaluated rows (evaluation.result_row: the
    results.COLUMNS, the episodes and the training loss).

    Args:
        run: the method, its settings, the env, the seed, the re-plan interval (set in
            DAgger's rollouts and in evaluation: `ablations.replanning`) and the device.
        on_row: called with every row as soon as it is evaluated (on a resumed run, first
            with the rows it had already finished).
        progress: show tqdm bars.
        checkpoint_dir: if given, save the trained policies there (checkpoints.py), under
            the run's name (`Run.name`).
        resume: DAgger methods only: continue from the last round saved in checkpoint_dir.

    Raises:
        checkpoints.CheckpointError: a checkpoint to resume from is corrupt or was made
            with other settings.
    """
    on_row = on_row or (lambda row: None)
    with replanning(run.execute_steps):
        if run.method in DAGGER_METHODS:
            return _train_dagger(run, on_row, progress, checkpoint_dir, resume)
        return _train(run, on_row, progress, checkpoint_dir)


def _train(run: Run, on_row, progress: bool, checkpoint_dir) -> list[dict]:
    """BC or flow matching: `train_and_evaluate` inside its re-plan interval."""
    method, difficulty, seed, settings = run.method, run.difficulty, run.seed, run.settings
    device = torch.device(run.device)
    expert = dagger.DeterministicExpert(command=ACTION_MEANING[difficulty]) if method == "bc_det" else None
    states, actions = collect_expert_data(difficulty, settings.demo_episodes, demo_seed(seed),
                                          pipe_speed=run.pipe_speed, expert=expert)
    train_args = dict(steps=settings.steps, batch_size=settings.batch_size, lr=settings.lr,
                      device=device, seed=seed, progress=progress)
    if method in ("bc_reg", "bc_det"):
        policy = BCPolicy().to(device)
        losses = train_bc(policy, states, actions, **train_args)
    elif method == "bc_flow":
        policy = FlowMatchingPolicy().to(device)
        losses = train_flow(policy, states, actions, **train_args)
    else:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    if checkpoint_dir is not None:
        save_checkpoint(checkpoint_path(checkpoint_dir, run.name, difficulty, seed),
                        {**checkpoint_config(run), "policy_class": type(policy).__name__},
                        policy.state_dict())
    result = evaluate_policy(policy, difficulty, eval_seeds(seed, settings.eval_episodes),
                             run.pipe_speed, device, progress=progress)
    row = result_row(1, result, len(states), losses)
    if method == "bc_flow":  # what the loss cannot show: where its samples land
        row["samples"] = sample_reading(policy, states, actions, device)
    on_row(row)
    return [row]


def _train_dagger(run: Run, on_row, progress: bool, checkpoint_dir, resume: bool) -> list[dict]:
    """`dagger.run_dagger` with this method's ablation, saving a checkpoint after every
    round: `train_and_evaluate` inside its re-plan interval."""
    config = checkpoint_config(run)
    resume_from = None
    if resume:
        if checkpoint_dir is None:
            raise ValueError("resume needs a checkpoint folder")
        resume_from = last_snapshot(checkpoint_dir, config, run.settings.rounds)
        if resume_from is None:
            print(f"{run.name} {run.difficulty} seed {run.seed}: no saved round to resume "
                  f"from; starting at round 1", file=sys.stderr)
    for row in resume_from.rows if resume_from else []:
        on_row(row)

    def on_round(snapshot) -> None:
        if checkpoint_dir is not None:
            save_snapshot(checkpoint_dir, config, snapshot, learner_class(run.method).__name__)
        on_row(snapshot.rows[-1])

    first_rollouts = resume_from.round + 1 if resume_from else 2
    with ablation(run.method, run.difficulty, run.settings, first_rollouts):
        return dagger.run_dagger(run.difficulty, run.settings, run.seed,
                                 torch.device(run.device), run.pipe_speed,
                                 aggregate=DAGGER_METHODS[run.method].get("aggregate", True),
                                 resume_from=resume_from, on_round=on_round, progress=progress)
