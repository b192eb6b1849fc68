"""Action chunks: their length, how many actions of each are executed, and windowing.

numpy only, so the experts can use it without torch.
"""

from __future__ import annotations

import numpy as np

ACTION_CHUNK = 20   # actions per predicted chunk
EXECUTE_STEPS = 10  # receding horizon: execute this many actions of each chunk, then re-query


def window_chunks(ep_states: list, ep_actions: list, action_chunk: int = ACTION_CHUNK):
    """Cut one episode into (state, next `action_chunk` actions) training pairs.

    Pair i is (ep_states[i], ep_actions[i:i + action_chunk]); the last `action_chunk - 1`
    states have no full chunk and are dropped, so an episode of T steps gives
    max(T - action_chunk + 1, 0) pairs.

    Args:
        ep_states: T observations, each float32 (4,).
        ep_actions: T actions (floats), ep_actions[i] labels ep_states[i].
        action_chunk: chunk length.

    Returns:
        (states, actions): lists of (4,) arrays and of (action_chunk,) arrays.
    """
    states, actions = [], []
    for i in range(len(ep_states) - action_chunk + 1):
        states.append(ep_states[i])
        actions.append(ep_actions[i:i + action_chunk])
    return states, actions


def stack_pairs(states: list, actions: list, action_chunk: int = ACTION_CHUNK):
    """Stack windowed pairs into float32 arrays (N, 4) and (N, action_chunk), N may be 0."""
    return (np.asarray(states, dtype=np.float32).reshape(-1, 4),
            np.asarray(actions, dtype=np.float32).reshape(-1, action_chunk))
