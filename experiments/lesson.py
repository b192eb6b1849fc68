"""The lesson in code: what BC learns from the random expert dies at hard mode's first
double-gap pipe, what keeps one gap gets through it, and the timing that decides which.

the staff's lesson test (`python -m pytest -m lesson`) checks the lesson itself,
in seconds and without today's measured numbers: a change of a knob (the chunk length,
EXECUTE_STEPS, the pipe speed, the rounds; experiments/knobs.py) that breaks the lesson
fails there, naming the re-plan interval, the steps and the figure, and one that keeps it
passes however the measured figures move.

What BC learns, without training it: regression with a mean squared error converges to
the mean of the demonstrations' chunks at each state. `Averager` computes that mean from
the expert's demonstrations directly (a kernel regression over the demonstrations at the
same pipe phase, weighted by how near their heights are), and the evaluator flies it under
the current re-plan schedule. Its demonstrations (`demonstrations`) take each gap of every
double-gap pipe equally often, from the same starts and gusts: the mean of a fair coin,
not of one seed's throws, so that the verdict does not hang on a seed's luck.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from env.flappy import (BIRD_X, DEFAULT_PIPE_SPEED, DOUBLE_GAP_CENTRES, DOUBLE_GAP_PIPE,
                        PIPE_SPACING, FlappyBirdEnv, bird_dynamics, double_gap_arrivals,
                        pipe_collision)
from expert import Expert, GapTrackingExpert, collect_expert_data
from experiments.health import WALL_SHARE, WALL_STEPS  # a wall, as the health checks see one
from provided import evaluation
from provided.chunks import ACTION_CHUNK
from provided.policy import ChunkPolicy

# The heights over which BC cannot tell the two gaps' demonstrations apart: the kernel's
# width in bird_y (and the gap centres). Measured against BC regression itself on today's
# settings and on four changes of a knob (the staff's cookbook, "The lesson's test"): the mean
# flown at 0.02 dies at the first double-gap pipe wherever real BC did, and passes it where
# real BC survived (re-planning every 5 steps). It is a calibration: at 0.015 the chunks of
# 16 (BC held there) already pass the pipe a third of the time, at 0.025 re-planning every
# 5 steps (BC broke there) stays dead.
HEIGHT_BANDWIDTH = 0.02
DEMO_STARTS = 25   # starts of the demonstrations, each flown once through every gap: 50 episodes


class Coin:
    """Stands in for an expert's generator: `Expert` takes gap 1 when random() < 0.5, so
    Coin(0.0) always takes the upper gap and Coin(0.99) always the lower one."""

    def __init__(self, value: float):
        self.value = value

    def random(self) -> float:
        return self.value


UPPER_GAP, LOWER_GAP = Coin(0.0), Coin(0.99)


def demonstrations(gaps=(UPPER_GAP, LOWER_GAP), starts: int = DEMO_STARTS, seed: int = 0,
                   pipe_speed: float = DEFAULT_PIPE_SPEED, action_chunk: int = ACTION_CHUNK):
    """Hard mode's expert demonstrations, every start flown once with each coin of `gaps`.

    Returns:
        (states float32 (N, 4), chunks float32 (N, action_chunk), lengths int64 (E,)): the
        windowed pairs as `collect_expert_data` makes them, and every episode's length.
    """
    states, chunks, lengths = [], [], []
    for coin in gaps:
        for start in range(seed, seed + starts):
            expert = Expert()
            expert.rng = coin
            s, a = collect_expert_data("hard", 1, start, action_chunk, pipe_speed, expert)
            states.append(s)
            chunks.append(a)
            lengths.append(len(s) + action_chunk - 1)  # T - action_chunk + 1 windows
    return np.concatenate(states), np.concatenate(chunks), np.array(lengths)


class Averager(ChunkPolicy):
    """The mean of the demonstrations' chunks at each state: what MSE regression learns.

    At a query state it averages the chunks of the demonstrations at the same pipe phase
    (the pipes move at one speed, so the distance obs[3] names the step of the pipe's
    approach), weighted by exp(-d^2 / (2 h^2)), d the distance between the states'
    (bird_y, gap1_y, gap2_y) and h = `bandwidth`.

    Args:
        states: float32 (N, 4) demonstration states.
        chunks: float32 (N, T) their action chunks.
        pipe_speed: the demonstrations' pipe speed (it turns a distance into steps).
        bandwidth: h, in screen heights.
    """

    def __init__(self, states: np.ndarray, chunks: np.ndarray, pipe_speed: float,
                 bandwidth: float = HEIGHT_BANDWIDTH):
        super().__init__()
        self.pipe_speed, self.bandwidth = pipe_speed, bandwidth
        phases = self._phase(states)
        order = np.argsort(phases, kind="stable")
        self.phases, first = np.unique(phases[order], return_index=True)
        groups = np.split(order, first[1:])
        self.groups = [(states[g, :3].astype(np.float64), chunks[g].astype(np.float64))
                       for g in groups]

    def _phase(self, states: np.ndarray) -> np.ndarray:
        """The step of the pipe's approach each state is at, int64 (N,)."""
        return np.rint(states[:, 3].astype(np.float64) * PIPE_SPACING / self.pipe_speed
                       ).astype(np.int64)

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        query = states.detach().cpu().numpy().astype(np.float64)  # (B, 4)
        # The nearest phase the demonstrations have (an exact one but for rounding).
        phase = self._phase(query)
        at = np.clip(np.searchsorted(self.phases, phase), 1, len(self.phases) - 1)
        at -= np.abs(self.phases[at - 1] - phase) <= np.abs(self.phases[at] - phase)
        means = []  # one small group per query: a loop over the batch stays cheap
        for s, group in zip(query, at):
            demo_states, demo_chunks = self.groups[group]
            d2 = ((demo_states - s[:3]) ** 2).sum(axis=1)
            weights = np.exp(-0.5 * (d2 - d2.min()) / self.bandwidth ** 2)
            means.append(weights @ demo_chunks / weights.sum())
        return torch.as_tensor(np.array(means), dtype=torch.float32, device=states.device)


def first_pipe_deaths(policy: ChunkPolicy, seeds, pipe_speed: float = DEFAULT_PIPE_SPEED) -> int:
    """How many of the episodes on `seeds` `policy` flies into the first double-gap pipe,
    played by the evaluator (provided/evaluation.py) at today's re-plan interval."""
    lengths, ends = evaluation.rollout_batch(policy, "hard", seeds, pipe_speed, record_ends=True)
    arrival = double_gap_arrivals("hard", pipe_speed)[0]
    return int(((np.abs(lengths - arrival) <= WALL_STEPS) & (ends == DOUBLE_GAP_PIPE)).sum())


@dataclass(frozen=True)
class Timing:
    """When hard mode's first double-gap pipe is decided, in steps of an episode.

    Attributes:
        arrival: the step it reaches the bird (a flight at the midpoint dies there).
        commit: the first step the expert sees it closer than commit_dist and picks a gap.
        needed: the steps the expert needs from a hover at the midpoint into either gap.
        execute_steps: the policies' re-plan interval.
    """

    arrival: int
    commit: int
    needed: int
    execute_steps: int

    @property
    def last_moment(self) -> int:
        """The last step at which turning from the midpoint still reaches a gap."""
        return self.arrival - self.needed

    @property
    def replans(self) -> list[int]:
        """The re-plans from the expert's commitment to the last moment, both included."""
        first = -(-self.commit // self.execute_steps) * self.execute_steps
        return list(range(first, self.last_moment + 1, self.execute_steps))

    def words(self) -> str:
        """The timing in one sentence, for messages and docs."""
        replans = " and ".join(f"{r}" for r in self.replans) or "none"
        return (f"the first double-gap pipe reaches the bird at step {self.arrival}; the "
                f"expert commits at step {self.commit} and needs {self.needed} steps to reach "
                f"either gap, so step {self.last_moment} is the last moment to turn; "
                f"re-planning every {self.execute_steps} steps, the re-plans from the "
                f"commitment to that moment are at steps {replans}")


def timing(pipe_speed: float = DEFAULT_PIPE_SPEED, execute_steps: int | None = None) -> Timing:
    """Today's `Timing` of hard mode's first double-gap pipe (execute_steps: the
    evaluator's re-plan interval, EXECUTE_STEPS unless `replanning` changed it)."""
    arrival, commit = _first_double_pipe(pipe_speed)
    return Timing(arrival, commit, _steps_to_reach_a_gap(),
                  evaluation.EXECUTE_STEPS if execute_steps is None else execute_steps)


def _first_double_pipe(pipe_speed: float) -> tuple[int, int]:
    """(arrival, commit) of hard mode's first double-gap pipe, flying the midpoint."""
    env, commit_dist = FlappyBirdEnv("hard", pipe_speed), GapTrackingExpert().commit_dist
    obs, _ = env.reset(seed=0)
    midpoint, commit, step, done = 0.5 * sum(DOUBLE_GAP_CENTRES), None, 0, False
    while not done:
        if commit is None and obs[1] != obs[2] and obs[3] < commit_dist:
            commit = step
        obs, _, terminated, truncated, _ = env.step(np.array([midpoint], np.float32))
        done, step = terminated or truncated, step + 1
    if commit is None or not terminated or obs[1] == obs[2]:
        raise ValueError("a flight at the midpoint between the gaps no longer dies at the "
                         "first double-gap pipe's wall")
    return step, commit


class _TowardsGap(GapTrackingExpert):
    """The experts' smoothing and commitment, with the gap chosen: the `gap`-th."""

    def __init__(self, gap: int):
        super().__init__()
        self.gap = gap

    def act(self, obs) -> float:
        gap1_y, gap2_y, committed = self._track_pipe(obs)
        raw = (gap1_y, gap2_y)[self.gap] if committed else 0.5 * (gap1_y + gap2_y)
        return self._smooth_target(raw)


def _steps_to_reach_a_gap() -> int:
    """The steps the expert needs from committing to having the bird inside its gap (either
    one; no gusts), starting from a hover at the midpoint between the gaps."""
    upper, lower = DOUBLE_GAP_CENTRES
    needed = []
    for gap in (0, 1):
        expert, y, v, steps = _TowardsGap(gap), 0.5 * (upper + lower), 0.0, 0
        expert.act(np.array([y, upper, lower, 1.0], np.float32))  # hovering, not committed
        while pipe_collision(y, BIRD_X, upper, lower):  # BIRD_X: as if inside the pipe
            target = expert.act(np.array([y, upper, lower, 0.0], np.float32))
            y, v = bird_dynamics(y, v, target, 0.0)
            steps += 1
        needed.append(steps)
    return max(needed)
