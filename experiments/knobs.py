"""Where each knob of the homework is set: its one home, by file and line.

A knob is a number a TA may turn: a constant of the env, the chunks or the experts, or a
default of a method's settings. A test that fails after one is changed says, by this table,
which line to change back or which figure to measure again; so do the staff's lesson
checks, which also name the knobs that differ from those the bands were measured under
(`changed_knobs`, `changed_since_recorded`). Everything the bands' record rests on has a
row here, and the staff's cookbook names every knob here in its table (staff tests check
both). Torch-free.
"""

from __future__ import annotations

import json
from typing import NamedTuple

from provided import ROOT


class Knob(NamedTuple):
    """One knob's home: the first line of `path` that starts with `start`, after the first
    line that starts with `after` (a class, where several classes set a field of one name)."""

    path: str
    start: str
    what: str
    after: str = ""


def _env(name: str, what: str) -> Knob:
    return Knob("env/flappy.py", f"{name} =", what)


def _field(cls: str, name: str, what: str) -> Knob:
    return Knob("provided/settings.py", f"    {name}: ", what, after=f"class {cls}")


KNOBS = {
    "ACTION_CHUNK": Knob("provided/chunks.py", "ACTION_CHUNK =", "actions per predicted chunk"),
    "EXECUTE_STEPS": Knob("provided/chunks.py", "EXECUTE_STEPS =",
                          "actions of each chunk executed before re-planning"),
    # The env's constants (hard and easy; drift's own have no band and no lesson leg).
    "BIRD_X": _env("BIRD_X", "the bird's horizontal position"),
    "BIRD_RADIUS": _env("BIRD_RADIUS", "half the bird's size"),
    "BIRD_START_Y": _env("BIRD_START_Y", "the range of the starting height"),
    "SPEED_GAIN": _env("SPEED_GAIN", "the physics: desired speed per unit of height error"),
    "MAX_SPEED": _env("MAX_SPEED", "the physics: the soft limit on the desired speed"),
    "INERTIA": _env("INERTIA", "the physics: the share of the speed error corrected per step"),
    "GUST_STD": _env("GUST_STD", "the gusts: one step's random kick to the speed"),
    "DEFAULT_PIPE_SPEED": _env("DEFAULT_PIPE_SPEED", "the pipes' speed"),
    "PIPE_WIDTH": _env("PIPE_WIDTH", "a pipe's thickness"),
    "PIPE_SPACING": _env("PIPE_SPACING", "the distance between pipes"),
    "FIRST_PIPE_X": _env("FIRST_PIPE_X", "where the first pipe starts"),
    "GAP_HALF_HEIGHT": _env("GAP_HALF_HEIGHT", "the gaps: half a gap's height"),
    "EASY_GAP_RANGE": _env("EASY_GAP_RANGE", "the gaps: easy mode's gap centres"),
    "HARD_SINGLE_GAP_RANGE": _env("HARD_SINGLE_GAP_RANGE", "the gaps: hard mode's single gaps"),
    "DOUBLE_GAP_CENTRES": _env("DOUBLE_GAP_CENTRES", "the gaps: a double-gap pipe's two gaps"),
    "MAX_EPISODE_STEPS": _env("MAX_EPISODE_STEPS", "the steps of a surviving episode"),
    "commit_dist": Knob("expert.py", "    def __init__(self, commit_dist",
                        "the distance at which the experts pick a gap"),
    "smoothing": Knob("expert.py", "    def __init__(self, commit_dist",
                      "how much the experts smooth their target (the same line)"),
    # The methods' settings: each field where its class sets it (provided/settings.py).
    "BCSettings.demo_episodes": _field("BCSettings", "demo_episodes", "bc_reg's demonstrations"),
    "BCSettings.steps": _field("BCSettings", "steps", "bc_reg's optimiser steps"),
    "BCSettings.batch_size": _field("BCSettings", "batch_size", "every method's batch size"),
    "BCSettings.lr": _field("BCSettings", "lr", "bc_reg's and bc_flow's learning rate"),
    "BCSettings.eval_episodes": _field("BCSettings", "eval_episodes",
                                       "held-out episodes per evaluation"),
    "FlowSettings.demo_episodes": _field("FlowSettings", "demo_episodes",
                                         "bc_flow's demonstrations"),
    "FlowSettings.steps": _field("FlowSettings", "steps", "bc_flow's optimiser steps"),
    "DaggerSettings.demo_episodes": _field("DaggerSettings", "demo_episodes",
                                           "DAgger's demonstrations (round 1)"),
    "DaggerSettings.steps": _field("DaggerSettings", "steps", "DAgger's round 1 steps"),
    "DaggerSettings.lr": _field("DaggerSettings", "lr", "DAgger's round 1 learning rate"),
    "DaggerSettings.rounds": _field("DaggerSettings", "rounds", "DAgger's rounds"),
    "DaggerSettings.episodes_per_round": _field("DaggerSettings", "episodes_per_round",
                                                "DAgger's rollouts per round"),
    "DaggerSettings.steps_per_round": _field("DaggerSettings", "steps_per_round",
                                             "DAgger's steps per retraining"),
    "DaggerSettings.lr_per_round": _field("DaggerSettings", "lr_per_round",
                                          "DAgger's retraining learning rate"),
    "DaggerSettings.beta": _field("DaggerSettings", "beta", "DAgger's expert mixture"),
    "DaggerSettings.beta_schedule": _field("DaggerSettings", "beta_schedule",
                                           "how DAgger's beta changes"),
}


def line_number(name: str) -> int:
    """The line (from 1) of knob `name`'s home.

    Raises:
        KeyError: no such knob, or its line is no longer in its file (then KNOBS needs the
            new wording).
    """
    knob = KNOBS[name]
    lines = (ROOT / knob.path).read_text(encoding="utf-8").splitlines()
    after = next((n for n, line in enumerate(lines) if line.startswith(knob.after)), None) \
        if knob.after else 0
    found = None if after is None else next(
        (n for n in range(after, len(lines)) if lines[n].startswith(knob.start)), None)
    if found is None:
        raise KeyError(f"{name}: no line of {knob.path} starts with {knob.start!r}"
                       f"{f' after {knob.after!r}' if knob.after else ''}; update "
                       f"experiments/knobs.py")
    return found + 1


def home(name: str) -> str:
    """Where knob `name` is set, in words: "provided/chunks.py line 11" (KeyError: see
    `line_number`)."""
    return f"{KNOBS[name].path} line {line_number(name)}"


def line_of(path: str, text: str) -> str:
    """Where `text` first appears in the project file `path`: "README.md line 17" (or the
    file alone if it is not there)."""
    lines = (ROOT / path).read_text(encoding="utf-8").splitlines()
    found = next((n for n, line in enumerate(lines, start=1) if text in line), None)
    return f"{path} line {found}" if found else path


def changed_knobs(then: dict, now: dict) -> list[str]:
    """The knobs whose values differ between two records of the conditions the bands rest
    on (`conditions`), each as "DOUBLE_GAP_CENTRES (env/flappy.py
    line 50): (0.72, 0.28) then, (0.654, 0.346) now"; a difference that is no knob's is
    given by its key."""
    changes = {}
    for key in sorted(set(then) | set(now)):
        old, new = then.get(key), now.get(key)
        if old == new:
            continue
        if key == "settings":  # {band: settings JSON}: the fields that differ, by class
            changes.update(_changed_fields(old or {}, new or {}))
        elif key == "GapTrackingExpert":
            changes.update({name: (old.get(name), new.get(name)) for name in (old or {}).keys()
                            | (new or {}).keys() if (old or {}).get(name) != (new or {}).get(name)})
        else:
            changes[key.rsplit(".", 1)[-1]] = (old, new)
    return [f"{name} ({home(name) if name in KNOBS else 'no knob of experiments/knobs.py'}): "
            f"{old!r} then, {new!r} now" for name, (old, new) in changes.items()]


def _changed_fields(then: dict, now: dict) -> dict:
    """{knob: (then, now)} for each settings field that differs in a band's recorded
    settings, named by the class that sets it (a band is "<method>_<env>")."""
    from provided.settings import defaults  # the classes, to find where a field is set

    changes = {}
    for band in sorted(set(then) | set(now)):
        old, new = json.loads(then.get(band) or "{}"), json.loads(now.get(band) or "{}")
        cls = type(defaults(band.rsplit("_", 1)[0]))
        for field in sorted(set(old) | set(new)):
            if old.get(field) != new.get(field):
                changes[settings_knob(cls, field)] = (old.get(field), new.get(field))
    return changes


def settings_knob(cls: type, field: str) -> str:
    """The knob of a settings field: "FlowSettings.demo_episodes" for FlowSettings's own
    default, "BCSettings.lr" for the one FlowSettings inherits."""
    owner = next((c for c in cls.__mro__ if field in vars(c).get("__annotations__", {})), cls)
    return f"{owner.__name__}.{field}"


def conditions() -> dict:
    """What the figures rest on that a TA may change: the constants of the env, the experts
    and the chunks (not drift's own, which no band uses), the experts' commitment and
    smoothing, and each band's default settings. Figures recorded under other conditions
    are stale (`changed_since_recorded`)."""
    import env.flappy
    import expert
    import provided.chunks
    from provided.bands import BANDS
    from provided.settings import defaults, to_json

    # How an episode ended (env.flappy.ENDS) names what the records say; no figure rests on it.
    labels = {"ENDS", "SURVIVED", "DOUBLE_GAP_PIPE", "SINGLE_GAP_PIPE", "OFF_SCREEN"}
    found, seen = {}, {}
    for module in (provided.chunks, env.flappy, expert):
        for name, value in vars(module).items():
            if name.isupper() and not name.startswith(("DRIFT_", "SPEED_COMMAND_")) \
                    and name not in labels \
                    and seen.get(name) is not value:  # once, where it is defined
                found[f"{module.__name__}.{name}"] = seen[name] = value
    gap_tracking = expert.GapTrackingExpert()
    found["GapTrackingExpert"] = {"commit_dist": gap_tracking.commit_dist,
                                  "smoothing": gap_tracking.smoothing}
    found["settings"] = {band.name: to_json(defaults(band.method, band.env)) for band in BANDS}
    return found


def changed_since_recorded(band, recorded: dict | None = None) -> list[str]:
    """What the `recorded` figures of `band` (default: provided/measured_bands.py's) rest on
    that is not what it is today: the constants of the env, the experts and the chunks, and
    the band's settings, one line per knob with its home (`changed_knobs`); [] if nothing
    changed."""
    if recorded is None:
        from provided.measured_bands import MEASURED_WITH as recorded
    now, then = conditions(), dict(recorded)
    now["settings"] = {band.name: now["settings"].get(band.name)}
    then["settings"] = {band.name: then.get("settings", {}).get(band.name)}
    return changed_knobs(then, now)
