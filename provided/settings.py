"""Every default setting of the methods and the ablations: their one home; and `Run`, what
one run is (a method with its settings, on one env, for one seed).

Torch-free, so that `python main.py --help`, which lists them, answers at once. A run's
settings are one frozen dataclass from main.py to the training loop. main.py makes an
option of every field declared with `option(...)`, its one-line help the field's, and the
student files' signatures take their defaults from here (`steps: int = BC.steps`). The
settings become JSON only in the files (results metadata, checkpoint config): `to_json`
writes them and `from_json` reads them back.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

from env.flappy import DEFAULT_PIPE_SPEED
from provided.chunks import EXECUTE_STEPS

EVAL_EPISODES = 100  # held-out evaluation episodes per evaluated policy, in every method
BETA_SCHEDULES = ("none", "linear", "exponential")  # how beta changes (experiments/mixing.py)


def option(default, help: str, *, low: float = 1, high: float = math.inf, choices=None):
    """A settings field that main.py offers as `--<name>`.

    Args:
        default: the field's default.
        help: its one-line --help text (main.py adds every method's default).
        low, high: the range a number must lie in (a count: 1 or more).
        choices: the values a string may take.
    """
    return field(default=default, metadata={"help": help, "low": low, "high": high,
                                            "choices": choices})


@dataclass(frozen=True)
class BCSettings:
    """BC regression (bc_reg) and BC on the deterministic expert (bc_det)."""

    demo_episodes: int = option(50, "expert demonstration episodes")
    # 1500 steps: about 8 passes over 50 episodes.
    steps: int = option(1500, "optimiser steps of training, for DAgger of round 1")
    batch_size: int = 256
    lr: float = 3e-3          # Adam's first learning rate, decayed to 0 along a cosine
    eval_episodes: int = option(EVAL_EPISODES, "held-out evaluation episodes per evaluated policy")


@dataclass(frozen=True)
class FlowSettings(BCSettings):
    """Flow matching (bc_flow): BC's settings, other values."""

    demo_episodes: int = 100  # the flow needs more data than the MLP to place both modes
    # 700 steps at BC's 3e-3 hold hard mode's band as 1100 at 2e-3 did, in 0.64x the
    # training time (issue #23, the staff notes).
    steps: int = 700          # about 2 passes over 100 episodes


@dataclass(frozen=True)
class DaggerSettings(BCSettings):
    """DAgger and its ablations (dagger, dagger_stochastic, dagger_noagg, beta mixtures):
    round 1's BC, then the rounds.

    Retraining warm-starts: it continues from the last round's weights and Adam state for
    `steps_per_round` minibatch steps over the whole aggregate, instead of training from
    scratch, which is several times cheaper (the `imitation` library's DAgger trainer also
    continues from the current weights). A fixed number of steps, not of epochs, keeps
    every round equally cheap as the aggregate grows, and each round's learning rate decays
    from `lr_per_round` to 0 again, so every evaluated policy is a settled one. Few
    demonstrations and as many rollouts per round let the relabelled, unimodal data
    outweigh the multimodal demonstrations quickly.
    """

    demo_episodes: int = 20       # few, so that the relabelled data outweighs them quickly
    steps: int = 1000             # round 1's
    lr: float = 3e-3              # round 1's
    rounds: int = option(5, "DAgger rounds; round 1 is BC on demonstrations")
    episodes_per_round: int = option(20, "DAgger policy rollouts relabelled per round")
    steps_per_round: int = option(300, "DAgger optimiser steps after each aggregation")
    # Each retraining restarts its cosine at half round 1's rate: the aggregate changes
    # little from round to round, and the full rate sometimes undid a round's gain (one
    # seed fell from 1000 to 918 on SSE4_2; the staff notes).
    lr_per_round: float = 1.5e-3
    beta: float = option(0.0, "DAgger methods: the expert's action is executed instead of the "
                              "policy's with probability beta at each rollout step", low=0, high=1)
    beta_schedule: str = option("none", "none: beta every round; linear: down towards 0 over "
                                        "the rounds; exponential: beta, beta^2, ...",
                                choices=BETA_SCHEDULES)


@dataclass(frozen=True)
class FlowDaggerSettings(DaggerSettings):
    """DAgger whose learner is the flow policy (dagger_flow, dagger_flow_det,
    dagger_flow_near): DAgger's settings, and how the flow samples."""

    temperature: float = option(1.0, "flow DAggers: the scale of the noise the flow's samples "
                                     "start from (1: plain sampling; 0: every sample starts at "
                                     "x0 = 0, the same chunk every time)", low=0, high=1)


BC = BCSettings()
FLOW = FlowSettings()
DAGGER = DaggerSettings()
# Drift mode's learner errors grow (its action is a speed in unstable air), and DAgger needs
# more rollouts, more steps and the full rate per round to teach the pull back from every
# state it strays to: with hard's settings it reached 525 at round 5 on seeds 0-4, with
# these at half the rate per round 836 (the staff's bench_drift).
DAGGER_DRIFT = dataclasses.replace(DAGGER, demo_episodes=50, episodes_per_round=40,
                                   steps=2000, steps_per_round=700, lr_per_round=3e-3)
# DAgger whose learner is the flow policy (dagger_flow, dagger_flow_det, dagger_flow_near;
# issue #25, the staff notes). Round 1 is bc_flow's training (its demonstrations,
# steps and rate), so round 1 is the bc_flow run of the same seed; each later round is a
# warm-started retraining, as the MLP's.
# A flow query is 20 U-Net passes, and the student's rollouts query one state at a time:
# rollouts are most of a round's cost, hence 10 per round on hard, where episodes last.
DAGGER_FLOW = FlowDaggerSettings(**{**dataclasses.asdict(DAGGER), "demo_episodes": FLOW.demo_episodes,
                                     "steps": FLOW.steps, "lr": FLOW.lr, "episodes_per_round": 10})
# Drift: MSE-DAgger's retraining (700 steps at the full rate per round), 20 rollouts.
DAGGER_FLOW_DRIFT = dataclasses.replace(DAGGER_FLOW, episodes_per_round=20, steps_per_round=700,
                                        lr_per_round=3e-3)
# The nearer-gap labels on drift, sampled from x0 = 0 (temperature 0), for 10 rounds: the
# same chunk for a state every time, so a rollout does not wander off the tube by a sample's
# spread, and the rounds it takes to climb there. Seeds 0-2, last round: 1000 / 987 / 998,
# against 337 / 342 / 420 at temperature 1 and 5 rounds (10 rounds alone: 360 / 380 / 292;
# temperature 0 alone: 988 / 892 / 460); seeds 3-4, run after the choice: 993 / 981
# (issue #34, the staff's bench_flow_drift, the answer key's Q11).
DAGGER_FLOW_NEAR_DRIFT = dataclasses.replace(DAGGER_FLOW_DRIFT, temperature=0.0, rounds=10)
SETTINGS_CLASSES = (BCSettings, FlowSettings, DaggerSettings, FlowDaggerSettings)
# Fields added after results files and checkpoints were written with them: a file without
# one was made with its class default (from_json).
ADDED_LATER = ("temperature",)

# What each DAgger method changes in `dagger.run_dagger` (experiments/ablations.py).
DAGGER_METHODS = {
    "dagger": {},
    "dagger_stochastic": {"labeller": "stochastic"},  # relabel with the multimodal Expert
    "dagger_noagg": {"aggregate": False},             # replace the data each round
    # The learner is the flow policy (guide Q11: "you'd need a generative model").
    "dagger_flow": {"learner": "flow", "labeller": "stochastic"},
    "dagger_flow_det": {"learner": "flow"},           # the DeterministicExpert's labels
    "dagger_flow_near": {"learner": "flow", "labeller": "nearer"},  # the gap nearer the bird
}
BASELINES = ("bc_reg", "bc_flow", "dagger")
FLOW_DAGGERS = ("dagger_flow", "dagger_flow_det", "dagger_flow_near")
METHODS = (*BASELINES, "bc_det", "dagger_stochastic", "dagger_noagg", *FLOW_DAGGERS)
# `--ablations` runs these: every method but the flow DAggers, and DAgger with a linearly
# decaying beta; `--ablations --with-flow` adds the flow DAggers (FLOW_ABLATIONS), which
# cost many times more (the staff notes).
ABLATIONS = [(method, {}) for method in METHODS if method not in FLOW_DAGGERS] \
    + [("dagger", {"beta": 0.5, "beta_schedule": "linear"})]
FLOW_ABLATIONS = [(method, {}) for method in FLOW_DAGGERS]


def defaults(method: str, difficulty: str = "hard"):
    """The default settings of `method` on `difficulty`."""
    if method == "dagger_flow_near" and difficulty == "drift":
        return DAGGER_FLOW_NEAR_DRIFT
    if method in FLOW_DAGGERS:
        return DAGGER_FLOW_DRIFT if difficulty == "drift" else DAGGER_FLOW
    if method in DAGGER_METHODS:
        return DAGGER_DRIFT if difficulty == "drift" else DAGGER
    if method == "bc_flow":
        return FLOW
    if method in ("bc_reg", "bc_det"):
        return BC
    raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def settings_for(method: str, overrides: dict, difficulty: str = "hard"):
    """The method's settings on `difficulty`, with the overrides that are not None and
    that the method has."""
    settings = defaults(method, difficulty)
    names = {f.name for f in dataclasses.fields(settings)}
    return dataclasses.replace(settings, **{k: v for k, v in overrides.items()
                                            if v is not None and k in names})


@dataclass(frozen=True)
class Run:
    """One training and evaluation of a method: what `experiments.methods.train_and_evaluate`
    (and, for DAgger, `dagger.run_dagger`) does.

    Attributes:
        method: one of METHODS.
        settings: the method's settings (`settings_for`).
        difficulty: the env: "easy", "hard" or "drift".
        pipe_speed: the env's pipe speed, in screen units per step.
        seed: the training seed; every env seed derives from it (provided/seeds.py).
        execute_steps: the re-plan interval of rollouts and evaluation (`--execute-steps`).
        device: where to train and evaluate, "cpu" or "cuda" (a torch.device where torch
            is used).
    """

    method: str
    settings: object
    difficulty: str = "hard"
    pipe_speed: float = DEFAULT_PIPE_SPEED
    seed: int = 0
    execute_steps: int = EXECUTE_STEPS
    device: str = "cpu"

    @property
    def name(self) -> str:
        """The run's name without its seed, which its results file and checkpoints are filed
        under: the method, plus beta if used, plus the re-plan interval if it is not
        EXECUTE_STEPS. Runs that differ only in their seed share it."""
        name = self.method
        if getattr(self.settings, "beta", 0) > 0:
            name += f"_beta{self.settings.beta:g}_{self.settings.beta_schedule}"
        if self.execute_steps != EXECUTE_STEPS:
            name += f"_replan{self.execute_steps}"
        return name


def method_of(run_name: str) -> str:
    """The method of a run name (`Run.name`): "dagger_beta0.5_linear" -> "dagger".

    Raises:
        ValueError: the name starts with no method's.
    """
    found = [m for m in METHODS if run_name == m or run_name.startswith(m + "_")]
    if not found:
        raise ValueError(f"{run_name!r} is no method's run name; the methods are "
                         f"{', '.join(METHODS)}")
    return max(found, key=len)  # "dagger_flow_det_replan5" is dagger_flow_det's, not dagger's


def to_json(settings) -> str:
    """The settings as the files record them: a JSON object, keys sorted."""
    return json.dumps(dataclasses.asdict(settings), sort_keys=True)


def from_json(method: str, text: str):
    """Settings of `method` that `to_json` wrote; a field of ADDED_LATER that the file does
    not have takes its class default.

    Raises:
        ValueError: not JSON, or not the fields of this version's settings of `method`.
    """
    cls = type(defaults(method))
    try:
        recorded = json.loads(text)
    except ValueError as err:
        raise ValueError(f"recorded settings that are not JSON ({err})") from None
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(recorded, dict) or set(recorded) - names \
            or names - set(recorded) - set(ADDED_LATER):
        raise ValueError(f"recorded settings that are not {cls.__name__}'s fields "
                         f"({', '.join(sorted(names))})")
    return cls(**recorded)
