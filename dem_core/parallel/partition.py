"""Spatial partition of a scene into one box per MPI rank.

Contract
--------
A :class:`Partition` cuts all of space into ``n_parts`` axis-aligned boxes:
half-open ``[lo, hi)`` along each axis, the outer faces at -inf/+inf, so every
point of space lies in exactly one part (:meth:`Partition.locate`). The boxes
are the leaves of a binary cut tree (each internal node cuts its box at one
coordinate along one axis; a point on the cut belongs to the upper side); the
parts are numbered in the tree's depth-first order, lower side first, so
neighbouring numbers are neighbouring boxes.

:func:`rcb_partition` is recursive coordinate bisection [1]_ (or a regular grid
with ``grid=``). It is pure NumPy with stable sorts and no randomness: every
rank that passes the same positions gets the same partition, bit for bit.

References
----------
.. [1] Berger, M. J., Bokhari, S. H. (1987). A partitioning strategy for
   nonuniform problems on multiprocessors. IEEE Trans. Computers C-36(5),
   570-580.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from coupling import checks

__all__ = ["Partition", "rcb_partition"]

logger = logging.getLogger("dem_core.parallel")

_LEAF = -1


@dataclass(frozen=True, eq=False)
class Partition:
    """One box per part and the cut tree that defines them.

    Attributes
    ----------
    n_parts : int
        Number of parts (ranks).
    lo, hi : ndarray, shape (n_parts, 3)
        Lower and upper corners of each part's box [m], float64; the box is
        ``lo <= x < hi`` per axis; the outer faces are -inf/+inf.
    axis, cut : ndarray, shape (n_nodes,)
        Cut tree: node ``k`` cuts along ``axis[k]`` (int32; -1 for a leaf) at
        ``cut[k]`` [m]; node 0 is the root.
    left, right : ndarray, shape (n_nodes,)
        Children of each internal node (int32; -1 for a leaf): ``left`` holds
        ``x[axis] < cut``.
    part : ndarray, shape (n_nodes,)
        Part number of each leaf (int32; -1 for an internal node).
    """

    n_parts: int
    lo: np.ndarray
    hi: np.ndarray
    axis: np.ndarray = field(repr=False)
    cut: np.ndarray = field(repr=False)
    left: np.ndarray = field(repr=False)
    right: np.ndarray = field(repr=False)
    part: np.ndarray = field(repr=False)

    # ------------------------------------------------------------ queries
    def locate(self, positions) -> np.ndarray:
        """Part of each point.

        Parameters
        ----------
        positions : array_like, shape (n, 3)
            Points [m], finite.

        Returns
        -------
        ndarray of int32, shape (n,)
            The part whose box holds each point.
        """
        x = _points("positions", positions)
        node = np.zeros(len(x), dtype=np.int64)
        active = np.flatnonzero(self.axis[node] != _LEAF)
        while active.size:
            k = node[active]
            go_left = x[active, self.axis[k]] < self.cut[k]
            node[active] = np.where(go_left, self.left[k], self.right[k])
            active = active[self.axis[node[active]] != _LEAF]
        return self.part[node].astype(np.int32)

    def neighbours(self, positions, reach) -> tuple[np.ndarray, np.ndarray]:
        """Parts other than its own whose box lies within `reach` of each point.

        These are the ranks on which a particle must exist as a ghost.

        Parameters
        ----------
        positions : array_like, shape (n, 3)
            Points [m], finite.
        reach : float or array_like, shape (n,)
            Distance [m], >= 0: a part is listed when the Euclidean distance
            from the point to the closest point of its (closed) box is <= reach.

        Returns
        -------
        ptr : ndarray of int64, shape (n + 1,)
            Point ``i``'s parts are ``parts[ptr[i]:ptr[i + 1]]``.
        parts : ndarray of int32, shape (m,)
            Ascending for each point; never the point's own part.

        Notes
        -----
        The tree is walked with each point's per-axis distance to the current
        box: a child's box differs from its parent's in one face, so the
        distance along the cut axis becomes ``max(d, x - cut)`` (lower child)
        or ``max(d, cut - x)`` (upper child), and a branch is left as soon as
        ``|d| > reach``.
        """
        x = _points("positions", positions)
        n = len(x)
        r = checks.real_array("reach", reach, finite=True)
        if r.ndim == 0:
            r = np.full(n, float(r))
        elif r.shape != (n,):
            raise ValueError(f"reach must be a scalar or have shape ({n},), got shape {r.shape}")
        if r.size and r.min() < 0.0:
            raise ValueError(f"reach must be >= 0 m, got {float(r.min())!r}")
        r2 = r * r
        own = self.locate(x)
        # only points within reach of a face of their own box can be near another box
        inside = np.minimum(x - self.lo[own], self.hi[own] - x).min(axis=1)
        point = np.flatnonzero(inside <= r).astype(np.int64)
        node = np.zeros(len(point), dtype=np.int64)
        dist = np.zeros((len(point), 3))
        found_point, found_part = [], []
        while point.size:
            leaf = self.axis[node] == _LEAF
            if np.any(leaf):
                p, nd = point[leaf], node[leaf]
                keep = self.part[nd] != own[p]
                found_point.append(p[keep])
                found_part.append(self.part[nd][keep])
                point, node, dist = point[~leaf], node[~leaf], dist[~leaf]
                if not point.size:
                    break
            ax = self.axis[node]
            c = self.cut[node]
            xa = x[point, ax]
            rows = np.arange(len(point))
            d_lo = dist.copy()
            d_lo[rows, ax] = np.maximum(dist[rows, ax], xa - c)
            d_hi = dist.copy()
            d_hi[rows, ax] = np.maximum(dist[rows, ax], c - xa)
            in_lo = np.einsum("ij,ij->i", d_lo, d_lo) <= r2[point]
            in_hi = np.einsum("ij,ij->i", d_hi, d_hi) <= r2[point]
            point = np.concatenate((point[in_lo], point[in_hi]))
            node = np.concatenate((self.left[node][in_lo], self.right[node][in_hi])).astype(np.int64)
            dist = np.concatenate((d_lo[in_lo], d_hi[in_hi]))
        if found_point:
            fp = np.concatenate(found_point)
            fq = np.concatenate(found_part).astype(np.int32)
        else:
            fp = np.zeros(0, dtype=np.int64)
            fq = np.zeros(0, dtype=np.int32)
        order = np.lexsort((fq, fp))
        fp, fq = fp[order], fq[order]
        ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(fp, minlength=n), out=ptr[1:])
        return ptr, np.ascontiguousarray(fq, dtype=np.int32)

    def counts(self, owner) -> np.ndarray:
        """Number of points owned by each part.

        Parameters
        ----------
        owner : array_like of int, shape (n,)
            Part of each point (what :meth:`locate` returns), in ``[0, n_parts)``.

        Returns
        -------
        ndarray of int64, shape (n_parts,)
            Points per part.
        """
        owner = np.asarray(owner)
        if owner.ndim != 1 or (owner.size and owner.dtype.kind not in "iu"):
            raise TypeError(f"owner must be a 1-d integer array, got dtype {owner.dtype} and "
                            f"shape {owner.shape}")
        if owner.size and (owner.min() < 0 or owner.max() >= self.n_parts):
            bad = owner[(owner < 0) | (owner >= self.n_parts)][0]
            raise ValueError(f"owner must lie in [0, {self.n_parts}), got {int(bad)}")
        return np.bincount(owner.astype(np.int64), minlength=self.n_parts).astype(np.int64)

    @staticmethod
    def imbalance(counts) -> float:
        """Load imbalance ``max / mean - 1`` [-] of per-part counts (0 when all are empty)."""
        c = np.asarray(counts, dtype=np.float64)
        if c.ndim != 1 or c.size == 0:
            raise ValueError(f"counts must be a non-empty 1-d array, got shape {c.shape}")
        mean = c.mean()
        return 0.0 if mean == 0.0 else float(c.max() / mean - 1.0)

    # ------------------------------------------------------------ state tree
    def to_tree(self) -> dict:
        """The partition as a checkpoint state tree (arrays and an int)."""
        return {"n_parts": int(self.n_parts), "lo": self.lo.copy(), "hi": self.hi.copy(),
                "axis": self.axis.copy(), "cut": self.cut.copy(), "left": self.left.copy(),
                "right": self.right.copy(), "part": self.part.copy()}

    @classmethod
    def from_tree(cls, tree) -> "Partition":
        """The partition :meth:`to_tree` saved.

        Raises
        ------
        ValueError
            A missing key, or arrays whose shapes or links do not form a cut
            tree with ``n_parts`` leaves.
        """
        missing = [k for k in ("n_parts", "lo", "hi", "axis", "cut", "left", "right", "part")
                   if k not in tree]
        if missing:
            raise ValueError(f"partition tree misses {', '.join(missing)}")
        n_parts = checks.integer("n_parts", tree["n_parts"], lo=1)
        arrays = {k: np.array(tree[k], dtype=np.float64 if k in ("lo", "hi", "cut") else np.int32)
                  for k in ("lo", "hi", "axis", "cut", "left", "right", "part")}
        part = _validated(n_parts, **arrays)
        return part


def _validated(n_parts, lo, hi, axis, cut, left, right, part) -> Partition:
    n_nodes = len(axis)
    for name, arr in (("cut", cut), ("left", left), ("right", right), ("part", part)):
        if arr.shape != (n_nodes,):
            raise ValueError(f"partition tree: {name} must have shape ({n_nodes},), got {arr.shape}")
    for name, arr in (("lo", lo), ("hi", hi)):
        if arr.shape != (n_parts, 3):
            raise ValueError(f"partition tree: {name} must have shape ({n_parts}, 3), got {arr.shape}")
    leaf = axis == _LEAF
    if n_nodes != 2 * n_parts - 1 or int(leaf.sum()) != n_parts:
        raise ValueError(f"partition tree: {n_nodes} nodes with {int(leaf.sum())} leaves do not "
                         f"make {n_parts} parts")
    inner = ~leaf
    if np.any((axis[inner] < 0) | (axis[inner] > 2)) \
            or np.any((left[inner] <= 0) | (left[inner] >= n_nodes)) \
            or np.any((right[inner] <= 0) | (right[inner] >= n_nodes)) \
            or sorted(part[leaf].tolist()) != list(range(n_parts)) \
            or not np.all(np.isfinite(cut[inner])):
        raise ValueError("partition tree: axis, cut, left, right or part do not form a cut tree")
    for arr in (lo, hi, axis, cut, left, right, part):
        arr.setflags(write=False)
    return Partition(n_parts, lo, hi, axis, cut, left, right, part)


def _points(name, positions) -> np.ndarray:
    x = checks.real_array(name, positions)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {x.shape}")
    if x.size and not np.all(np.isfinite(x)):
        i = int(np.argwhere(~np.isfinite(x))[0, 0])
        raise ValueError(f"{name} must be finite, got {x[i].tolist()} at index {i}")
    return np.ascontiguousarray(x)


class _Builder:
    """Accumulates the nodes of a cut tree in depth-first order."""

    def __init__(self):
        self.axis, self.cut, self.left, self.right, self.part = [], [], [], [], []
        self.lo, self.hi = [], []

    def node(self) -> int:
        for lst, v in ((self.axis, _LEAF), (self.cut, np.nan), (self.left, _LEAF),
                       (self.right, _LEAF), (self.part, _LEAF)):
            lst.append(v)
        return len(self.axis) - 1

    def leaf(self, k, lo, hi) -> None:
        self.part[k] = len(self.lo)
        self.lo.append(lo.copy())
        self.hi.append(hi.copy())

    def build(self, n_parts) -> Partition:
        i32 = lambda v: np.array(v, dtype=np.int32)  # noqa: E731
        return _validated(n_parts, np.array(self.lo, dtype=np.float64).reshape(-1, 3),
                          np.array(self.hi, dtype=np.float64).reshape(-1, 3), i32(self.axis),
                          np.array(self.cut, dtype=np.float64), i32(self.left), i32(self.right),
                          i32(self.part))


def _rcb(b: _Builder, k: int, x: np.ndarray, w: np.ndarray, idx: np.ndarray, n_parts: int,
         lo: np.ndarray, hi: np.ndarray) -> None:
    if n_parts == 1:
        b.leaf(k, lo, hi)
        return
    n_lo = n_parts // 2
    n_hi = n_parts - n_lo
    pts = x[idx]
    extent = pts.max(axis=0) - pts.min(axis=0)
    # longest extent first; ties to the lower axis (stable sort of -extent)
    chosen = None
    for ax in np.argsort(-extent, kind="stable"):
        order = np.argsort(pts[:, ax], kind="stable")
        xs = pts[order, ax]
        ws = w[idx][order]
        m = _split_index(xs, ws, n_lo / n_parts, n_lo, len(idx) - n_hi)
        if m is not None:
            chosen = (int(ax), order, xs, m)
            break
    if chosen is None:
        raise ValueError(f"cannot split {len(idx)} particles into {n_parts} ranks: their positions "
                         f"coincide (first index {int(idx[0])}, at {x[idx[0]].tolist()})")
    ax, order, xs, m = chosen
    cut = 0.5 * (xs[m - 1] + xs[m])
    if not xs[m - 1] < cut:      # neighbours one ulp apart: the midpoint rounds onto the lower one
        cut = xs[m]
    b.axis[k], b.cut[k] = ax, cut
    left = b.node()
    b.left[k] = left
    hi_left = hi.copy()
    hi_left[ax] = cut
    _rcb(b, left, x, w, idx[order[:m]], n_lo, lo, hi_left)
    right = b.node()
    b.right[k] = right
    lo_right = lo.copy()
    lo_right[ax] = cut
    _rcb(b, right, x, w, idx[order[m:]], n_hi, lo_right, hi)


def _split_index(xs, ws, fraction, m_min, m_max):
    """Number of sorted points on the lower side: the weighted quantile `fraction`,
    moved to the nearest index in ``[m_min, m_max]`` that separates distinct coordinates;
    None when there is none."""
    n = len(xs)
    total = ws.sum()
    if total > 0.0:
        cw = np.cumsum(ws)
        m = int(np.searchsorted(cw, fraction * total, side="left")) + 1
        # the nearer of cw[m-2] and cw[m-1] to the target
        if m >= 2 and abs(cw[m - 2] - fraction * total) <= abs(cw[m - 1] - fraction * total):
            m -= 1
    else:
        m = int(round(fraction * n))
    m = min(max(m, m_min), m_max)
    distinct = np.flatnonzero(xs[1:] > xs[:-1]) + 1        # valid m: xs[m-1] < xs[m]
    distinct = distinct[(distinct >= m_min) & (distinct <= m_max)]
    if distinct.size == 0:
        return None
    j = int(np.searchsorted(distinct, m))
    candidates = distinct[max(j - 1, 0):j + 1]
    return int(candidates[np.argmin(np.abs(candidates - m))])


def _grid(b: _Builder, k: int, edges, dims, cell, axis: int, lo, hi) -> None:
    """Cut the slabs ``cell[axis][0]:cell[axis][1]`` along `axis`, then the next axes."""
    a, z = cell[axis]
    if z - a == 1:
        if axis == 2:
            b.leaf(k, lo, hi)
            return
        _grid(b, k, edges, dims, cell, axis + 1, lo, hi)
        return
    mid = (a + z) // 2
    cut = edges[axis][mid]
    b.axis[k], b.cut[k] = axis, cut
    left = b.node()
    b.left[k] = left
    hi_left = hi.copy()
    hi_left[axis] = cut
    c_left = list(cell)
    c_left[axis] = (a, mid)
    _grid(b, left, edges, dims, c_left, axis, lo, hi_left)
    right = b.node()
    b.right[k] = right
    lo_right = lo.copy()
    lo_right[axis] = cut
    c_right = list(cell)
    c_right[axis] = (mid, z)
    _grid(b, right, edges, dims, c_right, axis, lo_right, hi)


def rcb_partition(positions, n_parts, weights=None, *, grid=None) -> Partition:
    """Partition space into `n_parts` boxes holding equal shares of the points.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Particle centres [m], finite; n >= n_parts.
    n_parts : int
        Number of parts (ranks), >= 1; any number, not only powers of two.
    weights : array_like, shape (n,), optional
        Work per particle [-], >= 0 (default 1 each): the halves get equal
        total weight.
    grid : tuple of 3 int, optional
        ``(gx, gy, gz)`` with ``gx * gy * gz == n_parts``: a regular grid of the
        points' bounding box instead of bisection (part ``(ix * gy + iy) * gz + iz``).

    Returns
    -------
    Partition

    Raises
    ------
    ValueError
        `n_parts` < 1, fewer particles than parts, a non-finite position
        (its index), weights of the wrong size or negative, a grid whose
        product is not `n_parts`.

    Notes
    -----
    Bisection: a node holding ``k`` parts splits its points along the longest
    extent of their bounding box, at the weighted quantile ``floor(k/2) / k``:
    the lower side gets ``floor(k/2)`` parts, the upper ``ceil(k/2)``. The cut
    lies midway between the two neighbouring coordinates. Equal coordinates
    are never separated (the split moves to the nearest distinct pair, or to
    the next longest axis), so :meth:`Partition.locate` returns the same owners
    the bisection assigned.
    """
    x = _points("positions", positions)
    n_parts = checks.integer("n_parts", n_parts, lo=1)
    n = len(x)
    if n < n_parts:
        raise ValueError(f"fewer particles ({n}) than ranks ({n_parts}): each rank needs at least one")
    if weights is None:
        w = np.ones(n)
    else:
        w = checks.real_array("weights", weights, finite=True)
        if w.shape != (n,):
            raise ValueError(f"weights must have shape ({n},) (one per particle), got {w.shape}")
        if n and w.min() < 0.0:
            i = int(np.argmin(w))
            raise ValueError(f"weights must be >= 0, got {float(w[i])!r} at index {i}")
    b = _Builder()
    root = b.node()
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    if grid is not None:
        try:
            dims = tuple(checks.integer(f"grid[{i}]", g, lo=1) for i, g in enumerate(grid))
        except TypeError:
            if not isinstance(grid, (tuple, list, np.ndarray)):
                raise TypeError(f"grid must be three integers (gx, gy, gz), got {grid!r}") from None
            raise
        if len(dims) != 3:
            raise ValueError(f"grid must be three integers (gx, gy, gz), got {tuple(grid)!r}")
        if dims[0] * dims[1] * dims[2] != n_parts:
            raise ValueError(f"grid {dims} has {dims[0] * dims[1] * dims[2]} cells, not the "
                             f"{n_parts} ranks (n_parts)")
        box_lo, box_hi = x.min(axis=0), x.max(axis=0)
        edges = [box_lo[a] + (box_hi[a] - box_lo[a]) * np.arange(dims[a] + 1) / dims[a]
                 for a in range(3)]
        _grid(b, root, edges, dims, [(0, dims[0]), (0, dims[1]), (0, dims[2])], 0, lo, hi)
    else:
        _rcb(b, root, x, w, np.arange(n), n_parts, lo, hi)
    return b.build(n_parts)
