"""Data association rules: gated nearest neighbour and JCBB (Gaussian filters), and
per-particle maximum likelihood (FastSLAM).

Nearest neighbour and JCBB work on linearised predictions of every candidate landmark:
innovations ``nu`` ``(K, C, 2)`` of ``K`` observations against ``C`` candidates and their individual
innovation covariances, giving the normalised innovation squared (NIS) matrix
``(K, C)``. An assignment is an array ``(K,)`` with a candidate index ``>= 0``,
:data:`NEW` (start a new landmark) or :data:`REJECT` (ambiguous, not used).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.stats import chi2

NEW = -1
REJECT = -2


def nis_matrix(nu: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``nu^T S^-1 nu`` for innovations ``(K, C, 2)`` and covariances ``(C, 2, 2)``
    (closed-form 2x2 inverse, vectorised)."""
    a, b, d = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
    det = a * d - b * b
    x, y = nu[..., 0], nu[..., 1]
    return (d * x * x - 2 * b * x * y + a * y * y) / det


def nearest_neighbour(nis: np.ndarray, gate_accept: float, gate_new: float) -> np.ndarray:
    """Greedy, one-to-one nearest neighbour on the NIS matrix ``(K, C)``.

    Pairs are taken in increasing NIS while both are free and ``NIS < gate_accept``; an
    observation whose smallest NIS over all candidates exceeds ``gate_new`` starts a new
    landmark; the rest (between the gates, or beaten to their landmark) are rejected.
    """
    k, c = nis.shape
    out = np.full(k, REJECT, dtype=np.int64)
    if c == 0:
        out[:] = NEW
        return out
    best = nis.min(axis=1)
    out[best > gate_new] = NEW
    order = np.argsort(nis, axis=None)
    used_obs = np.zeros(k, bool)
    used_lm = np.zeros(c, bool)
    flat = nis.ravel()
    for pos in order:
        if flat[pos] >= gate_accept:
            break
        i, j = divmod(int(pos), c)
        if used_obs[i] or used_lm[j]:
            continue
        out[i] = j
        used_obs[i] = used_lm[j] = True
    return out


def jcbb(nis: np.ndarray, joint_nis: Callable[[list[tuple[int, int]]], float],
         gate_new: float, confidence: float = 0.99, max_nodes: int = 2000,
         split: bool = True) -> np.ndarray:
    """Joint compatibility branch and bound (Neira & Tardós, 2001).

    Finds the hypothesis pairing the most observations with distinct landmarks whose
    *joint* NIS passes the chi-square test at ``confidence`` (ties broken by lower joint
    NIS), considering only individually compatible pairs. With ``split`` the search is
    split into groups of observations sharing candidates, each searched on its own — an
    approximation where the innovations of different groups are correlated (through the
    robot pose); ``split=False`` searches all observations together. Each search is
    bounded by ``max_nodes`` nodes — the best hypothesis found so far is kept if the
    budget runs out.
    ``joint_nis(pairs)`` evaluates the joint NIS of ``[(obs, candidate), ...]``.
    Observations left unpaired start a new landmark when their best NIS exceeds
    ``gate_new``, otherwise they are rejected.
    """
    k, c = nis.shape
    out = np.full(k, REJECT, dtype=np.int64)
    if c == 0:
        out[:] = NEW
        return out
    gate_ind = chi2.ppf(confidence, 2)
    compatible = nis < gate_ind
    cand = [list(np.flatnonzero(compatible[i])[np.argsort(nis[i, compatible[i]])])
            for i in range(k)]
    thresholds = [0.0] + [chi2.ppf(confidence, 2 * p) for p in range(1, k + 1)]

    groups = _groups(compatible) if split else [
        [i for i in range(k) if compatible[i].any()]]
    for group in groups:
        best: dict = {"pairs": [], "nis": np.inf}
        nodes = [0]

        def search(pos: int, pairs: list[tuple[int, int]], used: set[int], cur_nis: float,
                   group=group, best=best, nodes=nodes) -> None:
            nodes[0] += 1
            if pos == len(group):
                if len(pairs) > len(best["pairs"]) or (
                        len(pairs) == len(best["pairs"]) and cur_nis < best["nis"]):
                    best["pairs"], best["nis"] = list(pairs), cur_nis
                return
            if nodes[0] > max_nodes:
                return
            i = group[pos]
            for j in cand[i]:
                if j in used:
                    continue
                trial = pairs + [(i, int(j))]
                d2 = joint_nis(trial)
                if d2 < thresholds[len(trial)]:
                    used.add(int(j))
                    search(pos + 1, trial, used, d2)
                    used.discard(int(j))
            # skip observation i only if the rest could still beat the best
            if len(pairs) + len(group) - pos - 1 > len(best["pairs"]):
                search(pos + 1, pairs, used, cur_nis)

        search(0, [], set(), 0.0)
        for i, j in best["pairs"]:
            out[i] = j
    unpaired = out == REJECT
    out[unpaired & (nis.min(axis=1) > gate_new)] = NEW
    return out


def _groups(compatible: np.ndarray) -> list[list[int]]:
    """Observations connected through shared compatible candidates (union-find)."""
    k = compatible.shape[0]
    parent = list(range(k))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for j in range(compatible.shape[1]):
        obs = np.flatnonzero(compatible[:, j])
        for a in obs[1:]:
            ra, rb = find(int(obs[0])), find(int(a))
            if ra != rb:
                parent[ra] = rb
    groups: dict[int, list[int]] = {}
    for i in range(k):
        if compatible[i].any():
            groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def max_likelihood(loglik: np.ndarray, log_p0: float,
                   rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-particle maximum-likelihood association (thesis §3.6.1–3.6.2).

    ``loglik (N, C)``: log-likelihood of one observation under each particle's candidate
    landmarks (``-inf`` for non-candidates); ``log_p0``: the new-landmark likelihood.
    Returns ``(choice (N,), chosen log-likelihood (N,))`` with ``choice == C`` for a new
    landmark. With ``rng`` the association is drawn in proportion to the likelihoods
    (Gumbel-max) instead of taken at the maximum.
    """
    n = loglik.shape[0]
    full = np.concatenate([loglik, np.full((n, 1), log_p0)], axis=1)
    if rng is not None:
        choice = np.argmax(full + rng.gumbel(size=full.shape), axis=1)
    else:
        choice = np.argmax(full, axis=1)
    return choice, full[np.arange(n), choice]


def beyond_reach(means: np.ndarray, poses: np.ndarray, max_range: float) -> np.ndarray:
    """``(N, C)`` mask of landmarks ``means (N, C, 2)`` farther from the particles'
    ``poses (N, 3)`` than the laser could see them (``1.2 max_range + 5`` m: the margin
    covers the landmarks' and poses' own uncertainty)."""
    return distances(means, poses) > reach_distance(max_range)


def distances(means: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """``(N, C)`` distances [m] of landmarks ``means (N, C, 2)`` from the particles'
    positions ``poses[:, :2]`` (``poses (N, >=2)``)."""
    return np.hypot(means[..., 0] - poses[:, None, 0], means[..., 1] - poses[:, None, 1])


def footprint_range(max_range: float | None, z: np.ndarray,
                    max_detections: int | None) -> float | None:
    """The range [m] inside which the scan ``z (K, 2)`` (range [m], bearing [rad]) reported
    every landmark the laser could see: ``max_range`` (``None``: unlimited), or, when the
    scan holds ``max_detections`` detections — a laser that keeps only its nearest ones
    — the farthest reported range, if nearer. Beyond it, not being seen is no evidence
    against a landmark."""
    if max_detections is None or len(z) < max_detections:
        return max_range
    farthest = float(np.max(z[:, 0]))
    return farthest if max_range is None else min(max_range, farthest)


def reach_distance(max_range: float) -> float:
    """How far [m] a landmark may be from a particle and still be associated:
    ``1.2 max_range + 5`` (the margin covers the landmarks' and poses' own
    uncertainty); :func:`beyond_reach` is the test."""
    return max_range * 1.2 + 5.0
