"""DAgger as main.py runs it: the loop of `dagger.run_dagger`, plus the ablations and --resume.

It composes the same pieces as `dagger.run_dagger` (expert demonstrations, `bc.train_bc`,
the evaluator, the student's `dagger.rollout_and_relabel`) and adds what the homework's
loop leaves out: a callback after every round (checkpoints), resuming after a saved round,
progress bars, and the variants. The rollout semantics stay in one place, the student's
functions: a variant reaches them only through the names their code looks up, exactly
as the study guide's code does. While `rollout_and_relabel` runs,
- the stochastic labeller (`dagger_stochastic`) stands in for `dagger.DeterministicExpert`,
  and on `--env drift`, whose action is a speed, `dagger.DeterministicExpert` makes
  experts that command speeds (`expert.GapTrackingExpert`'s `command`);
- with β > 0, `dagger.FlappyBirdEnv` makes envs in which the expert sometimes drives
  (`mixing.ExpertMixing`).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

import dagger
from bc import BCPolicy, make_optimizer, train_bc
from env.flappy import ACTION_MEANING, DEFAULT_PIPE_SPEED, FlappyBirdEnv
from expert import Expert, collect_expert_data
from provided.chunks import ACTION_CHUNK, stack_pairs
from provided.evaluation import evaluate_policy, result_row
from provided.patching import patched
from provided.runs.mixing import ExpertMixing, beta_for_round
from provided.seeds import demo_seed, eval_seeds, rollout_seed
from provided.settings import DaggerSettings

LABELLERS = ("deterministic", "stochastic")


class StochasticLabeller(Expert):
    """The multimodal `Expert` as a DAgger labeller, with a coin of its own per episode.

    Student code makes a labeller per episode, or one per call, as it likes. So that the
    labels do not depend on that, the coin is reseeded at the first observation of every
    episode, from `seed` and that observation (which the episode's env seed determines).
    """

    def __init__(self, seed: int = 0, **kwargs):
        self.base_seed = seed
        super().__init__(seed=seed, **kwargs)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._fresh = True

    def act(self, obs) -> float:
        if self._fresh:
            entropy = np.frombuffer(np.asarray(obs, np.float32).tobytes(), np.uint32)
            self.rng = np.random.default_rng([self.base_seed, *entropy.tolist()])
            self._fresh = False
        return super().act(obs)


def collect(policy, difficulty: str, num_episodes: int, pipe_speed: float, first_seed: int,
            device, labeller: str = "deterministic", beta: float = 0.0):
    """One round's DAgger data from the student's `rollout_and_relabel`, as float32 arrays.

    Args:
        labeller: one of LABELLERS: "deterministic" (the homework) or "stochastic"
            (relabel with the multimodal expert, the dagger_stochastic ablation).
        beta: probability that the expert's action is executed at a rollout step.

    Returns:
        (states, actions): float32 (N, 4) and (N, ACTION_CHUNK); N may be 0 (student code
        may return lists, or arrays of shape (0,) when no episode was long enough).
    """
    command = ACTION_MEANING[difficulty]  # what the env's action means: a height or a speed
    if labeller == "stochastic":
        labeller_class = functools.partial(StochasticLabeller, seed=first_seed, command=command)
    elif command != "height":
        labeller_class = functools.partial(dagger.DeterministicExpert, command=command)
    else:
        labeller_class = dagger.DeterministicExpert
    replacements = {"DeterministicExpert": labeller_class}
    if beta > 0:
        def mixing_env(difficulty=difficulty, pipe_speed=pipe_speed, **kwargs):
            # The driver is an expert of its own: experts keep per-episode state.
            return ExpertMixing(FlappyBirdEnv(difficulty, pipe_speed=pipe_speed, **kwargs),
                                labeller_class(), beta)

        replacements["FlappyBirdEnv"] = mixing_env
    with patched(dagger, **replacements):
        new_states, new_actions = dagger.rollout_and_relabel(
            policy, difficulty, num_episodes, pipe_speed, first_seed, ACTION_CHUNK, device)
    return stack_pairs(new_states, new_actions)


def run_dagger_variant(difficulty: str, settings: DaggerSettings, seed: int,
                       device: str | torch.device = "cpu",
                       pipe_speed: float = DEFAULT_PIPE_SPEED, *,
                       labeller: str = "deterministic", aggregate: bool = True,
                       resume: dict | None = None, on_round=None,
                       progress: bool = False) -> list[dict]:
    """`dagger.run_dagger` with its variants, a callback per round and resuming.

    With the defaults of the keywords and settings.beta = 0 it gives run_dagger's rows
    exactly (a test checks it).

    Args:
        settings: the run's settings (provided/settings.py); settings.beta and
            settings.beta_schedule let the expert drive the rollouts with probability
            beta per step (mixing.py); beta 0 is pure DAgger.
        labeller: see `collect`.
        aggregate: False replaces the data set with each round's rollouts instead of
            adding them (the dagger_noagg ablation).
        resume: continue after a finished round: {"round", "rows", "policy", "optimizer",
            "states", "actions"}, as handed to `on_round`.
        on_round: called as on_round(row, snapshot) after every evaluated round, where
            snapshot is the `resume` dict for continuing after this round.
        progress: show progress bars.

    Returns:
        One dict per round: {"round", "mean", "std", "n_episodes", "n_samples"}.
    """
    if labeller not in LABELLERS:
        raise ValueError(f"labeller must be one of {LABELLERS}, got {labeller!r}")
    policy = BCPolicy().to(device)
    optimizer = make_optimizer(policy, settings.lr)
    train = dict(batch_size=settings.batch_size, device=device, optimizer=optimizer,
                 progress=progress)
    if resume is None:
        states, actions = collect_expert_data(difficulty, settings.demo_episodes,
                                              demo_seed(seed), pipe_speed=pipe_speed)
        train_bc(policy, states, actions, steps=settings.steps, lr=settings.lr, seed=seed,
                 **train)
        rows = []
    else:
        policy.load_state_dict(resume["policy"])
        optimizer.load_state_dict(resume["optimizer"])
        states, actions, rows = resume["states"], resume["actions"], list(resume["rows"])
    for dagger_round in range(len(rows) + 1, settings.rounds + 1):
        if dagger_round > 1:
            round_beta = beta_for_round(settings.beta, settings.beta_schedule,
                                        dagger_round - 2, settings.rounds - 1)
            new_states, new_actions = collect(policy, difficulty, settings.episodes_per_round,
                                              pipe_speed, rollout_seed(seed, dagger_round),
                                              device, labeller, round_beta)
            if aggregate:  # keep everything
                states = np.concatenate([states, new_states])
                actions = np.concatenate([actions, new_actions])
            else:
                states, actions = new_states, new_actions
            train_bc(policy, states, actions, steps=settings.steps_per_round,
                     lr=settings.lr_per_round, seed=seed + dagger_round, **train)
        result = evaluate_policy(policy, difficulty, eval_seeds(seed, settings.eval_episodes),
                                 pipe_speed, device, progress=progress)
        rows.append(result_row(dagger_round, result, len(states)))
        if on_round is not None:
            on_round(rows[-1], {"round": dagger_round, "rows": list(rows),
                                "policy": policy.state_dict(), "optimizer": optimizer.state_dict(),
                                "states": states, "actions": actions})
    return rows
