"""``BatchedEKFSLAM``: B EKF-SLAM filters with known association in stacked arrays.

The same filter as :class:`~filters.EKFSLAM` with ``association="known"`` (the same
prediction, batch update, landmark initialisation, state order and symmetrisation
schedule), run for B independent envs at once: the states live in arrays ``x (B, n)``
and ``P (B, n, n)`` padded to a capacity of ``n = 3 + 2 C`` landmarks, and each step
works on the leading block that holds the most landmarks any filter has mapped, so an
early, small map costs little. Filter ``i`` gives :class:`~filters.EKFSLAM`'s
estimate to round-off (the tests hold it to 1e-9).
"""

from __future__ import annotations

import numpy as np

from filters.ekf import EKFSLAM
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.sensor import (
    inverse_observe,
    inverse_observe_jacobians,
    observe_with_jacobians,
)
from uhs_gym.models.vehicle import motion, motion_jacobians
from uhs_gym.validation import check_int

#: updates between two symmetrisations of ``P`` (as :class:`~filters.EKFSLAM`)
SYMMETRISE_EVERY = 64


def _shear(fx: np.ndarray) -> bool:
    """Whether every ``F_x (B, 3, 3)`` is the identity but its first two rows' last column
    (the car-like and unicycle models' motion Jacobians)."""
    return bool(np.all(fx[:, :, :2] == np.eye(3)[:, :2]) and np.all(fx[:, 2, 2] == 1.0))


class BatchedEKFSLAM:
    """``num_envs`` EKF-SLAM filters, configured as ``like`` (an :class:`EKFSLAM` with
    known association and no track management: its vehicle, ``Q``, ``R`` and noise
    means), each holding up to ``capacity`` landmarks with ids in ``[0, capacity)``.

    Per-filter results: :attr:`pose` ``(B, 3)``, :attr:`pose_cov` ``(B, 3, 3)``,
    :attr:`n_landmarks` ``(B,)``, :meth:`landmarks` (means ``(B, C, 2)``, covariances
    ``(B, C, 2, 2)`` and ids ``(B, C)``, in each filter's state order, padded),
    :attr:`x` and :attr:`P` (the padded states; do not modify).

    Example:
        >>> import numpy as np
        >>> from filters import EKFSLAM
        >>> from filters.batched_ekf import BatchedEKFSLAM
        >>> f = BatchedEKFSLAM(2, capacity=10, like=EKFSLAM())
        >>> for i in range(2):
        ...     f.reset(i, np.zeros(3))
        >>> f.predict(np.array([[2.0, 0.1], [1.0, 0.0]]), 0.025)
        >>> z = np.array([[[10.0, 0.3]], [[5.0, -0.2]]])
        >>> f.update(z, ids=np.array([[7], [3]]), valid=np.ones((2, 1), bool))
        >>> f.n_landmarks.tolist()
        [1, 1]
    """

    def __init__(self, num_envs: int, capacity: int, like: EKFSLAM) -> None:
        self.num_envs = check_int("num_envs", num_envs, minimum=1, maximum=100_000)
        self.capacity = check_int("capacity", capacity, minimum=0, maximum=100_000)
        if not isinstance(like, EKFSLAM):
            raise ValueError(f"like must be an EKFSLAM, got {like!r}")
        if like.association != "known" or like.track_management:
            raise ValueError("the batched EKF runs known association without track "
                             f"management; got association={like.association!r}, "
                             f"track_management={like.track_management}")
        self.vehicle = like.vehicle
        self.motion_noise_cov = like.motion_noise_cov.copy()
        self.sensor_noise_cov = like.sensor_noise_cov.copy()
        self._u_shift = like.motion_noise_mean.copy() if like._shift_u else None
        self._z_shift = like.sensor_noise_mean.copy() if like._shift_z else None
        b, n = self.num_envs, 3 + 2 * self.capacity
        self.x = np.zeros((b, n))
        self.P = np.zeros((b, n, n))
        self.n_landmarks = np.zeros(b, dtype=np.int64)
        self.slot_of = np.full((b, self.capacity), -1, dtype=np.int64)  # id -> slot
        self.ids = np.full((b, self.capacity), -1, dtype=np.int64)      # slot -> id
        self.updates = np.zeros(b, dtype=np.int64)
        self._since_symmetrise = np.zeros(b, dtype=np.int64)
        #: ``(B, K)``: the id each observation of the last update was associated with
        #: (or started), -1 for clutter, padding and filters without a scan
        self.last_association = np.full((b, 0), -1, dtype=np.int64)

    @property
    def pose(self) -> np.ndarray:
        return self.x[:, :3]

    @property
    def pose_cov(self) -> np.ndarray:
        return self.P[:, :3, :3]

    def _width(self, rows: np.ndarray | None = None) -> int:
        m = self.n_landmarks if rows is None else self.n_landmarks[rows]
        return 3 + 2 * int(m.max(initial=0))

    def reset(self, index: int, pose0: np.ndarray) -> None:
        """Start filter ``index`` at ``pose0`` (3,) with zero covariance."""
        w = self._width(np.array([index]))
        self.x[index, :w] = 0.0
        self.x[index, :3] = pose0
        self.P[index, :w, :w] = 0.0
        m = int(self.n_landmarks[index])
        if m:
            self.slot_of[index, self.ids[index, :m]] = -1
        self.ids[index] = -1
        self.n_landmarks[index] = 0
        self.updates[index] = 0
        self._since_symmetrise[index] = 0

    # ------------------------------------------------------------------ predict

    def predict(self, u: np.ndarray, dt: float, active: np.ndarray | None = None) -> None:
        """Propagate the filters where ``active (B,)`` is true with measured controls
        ``u (B, 2)`` ``(v_e [m/s], alpha [rad])`` over ``dt`` [s]."""
        every = active is None or bool(np.all(active))
        idx = slice(None) if every else np.flatnonzero(active)
        if not every and idx.size == 0:
            return
        u = np.asarray(u, dtype=float)[idx]
        if self._u_shift is not None:
            u = u - self._u_shift
        pose = self.x[idx, :3]
        fx, fu = motion_jacobians(pose, u, dt, self.vehicle)
        new = motion(pose, u, dt, self.vehicle)
        P = self.P
        pvv = fx @ P[idx, :3, :3] @ np.swapaxes(fx, 1, 2) \
            + fu @ self.motion_noise_cov @ np.swapaxes(fu, 1, 2)
        w = self._width(None if every else idx)
        if w > 3:
            if every and _shear(fx):
                # F_x = I + e_x (a, b, 0)^T-like shear: F_x M = M with rows 0, 1 plus a, b
                # times row 2 — two in-place axpys instead of a batched 3 x 3 product
                block = P[:, :3, 3:w]
                block[:, 0] += fx[:, 0, 2, None] * block[:, 2]
                block[:, 1] += fx[:, 1, 2, None] * block[:, 2]
                P[:, 3:w, :3] = np.swapaxes(block, 1, 2)
            else:
                pvm = fx @ P[idx, :3, 3:w]
                P[idx, :3, 3:w] = pvm
                P[idx, 3:w, :3] = np.swapaxes(pvm, 1, 2)
        P[idx, :3, :3] = 0.5 * (pvv + np.swapaxes(pvv, 1, 2))
        self.x[idx, :3] = new

    # ------------------------------------------------------------------ update

    def update(self, z: np.ndarray, ids: np.ndarray, valid: np.ndarray) -> None:
        """One scan per filter: observations ``z (B, K, 2)`` (range [m], bearing [rad])
        with true landmark ids ``ids (B, K)``; ``valid (B, K)`` marks the real ones (a
        row with none is not an update). Negative ids (clutter) are ignored; an id seen
        for the first time starts a landmark (the first of repeated new ids)."""
        z = np.array(z, dtype=float)
        ids = np.asarray(ids).astype(np.int64)
        valid = np.asarray(valid, dtype=bool)
        b, k = valid.shape
        rows = np.flatnonzero(valid.any(axis=1))
        if self._z_shift is not None:
            z = z - self._z_shift
        z[..., 1] = wrap_angle(z[..., 1])
        if rows.size == 0:
            self.last_association = np.full((b, k), -1, dtype=np.int64)
            return
        self.updates[rows] += 1
        z, ids, valid = z[rows], ids[rows], valid[rows]
        if np.any(ids[valid] >= self.capacity):
            raise ValueError(f"ids must be below the capacity {self.capacity}, got "
                             f"{int(ids[valid].max())}")
        usable = valid & (ids >= 0)
        slot = np.where(usable, self.slot_of[rows[:, None], np.maximum(ids, 0)], -1)
        matched = usable & (slot >= 0)
        new = usable & (slot < 0)
        # the same new id twice in one scan: the first starts the landmark, the rest wait
        same = (ids[:, :, None] == ids[:, None, :]) & new[:, :, None] & new[:, None, :]
        earlier = np.tril(np.ones((k, k), dtype=bool), -1)
        new &= ~np.any(same & earlier[None], axis=2)
        assoc = np.where(matched, ids, -1)
        assoc = np.where(new, ids, assoc)
        if matched.any():
            # filters with maps of similar size together: each group works at its own width
            for g in self._groups(self.n_landmarks[rows]):
                self._correct(rows[g], z[g], slot[g], matched[g])
        if new.any():
            self._initialise(rows, z, ids, new)
        self.last_association = np.full((b, k), -1, dtype=np.int64)
        self.last_association[rows] = assoc

    @staticmethod
    def _groups(m: np.ndarray, ratio: float = 1.3, least: int | None = None
                ) -> list[np.ndarray]:
        """Indices of ``m`` (landmark counts) in groups of similar counts: sorted, a new
        group starts where the count passes ``ratio`` times the group's first (and the
        group holds ``least`` already, default a quarter of the filters and at least 8),
        so the padding to a group's largest map stays small and the groups few."""
        if least is None:
            least = max(8, len(m) // 4)
        order = np.argsort(m, kind="stable")
        groups, start = [], 0
        ms = m[order]
        for i in range(1, len(order)):
            if i - start >= least and 3 + 2 * ms[i] > ratio * (3 + 2 * ms[start]):
                groups.append(order[start:i])
                start = i
        groups.append(order[start:])
        return groups

    def _compact(self, mask: np.ndarray):
        """Per row, the columns of ``mask (R, K)`` moved to the front: ``(order (R, k),
        present (R, k))`` with ``k`` the most any row has."""
        order = np.argsort(~mask, axis=1, kind="stable")
        kk = int(mask.sum(axis=1).max())
        order = order[:, :kk]
        return order, np.take_along_axis(mask, order, axis=1)

    def _correct(self, rows: np.ndarray, z: np.ndarray, slot: np.ndarray,
                 matched: np.ndarray) -> None:
        """The batch update of :meth:`EKFSLAM._correct` for the matched observations."""
        keep = matched.any(axis=1)
        if not keep.any():  # a group of filters that only start landmarks this scan
            return
        rows, z, slot, matched = rows[keep], z[keep], slot[keep], matched[keep]
        order, present = self._compact(matched)
        z = np.take_along_axis(z, order[:, :, None], axis=1)
        slot = np.where(present, np.take_along_axis(slot, order, axis=1), 0)
        r, k = present.shape
        w = self._width(rows)
        x = self.x[rows, :w]
        pose = x[:, :3]
        lcol = 3 + 2 * slot  # (R, k) first state column of each observed landmark
        ri = np.arange(r)[:, None]
        lm = np.stack([x[ri, lcol], x[ri, lcol + 1]], axis=-1)
        # padding: a landmark 1 m ahead keeps the Jacobians finite; its rows are zeroed
        lm = np.where(present[:, :, None], lm, pose[:, None, :2] + (1.0, 0.0))
        zhat, hv, hm = observe_with_jacobians(pose[:, None, :], lm)
        hv = hv * present[:, :, None, None]
        hm = hm * present[:, :, None, None]
        # P_xz^T (R, 2k, w) = hv P[pose, :] + hm P[landmark, :] (P is symmetric)
        Pm = self.P
        p_pose = Pm[rows, :3, :w]
        cols = (lcol[:, :, None] + np.arange(2)).reshape(r, 2 * k)
        p_l = Pm[rows[:, None], cols, :w].reshape(r, k, 2, w)
        pxz_t = hv.reshape(r, 2 * k, 3) @ p_pose + (hm @ p_l).reshape(r, 2 * k, w)
        # S = H P_xz + R: the pose columns and each observation's landmark columns
        s = hv.reshape(r, 2 * k, 3) @ np.swapaxes(pxz_t[:, :, :3], 1, 2)
        rows_l = np.swapaxes(np.take_along_axis(pxz_t, cols[:, None, :], axis=2), 1, 2)
        s += (hm @ rows_l.reshape(r, k, 2, 2 * k)).reshape(r, 2 * k, 2 * k)
        eye = np.arange(k)
        blocks = np.where(present[:, :, None, None], self.sensor_noise_cov, np.eye(2))
        s4 = s.reshape(r, k, 2, k, 2)
        s4[:, eye, :, eye, :] += np.swapaxes(blocks, 0, 1)
        nu = z - zhat
        nu[..., 1] = wrap_angle(nu[..., 1])
        nu = np.where(present[:, :, None], nu, 0.0).reshape(r, 2 * k)
        chol = np.linalg.cholesky(0.5 * (s + np.swapaxes(s, 1, 2)))
        # W^T = L^-1 P_xz^T and v = L^-1 nu (L is small: 2k x 2k; its inverse is cheap)
        linv = np.linalg.inv(chol)
        wt = linv @ pxz_t
        v = (linv @ nu[:, :, None])[:, :, 0]
        x = x + (v[:, None, :] @ wt)[:, 0, :]
        x[:, 2] = wrap_angle(x[:, 2])
        self.x[rows, :w] = x
        # P -= W W^T, the O(n^2 k) step, each filter over its own n (maps differ in size)
        self._since_symmetrise[rows] += 1
        sym = self._since_symmetrise[rows] >= SYMMETRISE_EVERY
        self._since_symmetrise[rows[sym]] = 0
        widths = 3 + 2 * self.n_landmarks[rows]
        for j, (i, n, sy) in enumerate(zip(rows.tolist(), widths.tolist(), sym.tolist(),
                                           strict=True)):
            wj = wt[j, :, :n]
            pj = Pm[i, :n, :n]
            pj -= wj.T @ wj
            if sy:  # wash out the round-off asymmetry, as EKFSLAM does
                pj[...] = 0.5 * (pj + pj.T)

    def _initialise(self, rows: np.ndarray, z: np.ndarray, ids: np.ndarray,
                    new: np.ndarray) -> None:
        """:meth:`EKFSLAM._initialise` for the new observations, appended in order."""
        keep = new.any(axis=1)
        rows, z, ids, new = rows[keep], z[keep], ids[keep], new[keep]
        order, present = self._compact(new)
        z = np.take_along_axis(z, order[:, :, None], axis=1)
        ids = np.take_along_axis(ids, order, axis=1)
        z = np.where(present[:, :, None], z, (1.0, 0.0))
        r, k = present.shape
        m0 = self.n_landmarks[rows]
        w_old = self._width(rows)
        pose = self.x[rows, :3]
        means = inverse_observe(pose[:, None, :], z)
        gx, gz = inverse_observe_jacobians(pose[:, None, :], z)
        gx = gx * present[:, :, None, None]
        g = gx.reshape(r, 2 * k, 3)
        p_cross = g @ self.P[rows, :3, :w_old]  # (R, 2k, w_old)
        p_new = p_cross[:, :, :3] @ np.swapaxes(g, 1, 2)
        p4 = p_new.reshape(r, k, 2, k, 2)
        eye = np.arange(k)
        p4[:, eye, :, eye, :] += np.swapaxes(gz @ self.sensor_noise_cov @ np.swapaxes(gz, 2, 3),
                                             0, 1)
        p_new = 0.5 * (p_new + np.swapaxes(p_new, 1, 2))
        # scatter the present entries: landmark j of row b goes to slot m0[b] + j
        rb, jj = np.nonzero(present)
        bi = rows[rb]
        tgt = m0[rb] + jj
        c0 = 3 + 2 * tgt
        self.x[bi, c0] = means[rb, jj, 0]
        self.x[bi, c0 + 1] = means[rb, jj, 1]
        for c in range(2):
            self.P[bi, c0 + c, :w_old] = p_cross[rb, 2 * jj + c]
            self.P[bi, :w_old, c0 + c] = p_cross[rb, 2 * jj + c]
        # the new-new blocks: every present pair (j, l) of a row
        br, bj, bl = np.nonzero(present[:, :, None] & present[:, None, :])
        for c in range(2):
            for d in range(2):
                self.P[rows[br], 3 + 2 * (m0[br] + bj) + c, 3 + 2 * (m0[br] + bl) + d] = \
                    p_new[br, 2 * bj + c, 2 * bl + d]
        self.ids[bi, tgt] = ids[rb, jj]
        self.slot_of[bi, ids[rb, jj]] = tgt
        self.n_landmarks[rows] += present.sum(axis=1)

    # ------------------------------------------------------------------ belief

    def landmarks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Means ``(B, C, 2)``, marginal covariances ``(B, C, 2, 2)`` and ids ``(B, C)``
        of every filter's landmarks in state order (rows past ``n_landmarks[i]`` are
        zeros, id -1)."""
        c = self.capacity
        means = self.x[:, 3:].reshape(self.num_envs, c, 2)
        cols = 3 + 2 * np.arange(c)
        covs = np.empty((self.num_envs, c, 2, 2))
        covs[:, :, 0, 0] = self.P[:, cols, cols]
        covs[:, :, 0, 1] = self.P[:, cols, cols + 1]
        covs[:, :, 1, 0] = self.P[:, cols + 1, cols]
        covs[:, :, 1, 1] = self.P[:, cols + 1, cols + 1]
        return means, covs, self.ids
