"""Diagnostics of the hybrid filters' submap fusion against a simulator's truth.

What they measure, per fusion (:class:`FusionRecord`):

* the submap's **rigid offset** at export: the 3-dof NEES of the common error of the
  whole submap — the mean of its landmarks' position errors (2) and its pose's heading
  error (1) — from the matching projection of the exported covariance
  (:func:`rigid_offset_nees`). A joint NEES per dof over the ~60 dof of a submap cannot
  see a 2-3-dof overconfidence; this projection can;
* the local pose's own 3-dof NEES at export;
* the **global pose NEES just before and just after** the fusion (its jump), against the
  true pose at that step;
* the small-sample factor and the number of steps of the submap.

:func:`oracle_point` builds the linearisation point of an **oracle counterfactual**: the
fusion's Jacobians (HybridSLAM) or sigma points (UHS) taken at the true state
(:class:`filters.fusion.FusionForm`'s ``linearisation``), the innovations still from the
estimate — how much of an inconsistency the linearisation explains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uhs_gym.geometry import compose_point, compose_pose, inverse_pose, wrap_angle


def rigid_offset_projection(n_landmarks: int) -> np.ndarray:
    """``A (3, 3 + 2K)``: rows 0-1 the mean of the ``K`` landmarks' ``(x, y)`` [m] (the
    pose's position when ``K = 0``), row 2 the pose's heading [rad], for a state
    ``(x_v, l_1 .. l_K)``."""
    k = int(n_landmarks)
    if k < 0:
        raise ValueError(f"n_landmarks must be >= 0, got {n_landmarks!r}")
    a = np.zeros((3, 3 + 2 * k))
    if k:
        a[0, 3::2] = 1.0 / k
        a[1, 4::2] = 1.0 / k
    else:
        a[0, 0] = a[1, 1] = 1.0
    a[2, 2] = 1.0
    return a


def projected_nees(error: np.ndarray, cov: np.ndarray, a: np.ndarray) -> float:
    """NEES of the projection ``A e`` under ``A P A^T``: ``e^T A^T (A P A^T)^-1 A e``
    (``chi^2`` with ``rows(A)`` dof when ``e ~ N(0, P)``)."""
    error, cov, a = (np.asarray(v, dtype=float) for v in (error, cov, a))
    if error.ndim != 1 or cov.shape != (len(error), len(error)) or a.shape[1:] != error.shape:
        raise ValueError(f"error (n,), cov (n, n) and A (m, n) must agree, got "
                         f"{error.shape}, {cov.shape}, {a.shape}")
    d = a @ error
    return float(d @ np.linalg.solve(a @ cov @ a.T, d))


def submap_truth(start_pose: np.ndarray, end_pose: np.ndarray, landmarks: np.ndarray,
                 labels: np.ndarray) -> np.ndarray:
    """The true ``(x_v, l_1 .. l_K)`` of a submap started at the true ``start_pose``:
    the true end pose and the landmarks ``landmarks[labels]`` in the start's frame."""
    inv = inverse_pose(np.asarray(start_pose, dtype=float))
    rel = [compose_pose(inv, np.asarray(end_pose, dtype=float))]
    if len(labels):
        rel.append(compose_point(inv[None], landmarks[np.asarray(labels, dtype=int)]).ravel())
    return np.concatenate(rel)


def state_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``estimate - truth`` with the heading (index 2) wrapped."""
    d = np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float)
    d[2] = wrap_angle(d[2])
    return d


def rigid_offset_nees(x_l: np.ndarray, P_l: np.ndarray, truth: np.ndarray) -> float:
    """3-dof NEES of a submap's rigid offset (:func:`rigid_offset_projection`): the
    exported ``x_l (3 + 2K,)``, ``P_l`` against the true relative state ``truth``."""
    return projected_nees(state_error(x_l, truth), P_l,
                          rigid_offset_projection((len(x_l) - 3) // 2))


def pose_nees(mean: np.ndarray, cov: np.ndarray, true_pose: np.ndarray) -> float:
    """3-dof NEES of a pose estimate (heading wrapped)."""
    d = state_error(mean, true_pose)
    return float(d @ np.linalg.solve(cov, d))


def oracle_point(x_o: np.ndarray, landmarks_g: np.ndarray, x_v: np.ndarray,
                 landmarks_l: np.ndarray):
    """A linearisation point (:data:`filters.fusion.LinearisationPoint`) at the truth:
    the stack ``(x_o, m_1..m_M, x_v, l_1..l_K)`` of the true submap origin, the true
    global landmarks ``(M, 2)``, the true relative end pose and relative landmarks
    ``(K, 2)`` — the same at every call of one fusion."""
    stack = np.concatenate([x_o, np.ravel(landmarks_g), x_v, np.ravel(landmarks_l)])

    def point(z: np.ndarray, o: np.ndarray, pairs_cols: list) -> np.ndarray:
        return stack

    return point


@dataclass(frozen=True)
class FusionRecord:
    """One fusion: ``time`` [s], submap ``steps``, landmarks ``k``, the local filter's
    small-sample ``factor``, the submap's rigid-offset NEES (3 dof) and pose NEES (3 dof)
    at export, and the global pose NEES (3 dof) just before and just after."""

    time: float
    steps: int
    k: int
    factor: float
    offset_nees: float
    local_pose_nees: float
    nees_before: float
    nees_after: float

    @property
    def jump(self) -> float:
        """The fusion's change of the global pose NEES."""
        return self.nees_after - self.nees_before


def record_fusions(env, oracle: bool = False) -> list[FusionRecord]:
    """Wrap the hybrid filter of the belief env ``env`` (a
    :class:`filters.wrappers.SLAMBelief` over a simulated ``CarLikeSLAM``) so every
    fusion appends a :class:`FusionRecord` to the returned list (filled as the episode
    runs). ``oracle``: fuse with the Jacobians / sigma points at the true state
    (:func:`oracle_point`; known ids only, the labels must be the true landmark ids)."""
    filt = env.filter
    if not hasattr(filt, "fuse"):
        raise ValueError(f"record_fusions needs a hybrid filter, got {type(filt).__name__}")
    if oracle and filt.association != "known":
        raise ValueError(f"oracle fusion needs known ids (association 'known'), got "
                         f"{filt.association!r}")
    world = env.unwrapped.world
    records: list[FusionRecord] = []
    fuse, reset = filt.fuse, filt.reset
    start: list[np.ndarray] = []

    def recording_reset(*args, **kwargs):
        out = reset(*args, **kwargs)
        start[:] = [np.asarray(world.pose, dtype=float).copy()]
        return out

    def recording_fuse():
        true_now = np.asarray(world.pose, dtype=float).copy()
        origin = start[0]
        x_l, p_l, labels = filt.local.posterior_gaussian()
        truth = submap_truth(origin, true_now, world.landmarks, labels)
        before = filt.belief()
        factor = filt.local.spread_factor() if filt.local.spread_correction else 1.0
        form = filt.fusion
        if oracle:
            g = filt.global_
            point = oracle_point(origin, world.landmarks[g.ids.astype(int)], truth[:3],
                                 truth[3:].reshape(-1, 2))
            filt.fusion = type(form)(*([form.rule] if hasattr(form, "rule") else []),
                                     linearisation=point)
        try:
            res = fuse()
        finally:
            filt.fusion = form
        after = filt.belief()
        records.append(FusionRecord(
            time=filt.time, steps=int(before.counters.get("submap_steps", 0)),
            k=len(labels), factor=float(factor),
            offset_nees=rigid_offset_nees(x_l, p_l, truth),
            local_pose_nees=pose_nees(x_l[:3], p_l[:3, :3], truth[:3]),
            nees_before=pose_nees(before.pose_mean, before.pose_cov, true_now),
            nees_after=pose_nees(after.pose_mean, after.pose_cov, true_now)))
        start[:] = [true_now]
        return res

    filt.reset, filt.fuse = recording_reset, recording_fuse
    return records
