"""Compiled (numba) kernels of the particle filters' hot loops, one pass over particles.

Each kernel computes what a numpy expression of :mod:`filters.fastslam` or
:mod:`filters.existence` computes — the same formulas, term by term (those of
:class:`filters.landmark_ekf.RangeBearingEKF`) — without the ``(N, C)`` temporaries: a
particle's candidates are scored, tested and chosen in registers. The numpy code stays
the reference (``backend="numpy"``); the tests run both on seeded episodes and require
the same results. Loops over particles are ``prange`` loops, each particle's work
independent of the others', so any thread count gives the same result; a kernel
compiled with ``parallel=True`` runs them on numba's threads
(``numba.set_num_threads``), the serial build on one. Compiled once per machine and
cached (``cache=True``).

Modules: :mod:`~filters.kernels.association`, :mod:`~filters.kernels.landmarks`,
:mod:`~filters.kernels.merge`, :mod:`~filters.kernels.motion`,
:mod:`~filters.kernels.proposal`, :mod:`~filters.kernels.tree`; what they share in
``filters.kernels._common``.
"""

from filters.kernels._common import (
    AVAILABLE,
    BACKENDS,
    check_backend,
    set_threads,
    use_parallel,
    wrap,
)
from filters.kernels.association import first_free, ml_choose, prune_limit, slot_candidates
from filters.kernels.landmarks import update_landmarks, weigh_known
from filters.kernels.merge import merge_pairs
from filters.kernels.motion import move
from filters.kernels.proposal import (
    condition_rows,
    control_rates,
    draw_poses,
    predict_proposal,
    weigh_propose,
)
from filters.kernels.tree import (
    compact_leaves,
    pool_put,
    pool_take,
    remap_nodes,
    tree_gather,
    tree_own,
)

if AVAILABLE:
    from filters.kernels.association import ml_choose_parallel, ml_choose_serial
    from filters.kernels.landmarks import slot_bounds
    from filters.kernels.merge import touched_boxes

__all__ = ["AVAILABLE", "BACKENDS", "check_backend", "condition_rows", "control_rates",
           "draw_poses", "first_free", "merge_pairs", "ml_choose", "move",
           "predict_proposal", "prune_limit", "set_threads", "slot_bounds",
           "slot_candidates", "touched_boxes", "tree_gather", "tree_own", "pool_put",
           "pool_take", "compact_leaves", "remap_nodes",
           "update_landmarks", "use_parallel", "wrap",
           "weigh_known", "weigh_propose", "ml_choose_parallel", "ml_choose_serial"]
