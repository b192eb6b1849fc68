"""The methods, the ablations and their default settings, without importing torch.

`python main.py --help` lists every default, so this module must load in a blink: it reads
the defaults from the training functions' own signatures (`bc.train_bc`, `flow.train_flow`,
`dagger.run_dagger`) by parsing their source instead of importing them, so each default
keeps one home, the signature.
"""

from __future__ import annotations

import ast
import functools
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# What each DAgger-style method changes in provided.dagger_runs.run_dagger_variant.
DAGGER_VARIANTS = {
    "dagger": {},
    "dagger_stochastic": {"labeller": "stochastic"},  # relabel with the multimodal Expert
    "dagger_noagg": {"aggregate": False},             # replace the data each round
}
BASELINES = ("bc_reg", "bc_flow", "dagger")
METHODS = (*BASELINES, "bc_det", "dagger_stochastic", "dagger_noagg")
# `--ablations` runs these: every method, and DAgger with a linearly decaying beta.
ABLATIONS = [(method, {}) for method in METHODS] + [("dagger", {"beta": 0.5, "beta_schedule": "linear"})]


class SettingsError(Exception):
    """A file that holds defaults cannot be read; the message names it."""


def signature_defaults(file: str, function: str, *names: str) -> dict:
    """The literal defaults of `names` in the signature of top-level `function` of `file`.

    Args:
        file: path relative to the project root ("bc.py").

    Raises:
        SettingsError: the file does not parse, or lacks the function or a default.
    """
    path = ROOT / file
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), file)
    except (OSError, SyntaxError) as err:
        line = f" (line {err.lineno})" if isinstance(err, SyntaxError) else ""
        raise SettingsError(f"cannot read the defaults of {function} from {file}{line}: "
                            f"{getattr(err, 'msg', err)}; fix that file first")
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == function:
            args = node.args.args + node.args.kwonlyargs
            values = ([None] * (len(node.args.args) - len(node.args.defaults))
                      + node.args.defaults + node.args.kw_defaults)
            found = {a.arg: v for a, v in zip(args, values) if v is not None}
            try:
                return {name: ast.literal_eval(found[name]) for name in names}
            except (KeyError, ValueError) as err:
                raise SettingsError(f"{file}: {function} has no literal default for {err}")
    raise SettingsError(f"{file} has no function {function}; restore it from the handout")


@functools.cache
def defaults() -> dict:
    """Defaults per method, {method: {setting: value}}. Every one can be overridden from the
    command line.

    Raises:
        SettingsError: a student file does not parse (main.py reports it in one line).
    """
    training = ("steps", "batch_size", "lr")
    bc = {"demo_episodes": 50, **signature_defaults("bc.py", "train_bc", *training)}
    dagger = {**signature_defaults("dagger.py", "run_dagger", "demo_episodes", "steps",
                                   "steps_per_round", "batch_size", "lr", "lr_per_round",
                                   "rounds", "episodes_per_round"),
              **signature_defaults("provided/dagger_runs.py", "run_dagger_variant",
                                   "beta", "beta_schedule")}
    return {
        "bc_reg": bc,
        "bc_flow": {"demo_episodes": 100, **signature_defaults("flow.py", "train_flow", *training)},
        "bc_det": bc,
        **{method: dagger for method in DAGGER_VARIANTS},
    }


COMMON = {"eval_episodes": 100}
# Where an env needs other DAgger defaults than run_dagger's. In drift the learner's own
# errors grow (its action is a speed in unstable air), and DAgger needs more rollouts, more
# steps and the full learning rate per round to teach the pull back from every state it
# strays to: with hard's schedule it reached 525 at round 5 on seeds 0-4, with this one at
# half the rate per round 836 (benchmarks/bench_drift.py).
ENV_DAGGER_DEFAULTS = {
    "drift": {"demo_episodes": 50, "episodes_per_round": 40, "steps": 2000,
              "steps_per_round": 700, "lr_per_round": 3e-3},
}


def settings_for(method: str, overrides: dict, difficulty: str = "hard") -> dict:
    """The method's defaults on `difficulty`, updated with the overrides that are not None."""
    settings = {**COMMON, **defaults()[method]}
    if method in DAGGER_VARIANTS:
        settings.update(ENV_DAGGER_DEFAULTS.get(difficulty, {}))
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
