"""DAgger's ablations, reached through the names the student's code looks up.

main.py runs every DAgger-style method with `dagger.run_dagger`, the loop the student
reads. An ablation changes only what the study guide's code finds as module globals of
dagger.py (provided/patching.py). While its `rollout_and_relabel` runs,
- the stochastic labeller (`dagger_stochastic`) stands in for `dagger.DeterministicExpert`,
  and on `--env drift`, whose action is a speed, `dagger.DeterministicExpert` makes
  experts that command speeds (`expert.GapTrackingExpert`'s `command`);
- with β > 0, `dagger.FlappyBirdEnv` makes envs in which the expert sometimes drives
  (`mixing.ExpertMixing`), β following its schedule over the rounds.
dagger_noagg is `run_dagger`'s own `aggregate=False`; `ablation` puts the others in place.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

import dagger
from env.flappy import ACTION_MEANING, FlappyBirdEnv
from expert import Expert
from provided.patching import patched
from provided.runs.mixing import ExpertMixing, beta_for_round
from provided.settings import DAGGER_VARIANTS, DaggerSettings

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


def labeller_class(labeller: str, difficulty: str, first_seed: int):
    """What `dagger.DeterministicExpert` makes while one round's rollouts are relabelled.

    Args:
        labeller: one of LABELLERS: "deterministic" (the homework) or "stochastic"
            (relabel with the multimodal expert, the dagger_stochastic ablation).
        first_seed: the round's first env seed, the stochastic labeller's seed.
    """
    if labeller not in LABELLERS:
        raise ValueError(f"labeller must be one of {LABELLERS}, got {labeller!r}")
    command = ACTION_MEANING[difficulty]  # what the env's action means: a height or a speed
    if labeller == "stochastic":
        return functools.partial(StochasticLabeller, seed=first_seed, command=command)
    if command != "height":
        return functools.partial(dagger.DeterministicExpert, command=command)
    return dagger.DeterministicExpert


def stand_in_relabel(labeller: str, settings: DaggerSettings, first_round: int):
    """A stand-in for `dagger.rollout_and_relabel`: the student's, with the labeller and
    the round's β put where its code looks them up.

    Args:
        labeller: see `labeller_class`.
        settings: settings.beta and settings.beta_schedule give each round's β (mixing.py).
        first_round: the round of the first call (2, or the one after a resumed round);
            every call is the next round's.
    """
    student_relabel = dagger.rollout_and_relabel
    rounds = itertools.count(first_round)

    def rollout_and_relabel(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk,
                            device):
        beta = beta_for_round(settings.beta, settings.beta_schedule, next(rounds) - 2,
                              settings.rounds - 1)
        make_labeller = labeller_class(labeller, difficulty, seed)
        names = {"DeterministicExpert": make_labeller}
        if beta > 0:
            def mixing_env(difficulty=difficulty, pipe_speed=pipe_speed, **kwargs):
                # The driver is an expert of its own: experts keep per-episode state.
                return ExpertMixing(FlappyBirdEnv(difficulty, pipe_speed=pipe_speed, **kwargs),
                                    make_labeller(), beta)

            names["FlappyBirdEnv"] = mixing_env
        with patched(dagger, **names):
            return student_relabel(policy, difficulty, num_episodes, pipe_speed, seed,
                                   action_chunk, device)

    return rollout_and_relabel


def ablation(method: str, difficulty: str, settings: DaggerSettings, first_round: int = 2):
    """A block in which `dagger.run_dagger` runs `method`'s ablation (patching.patched).

    Nothing is replaced where nothing changes (the homework's DAgger on easy or hard, β 0):
    there the student's code runs as it stands.

    Args:
        method: a key of DAGGER_VARIANTS.
        first_round: the round of the first rollouts (2, or the one after a resumed round).
    """
    labeller = DAGGER_VARIANTS[method].get("labeller", "deterministic")
    if labeller == "deterministic" and ACTION_MEANING[difficulty] == "height" \
            and settings.beta == 0:
        return patched(dagger)
    return patched(dagger, rollout_and_relabel=stand_in_relabel(labeller, settings, first_round))
