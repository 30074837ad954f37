"""Submap fusion (CLSF / map joining) of a local Gaussian submap into a global map.

DESIGN §10. The global state is ``X = (x_o, m_1..m_M)`` — ``x_o`` the robot pose where
the submap started — and the local Gaussian ``L = (x_v, l_1..l_K)`` is expressed in the
frame of ``x_o`` and independent of ``X``. Fusion stacks ``Z = [X; L]`` with
``blockdiag(P_G, P_L)`` and:

1. applies, for each associated pair ``(m_i, l_j)``, the identity constraint
   ``c = m_i - x_o ⊕ l_j = 0`` as a noise-free observation, after a chi-square gate on
   ``c^T S^-1 c`` per pair (pairs that fail are *not* fused and are counted);
2. replaces the robot pose by ``x_o ⊕ x_v`` and appends the unmatched local landmarks
   as ``x_o ⊕ l_j``, with covariances and cross terms;
3. marginalises the local part out.

The three phases are :func:`associate`, the gated conditioning and the composition with
marginalisation. Two :class:`FusionForm` strategies share them: :class:`LinearFusion`
(EKF: Jacobians of the compound operators) and :class:`UnscentedFusion` (UKF: sigma
points over the variables each step touches, the rest of the state reached by
statistical linear regression). In the linear-Gaussian case (known
origin heading) both reproduce the exact Kalman solution.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from filters.association import NEW, jcbb, nearest_neighbour
from filters.sigma_points import SigmaRule
from filters.ukf import regress
from uhs_gym.geometry import (
    compose_point,
    compose_point_jacobians,
    compose_pose,
    compose_pose_jacobians,
    inverse_pose,
    wrap_angle,
)


@dataclass
class FusionResult:
    """The new global Gaussian and what happened to each local landmark."""

    x: np.ndarray
    P: np.ndarray
    ids: np.ndarray
    fused: int
    rejected: int
    new: int
    matched_ids: np.ndarray  # global ids that received a constraint
    rejected_local: np.ndarray  # local indices that failed the gate
    #: each paired constraint's chi-square (2 dof) in pairing order, accepted or not
    constraint_chi2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the fusion's innovation: ``c^T S^-1 c`` of the fused constraints together
    #: (``2 x fused`` dof; 0 when none) — the NIS of the map-joining update
    nis: float = 0.0
    #: :func:`select_submap`: the global ids whose estimate was replaced by the submap's
    selected_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: global ids of the pairs over the gate that were fused all the same
    #: (``gate_failure`` ``"fuse"`` / ``"inflate"``; counted in ``fused`` too)
    forced_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def _kalman_noise_free(z_mean, z_cov, nu, s, p_zy, jitter=1e-12):
    """``Z += K nu``, ``P -= K S K^T`` with ``K = P_Zy S^-1`` (returns new arrays)."""
    s = 0.5 * (s + s.T) + jitter * max(1.0, float(np.trace(s))) * np.eye(len(s))
    chol = np.linalg.cholesky(s)
    w = np.linalg.solve(chol, p_zy.T).T  # P_Zy L^-T
    v = np.linalg.solve(chol, nu)
    z_mean = z_mean + w @ v
    z_cov = z_cov - w @ w.T
    return z_mean, 0.5 * (z_cov + z_cov.T)


def _touched(o: np.ndarray, pairs_cols: list) -> tuple[np.ndarray, list]:
    """The stack columns the constraints touch, ``(x_o, m_0, l_0, m_1, l_1, ...)``, and
    the pairs' columns within that sub-stack."""
    cols = np.concatenate([o] + [np.concatenate([mc, lc]) for mc, lc in pairs_cols])
    sub = [(4 * k + 3 + np.arange(2), 4 * k + 5 + np.arange(2))
           for k in range(len(pairs_cols))]
    return cols, sub


#: where a fusion form takes its Jacobians / sigma points (:class:`FusionForm`)
LINEARISATIONS = ("estimate", "consistent")

#: ``point(z, o, pairs_cols) -> z_lin``: the stack at which to linearise the
#: constraints (``pairs_cols`` given) or the composition (``pairs_cols == []``)
LinearisationPoint = Callable[[np.ndarray, np.ndarray, list], np.ndarray]


def consistent_point(z: np.ndarray, o: np.ndarray, pairs_cols: list) -> np.ndarray:
    """The stack with each paired local landmark replaced by its global landmark seen
    from ``x_o`` (``l_j <- x_o^-1 ⊕ m_i``), so every constraint ``m_i - x_o ⊕ l_j``
    holds at the point. Linearised there, a constraint carries no information along a
    rotation of the whole global estimate (its Jacobian annihilates it, as it does a
    translation); linearised at the estimate it does, in proportion to the innovation
    (Huang, Mourikis & Roumeliotis's observability-constrained EKF; the cause of EKF-SLAM's
    inconsistency in Huang & Dissanayake 2007). The composition is left at the estimate."""
    if not pairs_cols:
        return z
    out = z.copy()
    inv = inverse_pose(z[o])
    for mc, lc in pairs_cols:
        out[lc] = compose_point(inv, z[mc])
    return out


class FusionForm(ABC):
    """How the fusion linearises: the identity constraints and the composition.

    ``z``, ``P`` are the stacked ``[X; L]`` mean and covariance, ``o`` the columns of
    ``x_o``; a pair's columns are ``(global landmark columns, local landmark columns)``.
    ``linearisation``: ``"estimate"`` (Jacobians / sigma points at the stack's mean),
    ``"consistent"`` (the constraints at :func:`consistent_point`) or a
    :data:`LinearisationPoint` (e.g. the true state, for an oracle counterfactual); the
    values (innovations, composed means) always come from the estimate.
    """

    def __init__(self, linearisation: str | LinearisationPoint = "estimate") -> None:
        if not callable(linearisation) and linearisation not in LINEARISATIONS:
            raise ValueError(f"linearisation must be one of {list(LINEARISATIONS)} or a "
                             f"callable (z, o, pairs_cols) -> z_lin, got {linearisation!r}")
        self.linearisation = linearisation

    def point(self, z: np.ndarray, o: np.ndarray, pairs_cols: list) -> np.ndarray:
        """The stack at which to linearise (``z`` itself under ``"estimate"``)."""
        if self.linearisation == "estimate":
            return z
        if self.linearisation == "consistent":
            return consistent_point(z, o, pairs_cols)
        z_lin = np.asarray(self.linearisation(z, o, pairs_cols), dtype=float)
        if z_lin.shape != z.shape:
            raise ValueError(f"the linearisation point must have the stack's shape "
                             f"{z.shape}, got {z_lin.shape}")
        return z_lin

    @abstractmethod
    def gate_terms(self, z: np.ndarray, P: np.ndarray, o: np.ndarray,
                   pairs_cols: list) -> tuple[np.ndarray, np.ndarray]:
        """Constraint value ``c (2p,)`` and its covariance ``S (2p, 2p)``."""

    @abstractmethod
    def update_terms(self, z: np.ndarray, P: np.ndarray, o: np.ndarray,
                     pairs_cols: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(c, S, P_Zc)``: value, covariance and cross-covariance with the stack."""

    @abstractmethod
    def compose(self, z: np.ndarray, P: np.ndarray, o: np.ndarray, v: np.ndarray,
                new_cols: list[np.ndarray], keep: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Moments of ``(x_o ⊕ x_v, x_o ⊕ l_j for the new_cols)``: mean ``(3 + 2u,)``,
        covariance and cross-covariance with the kept global landmarks ``keep``."""


class LinearFusion(FusionForm):
    """EKF form: Jacobians of the compound operators (DESIGN §10)."""

    @staticmethod
    def _constraint(z, o, pairs_cols, z_lin=None):
        """Stacked constraint values ``c (2p,)`` at ``z`` and Jacobian ``H (2p, nZ)`` at
        ``z_lin`` (default ``z``)."""
        z_lin = z if z_lin is None else z_lin
        p = len(pairs_cols)
        c = np.zeros(2 * p)
        h = np.zeros((2 * p, len(z)))
        xo = z[o]
        for k, (mc, lc) in enumerate(pairs_cols):
            ja, jp = compose_point_jacobians(z_lin[o], z_lin[lc])
            c[2 * k: 2 * k + 2] = z[mc] - compose_point(xo, z[lc])
            h[2 * k: 2 * k + 2, mc] = np.eye(2)
            h[2 * k: 2 * k + 2, o] = -ja
            h[2 * k: 2 * k + 2, lc] = -jp
        return c, h

    def gate_terms(self, z, P, o, pairs_cols):
        # H is zero outside x_o and the paired landmarks: H P H^T from their block only
        # (O(p^2), not O(p n^2) on the whole stack, as the update needs for P_Zc)
        cols, sub = _touched(o, pairs_cols)
        z_lin = self.point(z, o, pairs_cols)
        c, h = self._constraint(z[cols], np.arange(3), sub, z_lin[cols])
        return c, h @ P[np.ix_(cols, cols)] @ h.T

    def update_terms(self, z, P, o, pairs_cols):
        c, h = self._constraint(z, o, pairs_cols, self.point(z, o, pairs_cols))
        return c, h @ P @ h.T, P @ h.T

    def compose(self, z, P, o, v, new_cols, keep):
        u = len(new_cols)
        zl = self.point(z, o, [])
        ja, jb = compose_pose_jacobians(zl[o], zl[v])
        g = np.zeros((3 + 2 * u, len(z)))
        g[:3, o] = ja
        g[:3, v] = jb
        mean = [compose_pose(z[o], z[v])]
        for r, lc in enumerate(new_cols):
            pa, pp = compose_point_jacobians(zl[o], zl[lc])
            g[3 + 2 * r: 5 + 2 * r, o] = pa
            g[3 + 2 * r: 5 + 2 * r, lc] = pp
            mean.append(compose_point(z[o], z[lc]))
        gp = g @ P
        return np.concatenate(mean), gp @ g.T, gp[:, keep]


class UnscentedFusion(FusionForm):
    """UKF form: sigma points over the variables each step touches; the rest of the
    state is reached by statistical linear regression (:func:`filters.ukf.regress`)."""

    def __init__(self, rule: SigmaRule,
                 linearisation: str | LinearisationPoint = "estimate") -> None:
        if not isinstance(rule, SigmaRule):
            raise ValueError(f"rule must be a SigmaRule, got {rule!r}")
        super().__init__(linearisation)
        self.rule = rule

    def _transform(self, z, z_lin, p_ss, fn, in_angles, out_angles=()):
        """The unscented transform at ``z_lin``, its mean moved to the estimate ``z``:
        ``fn(z) + (UT mean - fn(z_lin))`` (the transform's second-order term kept)."""
        mean, p_yy, p_sy = self.rule.transform(z_lin, p_ss, fn, in_angles=in_angles,
                                               out_angles=out_angles)
        if z_lin is not z:
            shift = fn(z[None])[0] - fn(z_lin[None])[0]
            for a in out_angles:
                shift[a] = wrap_angle(shift[a])
            mean = mean + shift
            for a in out_angles:
                mean[a] = wrap_angle(mean[a])
        return mean, p_yy, p_sy

    def _moments(self, z, P, o, pairs_cols):
        """Unscented moments of the constraints over the variables they touch:
        ``(c, S, cross-covariance with those variables, their columns, their covariance)``."""
        cols, _ = _touched(o, pairs_cols)
        p = len(pairs_cols)

        def fn(pts):
            xo = pts[:, :3]
            out = np.empty((len(pts), 2 * p))
            for k in range(p):
                m = pts[:, 3 + 4 * k: 5 + 4 * k]
                l = pts[:, 5 + 4 * k: 7 + 4 * k]
                out[:, 2 * k: 2 * k + 2] = m - compose_point(xo, l)
            return out

        p_ss = P[np.ix_(cols, cols)]
        z_lin = self.point(z, o, pairs_cols)
        zc = z[cols]
        c_mean, p_cc, p_sc = self._transform(zc, zc if z_lin is z else z_lin[cols], p_ss,
                                             fn, (2,))
        return c_mean, p_cc, p_sc, cols, p_ss

    def update_terms(self, z, P, o, pairs_cols):
        c_mean, p_cc, p_sc, cols, p_ss = self._moments(z, P, o, pairs_cols)
        return c_mean, p_cc, regress(P[:, cols], p_ss, p_sc)

    def gate_terms(self, z, P, o, pairs_cols):
        # the gate needs no cross-covariance with the rest of the state
        c_mean, p_cc, _, _, _ = self._moments(z, P, o, pairs_cols)
        return c_mean, p_cc

    def compose(self, z, P, o, v, new_cols, keep):
        u = len(new_cols)
        in_cols = np.concatenate([o, v, *new_cols]).astype(np.int64)

        def fn(pts):
            xo, xv = pts[:, :3], pts[:, 3:6]
            out = [compose_pose(xo, xv)]
            for r in range(u):
                out.append(compose_point(xo, pts[:, 6 + 2 * r: 8 + 2 * r]))
            return np.concatenate(out, axis=1)

        p_ss = P[np.ix_(in_cols, in_cols)]
        z_lin = self.point(z, o, [])
        zi = z[in_cols]
        mean, p_nn, p_sn = self._transform(zi, zi if z_lin is z else z_lin[in_cols], p_ss,
                                           fn, (2, 5), (2,))
        return mean, p_nn, regress(P[np.ix_(keep, in_cols)], p_ss, p_sn).T


def _form(form: str | FusionForm, rule: SigmaRule | None) -> FusionForm:
    if isinstance(form, FusionForm):
        return form
    if form == "linear":
        return LinearFusion()
    if form == "unscented":
        if rule is None:
            raise ValueError("form='unscented' needs a sigma-point rule")
        return UnscentedFusion(rule)
    raise ValueError(f"form must be 'linear', 'unscented' or a FusionForm, got {form!r}")


@dataclass
class _Stack:
    """The stacked ``[X; L]`` Gaussian and its column bookkeeping."""

    z: np.ndarray
    P: np.ndarray
    ng: int

    @property
    def o(self) -> np.ndarray:
        return np.arange(3)

    @property
    def v(self) -> np.ndarray:
        return self.ng + np.arange(3)

    @staticmethod
    def mcols(i: int) -> np.ndarray:
        return 3 + 2 * i + np.arange(2)

    def lcols(self, j: int) -> np.ndarray:
        return self.ng + 3 + 2 * j + np.arange(2)


def individual_nis(x_g: np.ndarray, P_g: np.ndarray, x_l: np.ndarray, P_l: np.ndarray,
                   cross: bool = True) -> np.ndarray:
    """``(K, M)`` NIS of each composed local landmark ``x_o ⊕ l_j`` against each global
    ``m_i`` (linearised; the local and global Gaussians independent). ``cross``: include
    the global ``x_o``-``m_i`` cross-covariance (exact to first order); without it the
    NIS of a landmark correlated with ``x_o`` is that of an independent one."""
    m_g, k_l = (len(x_g) - 3) // 2, (len(x_l) - 3) // 2
    lm_l = x_l[3:].reshape(k_l, 2)
    comp = compose_point(x_g[:3], lm_l)
    ja, jp = compose_point_jacobians(x_g[:3], lm_l)
    j2 = 3 + 2 * np.arange(k_l)[:, None] + np.arange(2)
    cov_l = P_l[j2[:, :, None], j2[:, None, :]]
    s_comp = ja @ P_g[:3, :3] @ np.swapaxes(ja, 1, 2) + jp @ cov_l @ np.swapaxes(jp, 1, 2)
    i2 = 3 + 2 * np.arange(m_g)[:, None] + np.arange(2)
    cov_g = P_g[i2[:, :, None], i2[:, None, :]]
    nu = comp[:, None, :] - x_g[3:].reshape(m_g, 2)[None]
    s = s_comp[:, None] + cov_g[None]
    if cross:
        p_om = P_g[:3, 3:].reshape(3, m_g, 2).transpose(1, 0, 2)  # (M, 3, 2)
        c = np.einsum("kab,mbc->kmac", ja, p_om)
        s = s - c - np.swapaxes(c, 2, 3)
    return np.einsum("kmi,kmij,kmj->km", nu, np.linalg.inv(s), nu)


def associate(x_g: np.ndarray, P_g: np.ndarray, ids_g: np.ndarray, x_l: np.ndarray,
              P_l: np.ndarray, ids_l: np.ndarray, association: str = "ids",
              gate_accept: float = 9.21, gate_new: float = 25.0, *,
              joint_nis: Callable[[list[tuple[int, int]]], float] | None = None,
              jcbb_confidence: float = 0.99, jcbb_max_nodes: int = 2000
              ) -> tuple[list[tuple[int, int]], list[int]]:
    """Pairs ``(global slot i, local index j)`` and the unmatched local indices.

    ``"ids"``: the local labels are global ids. ``"nn"``: gated nearest neighbour of
    the composed local landmarks ``x_o ⊕ l_j`` against the global ones (NIS with both
    covariances, without the ``x_o``-``m_i`` cross term); observations between the gates
    are neither paired nor new. ``"jcbb"``: joint compatibility branch and bound
    (:func:`filters.association.jcbb`) on the NIS with the cross term, the hypothesis'
    joint NIS from ``joint_nis(pairs)`` (``[(i, j), ...]``; :func:`fuse_submap` passes
    the constraints' exact joint NIS over the stacked Gaussian).
    """
    m_g, k_l = (len(x_g) - 3) // 2, (len(x_l) - 3) // 2
    pairs: list[tuple[int, int]] = []
    unmatched: list[int] = []
    if association == "ids":
        slot_g = {int(g): i for i, g in enumerate(ids_g.tolist())}
        for j, lab in enumerate(ids_l.tolist()):
            i = slot_g.get(int(lab))
            (pairs.append((i, j)) if i is not None else unmatched.append(j))
        return pairs, unmatched
    if association not in ("nn", "jcbb"):
        raise ValueError(f"association must be 'ids', 'nn' or 'jcbb', got {association!r}")
    if association == "jcbb" and joint_nis is None:
        raise ValueError("association='jcbb' needs joint_nis (the hypothesis' joint NIS)")
    if k_l and m_g:
        d2 = individual_nis(x_g, P_g, x_l, P_l, cross=association == "jcbb")
        if association == "nn":
            assign = nearest_neighbour(d2, gate_accept, gate_new)
        else:
            # one search over the whole submap: every constraint shares x_o
            assign = jcbb(d2, lambda h: joint_nis([(i, j) for j, i in h]), gate_new,
                          jcbb_confidence, jcbb_max_nodes, split=False)
    else:
        assign = np.full(k_l, NEW)
    for j, a in enumerate(assign.tolist()):
        if a >= 0:
            pairs.append((a, j))
        elif a == NEW:
            unmatched.append(j)
    return pairs, unmatched


#: what a paired constraint over the fusion gate becomes (:func:`fuse_submap`)
GATE_FAILURES = ("drop", "fuse", "inflate")
#: how a hybrid closes a loop: map joining (:func:`fuse_submap`) or the thesis' selection
#: (:func:`select_submap`)
LOOP_CLOSURES = ("join", "select")


def _gate_and_condition(form: FusionForm, st: _Stack, pairs: list[tuple[int, int]],
                        gate: float, gate_failure: str = "drop"
                        ) -> tuple[list, list, list, np.ndarray, float]:
    """Chi-square gate per pair, then one batch update of the stack with the accepted
    constraints; returns the ``accepted``, ``rejected`` and ``forced`` pairs (forced:
    over the gate, fused all the same under ``gate_failure`` ``"fuse"`` or
    ``"inflate"``), each pair's chi-square and the fused constraints' joint NIS
    ``c^T S^-1 c`` (over the inflated ``S`` where a pair was inflated)."""
    accepted, rejected, forced, chi2 = [], [], [], []
    fused, noise = [], []  # in pairing order: the pairs fused and their added noise
    for i, j in pairs:
        c, s = form.gate_terms(st.z, st.P, st.o, [(st.mcols(i), st.lcols(j))])
        d2 = float(c @ np.linalg.solve(s + 1e-12 * np.eye(2), c))
        chi2.append(d2)
        if d2 < gate:
            accepted.append((i, j))
        elif gate_failure == "drop":
            rejected.append((i, j))
            continue
        else:
            forced.append((i, j))
        fused.append((i, j))
        # "inflate": the pair gets the noise (d2 / gate - 1) S of its own innovation
        # covariance, so it reads exactly at the gate: fused as the least surprising
        # constraint the gate allows, not as the impossible one the model calls it
        noise.append((d2 / gate - 1.0) * s if d2 >= gate and gate_failure == "inflate"
                     else None)
    nis = 0.0
    if fused:
        cols = [(st.mcols(i), st.lcols(j)) for i, j in fused]
        c, s, p_zy = form.update_terms(st.z, st.P, st.o, cols)
        for k, r in enumerate(noise):
            if r is not None:
                s[2 * k: 2 * k + 2, 2 * k: 2 * k + 2] += r
        nis = float(c @ np.linalg.solve(s + 1e-12 * np.eye(len(c)), c))
        st.z, st.P = _kalman_noise_free(st.z, st.P, -c, s, p_zy)
        st.z[2] = wrap_angle(st.z[2])
        st.z[st.ng + 2] = wrap_angle(st.z[st.ng + 2])
    return accepted, rejected, forced, np.array(chi2), nis


def _compose_and_marginalise(form: FusionForm, st: _Stack,
                             unmatched: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The new global Gaussian ``(x_o ⊕ x_v, m..., x_o ⊕ l_new...)``: the composed
    pose and new landmarks replace ``x_o`` and are appended; the local part is dropped."""
    ng = st.ng
    keep_m = np.arange(3, ng)
    new_mean, p_nn, p_nm = form.compose(st.z, st.P, st.o, st.v,
                                        [st.lcols(j) for j in unmatched], keep_m)
    n_out = 3 + 2 * len(unmatched) + len(keep_m)
    x_out = np.empty(n_out)
    x_out[:3] = new_mean[:3]
    x_out[3: ng] = st.z[keep_m]
    x_out[ng:] = new_mean[3:]
    # rows of the new block: the pose (0:3) and the new landmarks (ng:); the kept
    # landmarks are the contiguous 3:ng, so every block is a slice copy (no gather)
    P_out = np.empty((n_out, n_out))
    P_out[:3, :3] = p_nn[:3, :3]
    P_out[:3, ng:] = p_nn[:3, 3:]
    P_out[ng:, :3] = p_nn[3:, :3]
    P_out[ng:, ng:] = p_nn[3:, 3:]
    P_out[:3, 3:ng] = p_nm[:3]
    P_out[ng:, 3:ng] = p_nm[3:]
    P_out[3:ng, :3] = p_nm[:3].T
    P_out[3:ng, ng:] = p_nm[3:].T
    P_out[3:ng, 3:ng] = st.P[3:ng, 3:ng]
    return x_out, 0.5 * (P_out + P_out.T)


def _stack_and_pair(strategy: FusionForm, x_g, P_g, ids_g, x_l, P_l, ids_l, association,
                    gate_accept, gate_new, jcbb_confidence, jcbb_max_nodes):
    """The stacked ``[X; L]`` Gaussian (independent parts) and :func:`associate`'s pairs
    and unmatched local landmarks (JCBB scored by the constraints' exact joint NIS)."""
    ng, nl = len(x_g), len(x_l)
    P = np.zeros((ng + nl, ng + nl))
    P[:ng, :ng] = P_g
    P[ng:, ng:] = P_l
    st = _Stack(np.concatenate([x_g, x_l]), P, ng)

    def joint_nis(hyp: list[tuple[int, int]]) -> float:
        # both forms read only the touched block of the stack (_touched)
        c, s = strategy.gate_terms(st.z, st.P, st.o,
                                   [(st.mcols(i), st.lcols(j)) for i, j in hyp])
        return float(c @ np.linalg.solve(s + 1e-12 * np.eye(len(c)), c))

    pairs, unmatched = associate(x_g, P_g, ids_g, x_l, P_l, ids_l, association,
                                 gate_accept, gate_new, joint_nis=joint_nis,
                                 jcbb_confidence=jcbb_confidence,
                                 jcbb_max_nodes=jcbb_max_nodes)
    return st, pairs, unmatched


def fuse_submap(x_g: np.ndarray, P_g: np.ndarray, ids_g: np.ndarray, x_l: np.ndarray,
                P_l: np.ndarray, ids_l: np.ndarray, *, form: str | FusionForm = "linear",
                rule: SigmaRule | None = None, gate: float = 13.82,
                association: str = "ids", gate_accept: float = 9.21, gate_new: float = 25.0,
                next_id: int = 0, jcbb_confidence: float = 0.99,
                jcbb_max_nodes: int = 2000, gate_failure: str = "drop") -> FusionResult:
    """Fuse a local submap Gaussian into the global one.

    Args:
        x_g, P_g, ids_g: global ``(x_o, m...)`` ``(3 + 2M,)``, covariance, ids ``(M,)``.
        x_l, P_l, ids_l: local ``(x_v, l...)`` ``(3 + 2K,)``, covariance, labels ``(K,)``.
        form: a :class:`FusionForm`, or ``"linear"`` / ``"unscented"`` (then ``rule`` is
            the sigma-point rule).
        gate: chi-square gate of each identity constraint (2 dof; default 99.9 %).
        association: ``"ids"`` (local labels are global ids), ``"nn"`` (gated nearest
            neighbour of the composed local landmarks; ``gate_accept``/``gate_new``) or
            ``"jcbb"`` (joint compatibility of the pairing at ``jcbb_confidence``, the
            constraints' joint NIS under this ``form``, one search over the submap with
            a budget of ``jcbb_max_nodes`` nodes; ``gate_new`` as for ``"nn"``).
        next_id: first id for new landmarks under ``"nn"`` / ``"jcbb"``.
        gate_failure: what a paired constraint over ``gate`` becomes: ``"drop"`` (not
            fused, counted in ``rejected``; what the submap knew of the landmark is
            lost), ``"fuse"`` (fused as if it had passed) or ``"inflate"`` (fused with the
            noise ``(chi2 / gate - 1) S`` added to its innovation covariance ``S``, so it
            reads at the gate). Never a new landmark: a pair keeps its global one.
    """
    if gate_failure not in GATE_FAILURES:
        raise ValueError(f"gate_failure must be one of {list(GATE_FAILURES)}, "
                         f"got {gate_failure!r}")
    strategy = _form(form, rule)
    st, pairs, unmatched = _stack_and_pair(strategy, x_g, P_g, ids_g, x_l, P_l, ids_l,
                                           association, gate_accept, gate_new,
                                           jcbb_confidence, jcbb_max_nodes)
    accepted, rejected, forced, chi2, nis = _gate_and_condition(strategy, st, pairs, gate,
                                                                gate_failure)
    x_out, P_out = _compose_and_marginalise(strategy, st, unmatched)
    u = len(unmatched)
    if association == "ids":
        new_ids = ids_l[unmatched].astype(np.int64)
    else:
        new_ids = np.arange(next_id, next_id + u, dtype=np.int64)
    return FusionResult(
        x=x_out, P=P_out, ids=np.concatenate([ids_g.astype(np.int64), new_ids]),
        fused=len(accepted) + len(forced), rejected=len(rejected), new=u,
        matched_ids=ids_g[[i for i, _ in accepted + forced]].astype(np.int64),
        rejected_local=np.array([j for _, j in rejected], dtype=np.int64),
        constraint_chi2=chi2, nis=nis,
        forced_ids=ids_g[[i for i, _ in forced]].astype(np.int64))


def select_submap(x_g: np.ndarray, P_g: np.ndarray, ids_g: np.ndarray, x_l: np.ndarray,
                  P_l: np.ndarray, ids_l: np.ndarray, rng: np.random.Generator, *,
                  form: str | FusionForm = "linear", rule: SigmaRule | None = None,
                  gate: float = 13.82, association: str = "ids", gate_accept: float = 9.21,
                  gate_new: float = 25.0, next_id: int = 0, jcbb_confidence: float = 0.99,
                  jcbb_max_nodes: int = 2000) -> FusionResult:
    """The thesis' loop-closure rule (§5.2, §5.3.3) as a fusion variant: *select* between
    the two estimates of a re-observed landmark instead of joining them.

    For each pair (global landmark, submap landmark composed as ``x_o ⊕ l_j``) whose
    difference passes the chi-square ``gate`` — the thesis' "acceptable range" — one of
    the two estimates is chosen at random (``rng``, probability 1/2 each); a pair over
    the gate keeps the global estimate ("the first observation data"). No constraint is
    applied: a chosen submap estimate replaces the global landmark, mean and covariance,
    with the correlations its composition with ``x_o`` gives (the old estimate's are
    dropped). The robot pose becomes ``x_o ⊕ x_v`` and unmatched submap landmarks are
    appended, as in :func:`fuse_submap`, whose arguments these are.

    In the result ``fused`` counts the pairs inside the gate (either estimate kept),
    ``rejected`` those over it, and ``selected_ids`` the global ids whose estimate the
    submap's replaced.
    """
    strategy = _form(form, rule)
    st, pairs, unmatched = _stack_and_pair(strategy, x_g, P_g, ids_g, x_l, P_l, ids_l,
                                           association, gate_accept, gate_new,
                                           jcbb_confidence, jcbb_max_nodes)
    chi2, inside, taken, over = [], [], [], []
    for i, j in pairs:
        c, s = strategy.gate_terms(st.z, st.P, st.o, [(st.mcols(i), st.lcols(j))])
        d2 = float(c @ np.linalg.solve(s + 1e-12 * np.eye(2), c))
        chi2.append(d2)
        if d2 >= gate:
            over.append((i, j))
            continue
        inside.append((i, j))
        if rng.random() < 0.5:
            taken.append((i, j))
    x_out, P_out = _compose_and_marginalise(strategy, st, unmatched + [j for _, j in taken])
    # x_out is (pose, global landmarks, unmatched composed, taken composed): move each
    # taken composition into its global landmark's place and drop the old estimate
    ng, u = st.ng, len(unmatched)
    order = np.arange(ng + 2 * u)
    for k, (i, _) in enumerate(taken):
        src = ng + 2 * (u + k)
        order[3 + 2 * i: 5 + 2 * i] = (src, src + 1)
    x_out, P_out = x_out[order], P_out[np.ix_(order, order)]
    new_ids = (ids_l[unmatched].astype(np.int64) if association == "ids"
               else np.arange(next_id, next_id + u, dtype=np.int64))
    return FusionResult(
        x=x_out, P=P_out, ids=np.concatenate([ids_g.astype(np.int64), new_ids]),
        fused=len(inside), rejected=len(over), new=u,
        matched_ids=ids_g[[i for i, _ in inside]].astype(np.int64),
        rejected_local=np.array([j for _, j in over], dtype=np.int64),
        constraint_chi2=np.array(chi2), nis=0.0,
        selected_ids=ids_g[[i for i, _ in taken]].astype(np.int64))
