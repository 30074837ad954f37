"""Kernels of :class:`filters.landmark_store.TreeStore`, the persistent tree of landmark
blocks: reading ``K`` slots of every particle (:func:`tree_gather`) and writing them by
path copying (:func:`tree_write`), with the numpy methods' semantics.

The tree: a particle's root is an internal node; ``depth`` levels of internal nodes
(``nodes (P, fanout)``, child ids, -1 for an empty subtree) lead to a leaf block of
``block`` slots in the leaf pool (arrays ``(L, block, ...)``); slot ``s`` is in leaf
``s // block`` at offset ``s % block``, the child taken at level ``l`` (root 0) being
``(s // block // fanout**(depth - 1 - l)) % fanout`` (``divs[l]`` is the divisor).
"""

from __future__ import annotations

import numpy as np

from filters.kernels._common import AVAILABLE, jit, numba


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


def _write(roots, nodes, n_nodes, n_leaves, divs, fanout, block, means, covs, logodds,
           active, labels, slots, v_means, v_covs, v_logodds, v_active, v_labels):
    """Slot ``slots[k]`` (distinct) of particle ``i`` becomes ``v_*[k, i]``, by path
    copying: a node or leaf from before this call (id below ``n_nodes`` / ``n_leaves``,
    possibly shared) is copied once per particle before it is written, a copy
    (allocated here, reachable from this particle's new root only) is written in place.
    The pools must hold the copies; returns the pools' new sizes ``(nodes, leaves)``."""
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
            off = s % block
            means[leaf, off, 0], means[leaf, off, 1] = v_means[k, i, 0], v_means[k, i, 1]
            for r in range(2):
                for c in range(2):
                    covs[leaf, off, r, c] = v_covs[k, i, r, c]
            logodds[leaf, off] = v_logodds[k, i]
            active[leaf, off] = v_active[k, i]
            labels[leaf, off] = v_labels[k, i]
    return nn, nl


if AVAILABLE:
    _leaf = numba.njit(cache=True, inline="always")(_leaf)
    _copy_leaf = numba.njit(cache=True, inline="always")(_copy_leaf)
    _copy_node = numba.njit(cache=True, inline="always")(_copy_node)
    gather_kernel = jit(_gather, parallel=False)
    write_kernel = jit(_write, parallel=False)


def tree_gather(roots, nodes, divs, fanout: int, block: int, leaves, slots, out) -> None:
    """:func:`_gather` from the leaf pool ``leaves`` into the block ``out`` (both
    :class:`~filters.landmark_store.LandmarkBlock`)."""
    gather_kernel(roots, nodes, divs, fanout, block, leaves.means, leaves.covs,
                  leaves.logodds, leaves.active, leaves.labels,
                  np.ascontiguousarray(slots, dtype=np.int64), out.means, out.covs,
                  out.logodds, out.active, out.labels)


def tree_write(roots, nodes, n_nodes: int, n_leaves: int, divs, fanout: int, block: int,
               leaves, slots, values) -> tuple[int, int]:
    """:func:`_write` of the block ``values`` (``(K, N, ...)``); returns the pools' new
    sizes."""
    c = np.ascontiguousarray
    nn, nl = write_kernel(roots, nodes, n_nodes, n_leaves, divs, fanout, block,
                          leaves.means, leaves.covs, leaves.logodds, leaves.active,
                          leaves.labels, c(slots, dtype=np.int64),
                          c(values.means, dtype=np.float64), c(values.covs, dtype=np.float64),
                          c(values.logodds, dtype=np.float64), c(values.active, dtype=bool),
                          c(values.labels, dtype=np.int64))
    return int(nn), int(nl)
