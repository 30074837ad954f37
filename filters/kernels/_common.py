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


def _landmark_terms(dx, dy, z0, z1, heading, a, b, cc, r00, r01, r11):
    """One landmark's EKF terms for the observation ``(z0, z1)`` (range [m], bearing
    [rad]) from a pose with heading ``heading`` [rad], the landmark at ``(dx, dy)`` [m]
    from it with covariance ``[[a, b], [b, cc]]``; the formulas of
    :class:`~filters.landmark_ekf.RangeBearingEKF`, term by term: the innovation ``(nu0,
    nu1)``, ``H_m``'s rows ``(h00, h01), (h10, h11)``, ``P = Sigma H_m^T`` ``(p00, p01,
    p10, p11)`` and ``S = H_m P + R`` ``(s00, s01, s11)``."""
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    nu0 = z0 - r
    nu1 = wrap(z1 - math.atan2(dy, dx) + heading)
    h00, h01 = dx / r, dy / r
    h10, h11 = -dy / q, dx / q
    p00 = a * h00 + b * h01
    p01 = a * h10 + b * h11
    p10 = b * h00 + cc * h01
    p11 = b * h10 + cc * h11
    s00 = h00 * p00 + h01 * p10 + r00
    s01 = h00 * p01 + h01 * p11 + r01
    s11 = h10 * p01 + h11 * p11 + r11
    return nu0, nu1, h00, h01, h10, h11, p00, p01, p10, p11, s00, s01, s11


def _posterior(mx, my, a, b, cc, nu0, nu1, p00, p01, p10, p11, s00, s01, s11):
    """The landmark ``N((mx, my), [[a, b], [b, cc]])`` after its update from
    :func:`landmark_terms`: ``(m0, m1, c00, c01, c11)``
    (:meth:`~filters.landmark_ekf.RangeBearingEKF.posterior`'s formulas)."""
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    k00 = p00 * i00 + p01 * i01
    k01 = p00 * i01 + p01 * i11
    k10 = p10 * i00 + p11 * i01
    k11 = p10 * i01 + p11 * i11
    return (mx + k00 * nu0 + k01 * nu1, my + k10 * nu0 + k11 * nu1,
            a - (k00 * p00 + k01 * p01), b - (k00 * p10 + k01 * p11),
            cc - (k10 * p10 + k11 * p11))


if AVAILABLE:
    landmark_terms = numba.njit(cache=True, inline="always")(_landmark_terms)
    posterior = numba.njit(cache=True, inline="always")(_posterior)
else:  # pragma: no cover
    landmark_terms, posterior = _landmark_terms, _posterior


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
