"""Scripted experts for FlappyBirdEnv and the expert demonstrations for Problems 1 and 2.

The expert steers by choosing a target height. Far from the next pipe it hovers at the
midpoint between the pipe's gaps. Once the pipe is closer than `commit_dist` it commits to
a gap and keeps it until the next pipe appears. On a double-gap pipe `Expert` commits to
the upper or lower gap *at random*, so the same state is labelled "go up" in some
demonstrations and "go down" in others: the data is multimodal.

`dagger.DeterministicExpert` shares all of this except the choice (it always takes gap 1).
numpy only: no torch here.
"""

from __future__ import annotations

import numpy as np

from provided.chunks import ACTION_CHUNK, stack_pairs, window_chunks
from env.flappy import DEFAULT_PIPE_SPEED, FlappyBirdEnv


class GapTrackingExpert:
    """What both experts share: noticing a new pipe, committing, and smoothing the target.

    Args:
        commit_dist: commit to a gap once the observed pipe distance (obs[3]) is below this.
            0.218 commits 27 steps before the pipe reaches the bird at the default speed
            (at step 211 for the first double-gap pipe, which reaches the bird at step 238:
            one step after the re-plan at step 210); the expert needs 23 steps to reach
            either gap, so it must commit by step 215. That is the lesson: a policy that
            averages the gaps in the chunk it plans at step 210 can commit at step 220 at
            the earliest, 5 steps too late, however decisive it is then.
        smoothing: EMA factor of the target (0 = no smoothing); keeps the actions smooth.
        seed: seed of the expert's own random generator (used by `Expert` only).
    """

    def __init__(self, commit_dist: float = 0.218, smoothing: float = 0.2, seed: int | None = 0):
        self.commit_dist = commit_dist
        self.smoothing = smoothing
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the pipe, the commitment and the EMA. Call at the start of every episode.

        Args:
            seed: if given, also reseed the expert's random generator.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._last_gap_sig = None   # (gap1_y, gap2_y) of the pipe we last saw
        self._committed_gap = None  # target height chosen for that pipe, once committed
        self._ema = None            # smoothed target

    def _track_pipe(self, obs) -> tuple[float, float, bool]:
        """Read an observation, forget the commitment if a new pipe appeared.

        Returns:
            (gap1_y, gap2_y, committed): the next pipe's gap centres as floats, and whether
            the pipe is close enough to commit to a gap.
        """
        _, gap1_y, gap2_y, dist = (float(x) for x in obs)
        gap_sig = (gap1_y, gap2_y)
        if gap_sig != self._last_gap_sig:
            self._last_gap_sig = gap_sig
            self._committed_gap = None
        return gap1_y, gap2_y, dist < self.commit_dist

    def _smooth_target(self, raw_target: float) -> float:
        """EMA-smooth the raw target height and clip it to the action range [0, 1]."""
        if self._ema is None:
            self._ema = raw_target
        else:
            self._ema = self.smoothing * self._ema + (1.0 - self.smoothing) * raw_target
        return min(max(self._ema, 0.0), 1.0)


class Expert(GapTrackingExpert):
    """The multimodal expert: on a double-gap pipe it picks gap 1 or gap 2 at random."""

    def act(self, obs) -> float:
        """Target height for observation `obs` (float32 (4,)), a float in [0, 1]."""
        gap1_y, gap2_y, committed = self._track_pipe(obs)
        if committed:
            if self._committed_gap is None:
                self._committed_gap = gap1_y if self.rng.random() < 0.5 else gap2_y
            raw_target = self._committed_gap
        else:
            raw_target = 0.5 * (gap1_y + gap2_y)
        return self._smooth_target(raw_target)


def collect_expert_data(difficulty: str, num_episodes: int, seed: int,
                        action_chunk: int = ACTION_CHUNK, pipe_speed: float = DEFAULT_PIPE_SPEED,
                        expert: GapTrackingExpert | None = None):
    """Roll the expert out and window every episode into training pairs.

    Episode `ep` runs on env seed `seed + ep`; the expert's own generator is seeded with
    `seed`, so the same arguments always give the same data.

    Args:
        difficulty: "easy" or "hard".
        num_episodes: number of episodes to roll out.
        seed: first env seed; also seeds the expert.
        action_chunk: chunk length.
        pipe_speed: the env's pipe speed.
        expert: the expert to roll out (default: a fresh `Expert(seed=seed)`).

    Returns:
        (states, actions): float32 (N, 4) and float32 (N, action_chunk).
    """
    expert = Expert(seed=seed) if expert is None else expert
    env = FlappyBirdEnv(difficulty, pipe_speed=pipe_speed)
    states, actions = [], []
    for ep in range(num_episodes):
        obs, _ = env.reset(seed=seed + ep)
        expert.reset()
        ep_states, ep_actions = [], []
        done = False
        while not done:
            action = expert.act(obs)
            ep_states.append(obs.copy())  # some envs reuse one observation buffer
            ep_actions.append(action)
            obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
            done = terminated or truncated
        ep_pairs = window_chunks(ep_states, ep_actions, action_chunk)
        states += ep_pairs[0]
        actions += ep_pairs[1]
    return stack_pairs(states, actions, action_chunk)
