"""Shared helpers of the fast suite."""

import numpy as np
import pytest
import torch

from covert_hunt.config import EnvConfig

# Tiny networks: one thread is fastest and leaves the other core to whatever else runs.
torch.set_num_threads(1)


@pytest.fixture
def cfg():
    return EnvConfig()


def random_actions(rng: np.random.Generator, batch: int, hunters: int):
    """Uniform normalised actions for a batch: (B, M, 2) hunters and (B, 2) target."""
    return rng.uniform(-1.0, 1.0, (batch, hunters, 2)), rng.uniform(-1.0, 1.0, (batch, 2))
