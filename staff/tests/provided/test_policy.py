"""The chunk-policy interface (provided/policy.py)."""

import numpy as np
import torch

from provided.policy import ChunkPolicy, predict_chunks


class Doubling(ChunkPolicy):
    """Chunks of 3: the state's first entry, twice it, three times it."""

    def predict(self, states):
        assert not torch.is_grad_enabled(), "policies are queried without gradients"
        return states[:, :1] * torch.arange(1, 4, dtype=torch.float32)


def test_get_action_chunk_answers_one_state_with_one_numpy_chunk():
    policy = Doubling()
    for state in (torch.tensor([0.1, 0.2, 0.3, 0.4]), torch.tensor([[0.1, 0.2, 0.3, 0.4]])):
        chunk = policy.get_action_chunk(state)
        assert isinstance(chunk, np.ndarray) and chunk.dtype == np.float32
        np.testing.assert_allclose(chunk, [0.1, 0.2, 0.3], rtol=1e-6)


def test_predict_chunks_queries_a_batch_of_numpy_states_at_once():
    states = np.array([[0.1, 0, 0, 0], [0.2, 0, 0, 0]], np.float32)
    chunks = predict_chunks(Doubling(), states, torch.device("cpu"))
    assert chunks.shape == (2, 3) and chunks.dtype == np.float32
    np.testing.assert_allclose(chunks[1], [0.2, 0.4, 0.6], rtol=1e-6)
