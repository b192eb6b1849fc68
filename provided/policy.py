"""What every chunk policy offers, so rollouts and the evaluator treat BC and flow alike."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class ChunkPolicy(nn.Module):
    """Base class: a policy that maps states to chunks of target heights.

    Subclasses implement `predict`. Both methods run without gradients.
    """

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        """Action chunks for a batch of states.

        Args:
            states: float32 (B, 4) on the policy's device.

        Returns:
            float32 (B, action_chunk), every entry in [0, 1].
        """
        raise NotImplementedError

    @torch.inference_mode()
    def get_action_chunk(self, state_tensor: torch.Tensor) -> np.ndarray:
        """The chunk for a batch of one.

        Args:
            state_tensor: float32 (1, 4) (or (4,)) on the policy's device.

        Returns:
            numpy float32 (action_chunk,).
        """
        return self.predict(state_tensor.reshape(1, -1))[0].float().cpu().numpy()


@torch.inference_mode()
def predict_chunks(policy: ChunkPolicy, states: np.ndarray, device: torch.device) -> np.ndarray:
    """Batched query used by the evaluator.

    Args:
        states: float32 (B, 4) numpy observations.

    Returns:
        numpy float32 (B, action_chunk).
    """
    states_t = torch.as_tensor(states, dtype=torch.float32, device=device)
    return policy.predict(states_t).float().cpu().numpy()
