"""One knob for the threads a process computes with: torch's and the simulator kernel's (numba).

Parallel jobs (Ray workers, several processes on one machine) should each take 1; a process
alone on the machine may take every core. Without a call, numba uses every core and torch its
own default.
"""

from __future__ import annotations


def set_threads(n: int, torch: bool = True) -> None:
    """Let the vehicle-dynamics kernel, and torch unless ``torch=False``, use ``n`` threads."""
    import numba

    if n < 1:
        raise ValueError(f"threads must be >= 1, got {n}")
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    if torch:
        import torch as _torch

        _torch.set_num_threads(n)
