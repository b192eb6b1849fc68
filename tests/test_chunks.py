"""Chunk length, EXECUTE_STEPS and windowing (provided/chunks.py)."""

import numpy as np

from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS, stack_pairs, window_chunks


def test_the_receding_horizon_executes_part_of_each_chunk():
    assert 0 < EXECUTE_STEPS < ACTION_CHUNK


def test_window_chunks_drops_the_tail_and_handles_short_episodes():
    states, actions = window_chunks(list(range(25)), list(range(25)), 20)
    assert states == list(range(6)), "pair i starts at state i; the last 19 states have no chunk"
    assert actions[0] == list(range(20)) and actions[-1] == list(range(5, 25))
    assert window_chunks(list(range(20)), list(range(20)), 20) == ([0], [list(range(20))])
    assert window_chunks(list(range(5)), list(range(5)), 20) == ([], [])


def test_stack_pairs_gives_float32_arrays_of_the_chunk_length_even_when_empty():
    states, actions = stack_pairs([np.ones(4)] * 3, [np.arange(5)] * 3, action_chunk=5)
    assert states.shape == (3, 4) and actions.shape == (3, 5)
    assert states.dtype == actions.dtype == np.float32
    empty_states, empty_actions = stack_pairs(np.array([]), np.array([]))
    assert empty_states.shape == (0, 4) and empty_actions.shape == (0, ACTION_CHUNK)
