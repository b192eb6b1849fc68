"""Health checks of a finished run: do its figures look like a working method, and if not,
which blank is the likely cause. main.py prints them after the result lines (--no-health
turns them off), from what the run just wrote: its results file and, for DAgger, the data
it aggregated (results/checkpoints/<run>_<env>_seed<k>_data.npz).

Two kinds of check:
- figures against what a method reaches with its default settings (the bands of
  provided/bands.py, the README's table, measured by benchmarks/bench_bands.py). With
  other settings those figures do not apply, and the checks say so rather than calling a
  weak run broken.
- facts that hold with any settings: every DAgger round adds pairs, and the
  DeterministicExpert's labels at a double-gap pipe, once it has committed, head for the
  upper gap.

A line that starts with "likely bug:" names the blank to look at. A healthy run never
gets one (tests/test_health.py checks the runs benchmarks/measured_bands.py records).
"""

from __future__ import annotations

import numpy as np

from env.flappy import ACTION_MEANING, DOUBLE_GAP_CENTRES
from expert import GapTrackingExpert
from provided.bands import band_of, in_words, within
from provided.runs.checkpoints import CheckpointError, data_path, load_data
from provided.runs.results import ResultsError, read_results
from provided.chunks import EXECUTE_STEPS
from provided.settings import DAGGER_VARIANTS, FLOW_DAGGERS, defaults, from_json, method_of

STUCK_BELOW = 500            # a final DAgger round under this: the data is still multimodal
# A drop worth a word with any settings; the band's max_drop holds for the defaults.
DIP_NOTICE = 100
COMMIT_DIST = GapTrackingExpert().commit_dist
UPPER, LOWER = DOUBLE_GAP_CENTRES
# Once committed at a double-gap pipe, the deterministic label moves from wherever its
# smoothed target was (the midpoint, 0.5) most of the way to the upper gap in one step.
HEADING_UP = 0.55


def check_results(results_path, checkpoint_dir) -> list[str]:
    """The health lines of the run that wrote `results_path`, one seed after another."""
    try:
        results = read_results(results_path)
        run, difficulty = results.meta["method"], results.meta["env"]
        method = method_of(run)  # a beta or replan run is its method's
        settings = from_json(method, results.meta["settings"])
        replan = int(results.meta.get("execute_steps", EXECUTE_STEPS))
    except (ResultsError, KeyError, ValueError) as err:
        return [f"health: cannot read the results ({err})"]
    lines = []
    if replan != EXECUTE_STEPS:  # the bands were measured re-planning every EXECUTE_STEPS
        lines.append(f"health: re-planning every {replan} steps, not {EXECUTE_STEPS}: no "
                     f"expected figures apply (benchmarks/README.md, guide Q7)")
        settings = None
    for seed in results.seeds():
        mine = results.column("seed") == seed
        means = list(results.column("mean")[mine])
        sizes = [int(n) for n in results.column("n_samples")[mine]]
        prefix = "health" if len(results.seeds()) == 1 else f"health, seed {seed}"
        if method in DAGGER_VARIANTS:
            data = _rollout_labels(checkpoint_dir, run, difficulty, seed, sizes, method)
            found = dagger_health(method, difficulty, settings, means, sizes, data)
        else:
            found = bc_health(method, difficulty, settings, means[-1])
        lines += [f"{prefix}: {line}" for line in found]
    return lines


def is_default(method: str, difficulty: str, settings) -> bool:
    """Whether `settings` are the method's defaults on `difficulty`, for which the
    expected figures were measured (None: a run the figures do not apply to at all)."""
    return settings == defaults(method, difficulty)


def bc_health(method: str, difficulty: str, settings, mean: float) -> list[str]:
    """Lines for a BC or flow run that reached `mean`."""
    band = band_of(method, difficulty)
    if band is None:
        return []
    expected = in_words(band.final)
    if not is_default(method, difficulty, settings):
        return [f"{mean:.0f}; the settings are not the defaults, so the expected "
                f"{expected} does not apply"]
    low, high = band.final
    if within(mean, band.final):
        verdict = "BC fails here by design" if high is not None else "as expected"
        return [f"{mean:.0f} is in the expected {expected}: {verdict}"]
    if method == "bc_flow":
        cause = ("flow matching should keep both gaps and survive; check flow_matching_loss "
                 "(the interpolation, the target x1 - x0) and euler_sample (t from 0 "
                 "forwards, dt = 1 / num_steps)")
    elif difficulty == "easy" or mean < low:
        cause = ("BC should match the expert here; check bc_loss (the mean squared error of "
                 "policy(states) against action_chunks)")
    else:
        return [f"{mean:.0f} is above the expected {expected}: BC survived more double-gap "
                f"pipes than it should (averaging the gaps flies into the wall)"]
    return [f"likely bug: {mean:.0f} is outside the expected {expected}; {cause}"]


def dagger_health(method: str, difficulty: str, settings, means: list[float],
                  sizes: list[int], rollout_labels: tuple | None) -> list[str]:
    """Lines for a DAgger run: its rounds' means, data-set sizes, and the labels it added.

    Args:
        sizes: n_samples of each round: the size of the data the round's policy was trained on.
        rollout_labels: (states (N, 4), label chunks (N, T)) the rollouts added, or None
            where they were not saved.
    """
    lines = []
    aggregated = method != "dagger_noagg"
    new = [b - a for a, b in zip(sizes, sizes[1:])] if aggregated else sizes[1:]
    if new:
        lines.append("new pairs per round " + " / ".join(f"{n}" for n in new)
                     + (f"; data set {sizes[0]} -> {sizes[-1]}" if aggregated else ""))
    for dagger_round, count in enumerate(new, start=2):
        if count == 0:
            lines.append(f"likely bug: no new pairs in round {dagger_round}: "
                         f"rollout_and_relabel returned nothing; check rollout_episode's loop "
                         f"(play until terminated or truncated) and the windowing")
            break
    if rollout_labels is not None and ACTION_MEANING[difficulty] == "height" \
            and DAGGER_VARIANTS[method].get("labeller", "deterministic") == "deterministic":
        lines += _label_health(*rollout_labels)
    lines.append("rounds " + " -> ".join(f"{m:.0f}" for m in means))
    for dagger_round, (before, after) in enumerate(zip(means, means[1:]), start=2):
        if after < before - DIP_NOTICE:
            lines.append(f"round {dagger_round} fell from {before:.0f} to {after:.0f}: a round "
                         f"can dip, but the rounds should mostly climb")
    band = band_of(method, difficulty)
    if band is None and method in FLOW_DAGGERS:
        return lines + [f"no expected band for {method}: DAgger with a flow learner is a "
                        f"measured question (guide Q11, benchmarks/README.md), not a figure "
                        f"to reach"]
    if band is None:
        return lines  # expected figures exist for the homework's DAgger on hard only
    if not is_default(method, difficulty, settings):
        return lines + [f"the settings are not the defaults, so the expected figures "
                        f"({band.expected()}) do not apply"]
    if not within(means[0], band.first):
        lines.append(f"likely bug: round 1 ({means[0]:.0f}) is plain BC on the demonstrations "
                     f"and should lie in {in_words(band.first)}; check bc_loss (Problem 1)")
    if means[-1] < STUCK_BELOW:
        lines.append(f"likely bug: round {len(means)} below {STUCK_BELOW}: the relabelled data "
                     f"may still be multimodal; check DeterministicExpert.act")
    elif not within(means[-1], band.final):
        lines.append(f"round {len(means)} reached {means[-1]:.0f}, short of the expected "
                     f"{in_words(band.final)}; with the deterministic labels every seed should "
                     f"get there")
    else:
        lines.append(f"round {len(means)} {means[-1]:.0f}: in the expected {in_words(band.final)}")
    return lines


def _label_health(states: np.ndarray, labels: np.ndarray) -> list[str]:
    """Whether the labels at committed double-gap states head for the upper gap."""
    committed = (states[:, 1] != states[:, 2]) & (states[:, 3] < COMMIT_DIST)
    if not committed.any():
        return []
    wrong = labels[committed, 0] < HEADING_UP
    if not wrong.any():
        return [f"the {committed.sum()} relabelled states committed at double-gap pipes all "
                f"head for the upper gap, as the DeterministicExpert's labels must"]
    return [f"likely bug: {wrong.sum()} of {committed.sum()} relabelled states committed at a "
            f"double-gap pipe are labelled away from the upper gap ({UPPER}): check "
            f"DeterministicExpert.act (once committed, gap 1 every time), and that "
            f"rollout_episode stores the expert's labels, not the policy's actions"]


def _rollout_labels(checkpoint_dir, run: str, difficulty: str, seed: int, sizes: list[int],
                    method: str) -> tuple | None:
    """The (states, label chunks) that the rollouts added, from the saved data."""
    try:
        states, actions = load_data(data_path(checkpoint_dir, run, difficulty, seed), len(sizes))
    except CheckpointError:
        return None
    first = 0 if method == "dagger_noagg" else sizes[0]  # the demonstrations come first
    return states[first:], actions[first:]

