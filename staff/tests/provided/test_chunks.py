"""Chunk length, EXECUTE_STEPS and windowing (provided/chunks.py)."""

import numpy as np
import torch

from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS, stack_pairs, window_chunks
from provided.evaluation import rollout_batch
from provided.policy import ChunkPolicy


class Ramp(ChunkPolicy):
    """Chunks 0.4, 0.41, ...: each entry says where in its chunk it is. Records its queries."""

    def __init__(self):
        super().__init__()
        self.queries = 0

    def predict(self, states):
        self.queries += 1
        return 0.4 + 0.01 * torch.arange(ACTION_CHUNK, dtype=torch.float32).expand(len(states), -1)


def test_the_receding_horizon_executes_part_of_each_chunk():
    policy, executed = Ramp(), []

    def on_step(batch, live, chunks, k):
        assert chunks.shape == (1, ACTION_CHUNK)
        executed.append((int(batch.steps[0]), k, float(chunks[0, k])))

    length = int(rollout_batch(policy, "hard", [0], on_step=on_step)[0])
    assert 0 < EXECUTE_STEPS < ACTION_CHUNK, "part of each chunk, not all of it"
    assert length > 2 * ACTION_CHUNK and len(executed) == length
    # Step t executes entry t % EXECUTE_STEPS of the chunk queried at the last multiple of
    # EXECUTE_STEPS: the first EXECUTE_STEPS entries of every chunk, then a new query.
    assert [k for _, k, _ in executed] == [t % EXECUTE_STEPS for t, _, _ in executed]
    assert [t for t, _, _ in executed] == list(range(length))
    assert all(abs(action - (0.4 + 0.01 * k)) < 1e-6 for _, k, action in executed)
    assert policy.queries == -(-length // EXECUTE_STEPS)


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
