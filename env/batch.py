"""FlappyBirdBatch: many FlappyBirdEnv episodes stepped at once with numpy.

The evaluator runs 100 episodes of 1000 steps. Stepping 100 Python envs costs ~100x the
numpy call overhead of stepping one batch, so evaluation uses this class. It calls the same
physics functions as `FlappyBirdEnv` and draws pipes from one generator per episode seeded
exactly as `FlappyBirdEnv.reset(seed=...)` seeds its own, so episode `i` here is
bit-for-bit the episode that `FlappyBirdEnv` plays with `seeds[i]`.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding

from env.flappy import (DEFAULT_PIPE_SPEED, DIFFICULTIES, DOUBLE_GAP_PIPE, FIRST_PIPE_X,
                        MAX_EPISODE_STEPS, OFF_SCREEN, PIPE_SPACING, SINGLE_GAP_PIPE, SURVIVED,
                        draw_gaps, draw_start, hits_pipe, off_screen, pipe_distance,
                        pipe_passed, plan_heights, step_dynamics)


class FlappyBirdBatch:
    """A batch of independent episodes with no auto-reset: finished episodes stay finished.

    Args:
        difficulty: "easy", "hard" or "drift".
        seeds: one int seed per episode, length N.
        pipe_speed: units per step, as in `FlappyBirdEnv`.

    Attributes:
        done: bool (N,), True once an episode terminated or was truncated.
        steps: int64 (N,), the episode lengths so far (frozen once done).
        pipes_passed: int64 (N,).
        ends: int8 (N,), how each episode ended (env.flappy.ENDS): SURVIVED until it
            crashes, then DOUBLE_GAP_PIPE, SINGLE_GAP_PIPE or OFF_SCREEN.
    """

    def __init__(self, difficulty: str, seeds, pipe_speed: float = DEFAULT_PIPE_SPEED):
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"difficulty must be one of {DIFFICULTIES}, got {difficulty!r}")
        self.difficulty = difficulty
        self.pipe_speed = float(pipe_speed)
        self._dynamics = step_dynamics(difficulty)
        # seeding.np_random is what gym.Env.reset(seed=...) uses, so the draws match.
        self._rngs = [seeding.np_random(int(seed))[0] for seed in seeds]
        bird_y, gap1_y, gap2_y, gusts = zip(*(draw_start(rng, difficulty) for rng in self._rngs))
        n = len(self._rngs)
        self.bird_y = np.array(bird_y)
        self.bird_v = np.zeros(n)
        self.gap1_y = np.array(gap1_y)
        self.gap2_y = np.array(gap2_y)
        self._gusts = np.array(gusts).reshape(n, MAX_EPISODE_STEPS)  # (N, steps)
        self.pipe_x = np.full(n, FIRST_PIPE_X)
        # The pipe just passed, still on screen behind the bird; only drawn by frame().
        self.prev_pipe_x = np.full(n, np.nan)
        self.prev_gaps = np.full((n, 2), np.nan)
        self.steps = np.zeros(n, dtype=np.int64)
        self.pipes_passed = np.zeros(n, dtype=np.int64)
        self.done = np.zeros(n, dtype=bool)
        self.ends = np.full(n, SURVIVED, dtype=np.int8)

    def obs(self) -> np.ndarray:
        """The current observations, float32 (N, 4), in `FlappyBirdEnv`'s order."""
        columns = (self.bird_y, self.gap1_y, self.gap2_y, pipe_distance(self.pipe_x))
        return np.stack(columns, axis=1).astype(np.float32)

    def step(self, actions: np.ndarray) -> None:
        """Advance every unfinished episode by one step.

        Args:
            actions: float (N,), the actions (target heights, or drift mode's speed
                commands); entries of finished episodes are ignored. Clipped to [0, 1]
                like `FlappyBirdEnv`'s actions.
        """
        live = ~self.done
        actions = np.clip(np.asarray(actions, dtype=np.float64), 0.0, 1.0)
        # Finished episodes read a clamped index; their result is discarded below anyway.
        step_index = np.minimum(self.steps, MAX_EPISODE_STEPS - 1)
        gust = self._gusts[np.arange(len(self.steps)), step_index]
        new_y, new_v = self._dynamics(self.bird_y, self.bird_v, actions, gust)
        self.bird_y = np.where(live, new_y, self.bird_y)
        self.bird_v = np.where(live, new_v, self.bird_v)
        self.pipe_x = np.where(live, self.pipe_x - self.pipe_speed, self.pipe_x)
        self.prev_pipe_x = np.where(live, self.prev_pipe_x - self.pipe_speed, self.prev_pipe_x)
        hit = hits_pipe(self.bird_y, self.pipe_x, self.gap1_y, self.gap2_y) & live
        crashed = hit | (off_screen(self.bird_y) & live)
        if crashed.any():
            # Why they crashed, in array operations over the batch like the rest of this
            # step (it runs 1000 times an episode: a loop over episodes would outcost it).
            pipe_kind = np.where(self.gap1_y != self.gap2_y, DOUBLE_GAP_PIPE, SINGLE_GAP_PIPE)
            self.ends[crashed] = np.where(hit, pipe_kind, OFF_SCREEN)[crashed]
        # New pipes appear rarely (every ~150 steps), so a Python loop here is cheap.
        for i in np.flatnonzero(pipe_passed(self.pipe_x) & live):
            self.prev_pipe_x[i], self.prev_gaps[i] = self.pipe_x[i], (self.gap1_y[i], self.gap2_y[i])
            self.pipes_passed[i] += 1
            self.pipe_x[i] += PIPE_SPACING
            self.gap1_y[i], self.gap2_y[i] = draw_gaps(self._rngs[i], self.difficulty,
                                                       int(self.pipes_passed[i]))
        self.steps += live
        self.done |= crashed | (self.steps >= MAX_EPISODE_STEPS)

    def frame(self, i: int, plan=None) -> np.ndarray:
        """Episode `i` drawn like `FlappyBirdEnv.render()`, uint8 (H, W, 3).

        Args:
            plan: optional actions (T,) the policy executes next, drawn ahead of the bird
                as the heights they aim at (drift mode: the path they would fly).
        """
        from env.render import draw_frame  # lazy, like FlappyBirdEnv.render

        pipes = [(self.pipe_x[i], (self.gap1_y[i], self.gap2_y[i]))]
        if not np.isnan(self.prev_pipe_x[i]):
            pipes.append((self.prev_pipe_x[i], tuple(self.prev_gaps[i])))
        if plan is not None:
            plan = plan_heights(self.difficulty, self.bird_y[i], self.bird_v[i], plan)
        return draw_frame(self.bird_y[i], pipes, plan)
