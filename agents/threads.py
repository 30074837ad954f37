"""One thread per process for torch and BLAS: the matrices of a SLAM step and of a small
policy network are far too small for a thread pool to pay, and when vector-env workers
share the cores with the learner, idle-spinning pools cost several times the work."""

from __future__ import annotations

import importlib.util


def pin_threads(n: int | None = 1) -> None:
    """Limit torch (when installed), the BLAS/OpenMP pools (threadpoolctl) and the
    compiled particle kernels (numba, :func:`filters.kernels.set_threads`) to ``n``
    threads in this process; ``None`` leaves the libraries' defaults."""
    if n is None:
        return
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"threads must be an integer >= 1 or None, got {n!r}")
    if importlib.util.find_spec("threadpoolctl") is not None:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=n)
    from filters import kernels

    kernels.set_threads(n)
    if importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(n)
