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

Two forms share this skeleton: ``"linear"`` (EKF: Jacobians of the compound operators)
and ``"unscented"`` (UKF: sigma points over the variables each step touches, the rest of
the state reached by statistical linear regression). In the linear-Gaussian case (known
origin heading) both reproduce the exact Kalman solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from filters.association import NEW, nearest_neighbour
from filters.sigma_points import SigmaRule
from filters.ukf import regress
from uhs_gym.geometry import (
    compose_point,
    compose_point_jacobians,
    compose_pose,
    compose_pose_jacobians,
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


def _kalman_noise_free(z_mean, z_cov, nu, s, p_zy, jitter=1e-12):
    """``Z += K nu``, ``P -= K S K^T`` with ``K = P_Zy S^-1`` (returns new arrays)."""
    s = 0.5 * (s + s.T) + jitter * max(1.0, float(np.trace(s))) * np.eye(len(s))
    chol = np.linalg.cholesky(s)
    w = np.linalg.solve(chol, p_zy.T).T  # P_Zy L^-T
    v = np.linalg.solve(chol, nu)
    z_mean = z_mean + w @ v
    z_cov = z_cov - w @ w.T
    return z_mean, 0.5 * (z_cov + z_cov.T)


def _constraint_linear(z, P, o, pairs_cols):
    """Stacked constraint values ``c (2p,)`` and Jacobian ``H (2p, nZ)``."""
    nz = len(z)
    p = len(pairs_cols)
    c = np.zeros(2 * p)
    h = np.zeros((2 * p, nz))
    xo = z[o]
    for k, (mc, lc) in enumerate(pairs_cols):
        l = z[lc]
        ja, jp = compose_point_jacobians(xo, l)
        c[2 * k: 2 * k + 2] = z[mc] - compose_point(xo, l)
        h[2 * k: 2 * k + 2, mc] = np.eye(2)
        h[2 * k: 2 * k + 2, o] = -ja
        h[2 * k: 2 * k + 2, lc] = -jp
    return c, h


def _constraint_unscented(z, P, o, pairs_cols, rule: SigmaRule):
    """``(c_mean, P_cc, P_Zc)`` by a UT over (x_o, the m and l of the pairs)."""
    cols = np.concatenate([o] + [np.concatenate([mc, lc]) for mc, lc in pairs_cols])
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
    c_mean, p_cc, p_sc = rule.transform(z[cols], p_ss, fn, in_angles=(2,))
    return c_mean, p_cc, regress(P[:, cols], p_ss, p_sc)


def fuse_submap(x_g: np.ndarray, P_g: np.ndarray, ids_g: np.ndarray, x_l: np.ndarray,
                P_l: np.ndarray, ids_l: np.ndarray, *, form: str = "linear",
                rule: SigmaRule | None = None, gate: float = 13.82,
                association: str = "ids", gate_accept: float = 9.21, gate_new: float = 25.0,
                next_id: int = 0) -> FusionResult:
    """Fuse a local submap Gaussian into the global one.

    Args:
        x_g, P_g, ids_g: global ``(x_o, m...)`` ``(3 + 2M,)``, covariance, ids ``(M,)``.
        x_l, P_l, ids_l: local ``(x_v, l...)`` ``(3 + 2K,)``, covariance, labels ``(K,)``.
        form: ``"linear"`` or ``"unscented"`` (then ``rule`` is the sigma-point rule).
        gate: chi-square gate of each identity constraint (2 dof; default 99.9 %).
        association: ``"ids"`` (local labels are global ids) or ``"nn"`` (gated nearest
            neighbour of the composed local landmarks; ``gate_accept``/``gate_new``).
        next_id: first id for new landmarks under ``"nn"``.
    """
    if form not in ("linear", "unscented"):
        raise ValueError(f"form must be 'linear' or 'unscented', got {form!r}")
    if form == "unscented" and rule is None:
        raise ValueError("form='unscented' needs a sigma-point rule")
    ng, nl = len(x_g), len(x_l)
    m_g, k_l = (ng - 3) // 2, (nl - 3) // 2
    z = np.concatenate([x_g, x_l])
    P = np.zeros((ng + nl, ng + nl))
    P[:ng, :ng] = P_g
    P[ng:, ng:] = P_l
    o = np.arange(3)
    v = ng + np.arange(3)

    def mcols(i):
        return 3 + 2 * i + np.arange(2)

    def lcols(j):
        return ng + 3 + 2 * j + np.arange(2)

    # ---- association of local landmarks to global ones
    slot_g = {int(g): i for i, g in enumerate(ids_g.tolist())}
    pairs: list[tuple[int, int]] = []
    unmatched: list[int] = []
    if association == "ids":
        for j, lab in enumerate(ids_l.tolist()):
            i = slot_g.get(int(lab))
            (pairs.append((i, j)) if i is not None else unmatched.append(j))
    elif association == "nn":
        if k_l and m_g:
            lm_l = x_l[3:].reshape(k_l, 2)
            comp = compose_point(x_g[:3], lm_l)
            ja, jp = compose_point_jacobians(x_g[:3], lm_l)
            cov_l = np.stack([P_l[np.ix_(lcols(j) - ng, lcols(j) - ng)] for j in range(k_l)])
            s_comp = ja @ P_g[:3, :3] @ np.swapaxes(ja, 1, 2) + jp @ cov_l @ np.swapaxes(jp, 1, 2)
            cov_g = np.stack([P_g[np.ix_(mcols(i), mcols(i))] for i in range(m_g)])
            nu = comp[:, None, :] - x_g[3:].reshape(m_g, 2)[None]
            s = s_comp[:, None] + cov_g[None]
            d2 = np.einsum("kmi,kmij,kmj->km", nu, np.linalg.inv(s), nu)
            assign = nearest_neighbour(d2, gate_accept, gate_new)
        else:
            assign = np.full(k_l, NEW)
        for j, a in enumerate(assign.tolist()):
            if a >= 0:
                pairs.append((a, j))
            elif a == NEW:
                unmatched.append(j)
    else:
        raise ValueError(f"association must be 'ids' or 'nn', got {association!r}")

    # ---- per-pair chi-square gate, then one batch constraint update
    accepted, rejected_local = [], []
    for i, j in pairs:
        cols = [(mcols(i), lcols(j))]
        if form == "linear":
            c, h = _constraint_linear(z, P, o, cols)
            s = h @ P @ h.T
        else:
            c, s, _ = _constraint_unscented(z, P, o, cols, rule)
        d2 = float(c @ np.linalg.solve(s + 1e-12 * np.eye(2), c))
        (accepted if d2 < gate else rejected_local).append((i, j))
    if accepted:
        cols = [(mcols(i), lcols(j)) for i, j in accepted]
        if form == "linear":
            c, h = _constraint_linear(z, P, o, cols)
            s = h @ P @ h.T
            p_zy = P @ h.T
        else:
            c, s, p_zy = _constraint_unscented(z, P, o, cols, rule)
        z, P = _kalman_noise_free(z, P, -c, s, p_zy)
        z[2] = wrap_angle(z[2])
        z[ng + 2] = wrap_angle(z[ng + 2])

    # ---- compose: pose' = x_o ⊕ x_v, new landmarks x_o ⊕ l_j, marginalise the rest
    u = len(unmatched)
    in_cols = np.concatenate([o, v] + [lcols(j) for j in unmatched]).astype(np.int64)
    keep_m = np.arange(3, ng)
    if form == "linear":
        ja, jb = compose_pose_jacobians(z[o], z[v])
        g = np.zeros((3 + 2 * u, ng + nl))
        g[:3, o] = ja
        g[:3, v] = jb
        new_mean = [compose_pose(z[o], z[v])]
        for r, j in enumerate(unmatched):
            pa, pp = compose_point_jacobians(z[o], z[lcols(j)])
            g[3 + 2 * r: 5 + 2 * r, o] = pa
            g[3 + 2 * r: 5 + 2 * r, lcols(j)] = pp
            new_mean.append(compose_point(z[o], z[lcols(j)]))
        new_mean = np.concatenate(new_mean)
        gp = g @ P
        p_nn = gp @ g.T
        p_nm = gp[:, keep_m]
    else:

        def fn(pts):
            xo, xv = pts[:, :3], pts[:, 3:6]
            out = [compose_pose(xo, xv)]
            for r in range(u):
                out.append(compose_point(xo, pts[:, 6 + 2 * r: 8 + 2 * r]))
            return np.concatenate(out, axis=1)

        p_ss = P[np.ix_(in_cols, in_cols)]
        new_mean, p_nn, p_sn = rule.transform(z[in_cols], p_ss, fn, in_angles=(2, 5),
                                              out_angles=(2,))
        p_nm = regress(P[np.ix_(keep_m, in_cols)], p_ss, p_sn).T
    n_new = 3 + 2 * u
    n_out = n_new + len(keep_m)
    x_out = np.empty(n_out)
    x_out[:3] = new_mean[:3]
    x_out[3: ng] = z[keep_m]
    x_out[ng:] = new_mean[3:]
    P_out = np.empty((n_out, n_out))
    new_rows = np.concatenate([np.arange(3), np.arange(ng, n_out)])
    P_out[np.ix_(new_rows, new_rows)] = p_nn
    P_out[np.ix_(new_rows, np.arange(3, ng))] = p_nm
    P_out[np.ix_(np.arange(3, ng), new_rows)] = p_nm.T
    P_out[3:ng, 3:ng] = P[np.ix_(keep_m, keep_m)]
    P_out = 0.5 * (P_out + P_out.T)
    if association == "ids":
        new_ids = ids_l[unmatched].astype(np.int64)
    else:
        new_ids = np.arange(next_id, next_id + u, dtype=np.int64)
    return FusionResult(
        x=x_out, P=P_out, ids=np.concatenate([ids_g.astype(np.int64), new_ids]),
        fused=len(accepted), rejected=len(rejected_local), new=u,
        matched_ids=ids_g[[i for i, _ in accepted]].astype(np.int64),
        rejected_local=np.array([j for _, j in rejected_local], dtype=np.int64))
