"""Shared helpers of the fast suite."""

import os

# The dynamics kernel is a numba ``prange`` loop. With the suite's tiny batches (1-8 episodes)
# thread start-up costs more than the work, and on a shared 2-core machine it is ~6x slower
# than one thread; results do not depend on the thread count. Set before numba is imported;
# export NUMBA_NUM_THREADS to override.
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

# Tiny networks: one thread is fastest and leaves the other core to whatever else runs.
torch.set_num_threads(1)

from covert_hunt.config import EnvConfig  # noqa: E402


@pytest.fixture
def cfg():
    return EnvConfig()


def random_actions(rng: np.random.Generator, batch: int, hunters: int):
    """Uniform normalised actions for a batch: (B, M, 2) hunters and (B, 2) target."""
    return rng.uniform(-1.0, 1.0, (batch, hunters, 2)), rng.uniform(-1.0, 1.0, (batch, 2))
