"""Make the flat top-level modules importable from any working directory."""

import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(autouse=True)
def _seeded():
    """Every test starts from the same torch state and one thread, so results repeat."""
    torch.manual_seed(0)
    torch.set_num_threads(1)
