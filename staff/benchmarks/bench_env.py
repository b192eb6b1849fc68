"""Env and expert figures of the foundation issue. Prints them; asserts nothing.

    python -m staff.benchmarks.bench_env
"""

from __future__ import annotations

import time

import numpy as np

from staff.benchmarks import command_line
from dagger import DeterministicExpert
from env.flappy import DEFAULT_PIPE_SPEED, FIRST_PIPE_X, PIPE_SPACING, BIRD_RADIUS, BIRD_X, FlappyBirdEnv
from expert import Expert, collect_expert_data


def episode_lengths(difficulty: str, act, episodes: int, first_seed: int, reset=None) -> np.ndarray:
    env, lengths = FlappyBirdEnv(difficulty), []
    for ep in range(episodes):
        obs, _ = env.reset(seed=first_seed + ep)
        if reset:
            reset()
        t, done = 0, False
        while not done:
            obs, _, terminated, truncated, _ = env.step(np.array([act(obs)], np.float32))
            t, done = t + 1, terminated or truncated
        lengths.append(t)
    return np.array(lengths)


def main(argv=None) -> None:
    command_line("bench_env", __doc__).parse_args(argv)
    print("expert survival to 1000 steps, 200 episodes (seeds 50000-50199):")
    for name, cls in (("Expert", Expert), ("DeterministicExpert", DeterministicExpert)):
        for difficulty in ("easy", "hard"):
            expert = cls(seed=0)
            lengths = episode_lengths(difficulty, expert.act, 200, 50_000, expert.reset)
            print(f"  {name:20s} {difficulty}: {np.mean(lengths >= 1000):.1%} "
                  f"(min length {lengths.min()})")
    const = episode_lengths("hard", lambda obs: 0.5, 200, 50_000)
    arrival = (FIRST_PIPE_X + PIPE_SPACING - (BIRD_X + BIRD_RADIUS)) / DEFAULT_PIPE_SPEED
    print(f"constant 0.5 on hard: dies at step {const.min()}-{const.max()} in 200/200 episodes"
          if const.max() < 1000 else f"constant 0.5 survived {np.sum(const >= 1000)} episodes")
    print(f"first double-gap pipe reaches the bird at step {arrival:.0f}")

    env = FlappyBirdEnv("hard")
    env.reset(seed=0)
    action, steps = np.array([0.5], np.float32), 200_000
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    print(f"env step: {(time.perf_counter() - start) / steps * 1e6:.2f} us (incl. resets)")
    start = time.perf_counter()
    states, _ = collect_expert_data("hard", 100, seed=0)
    print(f"collect 100 expert episodes (hard): {time.perf_counter() - start:.2f} s, "
          f"{len(states)} windows")


if __name__ == "__main__":
    main()
