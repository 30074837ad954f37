"""What the compiled kernels share: numba (when importable), the jit settings, the one
angle-wrap helper they call, the backend names and the thread controls."""

from __future__ import annotations

import math

try:
    import numba
except ImportError:  # pragma: no cover - numba is a core dependency
    numba = None

LOG_2PI = math.log(2.0 * math.pi)
TWO_PI = 2.0 * math.pi
#: particles per block in the kernels that loop observations or slots outside particles
BLOCK = 64
#: whether the compiled backend can run here
AVAILABLE = numba is not None
BACKENDS = ("numba", "numpy")


def jit(fn, parallel: bool):
    """``fn`` compiled: no fastmath (IEEE arithmetic, the numpy reference's), cached on
    disk, the GIL released; ``parallel``: its ``prange`` loops on numba's threads."""
    return numba.njit(cache=True, parallel=parallel, fastmath=False, nogil=True)(fn)


def _wrap(a: float) -> float:
    """``uhs_gym.geometry.wrap_angle`` on a scalar: ``(a + pi) mod 2 pi - pi``."""
    return (a + math.pi) % TWO_PI - math.pi  # Python's float modulo, as numpy's


#: the kernels' angle wrap (compiled and inlined where numba is here)
wrap = numba.njit(cache=True, inline="always")(_wrap) if AVAILABLE else _wrap


def check_backend(backend: str) -> str:
    """``backend`` checked: one of :data:`BACKENDS`, and numba importable for
    ``"numba"``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "numba" and not AVAILABLE:
        raise ValueError("backend='numba' needs numba (pip install numba); "
                         "backend='numpy' runs without it")
    return backend


def set_threads(n: int) -> int:
    """Run the parallel kernels on ``n`` threads (at most numba's pool,
    ``NUMBA_NUM_THREADS``, fixed when numba starts); returns the number set. Results do
    not depend on it."""
    if not AVAILABLE:
        return 1
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def use_parallel(n: int) -> bool:
    """Whether a kernel over ``n`` particles runs on numba's threads: more than one is
    set (``numba.set_num_threads``) and ``n`` is large enough to pay for starting them."""
    return AVAILABLE and numba.get_num_threads() > 1 and n >= 2000
