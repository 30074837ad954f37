"""Kernels of :class:`filters.landmark_store.TreeStore`, the persistent tree of landmark
blocks: reading ``K`` slots of every particle (:func:`tree_gather`) and making them a
particle's own by path copying (:func:`tree_own`), to be written in place, with the numpy
methods' semantics.

The tree: a particle's root is an internal node; ``depth`` levels of internal nodes
(``nodes (P, fanout)``, child ids, -1 for an empty subtree) lead to a leaf block of
``block`` slots in the leaf pool (arrays ``(L, block, ...)``); slot ``s`` is in leaf
``s // block`` at offset ``s % block``, the child taken at level ``l`` (root 0) being
``(s // block // fanout**(depth - 1 - l)) % fanout`` (``divs[l]`` is the divisor).
"""

from __future__ import annotations

import numpy as np

from filters.kernels._common import AVAILABLE, jit, numba
from filters.landmark_store import LandmarkBlock


def _leaf(root, nodes, leaf_index, divs, fanout):
    """The leaf id holding leaf block ``leaf_index`` under ``root`` (-1: none)."""
    node = root
    for level in range(divs.shape[0]):
        if node < 0:
            return -1
        node = nodes[node, (leaf_index // divs[level]) % fanout]
    return node


def _gather(roots, nodes, divs, fanout, block, means, covs, logodds, active, labels,
            slots, o_means, o_covs, o_logodds, o_active, o_labels):
    """Slot ``slots[k]`` of particle ``i`` into ``o_*[k, i]`` (slot-major ``(K, N,
    ...)``); an empty subtree reads as an inactive zero landmark, label -1."""
    kk, n = slots.shape[0], roots.shape[0]
    for i in numba.prange(n):
        for k in range(kk):
            s = slots[k]
            leaf = _leaf(roots[i], nodes, s // block, divs, fanout)
            if leaf < 0:
                o_means[k, i, 0] = o_means[k, i, 1] = 0.0
                for r in range(2):
                    for c in range(2):
                        o_covs[k, i, r, c] = 0.0
                o_logodds[k, i] = 0.0
                o_active[k, i] = False
                o_labels[k, i] = -1
                continue
            off = s % block
            o_means[k, i, 0], o_means[k, i, 1] = means[leaf, off, 0], means[leaf, off, 1]
            for r in range(2):
                for c in range(2):
                    o_covs[k, i, r, c] = covs[leaf, off, r, c]
            o_logodds[k, i] = logodds[leaf, off]
            o_active[k, i] = active[leaf, off]
            o_labels[k, i] = labels[leaf, off]


def _copy_leaf(src, dst, block, means, covs, logodds, active, labels):
    """Leaf ``dst`` becomes a copy of leaf ``src``, or empty where ``src < 0``."""
    for j in range(block):
        if src >= 0:
            means[dst, j, 0], means[dst, j, 1] = means[src, j, 0], means[src, j, 1]
            for r in range(2):
                for c in range(2):
                    covs[dst, j, r, c] = covs[src, j, r, c]
            logodds[dst, j], active[dst, j], labels[dst, j] = \
                logodds[src, j], active[src, j], labels[src, j]
        else:
            means[dst, j, 0] = means[dst, j, 1] = 0.0
            for r in range(2):
                for c in range(2):
                    covs[dst, j, r, c] = 0.0
            logodds[dst, j], active[dst, j], labels[dst, j] = 0.0, False, -1


def _copy_node(src, dst, nodes):
    for c in range(nodes.shape[1]):
        nodes[dst, c] = nodes[src, c] if src >= 0 else -1


def _own(roots, nodes, n_nodes, n_leaves, divs, fanout, block, means, covs, logodds,
         active, labels, slots, flat):
    """Make slot ``slots[k]`` (distinct) of every particle ``i`` its own, by path copying:
    a node or leaf from before this call (id below ``n_nodes`` / ``n_leaves``, possibly
    shared) is copied once per particle, a copy (allocated here, reachable from this
    particle's new root only) is kept. ``flat[k, i]``: the slot's position ``leaf *
    block + offset`` in the leaf pool, to be written in place. The pools must hold the
    copies; returns the pools' new sizes ``(nodes, leaves)``."""
    nn, nl = n_nodes, n_leaves
    depth = divs.shape[0]
    for i in range(roots.shape[0]):
        root = roots[i]
        if root < n_nodes:
            _copy_node(root, nn, nodes)
            root = roots[i] = nn
            nn += 1
        for k in range(slots.shape[0]):
            s = slots[k]
            leaf_index = s // block
            node = root
            for level in range(depth - 1):
                d = (leaf_index // divs[level]) % fanout
                child = nodes[node, d]
                if child < n_nodes:
                    _copy_node(child, nn, nodes)
                    child = nodes[node, d] = nn
                    nn += 1
                node = child
            d = leaf_index % fanout  # divs[depth - 1] == 1
            leaf = nodes[node, d]
            if leaf < n_leaves:
                _copy_leaf(leaf, nl, block, means, covs, logodds, active, labels)
                leaf = nodes[node, d] = nl
                nl += 1
            flat[k, i] = leaf * block + s % block
    return nn, nl


def _take(flat, means, covs, logodds, active, labels, o_means, o_covs, o_logodds,
          o_active, o_labels):
    """``o_*[k, i] = pool[flat[k, i]]`` (the leaf pool's flat views)."""
    kk, n = flat.shape
    for k in range(kk):
        for i in range(n):
            j = flat[k, i]
            o_means[k, i, 0], o_means[k, i, 1] = means[j, 0], means[j, 1]
            o_covs[k, i, 0, 0], o_covs[k, i, 0, 1] = covs[j, 0, 0], covs[j, 0, 1]
            o_covs[k, i, 1, 0], o_covs[k, i, 1, 1] = covs[j, 1, 0], covs[j, 1, 1]
            o_logodds[k, i], o_active[k, i], o_labels[k, i] = \
                logodds[j], active[j], labels[j]


def _put(flat, means, covs, logodds, active, labels, v_means, v_covs, v_logodds,
         v_active, v_labels):
    """``pool[flat[k, i]] = v_*[k, i]`` (the leaf pool's flat views)."""
    kk, n = flat.shape
    for k in range(kk):
        for i in range(n):
            j = flat[k, i]
            means[j, 0], means[j, 1] = v_means[k, i, 0], v_means[k, i, 1]
            covs[j, 0, 0], covs[j, 0, 1] = v_covs[k, i, 0, 0], v_covs[k, i, 0, 1]
            covs[j, 1, 0], covs[j, 1, 1] = v_covs[k, i, 1, 0], v_covs[k, i, 1, 1]
            logodds[j], active[j], labels[j] = v_logodds[k, i], v_active[k, i], v_labels[k, i]


def _compact(live, means, covs, logodds, active, labels):
    """Leaf ``live[r]`` moves to ``r`` (``live`` ascending, so a leaf only moves down
    and the move is in place)."""
    block = means.shape[1]
    for r in range(live.shape[0]):
        j = live[r]
        if j != r:
            _copy_leaf(j, r, block, means, covs, logodds, active, labels)


def _remap(ids, nodes, child_map, out):
    """``out[r] = child_map[nodes[ids[r]]]`` (-1 stays -1): the live nodes ``ids`` with
    their children renumbered."""
    for r in range(ids.shape[0]):
        j = ids[r]
        for c in range(nodes.shape[1]):
            ch = nodes[j, c]
            out[r, c] = child_map[ch] if ch >= 0 else -1


if AVAILABLE:
    _leaf = numba.njit(cache=True, inline="always")(_leaf)
    _copy_leaf = numba.njit(cache=True, inline="always")(_copy_leaf)
    _copy_node = numba.njit(cache=True, inline="always")(_copy_node)
    gather_kernel = jit(_gather, parallel=False)
    own_kernel = jit(_own, parallel=False)
    take_kernel = jit(_take, parallel=False)
    compact_kernel = jit(_compact, parallel=False)
    remap_kernel = jit(_remap, parallel=False)
    put_kernel = jit(_put, parallel=False)


def tree_gather(roots, nodes, divs, fanout: int, block: int, leaves, slots, out) -> None:
    """:func:`_gather` from the leaf pool ``leaves`` into the block ``out`` (both
    :class:`~filters.landmark_store.LandmarkBlock`)."""
    gather_kernel(roots, nodes, divs, fanout, block, leaves.means, leaves.covs,
                  leaves.logodds, leaves.active, leaves.labels,
                  np.ascontiguousarray(slots, dtype=np.int64), out.means, out.covs,
                  out.logodds, out.active, out.labels)


def tree_own(roots, nodes, n_nodes: int, n_leaves: int, divs, fanout: int, block: int,
             leaves, slots) -> tuple[np.ndarray, int, int]:
    """:func:`_own`: ``(flat (K, N), nodes, leaves)``, the slots' positions in the leaf
    pool and the pools' new sizes."""
    slots = np.ascontiguousarray(slots, dtype=np.int64)
    flat = np.empty((slots.size, roots.shape[0]), dtype=np.int64)
    nn, nl = own_kernel(roots, nodes, n_nodes, n_leaves, divs, fanout, block, leaves.means,
                        leaves.covs, leaves.logodds, leaves.active, leaves.labels, slots,
                        flat)
    return flat, int(nn), int(nl)


def pool_take(pool, flat) -> LandmarkBlock:
    """:func:`_take`: the block ``(K, N, ...)`` at positions ``flat`` of the leaf pool's
    flat views ``pool``."""
    out = LandmarkBlock.empty(*flat.shape)
    take_kernel(flat, *(v for _, v in pool.items()), *(v for _, v in out.items()))
    return out


def pool_put(pool, flat, values) -> None:
    """:func:`_put`: the block ``values (K, N, ...)`` into the pool at ``flat``."""
    put_kernel(flat, *(v for _, v in pool.items()),
               *(np.ascontiguousarray(v) for _, v in values.items()))


def compact_leaves(leaves, live) -> None:
    """:func:`_compact` on the leaf pool ``leaves``."""
    compact_kernel(np.ascontiguousarray(live, dtype=np.int64),
                   *(v for _, v in leaves.items()))


def remap_nodes(ids, nodes, child_map) -> np.ndarray:
    """:func:`_remap`: ``(len(ids), fanout)``."""
    out = np.empty((ids.shape[0], nodes.shape[1]), dtype=np.int64)
    remap_kernel(np.ascontiguousarray(ids, dtype=np.int64), nodes, child_map, out)
    return out
