"""Per-particle landmark maps: a dense array store and a shared persistent tree.

A store holds, for ``N`` particles and ``C`` landmark slots, each landmark's mean
``(2,)`` [m], covariance ``(2, 2)`` [m^2], existence log-odds, an ``active`` flag and a
``label`` (which landmark it is, shared across particles). Both stores expose the same
vectorised operations — never a Python loop over particles:

* ``get(slots)`` with one slot per particle -> arrays ``(N, ...)``;
* ``set(rows, slots, ...)`` writes one slot in each listed particle;
* ``get_slots(slots)`` / ``set_slots(slots, ...)``: ``K`` slots of every particle,
  arrays ``(K, N, ...)`` (a scan's known observations at once);
* ``get_all()`` -> arrays ``(N, C, ...)``;
* ``resample(idx)`` keeps particles ``idx``.

:class:`DenseStore` keeps ``(N, C, ...)`` arrays; resampling gathers them by index, so
no two particles ever share storage. :class:`TreeStore` is the log(M) FastSLAM
representation (thesis §3.7): each particle's map is a persistent tree whose leaves are
blocks of landmarks; particles share subtrees, resampling copies only root indices, and
a write copies just the leaf block and the nodes on its path (path copying), so blocks
are immutable once shared. Unreachable blocks are reclaimed by a vectorised
mark-and-compact pass.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

FIELDS = ("means", "covs", "logodds", "active", "labels")


@dataclass
class LandmarkBlock:
    """Landmarks of a store over some leading shape (``(N,)`` particles, ``(N, C)``
    particles x slots, ``(K, N)`` slots x particles, ...): ``means (..., 2)`` [m],
    ``covs (..., 2, 2)`` [m^2], existence ``logodds (...)``, ``active (...)`` and
    ``labels (...)`` (which landmark it is, shared across particles; -1 for none)."""

    means: np.ndarray
    covs: np.ndarray
    logodds: np.ndarray
    active: np.ndarray
    labels: np.ndarray

    @classmethod
    def empty(cls, *shape: int) -> LandmarkBlock:
        """Inactive zeros (labels -1) of leading shape ``shape``."""
        return cls(np.zeros(shape + (2,)), np.zeros(shape + (2, 2)), np.zeros(shape),
                   np.zeros(shape, dtype=bool), np.full(shape, -1, dtype=np.int64))

    def items(self) -> Iterator[tuple[str, np.ndarray]]:
        """``(field, array)`` in :data:`FIELDS` order."""
        return ((name, getattr(self, name)) for name in FIELDS)

    def map(self, fn: Callable[[np.ndarray], np.ndarray]) -> LandmarkBlock:
        """A block of ``fn`` of each field."""
        return LandmarkBlock(*(fn(getattr(self, name)) for name in FIELDS))


def _empty(n: int, c: int) -> LandmarkBlock:
    return LandmarkBlock.empty(n, c)


def _empty_major(c: int, n: int) -> LandmarkBlock:
    """:func:`_empty` with the slot axis first: arrays ``(c, n, ...)``."""
    return LandmarkBlock.empty(c, n)


class LandmarkStore(ABC):
    """Interface shared by the dense and the tree store."""

    n: int
    capacity: int

    @abstractmethod
    def get(self, slots) -> LandmarkBlock:
        """Slot ``slots[i]`` of particle ``i`` for every particle (or one slot for all):
        arrays ``(N, ...)``."""

    @abstractmethod
    def get_pairs(self, rows: np.ndarray, slots: np.ndarray) -> LandmarkBlock:
        """Slot ``slots[j]`` of particle ``rows[j]`` (any pairs): arrays ``(P, ...)``."""

    @abstractmethod
    def set(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        """Write ``values`` (any of ``FIELDS``, leading dim ``len(rows)``) into slot
        ``slots[i]`` of particle ``rows[i]`` (``rows`` distinct)."""

    @abstractmethod
    def get_all(self, limit: int) -> LandmarkBlock:
        """Slots ``0..limit-1`` of every particle: arrays ``(N, limit, ...)``."""

    @abstractmethod
    def resample(self, idx: np.ndarray) -> None:
        """Keep particles ``idx`` ``(N,)`` (with repeats)."""

    @abstractmethod
    def grow(self, capacity: int) -> None:
        """Make room for at least ``capacity`` slots."""

    @abstractmethod
    def nbytes(self) -> int:
        """Bytes of landmark storage held."""

    def set_many(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        """Like :meth:`set` for arbitrary ``(row, slot)`` pairs (rows may repeat): applied
        in rounds of distinct rows, as many rounds as the most pairs in one particle."""
        rows = np.asarray(rows, dtype=np.int64)
        order = np.argsort(rows, kind="stable")
        rows, slots = rows[order], np.asarray(slots)[order]
        values = {k: np.asarray(v)[order] for k, v in values.items()}
        # rank of each pair within its particle
        start = np.searchsorted(rows, rows, side="left")
        rank = np.arange(rows.size) - start
        for r in range(int(rank.max()) + 1 if rank.size else 0):
            sel = rank == r
            self.set(rows[sel], slots[sel], **{k: v[sel] for k, v in values.items()})

    def get_slots(self, slots: np.ndarray) -> LandmarkBlock:
        """Slots ``slots (K,)`` of every particle: arrays ``(K, N, ...)``."""
        got = [self.get(int(s)) for s in slots]
        if not got:
            return _empty_major(0, self.n)
        return LandmarkBlock(*(np.stack([getattr(g, k) for g in got]) for k in FIELDS))

    def set_slots(self, slots: np.ndarray, **values: np.ndarray) -> None:
        """Write ``values`` (arrays ``(K, N, ...)``) into slots ``slots (K,)`` (distinct)
        of every particle."""
        rows = np.arange(self.n)
        for j, s in enumerate(np.asarray(slots).tolist()):
            self.set(rows, np.full(self.n, s), **{k: v[j] for k, v in values.items()})

    def slot_major(self, limit: int) -> LandmarkBlock:
        """Slots ``0..limit-1`` of every particle, slot-major ``(limit, N, ...)``, for
        reading (the compiled kernels' layout): a view where the store holds them so."""
        return self.get_slots(np.arange(limit))

    @abstractmethod
    def get_particle(self, row: int, limit: int) -> LandmarkBlock:
        """Slots ``0..limit-1`` of particle ``row``: arrays ``(limit, ...)``."""

    def ensure(self, slot: int) -> None:
        """Grow geometrically so that ``slot`` exists."""
        if slot >= self.capacity:
            self.grow(max(slot + 1, 2 * self.capacity))


class DenseStore(LandmarkStore):
    """Landmark-major arrays ``(C, N, ...)``: slot ``s`` of every particle is one
    contiguous row, so the per-observation reads and writes of a scan touch contiguous
    memory; resampling gathers along the particle axis, so no two particles ever share
    storage. The ``(N, ...)``-first views of the interface are transposed views."""

    def __init__(self, n: int, capacity: int = 16) -> None:
        self.n = n
        self.capacity = capacity
        self.data = _empty_major(capacity, n)

    def get(self, slots) -> LandmarkBlock:
        if np.ndim(slots) == 0:  # one slot for every particle: a contiguous copy
            s = int(slots)
            return self.data.map(lambda v: v[s].copy())
        r = np.arange(self.n)
        return self.data.map(lambda v: v[slots, r])

    def get_pairs(self, rows: np.ndarray, slots: np.ndarray) -> LandmarkBlock:
        return self.data.map(lambda v: v[slots, rows])

    def set(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        for k, v in values.items():
            getattr(self.data, k)[slots, rows] = v

    def get_slots(self, slots: np.ndarray) -> LandmarkBlock:
        return self.data.map(lambda v: v[slots])  # fancy index: a copy

    def set_slots(self, slots: np.ndarray, **values: np.ndarray) -> None:
        for k, v in values.items():
            getattr(self.data, k)[slots] = v

    def get_all(self, limit: int) -> LandmarkBlock:
        return self.data.map(lambda v: np.swapaxes(v[:limit], 0, 1))

    def slot_major(self, limit: int) -> LandmarkBlock:
        return self.data.map(lambda v: v[:limit])  # views

    def get_particle(self, row: int, limit: int) -> LandmarkBlock:
        return self.data.map(lambda v: v[:limit, row])

    def set_many(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        self.set(rows, slots, **values)  # fancy assignment takes repeated rows as they are

    def resample(self, idx: np.ndarray) -> None:
        # a gather copies: afterwards no two particles share landmark storage
        self.data = self.data.map(lambda v: np.take(v, idx, axis=1))

    def grow(self, capacity: int) -> None:
        if capacity <= self.capacity:
            return
        new = _empty_major(capacity, self.n)
        for k, v in self.data.items():
            getattr(new, k)[: self.capacity] = v
        self.data = new
        self.capacity = capacity

    def nbytes(self) -> int:
        return int(sum(v.nbytes for _, v in self.data.items()))


def _distinct(ids: np.ndarray, size: int) -> np.ndarray:
    """The distinct ids ``>= 0`` among ``ids`` (all below ``size``), sorted: a mask over
    the pool, ``O(size)`` rather than a sort of ``ids``."""
    mark = np.zeros(size, dtype=bool)
    mark[ids[ids >= 0]] = True
    return np.flatnonzero(mark)


class TreeStore(LandmarkStore):
    """Persistent tree of landmark blocks shared among particles (path copying).

    Slot ``s`` lives in leaf block ``s // block`` at offset ``s % block``; leaf blocks
    hang under internal nodes of ``fanout`` children, ``depth`` levels deep (grown by
    adding a root level). Node and block pools are shared by all particles; index -1
    is an empty subtree (reads as inactive slots).

    Args:
        n: particles.
        block: landmarks per leaf block.
        fanout: children per internal node.
        compiled: :meth:`get_slots` and :meth:`set_slots` by the compiled kernels of
            :mod:`filters.kernels.tree` (the same values; the pools' numbering may
            differ), and :meth:`own_slots` available.
    """

    def __init__(self, n: int, capacity: int = 16, block: int = 4, fanout: int = 8,
                 compiled: bool = False) -> None:
        if block < 1 or fanout < 2:
            raise ValueError(f"block must be >= 1 and fanout >= 2, got {block}, {fanout}")
        self.n = n
        self.compiled = bool(compiled)
        self.block = block
        self.fanout = fanout
        self.depth = 1  # internal levels above the leaves
        self._leaves = _empty(0, block)  # pool: (L, block, ...)
        self._n_leaves = 0
        self._nodes = np.full((0, fanout), -1, dtype=np.int64)  # pool of internal nodes
        self._n_nodes = 0
        self.roots = np.full(n, -1, dtype=np.int64)
        while block * fanout**self.depth < capacity:
            self.depth += 1
        self._live_after_gc = 0

    @property
    def capacity(self) -> int:
        return self.block * self.fanout**self.depth

    # ------------------------------------------------------------------ pools

    def _alloc_leaves(self, k: int) -> np.ndarray:
        need = self._n_leaves + k
        cap = self._leaves.means.shape[0]
        if need > cap:
            new_cap = max(need, 2 * cap, 16)
            grown = _empty(new_cap, self.block)
            for key, v in self._leaves.items():
                getattr(grown, key)[: self._n_leaves] = v[: self._n_leaves]
            self._leaves = grown
        ids = np.arange(self._n_leaves, need)
        self._n_leaves = need
        return ids

    def _alloc_nodes(self, k: int) -> np.ndarray:
        need = self._n_nodes + k
        cap = self._nodes.shape[0]
        if need > cap:
            grown = np.full((max(need, 2 * cap, 16), self.fanout), -1, dtype=np.int64)
            grown[: self._n_nodes] = self._nodes[: self._n_nodes]
            self._nodes = grown
        ids = np.arange(self._n_nodes, need)
        self._n_nodes = need
        return ids

    def _reserve(self, leaves: int, nodes: int) -> None:
        """Room in the pools for ``leaves`` and ``nodes`` more (the counts unchanged)."""
        n_leaves, n_nodes = self._n_leaves, self._n_nodes
        self._alloc_leaves(leaves)
        self._alloc_nodes(nodes)
        self._n_leaves, self._n_nodes = n_leaves, n_nodes

    def _divisors(self) -> np.ndarray:
        """Per internal level (root first), the divisor of a leaf index giving its child
        digit: ``fanout**(depth - 1 - level)``."""
        return self.fanout ** np.arange(self.depth - 1, -1, -1, dtype=np.int64)

    def _digits(self, slots: np.ndarray) -> list[np.ndarray]:
        """Child index per internal level (root first) for leaf ``slots // block``."""
        leaf = slots // self.block
        out = []
        for level in range(self.depth - 1, -1, -1):
            out.append((leaf // self.fanout**level) % self.fanout)
        return out

    # ------------------------------------------------------------------ reads

    def _leaf_ids(self, roots: np.ndarray, slots: np.ndarray) -> np.ndarray:
        node = roots.copy()
        for digit in self._digits(slots):
            ok = node >= 0
            nxt = np.full_like(node, -1)
            nxt[ok] = self._nodes[node[ok], digit[ok]]
            node = nxt
        return node

    def get(self, slots) -> LandmarkBlock:
        return self.get_pairs(np.arange(self.n), np.broadcast_to(slots, (self.n,)))

    def get_pairs(self, rows: np.ndarray, slots: np.ndarray) -> LandmarkBlock:
        rows = np.asarray(rows, dtype=np.int64)
        slots = np.asarray(slots, dtype=np.int64)
        leaf = self._leaf_ids(self.roots[rows], slots)
        off = slots % self.block
        out = LandmarkBlock.empty(rows.size)
        ok = leaf >= 0
        for k, v in self._leaves.items():
            getattr(out, k)[ok] = v[leaf[ok], off[ok]]
        return out

    def get_slots(self, slots: np.ndarray) -> LandmarkBlock:
        slots = np.asarray(slots, dtype=np.int64)
        k = slots.size
        if self.compiled:
            from filters import kernels

            out = LandmarkBlock.empty(k, self.n)
            kernels.tree_gather(self.roots, self._nodes, self._divisors(), self.fanout,
                                self.block, self._leaves, slots, out)
            return out
        flat = np.repeat(slots, self.n)  # (K * N,): slot-major like the result
        leaf = self._leaf_ids(np.tile(self.roots, k), flat)
        off = flat % self.block
        ok = leaf >= 0
        out = LandmarkBlock.empty(k * self.n)
        for key, v in self._leaves.items():
            getattr(out, key)[ok] = v[leaf[ok], off[ok]]
        return out.map(lambda v: v.reshape((k, self.n) + v.shape[1:]))

    def get_all(self, limit: int) -> LandmarkBlock:
        n_blocks = -(-limit // self.block)
        out = _empty(self.n, n_blocks * self.block)
        blocks = np.arange(n_blocks)
        leaf = self._leaf_ids(np.repeat(self.roots, n_blocks),
                              np.tile(blocks * self.block, self.n)).reshape(self.n, n_blocks)
        ok = leaf >= 0
        for k, v in self._leaves.items():
            dst = getattr(out, k).reshape((self.n, n_blocks, self.block) + v.shape[2:])
            dst[ok] = v[leaf[ok]]
        return out.map(lambda v: v[:, :limit])

    def get_particle(self, row: int, limit: int) -> LandmarkBlock:
        n_blocks = -(-limit // self.block)
        blocks = np.arange(n_blocks)
        leaf = self._leaf_ids(np.full(n_blocks, self.roots[row]), blocks * self.block)
        out = _empty(n_blocks, self.block)
        ok = leaf >= 0
        for k, v in self._leaves.items():
            getattr(out, k)[ok] = v[leaf[ok]]
        return out.map(lambda v: v.reshape((n_blocks * self.block,) + v.shape[2:])[:limit])

    # ------------------------------------------------------------------ writes

    def set(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        self._write(rows, np.broadcast_to(np.asarray(slots, dtype=np.int64), rows.shape),
                    values)

    def set_many(self, rows: np.ndarray, slots: np.ndarray, **values: np.ndarray) -> None:
        self.set(rows, slots, **values)  # one path-copying pass takes repeated rows too

    def set_slots(self, slots: np.ndarray, **values: np.ndarray) -> None:
        slots = np.asarray(slots, dtype=np.int64)
        n, k = self.n, slots.size
        if self.compiled and k:
            flat = self.own_slots(slots)
            pool = self.pool()
            for key, v in values.items():
                getattr(pool, key)[flat] = v
            return
        cols = np.arange(n)[None, :]

        def grouping(div: int) -> tuple[np.ndarray, np.ndarray]:
            # pairs are (slot j, particle r) at j * N + r: the groups follow from the K
            # slots' prefixes alone, no sort over K * N pairs
            _, first_j, rank = np.unique((slots // self.block) // div, return_index=True,
                                         return_inverse=True)
            return (first_j[:, None] * n + cols).ravel(), (rank[:, None] * n + cols).ravel()

        self._write(np.tile(np.arange(n), k), np.repeat(slots, n),
                    {key: np.reshape(v, (k * n,) + np.shape(v)[2:])
                     for key, v in values.items()}, grouping)

    def _write(self, rows: np.ndarray, slots: np.ndarray, values: dict,
               grouping=None) -> None:
        """Write distinct ``(row, slot)`` pairs by path copying, all at once: every leaf
        block and internal node on the pairs' paths is copied once per particle (pairs
        that share a block or a node share its copy), then the copies are linked
        bottom-up and become the particles' new roots."""
        if rows.size == 0:
            return
        self.ensure(int(slots.max()))
        # reclaim before the write (it renumbers nodes) when garbage could be half the
        # pool after it: amortised O(1) per write
        if self._n_leaves + rows.size > 2 * self._live_after_gc + 4 * self.n:
            self.collect(headroom=rows.size)
        digits = self._digits(slots)
        path = [self.roots[rows]]  # old nodes on each pair's path, root first
        for digit in digits:
            node = path[-1]
            ok = node >= 0
            nxt = np.full_like(node, -1)
            nxt[ok] = self._nodes[node[ok], digit[ok]]
            path.append(nxt)
        leaf_index = slots // self.block
        if grouping is None:
            def grouping(div: int) -> tuple[np.ndarray, np.ndarray]:
                """``(first pair of each group, group of each pair)`` for the groups of
                pairs sharing a particle and ``leaf_index // div``."""
                _, first, group = np.unique(rows * (self.fanout**self.depth)
                                            + leaf_index // div, return_index=True,
                                            return_inverse=True)
                return first, group
        # one new leaf block per (particle, block): a copy of the old one, or empty
        first, group = grouping(1)
        new_leaf = self._alloc_leaves(first.size)
        old_leaf = path[-1][first]
        had = old_leaf >= 0
        fresh = None if had.all() else _empty(1, self.block)
        for k, v in self._leaves.items():
            if had.any():
                v[new_leaf[had]] = v[old_leaf[had]]
            if fresh is not None:
                v[new_leaf[~had]] = getattr(fresh, k)[0]
        off = slots % self.block
        for k, val in values.items():
            getattr(self._leaves, k)[new_leaf[group], off] = val
        # one new node per (particle, node) on the paths, bottom-up
        child = new_leaf[group]  # per pair: the new id of its child on the path
        for level in range(self.depth - 1, -1, -1):
            first, group = grouping(self.fanout ** (self.depth - level))
            new = self._alloc_nodes(first.size)
            old = path[level][first]
            ok = old >= 0
            self._nodes[new[ok]] = self._nodes[old[ok]]
            self._nodes[new[~ok]] = -1
            self._nodes[new[group], digits[level]] = child
            child = new[group]
        self.roots[rows] = child

    def own_slots(self, slots: np.ndarray) -> np.ndarray:
        """Make slots ``slots`` (distinct) of every particle its own (compiled path
        copying, :func:`filters.kernels.tree_own`, with :meth:`_write`'s collection
        rule), to be written in place in :meth:`pool` until the next write or
        collection: their positions there, ``(K, N)``."""
        from filters import kernels

        slots = np.asarray(slots, dtype=np.int64)
        if not slots.size:
            return np.zeros((0, self.n), dtype=np.int64)
        pairs = slots.size * self.n
        self.ensure(int(slots.max()))
        if self._n_leaves + pairs > 2 * self._live_after_gc + 4 * self.n:
            self.collect(headroom=pairs)
        # at most a root per particle, a node per pair and level below it, a leaf per pair
        self._reserve(pairs, self.n + pairs * (self.depth - 1))
        flat, self._n_nodes, self._n_leaves = kernels.tree_own(
            self.roots, self._nodes, self._n_nodes, self._n_leaves, self._divisors(),
            self.fanout, self.block, self._leaves, slots)
        return flat

    def pool(self) -> LandmarkBlock:
        """The leaf pool's landmarks as flat views ``(blocks * block, ...)``, indexed by
        :meth:`own_slots`' positions."""
        return self._leaves.map(lambda v: v.reshape((-1,) + v.shape[2:]))

    def grow(self, capacity: int) -> None:
        while self.capacity < capacity:
            # a new root level: the old tree becomes child 0
            new = self._alloc_nodes(self.n)
            self._nodes[new] = -1
            self._nodes[new, 0] = self.roots
            self.roots = np.where(self.roots >= 0, new, -1)
            self.depth += 1

    def resample(self, idx: np.ndarray) -> None:
        # an index copy per particle: blocks are shared, never written in place
        self.roots = self.roots[idx]

    # ------------------------------------------------------------------ memory

    def collect(self, headroom: int = 0) -> None:
        """Drop unreachable nodes and blocks (mark level by level, then compact), keeping
        room for the writes until the next collection plus ``headroom`` blocks."""
        roots_before = self.roots
        live_nodes = []
        frontier = _distinct(self.roots, self._nodes.shape[0])
        for level in range(self.depth):
            live_nodes.append(frontier)
            pool = self._leaves.means.shape[0] if level == self.depth - 1 else \
                self._nodes.shape[0]
            frontier = _distinct(self._nodes[frontier].ravel(), pool)
        live_leaves = frontier
        node_map = np.full(self._nodes.shape[0], -1, dtype=np.int64)
        all_live = np.concatenate(live_nodes) if live_nodes else np.empty(0, np.int64)
        node_map[all_live] = np.arange(all_live.size)
        leaf_map = np.full(self._leaves.means.shape[0], -1, dtype=np.int64)
        leaf_map[live_leaves] = np.arange(live_leaves.size)
        # rewrite pointers: internal levels point at nodes, the last level at leaves; the
        # pools compacted in place (a pool's tail past its count is never read before it
        # is written), grown only where the writes until the next collection (it runs
        # when the pool passes 2 x live + 4 N) would not fit
        if self.compiled:
            from filters import kernels
        remapped = []
        for level, ids in enumerate(live_nodes):
            mapping = leaf_map if level == self.depth - 1 else node_map
            if self.compiled:
                remapped.append(kernels.remap_nodes(ids, self._nodes, mapping))
                continue
            ch = self._nodes[ids]
            remapped.append(np.where(ch >= 0, mapping[np.maximum(ch, 0)], -1))
        node_cap = 2 * all_live.size + (4 * self.n + headroom) * self.depth + 16
        if node_cap > self._nodes.shape[0]:
            self._nodes = np.full((node_cap, self.fanout), -1, dtype=np.int64)
        if remapped:
            self._nodes[: all_live.size] = np.concatenate(remapped)
        self._n_nodes = all_live.size
        cap = 2 * live_leaves.size + 4 * self.n + headroom + 16
        if self.compiled and cap <= self._leaves.means.shape[0]:
            kernels.compact_leaves(self._leaves, live_leaves)  # a leaf only moves down
        else:  # numpy: a gather into a new pool beats one into itself
            leaves = _empty(cap, self.block)
            for k, v in self._leaves.items():
                getattr(leaves, k)[: live_leaves.size] = v[live_leaves]
            self._leaves = leaves
        self._n_leaves = live_leaves.size
        live_root = self.roots >= 0
        self.roots = np.full_like(self.roots, -1)
        self.roots[live_root] = node_map[roots_before[live_root]]
        self._live_after_gc = live_leaves.size

    def nbytes(self) -> int:
        leaves = sum(v[: self._n_leaves].nbytes for _, v in self._leaves.items())
        return int(leaves + self._nodes[: self._n_nodes].nbytes + self.roots.nbytes)
