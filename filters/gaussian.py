"""Shared machinery of the Gaussian (EKF/UKF) SLAM filters.

The state is ``x = (x_v, m_1, ..., m_M)``: the robot pose (3) and M landmarks (2 each),
with joint covariance ``P``. Both live in preallocated buffers that grow geometrically,
so adding a landmark never reallocates per step. Subclasses provide the prediction,
the correction of associated observations and the initialisation of new landmarks;
association (known ids, gated nearest neighbour, JCBB) and bookkeeping live here.
"""

from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np
from scipy.linalg.blas import dgemm
from scipy.linalg.lapack import dpotrf, dtrtrs

from filters.association import (
    NEW,
    REJECT,
    jcbb,
    nearest_neighbour,
    nis_matrix,
)
from filters.base import Belief, SLAMFilter
from filters.footprint import SensorFootprint
from filters.logodds import LogOdds
from filters.tracks import Tracks, TrackSettings
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.sensor import observe_with_jacobians
from uhs_gym.validation import check_int, check_positive, check_range


def block_diag_repeat(block: np.ndarray, k: int) -> np.ndarray:
    """``blockdiag(block, ..., block)`` with ``k`` copies of a 2x2 block, ``(2k, 2k)``."""
    out = np.zeros((k, 2, k, 2))
    idx = np.arange(k)
    out[idx, :, idx, :] = block
    return out.reshape(2 * k, 2 * k)


def unique_slots(slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(slots, return_inverse=True)``, short-cut when already distinct."""
    if len(set(slots.tolist())) == len(slots):
        return slots, np.arange(len(slots))
    return np.unique(slots, return_inverse=True)


class GaussianSLAM(SLAMFilter):
    """Base of :class:`~filters.EKFSLAM` and :class:`~filters.UKFSLAM`.

    Options (keyword arguments; ranges are checked, a value outside raises a
    ``ValueError``):
        association: ``"known"``, ``"nn"`` (gated nearest neighbour) or ``"jcbb"``.
        gate_accept: NIS below which an observation may be associated (chi-square, 2 dof;
            default 4.0 as in the classic simulator; in (0, 1e6], ``gate_new`` in
            [gate_accept, 1e6]).
        gate_new: NIS above which (to every landmark) an observation starts a new landmark
            (default 25.0); observations between the gates are rejected as ambiguous.
        jcbb_confidence, jcbb_max_nodes: JCBB's joint chi-square confidence in (0, 1) and
            its search budget per group of ambiguous observations (1 to 1e7 nodes).
        max_range: landmarks predicted beyond this range [m] (in (0, 1e4]) are not
            association candidates (default: no limit); with ``fov_deg`` [deg] (in
            (0, 360], default 360) it is
            the footprint inside which an unseen landmark counts as negative evidence.
        max_detections: the laser's detections per scan (``K_max``, in [1, 10000]): a
            scan that holds this many reported only the nearest, so the footprint of
            the negative evidence ends at the farthest of them
            (:func:`~filters.association.footprint_range`; default: no limit).
        track_management: new landmarks start tentative and are confirmed after
            ``confirm_hits`` associations within ``confirm_window`` scans, else deleted;
            an existence log-odds (``logodds_hit``/``logodds_miss`` per scan, clamped at
            ``logodds_max``) deletes landmarks that fall below ``logodds_min``
            (:mod:`filters.tracks`). Default: on for unknown association, off for known
            ids. Only confirmed landmarks are in the belief; :attr:`x` and :attr:`P`
            hold the tentative ones too.
    """

    supported_associations = ("known", "nn", "jcbb")

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 motion_noise=None, sensor_noise=None,
                 association: str = "known", gate_accept: float = 4.0, gate_new: float = 25.0,
                 jcbb_confidence: float = 0.99, jcbb_max_nodes: int = 2000,
                 max_range: float | None = None, fov_deg: float = 360.0,
                 max_detections: int | None = None, track_management: bool | None = None,
                 confirm_hits: int = 2, confirm_window: int = 10, logodds_hit: float = 1.0,
                 logodds_miss: float = 0.6, logodds_min: float = -1.5,
                 logodds_max: float = 4.0) -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, association,
                         motion_noise=motion_noise, sensor_noise=sensor_noise)
        check_positive("gate_accept", gate_accept, maximum=1e6)
        check_range("gate_new", gate_new, gate_accept, 1e6)
        check_range("jcbb_confidence", jcbb_confidence, 0.0, 1.0, low_open=True, high_open=True)
        check_int("jcbb_max_nodes", jcbb_max_nodes, minimum=1, maximum=10**7)
        self.footprint = SensorFootprint(max_range, fov_deg, max_detections)
        self.gate_accept = float(gate_accept)
        self.gate_new = float(gate_new)
        self.jcbb_confidence = float(jcbb_confidence)
        self.jcbb_max_nodes = int(jcbb_max_nodes)
        if track_management is not None and not isinstance(track_management, (bool, np.bool_)):
            raise ValueError(f"track_management must be True, False or None, "
                             f"got {track_management!r}")
        self.track_management = (association != "known") if track_management is None \
            else bool(track_management)
        self.track_settings = TrackSettings(
            confirm_hits, confirm_window,
            LogOdds(logodds_hit, logodds_miss, logodds_min, logodds_max))

    # ------------------------------------------------------------------ state

    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        self._x = pose0.copy()
        self._P = cov0.copy()
        self._ids = np.empty(0, dtype=np.int64)
        self._slot: dict[int, int] = {}
        self._next_id = 0
        self._since_symmetrise = 0
        self.tracks = Tracks(self.track_settings)
        self.counters["deleted"] = 0

    @property
    def n(self) -> int:
        """State dimension ``3 + 2M``."""
        return self._x.shape[0]

    @property
    def x(self) -> np.ndarray:
        """State mean ``(3 + 2M,)`` (the filter's own array; do not modify)."""
        return self._x

    @property
    def P(self) -> np.ndarray:
        """Joint covariance ``(3 + 2M, 3 + 2M)`` (the filter's own array; do not modify)."""
        return self._P

    @property
    def n_landmarks(self) -> int:
        return (self.n - 3) // 2

    @property
    def ids(self) -> np.ndarray:
        """Landmark ids ``(M,)`` in state order (a copy)."""
        return self._ids.copy()

    @property
    def next_id(self) -> int:
        """The id the next new landmark gets under unknown association."""
        return self._next_id

    def _append(self, means: np.ndarray, p_new: np.ndarray, p_cross: np.ndarray,
                ids: np.ndarray) -> None:
        """Add landmarks ``means (k, 2)`` with covariance ``p_new (2k, 2k)`` and
        cross-covariance ``p_cross (2k, n)`` with the current state.

        ``P`` is kept as one C-contiguous array so that the update can run BLAS in place;
        growing it copies O(n^2), which happens only on steps that map new landmarks.
        """
        k = means.shape[0]
        n = self.n
        x = np.empty(n + 2 * k)
        x[:n] = self._x
        x[n:] = means.ravel()
        P = np.empty((n + 2 * k, n + 2 * k))
        P[:n, :n] = self._P
        P[n:, :n] = p_cross
        P[:n, n:] = p_cross.T
        P[n:, n:] = 0.5 * (p_new + p_new.T)
        m0 = self.n_landmarks
        for off, lid in enumerate(ids.tolist()):
            self._slot[int(lid)] = m0 + off
        self._ids = np.concatenate([self._ids, ids.astype(np.int64)])
        self._x, self._P = x, P
        self.tracks.add(k)

    def _delete(self, remove: np.ndarray) -> None:
        """Remove the landmarks where ``remove (M,)`` is true: their rows and columns of
        ``x`` and ``P`` (one O(n^2) copy), ids and track state."""
        keep = ~remove
        cols = self._cols(np.flatnonzero(keep))
        self._x = self._x[cols]
        self._P = np.ascontiguousarray(self._P[np.ix_(cols, cols)])
        self._ids = self._ids[keep]
        self._slot = {int(lid): i for i, lid in enumerate(self._ids.tolist())}
        self.tracks.keep(keep)
        self.counters["deleted"] += int(remove.sum())

    def set_state(self, x: np.ndarray, P: np.ndarray, ids: np.ndarray,
                  next_id: int | None = None) -> None:
        """Replace the whole state: mean ``x (3 + 2M,)``, covariance ``P`` and landmark
        ``ids (M,)`` (what the hybrid filters' fusion produces); ``next_id`` moves the
        id counter of unknown association (it never moves back). Validated first: on a
        ``ValueError`` the filter is unchanged."""
        self._require_reset()
        x = np.asarray(x, dtype=float)
        n = x.shape[0] if x.ndim == 1 else -1
        P = np.asarray(P, dtype=float)
        ids = np.asarray(ids)
        if n < 3 or (n - 3) % 2 or P.shape != (n, n) or ids.shape != ((n - 3) // 2,):
            raise ValueError(f"inconsistent state: x {x.shape}, P {P.shape}, ids {ids.shape}; "
                             "need x (3 + 2M,), P (3 + 2M, 3 + 2M), ids (M,)")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ValueError("x and P must be finite")
        if np.unique(ids).size != ids.size:
            raise ValueError(f"ids must be distinct, got {ids.tolist()}")
        if next_id is not None and (isinstance(next_id, bool) or int(next_id) != next_id):
            raise ValueError(f"next_id must be an integer or None, got {next_id!r}")
        self._x = x.copy()
        self._P = np.ascontiguousarray(0.5 * (P + P.T))
        self._ids = ids.astype(np.int64).copy()
        self._slot = {int(lid): i for i, lid in enumerate(self._ids.tolist())}
        if next_id is not None:
            self._next_id = max(self._next_id, int(next_id))
        # a replaced state comes confirmed (e.g. a fused submap, whose particles managed
        # their own landmarks' existence)
        self.tracks = Tracks(self.track_settings)
        self.tracks.add(len(self._ids), confirmed=True)

    def _cols(self, slots: np.ndarray) -> np.ndarray:
        """State indices of the pose and of the landmarks at ``slots``."""
        lm = (3 + 2 * np.asarray(slots, dtype=np.int64))[:, None] + np.arange(2)
        return np.concatenate([np.arange(3), lm.ravel()])

    def _apply_gain(self, nu: np.ndarray, s: np.ndarray, p_xz: np.ndarray) -> None:
        """Kalman update ``x += K nu``, ``P -= K S K^T`` with ``K = P_xz S^-1``, in O(n^2 k):
        ``W = P_xz L^-T`` with ``S = L L^T``, so ``K nu = W (L^-1 nu)`` and
        ``K S K^T = W W^T`` — no n x n products, no Joseph form."""
        chol, info = dpotrf(0.5 * (s + s.T), lower=1, clean=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"innovation covariance is not positive definite "
                                        f"(LAPACK dpotrf info={info})")
        # one triangular solve for [P_xz^T | nu]: W^T = L^-1 P_xz^T (2k, n), v = L^-1 nu
        rhs = np.empty((nu.shape[0], p_xz.shape[0] + 1), order="F")
        rhs[:, :-1] = p_xz.T
        rhs[:, -1] = nu
        sol, info = dtrtrs(chol, rhs, lower=1, overwrite_b=1)
        wt, v = sol[:, :-1], sol[:, -1]
        self._x += v @ wt
        self._x[2] = wrap_angle(self._x[2])
        # P -= W W^T in place: P is symmetric, so its C-ordered buffer is also P^T in
        # Fortran order and dgemm can overwrite it without a temporary.
        out = dgemm(-1.0, wt, wt, beta=1.0, c=self._P.T, trans_a=1, overwrite_c=1)
        if not np.shares_memory(out, self._P):  # pragma: no cover - BLAS declined in place
            self._P = np.ascontiguousarray(out.T)
        self._since_symmetrise += 1
        if self._since_symmetrise >= 64:
            # gemm sums (i, j) and (j, i) in different orders: wash out the round-off drift
            self._P += self._P.T
            self._P *= 0.5
            self._since_symmetrise = 0
        self.last_innovation = (nu, s)

    # ------------------------------------------------------------------ association

    def _candidates(self) -> np.ndarray:
        m = self.n_landmarks
        if m == 0 or self.max_range is None:
            return np.arange(m)
        lm = self.x[3:].reshape(m, 2)
        d = np.hypot(lm[:, 0] - self.x[0], lm[:, 1] - self.x[1])
        return np.flatnonzero(d <= self.max_range * 1.2 + 5.0)

    def _linearised(self, cand: np.ndarray):
        """Predicted observations, Jacobians and innovation covariances of candidates."""
        x, P = self.x, self.P
        lm = x[3:].reshape(-1, 2)[cand]
        zhat, hv, hm = observe_with_jacobians(x[:3], lm)
        cols = 3 + 2 * cand
        pvm = np.stack([P[:3, cols], P[:3, cols + 1]], axis=-1).transpose(1, 0, 2)  # (C,3,2)
        pmm = np.empty((len(cand), 2, 2))
        pmm[:, 0, 0] = P[cols, cols]
        pmm[:, 0, 1] = P[cols, cols + 1]
        pmm[:, 1, 0] = P[cols + 1, cols]
        pmm[:, 1, 1] = P[cols + 1, cols + 1]
        cross = hv @ pvm @ np.swapaxes(hm, 1, 2)
        s = (hv @ P[:3, :3] @ np.swapaxes(hv, 1, 2) + cross + np.swapaxes(cross, 1, 2)
             + hm @ pmm @ np.swapaxes(hm, 1, 2) + self.sensor_noise_cov)
        return zhat, hv, hm, s

    def _associate_unknown(self, z: np.ndarray) -> np.ndarray:
        """Assignment per observation: a landmark slot, NEW or REJECT."""
        cand = self._candidates()
        if cand.size == 0:
            return np.full(len(z), NEW, dtype=np.int64)
        zhat, hv, hm, s = self._linearised(cand)
        nu = z[:, None, :] - zhat[None, :, :]
        nu[..., 1] = wrap_angle(nu[..., 1])
        nis = nis_matrix(nu, s)
        self._near = cand[np.any(nis < self.gate_new, axis=0)]
        if self.association == "nn":
            local = nearest_neighbour(nis, self.gate_accept, self.gate_new)
        else:
            P = self.P
            r = self.sensor_noise_cov

            def joint_nis(pairs):
                obs = [i for i, _ in pairs]
                cj = [j for _, j in pairs]
                uniq, inv = np.unique(cj, return_inverse=True)
                cols = self._cols(cand[uniq])
                p = len(pairs)
                h = np.zeros((2 * p, cols.size))
                for row, (jj, u) in enumerate(zip(cj, inv, strict=True)):
                    h[2 * row: 2 * row + 2, :3] = hv[jj]
                    h[2 * row: 2 * row + 2, 3 + 2 * u: 5 + 2 * u] = hm[jj]
                ss = h @ P[np.ix_(cols, cols)] @ h.T + np.kron(np.eye(p), r)
                v = nu[obs, cj].ravel()
                return float(v @ np.linalg.solve(ss, v))

            local = jcbb(nis, joint_nis, self.gate_new, self.jcbb_confidence,
                         self.jcbb_max_nodes)
        out = local.copy()
        hit = local >= 0
        out[hit] = cand[local[hit]]
        return out

    # ------------------------------------------------------------------ update

    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        k = len(z)
        self.last_association = np.full(k, -1, dtype=np.int64)
        self.last_innovation = None
        self._near = np.empty(0, dtype=np.int64)
        if k == 0:
            self._account_scan(np.empty(0, dtype=np.int64), 0, z)
            return
        m_before = self.n_landmarks
        if self.association == "known":
            assign = np.full(k, REJECT, dtype=np.int64)
            for i, lid in enumerate(ids.tolist()):
                if lid < 0:
                    continue
                slot = self._slot.get(lid)
                assign[i] = NEW if slot is None else slot
            new_ids = ids[assign == NEW]
            # the same new id twice in one scan: initialise from the first, use the rest later
            if new_ids.size != np.unique(new_ids).size:
                _, first = np.unique(new_ids, return_index=True)
                new_pos = np.flatnonzero(assign == NEW)
                dup = np.setdiff1d(np.arange(new_pos.size), first)
                assign[new_pos[dup]] = REJECT
                new_ids = ids[assign == NEW]
        else:
            assign = self._associate_unknown(z)
            n_new = int(np.sum(assign == NEW))
            new_ids = np.arange(self._next_id, self._next_id + n_new, dtype=np.int64)
        matched = assign >= 0
        if matched.any():
            self._correct(z[matched], assign[matched])
            self.last_association[matched] = self._ids[assign[matched]]
        is_new = assign == NEW
        if is_new.any():
            self._initialise(z[is_new], new_ids)
            self.last_association[is_new] = new_ids
            if self.association != "known":
                self._next_id += int(is_new.sum())
        self.counters["associated"] += int(matched.sum())
        self.counters["new_landmarks"] += int(is_new.sum())
        self.counters["rejected"] += int(np.sum(assign == REJECT))
        self._account_scan(assign[matched], m_before, z)

    def _account_scan(self, matched_slots: np.ndarray, m_before: int, z: np.ndarray) -> None:
        """Track management after the scan ``z``: hits for the associated landmarks,
        misses for those predicted in its footprint with no observation near them (NIS
        below ``gate_new``), then deletion of the expired and the improbable."""
        if not self.track_management or not self.n_landmarks:
            return
        m = self.n_landmarks
        associated = np.zeros(m, dtype=bool)
        associated[matched_slots] = True
        missed = self._in_footprint(self.footprint.evidence_range(z))
        missed[m_before:] = False  # created by this scan
        missed[associated] = False
        missed[self._near] = False  # an ambiguous observation may have been it
        remove = self.tracks.scan_done(associated, missed)
        if remove.any():
            self._delete(remove)

    def _in_footprint(self, max_range: float | None) -> np.ndarray:
        """``(M,)``: landmarks the laser should see from the current pose estimate,
        within ``max_range`` [m] (``None``: unlimited) and the field of view."""
        x = self.x
        lm = x[3:].reshape(-1, 2)
        dx, dy = lm[:, 0] - x[0], lm[:, 1] - x[1]
        inside = np.ones(len(lm), dtype=bool)
        if max_range is not None:
            inside &= dx * dx + dy * dy <= max_range**2
        if self.half_fov < math.pi:
            inside &= np.abs(wrap_angle(np.arctan2(dy, dx) - x[2])) <= self.half_fov
        return inside

    @abstractmethod
    def _correct(self, z: np.ndarray, slots: np.ndarray) -> None:
        """Update with observations ``z (k, 2)`` of the landmarks at ``slots (k,)``."""

    @abstractmethod
    def _initialise(self, z: np.ndarray, ids: np.ndarray) -> None:
        """Add landmarks from observations ``z (k, 2)`` under labels ``ids (k,)``."""

    # ------------------------------------------------------------------ belief

    def landmark_blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """Landmark means ``(M, 2)`` and marginal covariances ``(M, 2, 2)`` (copies)."""
        m = self.n_landmarks
        P = self.P
        cols = 3 + 2 * np.arange(m)
        covs = np.empty((m, 2, 2))
        covs[:, 0, 0] = P[cols, cols]
        covs[:, 0, 1] = P[cols, cols + 1]
        covs[:, 1, 0] = P[cols + 1, cols]
        covs[:, 1, 1] = P[cols + 1, cols + 1]
        return self.x[3:].reshape(m, 2).copy(), covs

    def belief(self, joint: bool = True) -> Belief:
        self._require_reset()
        means, covs = self.landmark_blocks()
        ids = self._ids.copy()
        counters = dict(self.counters)
        joint_cov = self.P.copy() if joint else None
        if self.track_management:
            ok = self.tracks.confirmed
            counters["tentative"] = int(np.sum(~ok))
            if not ok.all():  # tentative landmarks are not part of the estimate
                means, covs, ids = means[ok], covs[ok], ids[ok]
                cols = self._cols(np.flatnonzero(ok))
                joint_cov = self.P[np.ix_(cols, cols)] if joint else None
        return Belief(pose_mean=self.x[:3].copy(), pose_cov=self.P[:3, :3].copy(),
                      landmark_ids=ids, landmark_means=means, landmark_covs=covs,
                      joint_cov=joint_cov, counters=counters)

    def _belief(self) -> Belief:
        return self.belief()

    def symmetry_error(self) -> float:
        """``max |P - P^T|`` — a diagnostic (round-off level, washed out every 64 updates)."""
        return float(np.max(np.abs(self.P - self.P.T)))
