"""Scripted experts for FlappyBirdEnv and the expert demonstrations for Problems 1 and 2.

The expert steers by choosing a target height. Far from the next pipe it hovers at the
midpoint between the pipe's gaps. Once the pipe is closer than `commit_dist` it commits to
a gap and keeps it until the next pipe appears. On a double-gap pipe `Expert` commits to
the upper or lower gap *at random*, so the same state is labelled "go up" in some
demonstrations and "go down" in others: the data is multimodal.

`dagger.DeterministicExpert` shares all of this except the choice (it always takes gap 1).

In drift mode the action is a commanded vertical speed, not a height. There both experts
still choose the same smoothed target height, and `GapTrackingExpert` turns it into a speed
command as its last step, by feedback on the bird's height (`command="speed"`). So the
command is provided code, and `DeterministicExpert.act`'s one student line is the same in
every mode.
numpy only: no torch here.
"""

from __future__ import annotations

import numpy as np

from provided.chunks import ACTION_CHUNK, stack_pairs, window_chunks
from env.flappy import (ACTION_MEANING, DEFAULT_PIPE_SPEED, DRIFT_BALANCE_Y, DRIFT_INSTABILITY,
                        DRIFT_MAX_SPEED, FlappyBirdEnv)

# Drift mode's feedback: the expert wants to climb at SPEED_COMMAND_GAIN per unit of height
# error, softly capped, the controller that easy and hard build into the env
# (env.flappy.bird_dynamics) moved into the expert, and it also cancels the unstable air's
# push. Its net pull back to the target (0.2 against the air's 0.15 per step) is what a
# learner has to copy; one that learns only part of the height dependence falls.
SPEED_COMMAND_GAIN = 0.2     # desired vertical speed per unit of height error (1/step)
SPEED_COMMAND_CAP = 0.02     # soft limit on that desired speed (units/step)
COMMANDS = ("height", "speed")


def speed_command(target_y: float, bird_y: float) -> float:
    """Drift mode's action for steering from `bird_y` towards `target_y`, a float in [0, 1].

    The desired speed is proportional to the height error, softly capped at
    `SPEED_COMMAND_CAP` (a softsign: smooth, no `min`), minus the push of the unstable air
    at `bird_y`; the action that asks for it (see `env.flappy.drift_dynamics`) is clipped
    to [0, 1]. Holding still needs no clipping between heights 0.17 and 0.83 (both gap pairs
    lie inside); beyond them the air is stronger than any command and the bird is lost.
    """
    desired_v = SPEED_COMMAND_GAIN * (target_y - bird_y)
    desired_v = desired_v / (1.0 + abs(desired_v) / SPEED_COMMAND_CAP)
    desired_v -= DRIFT_INSTABILITY * (bird_y - DRIFT_BALANCE_Y)
    return min(max(0.5 + 0.5 * desired_v / DRIFT_MAX_SPEED, 0.0), 1.0)


class GapTrackingExpert:
    """What both experts share: noticing a new pipe, committing, and smoothing the target.

    Args:
        commit_dist: commit to a gap once the observed pipe distance (obs[3]) is below this.
            The lesson's timing rests on it (the staff's lesson test checks the lesson
            itself): a policy that averaged the gaps
            needs two re-plans between the expert's commitment and the last moment to turn
            from the midpoint to pick a gap, and gets at most one. Today the first
            double-gap pipe reaches the bird at step 238; 0.218 commits at step 211; from a
            hover at the midpoint the bird needs 18 steps to reach either gap, so step 220
            is the last moment to turn, and the one re-plan from step 211 to step 220 is at
            step 220.
        smoothing: EMA factor of the target (0 = no smoothing); keeps the actions smooth.
        seed: seed of the expert's own random generator (used by `Expert` only).
        command: what `act` returns: "height" (the smoothed target height; easy and hard)
            or "speed" (drift mode: `speed_command` from the smoothed target and the bird's
            height obs[0]). `env.flappy.ACTION_MEANING[difficulty]` names the right one.
    """

    def __init__(self, commit_dist: float = 0.218, smoothing: float = 0.2, seed: int | None = 0,
                 command: str = "height"):
        if command not in COMMANDS:
            raise ValueError(f"command must be one of {COMMANDS}, got {command!r}")
        self.command = command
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
        self._bird_y = None         # height in the last observation read

    def _track_pipe(self, obs) -> tuple[float, float, bool]:
        """Read an observation, forget the commitment if a new pipe appeared.

        Returns:
            (gap1_y, gap2_y, committed): the next pipe's gap centres as floats, and whether
            the pipe is close enough to commit to a gap.
        """
        bird_y, gap1_y, gap2_y, dist = (float(x) for x in obs)
        self._bird_y = bird_y  # for _smooth_target's speed command
        gap_sig = (gap1_y, gap2_y)
        if gap_sig != self._last_gap_sig:
            self._last_gap_sig = gap_sig
            self._committed_gap = None
        return gap1_y, gap2_y, dist < self.commit_dist

    def _smooth_target(self, raw_target: float) -> float:
        """EMA-smooth the raw target height and clip it to the action range [0, 1].

        With `command="speed"` the result is then turned into drift mode's speed command
        from the bird's height that the last `_track_pipe(obs)` read.
        """
        if self._ema is None:
            self._ema = raw_target
        else:
            self._ema = self.smoothing * self._ema + (1.0 - self.smoothing) * raw_target
        target = min(max(self._ema, 0.0), 1.0)
        if self.command == "speed":
            return speed_command(target, self._bird_y)
        return target


class Expert(GapTrackingExpert):
    """The multimodal expert: on a double-gap pipe it picks gap 1 or gap 2 at random."""

    def act(self, obs) -> float:
        """Action for observation `obs` (float32 (4,)), a float in [0, 1]: the target
        height, or with `command="speed"` the speed command towards it."""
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
        difficulty: "easy", "hard" or "drift".
        num_episodes: number of episodes to roll out.
        seed: first env seed; also seeds the expert.
        action_chunk: chunk length.
        pipe_speed: the env's pipe speed.
        expert: the expert to roll out (default: a fresh `Expert(seed=seed)` whose command
            suits `difficulty`).

    Returns:
        (states, actions): float32 (N, 4) and float32 (N, action_chunk).

    Raises:
        ValueError: `expert` outputs the wrong kind of action for `difficulty` (a height
            expert in drift mode would fly into the floor and teach that).
    """
    command = ACTION_MEANING[difficulty]
    expert = Expert(seed=seed, command=command) if expert is None else expert
    if expert.command != command:
        raise ValueError(f"{difficulty} mode's action is a {command}, but the expert outputs a "
                         f"{expert.command}; make it with command={command!r}")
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
