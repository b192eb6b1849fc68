"""Health checks of a finished run: do its figures look like a working method, and if not,
which blank is the likely cause. main.py prints them after the result lines (--no-health
turns them off), from what the run just wrote: its results file and, for DAgger, the data
it aggregated (results/checkpoints/<run name>_<env>_seed<k>_data.npz).

Two kinds of check:
- figures against what a method reaches with its default settings (the bands of
  provided/bands.py, the README's table, as the course staff measured them). With
  other settings those figures do not apply, and the checks say so rather than calling a
  weak run broken.
- facts that hold with any settings: every DAgger round adds pairs, and the
  DeterministicExpert's labels at a double-gap pipe, once it has committed, head for the
  upper gap.

- what the run records beside its rows (results.RECORDS): its training loss (does it fall,
  is it finite, does a flow loss lie where a correct flow_matching_loss puts it) and its
  episodes (do almost all of a round's die at one step: a wall, not bad luck).

A line that starts with "likely bug:" names the blank to look at. A healthy run never
gets one (the staff's tests check every measured run of the reference against them).
"""

from __future__ import annotations

import numpy as np

from env.flappy import (ACTION_MEANING, DEFAULT_PIPE_SPEED, DOUBLE_GAP_CENTRES,
                        DOUBLE_GAP_PIPE, ENDS, SURVIVED, double_gap_arrivals)
from expert import GapTrackingExpert
from provided.bands import band_of, in_words, within
from experiments.checkpoints import CheckpointError, data_path, load_data
from experiments.results import ResultsError, read_results
from provided.chunks import EXECUTE_STEPS
from provided.settings import DAGGER_METHODS, FLOW_DAGGERS, defaults, from_json, method_of

STUCK_BELOW = 500            # a final DAgger round under this: the data is still multimodal
# A drop worth a word with any settings; the band's max_drop holds for the defaults.
DIP_NOTICE = 100
_EXPERT = GapTrackingExpert()
COMMIT_DIST = _EXPERT.commit_dist
UPPER, LOWER = DOUBLE_GAP_CENTRES
# Once committed at a double-gap pipe, the deterministic label moves from wherever its
# smoothed target was (the midpoint between the gaps) the share 1 - smoothing of the way to
# the upper gap in one step, and on from there: a label past half that first step heads up
# (0.588 today), whatever the gaps and the smoothing.
HEADING_UP = sum(DOUBLE_GAP_CENTRES) / 2 + (1 - _EXPERT.smoothing) * (UPPER - LOWER) / 4

# The thresholds of the checks that read the records, their one home. Measured by the course
# staff on the reference (training seeds 0-4, hard mode) and on the wrong solutions each
# check is meant to catch (the staff notes, "What the health checks see").
# A training's loss "falls" when the mean of its last tenth of points is below this share
# of the mean of its first tenth. The reference's bc_loss ends at 48-50% of its start
# (bc_reg, seeds 0-4; DAgger round 1: 43-46%); bc_loss with action_chunks[:, None]
# ends at 100%.
FALLS_BELOW = 0.8
# From this many optimiser steps on, a loss that did not fall is a bug whatever the other
# settings: the reference's bc_loss falls below FALLS_BELOW of its start within 200 steps
# (bc_reg, seeds 0-4).
FALL_TELLS_AFTER = 200
# Where the last tenth of a correct flow_matching_loss lies with the default settings on
# hard mode: the reference's 0.0223-0.0273 (seeds 0-4, 700 steps at lr 3e-3; it was
# 0.0150-0.0179 at 1100 steps and 2e-3), widened about 2x each way. A sum instead of the
# mean multiplies it by the batch's B * T entries (the mutant "flow sum" ends at 114).
FLOW_LOSS_RANGE = (0.011, 0.055)
# A wall: at least this share of a round's episodes crash within WALL_STEPS steps of one
# another. The reference BC on hard mode, by design, puts 47-100% of its episodes (seeds
# 0-4) at step 238; the reference DAgger's last round crashes none.
WALL_SHARE = 0.8
WALL_STEPS = 3
# A reading of the flow's samples (`sample_reading`), which no loss reading replaces: a
# sampler that gives the model other states than the ones asked about, or a loss with the
# target x0 - x1, trains a loss that falls as a correct one does. At SAMPLE_PROBES of the
# demonstrations' own states, a correct flow's chunk lies much nearer the demonstration's
# chunk at that state than the chunk of another probe; a chunk that ignores the state, or
# noise, lies as near one as the other. The ratio of the two medians, measured on the
# reference (seeds 0-4, every env, at the default steps and at 300) and on the wrong
# solutions (the staff notes, "What the health checks see"): the reference 0.25 or less,
# the wrong ones 0.95 or more.
SAMPLE_PROBES = 256
SAMPLE_RATIO = 0.5         # a flow whose ratio is above this ignores the state: a bug
SAMPLES_TELL_AFTER = 300   # optimiser steps: fewer train no flow to say anything of its sampler


def check_results(results_path, checkpoint_dir) -> list[str]:
    """The health lines of the run that wrote `results_path`, one seed after another."""
    try:
        results = read_results(results_path)
        run_name, difficulty = results.meta["method"], results.meta["env"]
        method = method_of(run_name)  # a beta or replan run is its method's
        settings = from_json(method, results.meta["settings"])
        replan = int(results.meta.get("execute_steps", EXECUTE_STEPS))
    except (ResultsError, KeyError, ValueError) as err:
        return [f"health: cannot read the results ({err})"]
    pipe_speed = float(results.meta.get("pipe_speed", DEFAULT_PIPE_SPEED))
    lines, band = [], band_of(method, difficulty)
    stale = stale_band(band)
    if replan != EXECUTE_STEPS:  # the bands were measured re-planning every EXECUTE_STEPS
        lines.append(f"health: re-planning every {replan} steps, not {EXECUTE_STEPS}: no "
                     f"expected figures apply (the study guide's Q7)")
        settings = None
    elif stale:  # a knob changed since the band was measured: it cannot judge this run
        lines.append(f"health: the bands were measured under other constants "
                     f"({'; '.join(stale)}): re-measure them with the staff's bench_bands "
                     f"--record --bands {band.name} (their cookbook, \"Typical changes\"); "
                     f"until then no expected figures apply")
        settings = None
    for seed in results.seeds():
        mine = results.column("seed") == seed
        means = list(results.column("mean")[mine])
        sizes = [int(n) for n in results.column("n_samples")[mine]]
        rounds = results.rounds(seed)
        prefix = "health" if len(results.seeds()) == 1 else f"health, seed {seed}"
        found = loss_health(method, difficulty, settings,
                            [(r, results.record("loss_steps", seed, r),
                              results.record("loss", seed, r)) for r in rounds])
        if method == "bc_flow":
            steps = results.record("loss_steps", seed, rounds[-1])
            found += sample_health(results.record("samples", seed, rounds[-1]),
                                   int(steps[-1]) if steps is not None and len(steps) else 0)
        if method in DAGGER_METHODS:
            data = _rollout_labels(checkpoint_dir, run_name, difficulty, seed, sizes, method)
            found += dagger_health(method, difficulty, settings, means, sizes, data)
        else:
            found += bc_health(method, difficulty, settings, means[-1])
        for dagger_round in rounds:
            lengths = results.record("lengths", seed, dagger_round)
            ends = results.record("ends", seed, dagger_round)
            if lengths is not None and ends is not None:
                where = f"round {dagger_round}: " if method in DAGGER_METHODS else ""
                found += [where + line for line in wall_health(difficulty, pipe_speed, lengths, ends)]
        lines += [f"{prefix}: {line}" for line in found]
    return lines


def sample_reading(policy, states: np.ndarray, actions: np.ndarray, device="cpu",
                   seed: int = 0) -> list[float]:
    """How far a policy's chunks lie from the demonstrations' at the demonstrations' states.

    Args:
        policy: the trained ChunkPolicy (for bc_flow, its chunks are the student's
            euler_sample's).
        states: float32 (N, 4), the demonstrations' states; actions: float32 (N, T), their
            chunks.
        seed: which SAMPLE_PROBES of the states are asked about.

    Returns:
        [the median RMS distance between the policy's chunk and the demonstration's at each
        probe, the same to the demonstration's chunk of the next probe, the share of chunk
        entries outside [0, 1]]: plain floats, as the results file records them ("samples").
    """
    from provided.policy import predict_chunks  # torch: only a run that has a policy needs it

    probes = np.random.default_rng(seed).choice(len(states), min(SAMPLE_PROBES, len(states)),
                                                replace=False)
    chunks = predict_chunks(policy, states[probes], device)  # (P, T)

    def median_distance(to):  # the median over probes of the RMS distance to `to` (P, T)
        return float(np.median(np.sqrt(((chunks - to) ** 2).mean(axis=1))))

    return [median_distance(actions[probes]), median_distance(actions[np.roll(probes, 1)]),
            float(((chunks < 0) | (chunks > 1)).mean())]


def sample_health(reading, trained: int) -> list[str]:
    """Lines about a flow run's samples (`sample_reading`'s [own, other, outside], or None
    where the file has none) after `trained` optimiser steps, with any other settings."""
    if reading is None or len(reading) != 3 or trained < SAMPLES_TELL_AFTER:
        return []
    own, other, outside = (float(x) for x in reading)
    if outside > 0:
        return [f"likely bug: {outside:.1%} of the sampled chunks' entries lie outside the "
                f"action range [0, 1]; check euler_sample: return from_flow_space(x) clamped "
                f"to [0, 1]"]
    ratio = own / other if other > 0 else 1.0
    if ratio > SAMPLE_RATIO:
        return [f"likely bug: the flow's chunks ignore the state they are asked for: at a "
                f"demonstration's state a chunk is as far from the expert's chunk there "
                f"({own:.3f}) as from another state's ({other:.3f}). Check euler_sample (give "
                f"the model the states it samples for, at every step) and flow_matching_loss "
                f"(the velocity target is x1 - x0, from the noise to the data)"]
    return [f"healthy: the flow's chunks follow the state they are asked for (at a "
            f"demonstration's state {own / other:.0%} as far from the expert's chunk there as "
            f"from another state's)"]


def loss_health(method: str, difficulty: str, settings, trainings: list[tuple]) -> list[str]:
    """Lines about a run's training loss: NaN, not falling, or (flow matching) outside the
    range a correct flow_matching_loss reaches.

    Args:
        trainings: (round, loss_steps, loss) per round, as the results file records them
            (float64 (K,) each, or None where the file has none); round 1's is the training
            on the demonstrations, a later round's its retraining.
    """
    blank = "flow_matching_loss" if method == "bc_flow" else "bc_loss"
    lines = []
    for dagger_round, steps, loss in trainings:
        if loss is None or not len(loss):
            continue
        which = f"round {dagger_round}'s training loss" if method in DAGGER_METHODS \
            else "the training loss"
        if not np.isfinite(loss).all():
            first = int(steps[np.flatnonzero(~np.isfinite(loss))[0]])
            return [f"likely bug: {which} is {loss[~np.isfinite(loss)][0]} by step {first}; "
                    f"check {blank}: a loss that divides by zero, takes a log of 0 or grows "
                    f"without bound"]
        if dagger_round != 1:
            continue  # a retraining starts from a trained policy: its loss need not fall
        tenth = max(1, len(loss) // 10)
        start, end = float(loss[:tenth].mean()), float(loss[-tenth:].mean())
        trained = int(steps[-1])  # the last optimiser step of the training
        if not end < FALLS_BELOW * start:
            if trained < FALL_TELLS_AFTER:
                lines.append(f"{which} went from {start:.3g} to {end:.3g} in {trained} steps, "
                             f"too few to tell whether it falls")
                continue
            lines.append(f"likely bug: {which} did not fall in {trained} steps: its last "
                         f"tenth averages {end:.3g}, {end / start:.0%} of its first tenth "
                         f"({start:.3g}); check {blank}: it must compare each prediction with "
                         f"its own target (two tensors of one shape: a (B, T) against a "
                         f"(B, 1, T) broadcasts to every pair, which no policy can fit) and "
                         f"keep the graph")
            continue
        lines.append(f"{which} fell from {start:.3g} to {end:.3g} ({end / start:.0%})")
        low, high = FLOW_LOSS_RANGE
        if method == "bc_flow" and difficulty == "hard" and is_default(method, difficulty, settings) \
                and not low <= end <= high:
            lines.append(f"likely bug: flow_matching_loss ends at {end:.3g}, outside the "
                         f"{low:g} to {high:g} a correct one reaches here; check its scale: the "
                         f"mean (not the sum) of the squared error against the velocity x1 - x0, "
                         f"with x1 = to_flow_space(action_chunks) and x0 ~ N(0, 1)")
    return lines


def wall_health(difficulty: str, pipe_speed: float, lengths: np.ndarray,
                ends: np.ndarray) -> list[str]:
    """A line if almost all of one evaluation's episodes crash at one step: a wall, not bad
    luck (for BC on hard mode, the wall between the two gaps of the first double-gap pipe).

    Args:
        lengths: float64 (N,), the episodes' lengths.
        ends: float64 (N,), how each ended (env.flappy.ENDS).
    """
    crashed = lengths[ends != SURVIVED]
    if not len(crashed):
        return []
    near = np.abs(crashed[:, None] - crashed[None, :]) <= WALL_STEPS  # (C, C)
    step = float(crashed[near.sum(axis=1).argmax()])
    at_wall = np.abs(lengths - step) <= WALL_STEPS
    at_wall &= ends != SURVIVED
    count, n = int(at_wall.sum()), len(lengths)
    if count < WALL_SHARE * n:
        return []
    kinds, counts = np.unique(ends[at_wall], return_counts=True)
    kind = int(kinds[counts.argmax()])
    arrivals = double_gap_arrivals(difficulty, pipe_speed)
    pipe = next((k for k, arrival in enumerate(arrivals) if abs(arrival - step) <= WALL_STEPS),
                None)
    if kind == DOUBLE_GAP_PIPE and pipe is not None:
        where = f"the wall at the {ORDINALS[pipe]} double-gap pipe"
    else:
        where = f"{ENDS[kind]} at step {step:.0f}"
    every = "every episode" if count == n else "almost every episode"
    return [f"{count} of {n} episodes end at step {step:.0f}"
            f"{f' ± {WALL_STEPS}' if np.ptp(lengths[at_wall]) else ''}: {every} hits {where} "
            f"(a wall, not bad luck)"]


ORDINALS = ("first", "second", "third")  # of the double-gap pipes (double_gap_arrivals)


def stale_band(band) -> list[str]:
    """The knobs that differ from those `band` was measured under (provided/measured_bands.py,
    whose staff test skips on the same difference), one line each; [] for no band."""
    if band is None:
        return []
    from experiments.knobs import changed_since_recorded  # reads the record: only here

    return changed_since_recorded(band)


def is_default(method: str, difficulty: str, settings) -> bool:
    """Whether `settings` are the method's defaults on `difficulty`, for which the
    expected figures were measured (None: a run the figures do not apply to at all)."""
    return settings == defaults(method, difficulty)


def _not_judged(settings) -> str:
    """Why a run gets no verdict from the expected figures (settings None: check_results
    said why, in its first line)."""
    return "the settings are not the defaults" if settings is not None else "as said above"


def bc_health(method: str, difficulty: str, settings, mean: float) -> list[str]:
    """Lines for a BC or flow run that reached `mean`."""
    band = band_of(method, difficulty)
    if band is None:
        return []
    expected = in_words(band.final)
    if not is_default(method, difficulty, settings):
        return [f"{mean:.0f}; {_not_judged(settings)}, so the expected {expected} does not "
                f"apply"]
    low, high = band.final
    if within(mean, band.final):
        return [f"{mean:.0f}, in the expected {expected}"
                + (": BC fails here by design" if high is not None else "")]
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
            and DAGGER_METHODS[method].get("labeller", "deterministic") == "deterministic":
        lines += _label_health(*rollout_labels)
    lines.append("rounds " + " -> ".join(f"{m:.0f}" for m in means))
    for dagger_round, (before, after) in enumerate(zip(means, means[1:]), start=2):
        if after < before - DIP_NOTICE:
            lines.append(f"round {dagger_round} fell from {before:.0f} to {after:.0f}: a round "
                         f"can dip, but the rounds should mostly climb")
    band = band_of(method, difficulty)
    if band is None and method in FLOW_DAGGERS:
        return lines + [f"no expected band for {method}: DAgger with a flow learner is a "
                        f"measured question (the study guide's Q11), not a figure "
                        f"to reach"]
    if band is None:
        return lines  # expected figures exist for the homework's DAgger on hard only
    if not is_default(method, difficulty, settings):
        return lines + [f"{_not_judged(settings)}, so the expected figures "
                        f"({band.expected()}) do not apply"]
    for dagger_round, (before, after) in enumerate(zip(means, means[1:]), start=2):
        if band.max_drop is not None and after < before - band.max_drop:
            lines.append(f"round {dagger_round} fell by {before - after:.0f}, more than the "
                         f"expected at most {band.max_drop:g} (provided/bands.py): the "
                         f"reference's rounds dip less; compare another --seed")
    low, high = band.first
    if high is not None and means[0] > high:
        lines.append(f"likely bug: round 1 ({means[0]:.0f}) is above the expected "
                     f"{in_words(band.first)}: it is plain BC on the random expert's "
                     f"demonstrations, whose mean squared error averages the two gaps into the "
                     f"wall; check bc_loss (Problem 1: the mean squared error)")
    elif not within(means[0], band.first):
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


def _rollout_labels(checkpoint_dir, run_name: str, difficulty: str, seed: int,
                    sizes: list[int], method: str) -> tuple | None:
    """The (states, label chunks) that the rollouts added, from the saved data."""
    try:
        states, actions = load_data(data_path(checkpoint_dir, run_name, difficulty, seed),
                                    len(sizes))
    except CheckpointError:
        return None
    first = 0 if method == "dagger_noagg" else sizes[0]  # the demonstrations come first
    return states[first:], actions[first:]

