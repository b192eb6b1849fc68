"""The lesson, run: the real methods at today's settings, and what their episodes did.

`python -m pytest -m lesson` (staff/tests/test_lesson.py) trains and evaluates the
runs of `RUNS` as main.py does (experiments/methods.py's `train_and_evaluate`, default
settings, 100 held-out episodes each) and checks the lesson's four legs on how each
episode ended (the results rows' "ends", env.flappy.ENDS):

- BC regression (bc_reg) on hard mode mostly dies at double-gap pipes, on every seed;
- BC regression on easy mode, single gaps only, survives;
- DAgger climbs from the wall (its round 1, BC on its own demonstrations, ends most
  episodes at double-gap pipes) to the expert's level (its last round survives);
- flow matching (bc_flow) survives hard mode.

No measured mean is read, so a knob's change that keeps the lesson passes however the
figures move. A leg that fails says what the runs did and why (`explanation`): which knobs
differ from those the bands were measured under (provided/measured_bands.py, named by
their homes in experiments/knobs.py), and how the first double-gap pipe's timing (`Timing`)
moved with them: a policy that averages the gaps needs two re-plans between the expert's
commitment and the last moment to turn, and the homework's timing gives it one.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass

import numpy as np

from env.flappy import (BIRD_X, DEFAULT_PIPE_SPEED, DOUBLE_GAP_CENTRES, DOUBLE_GAP_PIPE, ENDS,
                        SURVIVED, FlappyBirdEnv, bird_dynamics, double_gap_arrivals,
                        pipe_collision)
from expert import GapTrackingExpert
from experiments.health import WALL_STEPS  # "at one step", as the health checks say it
from experiments.knobs import changed_knobs

# The runs the legs read: (method, env, training seeds). Seeds 0-2 of BC and DAgger on hard,
# where seeds differ most (bc_reg 241 / 340 / 264 today); one seed where every seed
# survives (bc_reg easy and bc_flow hard: 1000 and 992-1000 on seeds 0-2). 53-85 s of CPU
# on the 2-core development machine, 77-105 s wall at load 2-5 (staff/benchmarks/README.md).
RUNS = (("bc_flow", "hard", (0,)), ("dagger", "hard", (0, 1, 2)), ("bc_reg", "hard", (0, 1, 2)),
        ("bc_reg", "easy", (0,)))
# "Mostly" and "survives", in shares of one evaluation's episodes: at least this share ends
# at a double-gap pipe, or survives all MAX_EPISODE_STEPS. Measured on seeds 0-2, 100
# episodes (staff/benchmarks/README.md, "The lesson's test, against real runs"): today bc_reg hard
# puts 97-100% at double-gap pipes, and DAgger's last round, bc_reg easy and bc_flow survive
# in 99-100%; where the lesson broke, BC put 83% (EXECUTE_STEPS 5, seed 1), 87% (commit_dist
# x 1.5, seed 2) and 89% (five times the gusts, seed 2) at double-gap pipes, and with the
# pipes at 0.006 DAgger's last round survived in 49-78%.
MOST = 0.9
# DAgger's round 1 is BC on DAgger's own 20 demonstrations: it starts at the wall when more
# than this share of its episodes end at a double-gap pipe (98-100% today; 83% on seed 1
# with chunks of 16 executing 8, where DAgger still climbs to 1000 on every seed).
AT_THE_WALL = 0.5


def _train(job: tuple) -> tuple[tuple, list[dict]]:
    """One run in a worker process (top level, so that it pickles): job is (method, env,
    seed); one torch thread, as main.py's default, so each row is main.py's row."""
    from experiments.methods import train_and_evaluate  # torch: only the workers need it
    from provided.seeds import seed_everything
    from provided.settings import Run, settings_for

    method, env, seed = job
    seed_everything(seed, 1)
    return job, train_and_evaluate(Run(method, settings_for(method, {}, env), env, seed=seed))


def lesson_runs(workers: int = 2) -> dict:
    """Every run of `RUNS`, in a pool of `workers` processes ("spawn", safe with torch).

    Returns:
        {(method, env): {seed: rows}}, rows as `train_and_evaluate` returns them (one per
        DAgger round), each with its episodes' "lengths" and "ends".
    """
    jobs = [(method, env, seed) for method, env, seeds in RUNS for seed in seeds]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        done = dict(pool.imap_unordered(_train, jobs))
    return {(method, env): {seed: done[(method, env, seed)] for seed in seeds}
            for method, env, seeds in RUNS}


def ending(row: dict, env: str = "hard") -> str:
    """How one evaluation's episodes ended, in words: "mean 340: 97 of 100 at a double-gap
    pipe (41 at the first), 3 survived"."""
    ends, lengths = np.array(row["ends"]), np.array(row["lengths"])
    n, at_double = len(ends), ends == DOUBLE_GAP_PIPE
    first = double_gap_arrivals(env)[:1]
    at_first = int((at_double & (np.abs(lengths - first[0]) <= WALL_STEPS)).sum()) if first else 0
    others = {ENDS[e]: int((ends == e).sum()) for e in np.unique(ends)
              if e not in (DOUBLE_GAP_PIPE, SURVIVED)}
    return (f"mean {row['mean']:.0f}: {int(at_double.sum())} of {n} at a double-gap pipe "
            f"({at_first} at the first), {int((ends == SURVIVED).sum())} survived"
            + "".join(f", {count} at {where}" for where, count in others.items()))


def share(row: dict, end: int) -> float:
    """The share of one evaluation's episodes that ended as `end` (env.flappy.ENDS)."""
    return float(np.mean(np.array(row["ends"]) == end))


def bc_dies_at_double_gaps(runs: dict) -> list[str]:
    """What breaks the first leg: the bc_reg hard seeds where fewer than MOST of the
    episodes end at a double-gap pipe ([] if the leg holds)."""
    return [f"bc_reg hard seed {seed}: {ending(rows[-1])}"
            for seed, rows in runs[("bc_reg", "hard")].items()
            if share(rows[-1], DOUBLE_GAP_PIPE) < MOST]


def survives(runs: dict, method: str, env: str) -> list[str]:
    """What breaks a survival leg: the seeds of `method` on `env` whose (last) evaluation
    has fewer than MOST of its episodes surviving."""
    return [f"{method} {env} seed {seed}: {ending(rows[-1], env)}"
            for seed, rows in runs[(method, env)].items() if share(rows[-1], SURVIVED) < MOST]


def dagger_climbs(runs: dict) -> list[str]:
    """What breaks DAgger's leg: the seeds whose round 1 (BC on its demonstrations) does
    not start at the wall (AT_THE_WALL), or whose last round does not survive (MOST)."""
    broken = []
    for seed, rows in runs[("dagger", "hard")].items():
        means = " -> ".join(f"{row['mean']:.0f}" for row in rows)
        if share(rows[0], DOUBLE_GAP_PIPE) <= AT_THE_WALL:
            broken.append(f"dagger hard seed {seed} ({means}): round 1, BC on its "
                          f"demonstrations, did not start at the wall: {ending(rows[0])}")
        if share(rows[-1], SURVIVED) < MOST:
            broken.append(f"dagger hard seed {seed} ({means}): round {len(rows)} did not "
                          f"reach the expert's level: {ending(rows[-1])}")
    return broken


def explanation() -> str:
    """Why a leg may have broken, for its message: the knobs that differ from those the bands
    were measured under, and the first double-gap pipe's timing then and now."""
    from experiments.knobs import conditions  # the record's own reading of the knobs
    from provided.measured_bands import MEASURED_WITH

    changed = changed_knobs(MEASURED_WITH, conditions())
    then = timing(MEASURED_WITH["env.flappy.DEFAULT_PIPE_SPEED"],
                  MEASURED_WITH["provided.chunks.EXECUTE_STEPS"],
                  MEASURED_WITH["GapTrackingExpert"]["commit_dist"])
    now = timing()
    knobs = ("the knobs that differ from those the bands were measured under "
             "(provided/measured_bands.py): " + "; ".join(changed)) if changed else \
        "no knob differs from those the bands were measured under"
    if (then.commit, then.replans) == (now.commit, now.replans):
        moved = (f"The commitment and the re-plans are those of the recorded pipe speed, "
                 f"EXECUTE_STEPS and commit_dist ({now.words()}): the cause is another of the "
                 f"knobs above")
    else:
        moved = (f"The timing moved: under the recorded pipe speed, EXECUTE_STEPS and "
                 f"commit_dist {then.words()}; now {now.words()}. A policy that averages the "
                 f"gaps needs two re-plans in that window (the first tilts the bird off the "
                 f"midpoint, the second steers into the nearer gap); it had "
                 f"{len(then.replans)} and has {len(now.replans)}"
                 + (" (as many: the wall stands, and what broke is another leg's)"
                    if len(then.replans) == len(now.replans) else ""))
    return f"{knobs}. {moved}. Change the knob back, or retune the knobs together"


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


def timing(pipe_speed: float = DEFAULT_PIPE_SPEED, execute_steps: int | None = None,
           commit_dist: float | None = None) -> Timing:
    """The `Timing` of hard mode's first double-gap pipe at this pipe speed, re-plan
    interval (the evaluator's, EXECUTE_STEPS unless `replanning` changed it) and commit
    distance (the experts' default), with today's gaps and physics."""
    from provided import evaluation  # the evaluator's interval, as `replanning` sets it

    arrival, commit = _first_double_pipe(pipe_speed, commit_dist)
    return Timing(arrival, commit, _steps_to_reach_a_gap(),
                  evaluation.EXECUTE_STEPS if execute_steps is None else execute_steps)


def _first_double_pipe(pipe_speed: float, commit_dist: float | None) -> tuple[int, int]:
    """(arrival, commit) of hard mode's first double-gap pipe, flying the midpoint."""
    env = FlappyBirdEnv("hard", pipe_speed)
    commit_dist = GapTrackingExpert().commit_dist if commit_dist is None else commit_dist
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
