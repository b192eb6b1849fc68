"""The lesson itself (experiments/lesson.py), in seconds: `python -m pytest -m lesson`.

Its three legs, each on the knobs as they are now (experiments/knobs.py): what BC learns
from the random expert (the mean of its chunks) dies at hard mode's first double-gap pipe,
while the expert flies through; what keeps one gap gets through; and DAgger with the
deterministic labels climbs past it. None of them reads a measured figure, so a knob's
change that keeps the lesson passes here, and one that breaks it fails, saying why.
"""

import dataclasses

import numpy as np
import pytest
import torch

import dagger
from experiments.knobs import home
from experiments.lesson import (HEIGHT_BANDWIDTH, UPPER_GAP, WALL_SHARE, Averager,
                                demonstrations, first_pipe_deaths, timing)
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.seeds import eval_seeds, seed_everything
from provided.settings import DAGGER, EVAL_EPISODES
from env.flappy import DEFAULT_PIPE_SPEED, MAX_EPISODE_STEPS, PIPE_SPACING, double_gap_arrivals

pytestmark = pytest.mark.lesson

SEEDS = eval_seeds(0, EVAL_EPISODES)
KNOBS = (f"EXECUTE_STEPS = {EXECUTE_STEPS} ({home('EXECUTE_STEPS')}), the pipe speed "
         f"{DEFAULT_PIPE_SPEED:g} ({home('DEFAULT_PIPE_SPEED')}) or the expert's commit_dist "
         f"({home('commit_dist')})")


def test_the_expert_flies_through_every_pipe_whichever_gap_it_takes():
    _, _, lengths = demonstrations()
    crashed = int((lengths < MAX_EPISODE_STEPS).sum())
    assert not crashed, (
        f"the expert crashed in {crashed} of {len(lengths)} hard episodes (taking either gap "
        f"of every double-gap pipe): there is nothing to imitate. {timing().words()}. Change "
        f"{KNOBS} back")


def test_the_mean_of_the_experts_chunks_dies_at_the_first_double_gap_pipe():
    states, chunks, _ = demonstrations()
    died = first_pipe_deaths(Averager(states, chunks, DEFAULT_PIPE_SPEED), SEEDS)
    now = timing()
    assert died >= WALL_SHARE * len(SEEDS), (
        f"the lesson broke: the mean of the expert's chunks (what BC regression learns), "
        f"re-planned every EXECUTE_STEPS = {EXECUTE_STEPS} steps, got through hard mode's "
        f"first double-gap pipe (step {now.arrival}) in {len(SEEDS) - died} of {len(SEEDS)} "
        f"episodes; it must die there in {WALL_SHARE:.0%} or more. Why: {now.words()}. A "
        f"policy that averages the gaps needs two re-plans in that window to pick a gap (the "
        f"first finds the bird between the gaps' demonstrations and tilts it, the second "
        f"steers into the nearer gap): with {len(now.replans)} there, BC survives double-gap "
        f"pipes. Change {KNOBS} so that at most one re-plan falls between the commitment and "
        f"the last moment")


def test_the_mean_of_one_gaps_chunks_gets_through_it():
    states, chunks, _ = demonstrations(gaps=(UPPER_GAP,))
    died = first_pipe_deaths(Averager(states, chunks, DEFAULT_PIPE_SPEED), SEEDS)
    assert died <= (1 - WALL_SHARE) * len(SEEDS), (
        f"the mean of the chunks of an expert that always takes the upper gap (what BC "
        f"learns from the DeterministicExpert's labels), re-planned every EXECUTE_STEPS = "
        f"{EXECUTE_STEPS} steps, died at the first double-gap pipe in {died} of {len(SEEDS)} "
        f"episodes: a policy that keeps one gap must get through it, or neither flow matching "
        f"nor DAgger can fix BC. {timing().words()}. Change {KNOBS} back")


def test_dagger_with_the_deterministic_labels_climbs_past_it():
    seed_everything(0)
    settings = dataclasses.replace(DAGGER, eval_episodes=50)
    rows = dagger.run_dagger("hard", settings)
    arrival = double_gap_arrivals("hard")[0]
    means = " -> ".join(f"{row['mean']:.0f}" for row in rows)
    last = rows[-1]
    past = sum(length > arrival for length in last["lengths"])
    assert past >= WALL_SHARE * len(last["lengths"]) and last["mean"] > rows[0]["mean"], (
        f"DAgger with the DeterministicExpert's labels (provided/settings.py's DAGGER, "
        f"{settings.rounds} rounds, {home('rounds')}) went {means} on hard seed 0 and its last "
        f"round got past the first double-gap pipe (step {arrival}) in {past} of "
        f"{len(last['lengths'])} episodes; it must climb, and get past in "
        f"{WALL_SHARE:.0%} or more")


def test_the_averager_weighs_the_demonstrations_at_the_same_phase_by_height():
    # Two demonstrations at one pipe phase, one bandwidth apart in height, and one at
    # another phase: at the first one's state the mean is 1 : exp(-1/2) between their
    # chunks, and the other phase counts for nothing.
    h = HEIGHT_BANDWIDTH
    step = DEFAULT_PIPE_SPEED / PIPE_SPACING  # one step of the pipe's approach in obs[3]
    states = np.array([[0.5, 0.72, 0.28, 100 * step], [0.5 + h, 0.72, 0.28, 100 * step],
                       [0.5, 0.72, 0.28, 101 * step]], np.float32)
    chunks = np.stack([np.zeros(ACTION_CHUNK), np.ones(ACTION_CHUNK), np.full(ACTION_CHUNK, 7.0)])
    policy = Averager(states, chunks.astype(np.float32), DEFAULT_PIPE_SPEED)
    got = policy.predict(torch.as_tensor(states[:1])).numpy()
    want = np.exp(-0.5) / (1 + np.exp(-0.5))
    assert got.shape == (1, ACTION_CHUNK) and got == pytest.approx(np.full((1, ACTION_CHUNK), want),
                                                                   abs=1e-5)
    assert policy.predict(torch.as_tensor(states[2:])).numpy() == pytest.approx(7.0)


def test_the_timing_counts_the_replans_from_the_commitment_to_the_last_moment():
    now = timing()
    for interval in (1, 5, EXECUTE_STEPS, ACTION_CHUNK):
        replans = timing(execute_steps=interval).replans
        assert replans == [r for r in range(0, now.arrival, interval)
                           if now.commit <= r <= now.last_moment], interval
