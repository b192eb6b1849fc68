"""The flappy-dagger environment. Importing this package registers
`flappy_dagger/FlappyBird-v0` with Gymnasium."""

import gymnasium as gym

from env.batch import FlappyBirdBatch
from env.flappy import DEFAULT_PIPE_SPEED, MAX_EPISODE_STEPS, FlappyBirdEnv

ENV_ID = "flappy_dagger/FlappyBird-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="env.flappy:FlappyBirdEnv",
                 max_episode_steps=MAX_EPISODE_STEPS)

__all__ = ["ENV_ID", "DEFAULT_PIPE_SPEED", "MAX_EPISODE_STEPS", "FlappyBirdBatch", "FlappyBirdEnv"]
