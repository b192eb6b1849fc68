"""Draw a FlappyBirdEnv frame as an RGB uint8 array with numpy only (no window, no pygame)."""

from __future__ import annotations

import numpy as np

from env.flappy import BIRD_RADIUS, BIRD_X, GAP_HALF_HEIGHT, PIPE_WIDTH

FRAME_SIZE = 256                      # pixels per screen unit, width and height
SKY = np.array([135, 206, 235], np.uint8)
PIPE = np.array([60, 160, 60], np.uint8)
BIRD = np.array([250, 200, 30], np.uint8)
PLAN = np.array([255, 255, 255], np.uint8)  # white, not red: the GIF's red marks a crash
# The plan's dots, one per step still to execute, left to right ahead of the bird. Not at
# the x the bird will reach at that step: the pipes move 1.3 pixels a step, and dots that
# close merge into a bar.
PLAN_DOT_SPACING = 6 / FRAME_SIZE     # screen units between two dots (6 pixels)
PLAN_DOT_RADIUS = 2 / FRAME_SIZE      # screen units (2 pixels)

# Pixel-centre coordinates in screen units, y pointing up (row 0 is the top of the screen).
_X = (np.arange(FRAME_SIZE) + 0.5) / FRAME_SIZE
_Y = 1.0 - (np.arange(FRAME_SIZE) + 0.5) / FRAME_SIZE


def draw_frame(bird_y: float, pipes, plan=None) -> np.ndarray:
    """Draw one frame.

    Args:
        bird_y: the bird's height.
        pipes: iterable of (pipe_x, (gap1_y, gap2_y)) for every pipe to draw.
        plan: optional float array (T,) of heights, one per step the policy will still
            execute before it re-plans (FlappyBirdBatch.frame: the heights it aims at; in
            drift mode the path its commands fly), drawn as dots ahead of the bird,
            PLAN_DOT_SPACING apart.

    Returns:
        uint8 array of shape (FRAME_SIZE, FRAME_SIZE, 3).
    """
    frame = np.empty((FRAME_SIZE, FRAME_SIZE, 3), np.uint8)
    frame[:] = SKY
    for pipe_x, (gap1_y, gap2_y) in pipes:
        cols = (_X >= pipe_x) & (_X <= pipe_x + PIPE_WIDTH)
        open_rows = (np.abs(_Y - gap1_y) <= GAP_HALF_HEIGHT) | (np.abs(_Y - gap2_y) <= GAP_HALF_HEIGHT)
        frame[np.ix_(~open_rows, cols)] = PIPE
    if plan is not None:
        for k, target_y in enumerate(plan):
            _disc(frame, BIRD_X + BIRD_RADIUS + (k + 1) * PLAN_DOT_SPACING, float(target_y),
                  PLAN_DOT_RADIUS, PLAN)
    _disc(frame, BIRD_X, bird_y, BIRD_RADIUS, BIRD)
    return frame


def _disc(frame: np.ndarray, x: float, y: float, radius: float, colour: np.ndarray) -> None:
    inside = (_X[None, :] - x) ** 2 + (_Y[:, None] - y) ** 2 <= radius ** 2
    frame[inside] = colour
