r"""Supernodal triangular solves with a Cholesky factor, in parallel over subtrees.

A factor :math:`P A P^T = L L^T` (CHOLMOD's, any fill-reducing permutation
:math:`P`) is reused for thousands of right-hand sides in a coupled run, where
the two triangular solves are the whole cost of a step. They are memory bound
(each entry of :math:`L` is read once per solve) and CHOLMOD does them on one
core. :class:`SupernodalSolve` stores :math:`L` once more as dense supernodal
blocks and solves with Numba on all threads:

* **Supernodes**: consecutive columns :math:`j, j+1` with
  :math:`\mathrm{parent}(j) = j+1` and one entry fewer in column :math:`j+1`
  have the same sparsity below the diagonal block (Liu, Ng & Peyton 1993,
  SIAM J. Matrix Anal. Appl. 14:242). A supernode of ``w`` columns and ``m``
  rows is an ``m x w`` row-major block and one list of ``m`` row indices: 8
  bytes per entry of :math:`L` instead of 12 for compressed columns, and each
  off-diagonal row is one short dot product.
* **Subtrees**: the elimination tree of the supernodes (parent = the supernode
  of the first row below the block) is split, from its roots down, into a *top*
  set and disjoint complete subtrees, which are packed into ``n_groups`` groups
  of near-equal work (largest first; the split with the least
  ``top + max(group)`` work is kept). A subtree's forward solve writes only its
  own rows and rows of the top set; the latter go to a private accumulator per
  group, which is summed before the top set is solved supernode by supernode.
  The backward solve runs the top set first, then the groups in parallel, each
  reading only its own rows and the finished top rows. In the top set, the
  large panels (the separators' rows below their diagonal blocks) are split
  between the groups: by rows in the forward solve, by columns in the backward
  one. Threads never write the same entry and the split depends only on
  ``n_groups``, so the result does not depend on the number of threads.

In exact arithmetic this is the same substitution as CHOLMOD's; the rounding
differs only in the order of the sums (the tests compare to 1e-12 relative).
Cost of building: one conversion of the factor to compressed columns and a
copy of its entries (process CPU on the loaded 2-core development machine: 0.6 s
for 6.6 million entries, about 50 solves; about 10 s for 1.5e8 entries). On one
thread a solve reads about the entries CHOLMOD's supernodal solve reads and takes
10-15 % less time (the kernels' loops vectorise); the subtree groups add a second
thread.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np

from coupling._jit import JIT, JIT_DOT, JIT_PARALLEL, njit

__all__ = ["SupernodalSolve"]


@njit(**JIT)
def _supernodes(indptr, indices, n):
    """Column ranges of the supernodes of a CSC factor (diagonal first, sorted rows)."""
    start = np.empty(n + 1, np.int64)
    ns = 0
    j = 0
    while j < n:
        start[ns] = j
        ns += 1
        k = j
        while k + 1 < n:
            cnt = indptr[k + 1] - indptr[k]
            if cnt < 2 or indices[indptr[k] + 1] != k + 1 \
                    or indptr[k + 2] - indptr[k + 1] != cnt - 1:
                break
            k += 1
        j = k + 1
    start[ns] = n
    return start[:ns + 1]


_TILE = 64
"""Rows per tile of the column-to-row-major copy of a diagonal triangle (a separator's
triangle of thousands of columns copied column by column misses the cache on every
write)."""


@njit(**JIT)
def _blocks(indptr, indices, data, start, n):
    """Row lists, row-major blocks, pointers and the supernodal elimination tree."""
    ns = start.size - 1
    rptr = np.empty(ns + 1, np.int64)
    bptr = np.empty(ns + 1, np.int64)
    rptr[0] = 0
    bptr[0] = 0
    for s in range(ns):
        c0 = start[s]
        w = start[s + 1] - c0
        m = indptr[c0 + 1] - indptr[c0]
        rptr[s + 1] = rptr[s] + m
        bptr[s + 1] = bptr[s] + m * w
    rows = np.empty(rptr[ns], np.int32)   # half the index traffic of int64 (n < 2**31)
    block = np.zeros(bptr[ns])
    super_of = np.empty(n, np.int64)
    for s in range(ns):
        for c in range(start[s], start[s + 1]):
            super_of[c] = s
    parent = np.full(ns, -1, np.int64)
    for s in range(ns):
        c0 = start[s]
        w = start[s + 1] - c0
        m = rptr[s + 1] - rptr[s]
        p0 = indptr[c0]
        rows[rptr[s]:rptr[s] + m] = indices[p0:p0 + m]
        b0 = bptr[s]
        h = m - w
        for r0 in range(0, w, _TILE):     # diagonal triangle, row-major, by tiles
            r1 = min(r0 + _TILE, w)
            for k in range(r1):
                q = indptr[c0 + k]        # column c0 + k holds rows[k:] of the supernode
                for r in range(max(r0, k), r1):
                    block[b0 + r * w + k] = data[q + r - k]
        for k in range(w):
            q = indptr[c0 + k]
            base = b0 + w * w + k * h     # panel below it, one contiguous run per column
            block[base:base + h] = data[q + w - k:q + w - k + h]
        if m > w:
            parent[s] = super_of[rows[rptr[s] + w]]
    return rows, rptr, block, bptr, parent


@njit(**JIT)
def _subtree_work(parent, work):
    total = work.astype(np.float64)
    for s in range(parent.size):          # children have lower numbers than parents
        if parent[s] >= 0:
            total[parent[s]] += total[s]
    return total


# The kernels below index slices from 0 (``row[k]``, ``k`` in a range): with an offset
# (``block[base + k]``) Numba's negative-index wrap-around cannot be proven dead and the
# loops are not vectorised (7x slower on the triangles, measured).

@njit(**JIT_DOT)
def _forward_triangle(s, y, start, block, bptr):
    c0 = start[s]
    w = start[s + 1] - c0
    b0 = bptr[s]
    ys = y[c0:c0 + w]
    for i in range(w):                    # row-oriented: contiguous rows of the block
        row = block[b0 + i * w:b0 + i * w + i + 1]
        v = 0.0
        for k in range(i):
            v += row[k] * ys[k]
        ys[i] = (ys[i] - v) / row[i]


@njit(**JIT_DOT)
def _forward_panel(s, lo, hi, y, acc, work, top, start, rows, rptr, block, bptr, private):
    """Rows ``lo:hi`` of the panel below supernode ``s``: ``y[rows] -= P y_s``."""
    c0 = start[s]
    w = start[s + 1] - c0
    h = rptr[s + 1] - rptr[s] - w
    p0 = bptr[s] + w * w
    m = hi - lo
    out = work[lo:hi]
    for r in range(m):
        out[r] = 0.0
    k = 0
    while k + 4 <= w:                     # four columns per pass over work
        y0 = y[c0 + k]
        y1 = y[c0 + k + 1]
        y2 = y[c0 + k + 2]
        y3 = y[c0 + k + 3]
        q = p0 + k * h + lo
        col0 = block[q:q + m]
        col1 = block[q + h:q + h + m]
        col2 = block[q + 2 * h:q + 2 * h + m]
        col3 = block[q + 3 * h:q + 3 * h + m]
        for r in range(m):
            out[r] += col0[r] * y0 + col1[r] * y1 + col2[r] * y2 + col3[r] * y3
        k += 4
    while k < w:
        yk = y[c0 + k]
        q = p0 + k * h + lo
        col = block[q:q + m]
        for r in range(m):
            out[r] += col[r] * yk
        k += 1
    r0 = rptr[s] + w + lo
    targets = rows[r0:r0 + m]
    for r in range(m):
        row = targets[r]
        if private and top[row]:
            acc[row] += out[r]
        else:
            y[row] -= out[r]


@njit(**JIT_DOT)
def _forward_super(s, y, acc, work, top, start, rows, rptr, block, bptr, private):
    _forward_triangle(s, y, start, block, bptr)
    h = rptr[s + 1] - rptr[s] - (start[s + 1] - start[s])
    if h > 0:
        _forward_panel(s, 0, h, y, acc, work, top, start, rows, rptr, block, bptr, private)


@njit(**JIT_DOT)
def _backward_panel(s, lo, hi, x, tmp, work, start, rows, rptr, block, bptr):
    """Columns ``lo:hi`` of supernode ``s``: ``tmp = x_s - P^T x[rows]`` (``work`` holds
    the gathered ``x[rows]``)."""
    c0 = start[s]
    w = start[s + 1] - c0
    h = rptr[s + 1] - rptr[s] - w
    p0 = bptr[s] + w * w
    xr = work[:h]
    k = lo
    while k + 4 <= hi:                    # four column dot products per pass
        q = p0 + k * h
        col0 = block[q:q + h]
        col1 = block[q + h:q + 2 * h]
        col2 = block[q + 2 * h:q + 3 * h]
        col3 = block[q + 3 * h:q + 4 * h]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for r in range(h):
            v = xr[r]
            a0 += col0[r] * v
            a1 += col1[r] * v
            a2 += col2[r] * v
            a3 += col3[r] * v
        tmp[k] = x[c0 + k] - a0
        tmp[k + 1] = x[c0 + k + 1] - a1
        tmp[k + 2] = x[c0 + k + 2] - a2
        tmp[k + 3] = x[c0 + k + 3] - a3
        k += 4
    while k < hi:
        q = p0 + k * h
        col = block[q:q + h]
        a = 0.0
        for r in range(h):
            a += col[r] * xr[r]
        tmp[k] = x[c0 + k] - a
        k += 1


@njit(**JIT_DOT)
def _backward_triangle(s, x, tmp, start, block, bptr):
    c0 = start[s]
    w = start[s + 1] - c0
    b0 = bptr[s]
    for k in range(w - 1, -1, -1):        # transposed: row k updates the earlier unknowns
        row = block[b0 + k * w:b0 + k * w + k + 1]
        xk = tmp[k] / row[k]
        x[c0 + k] = xk
        for i in range(k):
            tmp[i] -= row[i] * xk


@njit(**JIT_DOT)
def _gather(s, lo, hi, x, work, start, rows, rptr):
    r0 = rptr[s] + start[s + 1] - start[s] + lo
    source = rows[r0:r0 + hi - lo]
    out = work[lo:hi]
    for r in range(hi - lo):
        out[r] = x[source[r]]


@njit(**JIT_DOT)
def _backward_super(s, x, tmp, work, start, rows, rptr, block, bptr):
    w = start[s + 1] - start[s]
    h = rptr[s + 1] - rptr[s] - w
    _gather(s, 0, h, x, work, start, rows, rptr)
    _backward_panel(s, 0, w, x, tmp, work, start, rows, rptr, block, bptr)
    _backward_triangle(s, x, tmp, start, block, bptr)


SPLIT_PANEL = 32768
"""Panels of top-set supernodes with at least this many entries are split between
the groups (rows in the forward solve, columns in the backward one)."""

@njit(**JIT_PARALLEL)
def _forward_split(s, n_parts, y, acc, work, top, start, rows, rptr, block, bptr):
    h = rptr[s + 1] - rptr[s] - (start[s + 1] - start[s])
    for t in numba.prange(n_parts):
        _forward_panel(s, t * h // n_parts, (t + 1) * h // n_parts, y, acc, work, top, start,
                       rows, rptr, block, bptr, False)


@njit(**JIT_PARALLEL)
def _backward_split(s, n_parts, x, tmp, work, start, rows, rptr, block, bptr):
    w = start[s + 1] - start[s]
    h = rptr[s + 1] - rptr[s] - w
    for t in numba.prange(n_parts):
        _gather(s, t * h // n_parts, (t + 1) * h // n_parts, x, work, start, rows, rptr)
    for t in numba.prange(n_parts):
        _backward_panel(s, t * w // n_parts, (t + 1) * w // n_parts, x, tmp, work, start,
                        rows, rptr, block, bptr)


@njit(**JIT_PARALLEL)
def _solve(b, perm, start, rows, rptr, block, bptr, top, top_rows, top_supers,
           group_supers, group_ptr, split_panel, y, acc, work, tmp, out):
    """``out = A^{-1} b`` with ``P A P^T = L L^T`` (``perm``: ``(P b) = b[perm]``).

    Scratch: ``y`` (n), ``acc`` (groups, n; zero on entry and on return), ``work``
    (groups, max panel height), ``tmp`` (groups, max width)."""
    n = b.size
    n_groups = group_ptr.size - 1
    for i in range(n):
        y[i] = b[perm[i]]
    for g in numba.prange(n_groups):
        for q in range(group_ptr[g], group_ptr[g + 1]):
            _forward_super(group_supers[q], y, acc[g], work[g], top, start, rows, rptr, block,
                           bptr, True)
    for g in range(n_groups):                 # only top rows were accumulated
        a = acc[g]
        for i in top_rows:
            y[i] -= a[i]
            a[i] = 0.0
    for q in range(top_supers.size):
        s = top_supers[q]
        w = start[s + 1] - start[s]
        h = rptr[s + 1] - rptr[s] - w
        _forward_triangle(s, y, start, block, bptr)
        if n_groups > 1 and h * w >= split_panel:
            _forward_split(s, n_groups, y, acc[0], work[0], top, start, rows, rptr, block, bptr)
        elif h > 0:
            _forward_panel(s, 0, h, y, acc[0], work[0], top, start, rows, rptr, block, bptr,
                           False)
    for q in range(top_supers.size - 1, -1, -1):
        s = top_supers[q]
        w = start[s + 1] - start[s]
        h = rptr[s + 1] - rptr[s] - w
        if n_groups > 1 and h * w >= split_panel:
            _backward_split(s, n_groups, y, tmp[0], work[0], start, rows, rptr, block, bptr)
        else:
            _gather(s, 0, h, y, work[0], start, rows, rptr)
            _backward_panel(s, 0, w, y, tmp[0], work[0], start, rows, rptr, block, bptr)
        _backward_triangle(s, y, tmp[0], start, block, bptr)
    for g in numba.prange(n_groups):
        for q in range(group_ptr[g + 1] - 1, group_ptr[g] - 1, -1):
            _backward_super(group_supers[q], y, tmp[g], work[g], start, rows, rptr, block, bptr)
    for i in range(n):
        out[perm[i]] = y[i]


def _split(parent, work, n_groups, max_expansions=256):
    """Top set and groups of whole subtrees (lists of supernode roots), least critical work."""
    ns = parent.size
    subtree = _subtree_work(parent, work)
    children = [[] for _ in range(ns)]
    roots = []
    for s in range(ns):
        (children[parent[s]] if parent[s] >= 0 else roots).append(s)
    heap = [(-subtree[s], s) for s in roots]
    heapq.heapify(heap)
    top_work = 0.0
    expanded = []
    best = None
    for _ in range(max_expansions + 1):
        loads = [0.0] * n_groups
        assign = [[] for _ in range(n_groups)]
        for neg, s in sorted(heap):                     # largest first onto the lightest group
            g = min(range(n_groups), key=loads.__getitem__)
            loads[g] -= neg
            assign[g].append(s)
        cost = top_work + max(loads)
        if best is None or cost < best[0]:
            best = (cost, list(expanded), assign)
        if not heap:
            break
        neg, s = heapq.heappop(heap)
        expanded.append(s)
        top_work += work[s]
        for c in children[s]:
            heapq.heappush(heap, (-subtree[c], c))
    return best[1], best[2]


class SupernodalSolve:
    r"""``solve(b) = A^{-1} b`` from a Cholesky factor :math:`P A P^T = L L^T`.

    Parameters
    ----------
    lower : sparse matrix, shape (n, n)
        The factor :math:`L` (lower triangular, positive diagonal), e.g.
        ``sksparse.cholmod.Factor.L()``.
    perm : array_like of int, shape (n,)
        :math:`P` as an index array: row ``i`` of :math:`P A P^T` is row
        ``perm[i]`` of :math:`A` (``Factor.P()``).
    n_groups : int
        Number of parallel subtree groups (default 2, the cores of the CI
        machine); any number of Numba threads gives the same result.
    split_panel : int
        Top-set panels with at least this many entries are split between the
        groups (default :data:`SPLIT_PANEL`).

    Attributes
    ----------
    n_supernodes : int
    parallel_fraction : float
        Share of the factor's work inside the parallel groups.
    """

    def __init__(self, lower, perm, n_groups=2, split_panel=SPLIT_PANEL):
        import scipy.sparse as sp

        lower = sp.csc_matrix(lower)
        n = lower.shape[0]
        if lower.shape != (n, n):
            raise ValueError(f"the factor must be square, got shape {lower.shape}")
        perm = np.asarray(perm)
        if perm.shape != (n,):
            raise ValueError(f"perm must have shape ({n},), got {perm.shape}")
        if perm.dtype.kind not in "iu":
            raise TypeError(f"perm must be an integer array, got dtype {perm.dtype}")
        perm = perm.astype(np.int64)
        seen = np.bincount(np.clip(perm, 0, max(n - 1, 0)), minlength=n) if n else perm
        if n and (perm.min() < 0 or perm.max() >= n or np.any(seen != 1)):
            bad = int(np.flatnonzero(seen != 1)[0]) if np.any(seen != 1) else int(perm.min())
            raise ValueError(f"perm must be a permutation of 0..{n - 1}; index {bad} is "
                             "missing, repeated or out of range")
        n_groups = int(n_groups)
        if n_groups < 1:
            raise ValueError(f"n_groups must be >= 1, got {n_groups!r}")
        self.split_panel = int(split_panel)
        if n >= 2 ** 31:
            raise ValueError(f"the factor has {n} columns, at most 2**31 - 1 are supported")
        lower.sort_indices()
        indptr = lower.indptr.astype(np.int64)
        indices = lower.indices                     # int32 or int64, as SciPy holds them
        data = np.asarray(lower.data, dtype=np.float64)
        counts = np.diff(indptr)
        first = np.full(n, -1, np.int64)            # row of each column's first entry
        first[counts > 0] = indices[indptr[:-1][counts > 0]]
        if n and np.any(first != np.arange(n)):
            bad = int(np.flatnonzero(first != np.arange(n))[0])
            raise ValueError("the factor must be lower triangular with a stored diagonal; "
                             f"column {bad} is not")
        if n and not np.all(data[indptr[:-1]] > 0.0):
            bad = int(np.flatnonzero(~(data[indptr[:-1]] > 0.0))[0])
            raise ValueError(f"the factor's diagonal must be > 0, got {data[indptr[bad]]!r} "
                             f"in column {bad}")
        start = _supernodes(indptr, indices, n)
        self.rows, self.rptr, self.block, self.bptr, parent = _blocks(indptr, indices, data,
                                                                       start, n)
        self.start = start
        self.perm = perm
        self.n = n
        self.n_supernodes = start.size - 1
        width = np.diff(start)
        work = (np.diff(self.rptr) * width).astype(np.float64)
        expanded, assign = _split(parent, work, n_groups)
        # owner of each supernode: its subtree root's group, or -1 (top)
        owner = np.full(self.n_supernodes, -2, np.int64)
        owner[np.asarray(expanded, dtype=np.int64)] = -1
        for g, group_roots in enumerate(assign):
            owner[np.asarray(group_roots, dtype=np.int64)] = g
        for s in range(self.n_supernodes - 1, -1, -1):   # parents first
            if owner[s] == -2:
                owner[s] = owner[parent[s]]
        self.top_supers = np.flatnonzero(owner == -1).astype(np.int64)
        order = np.argsort(owner, kind="stable")
        order = order[owner[order] >= 0]
        counts = np.bincount(owner[order], minlength=n_groups)
        self.group_supers = order.astype(np.int64)
        self.group_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        col_owner = np.repeat(owner, width)
        self.top = col_owner == -1
        self.top_rows = np.flatnonzero(self.top).astype(np.int64)
        self.max_width = int(width.max()) if width.size else 1
        height = np.diff(self.rptr) - width
        self.max_height = int(height.max()) if height.size else 1
        # scratch of _solve, kept across calls (a solve is not re-entrant)
        self._y = np.empty(n)
        self._acc = np.zeros((n_groups, n))
        self._work = np.empty((n_groups, max(self.max_height, 1)))
        self._tmp = np.empty((n_groups, self.max_width))
        total = float(work.sum()) or 1.0
        self.parallel_fraction = float(work[owner >= 0].sum()) / total

    def __call__(self, b):
        b = np.ascontiguousarray(b, dtype=np.float64)
        if b.shape != (self.n,):
            raise ValueError(f"right-hand side must have shape ({self.n},), got {b.shape}")
        out = np.empty(self.n)
        _solve(b, self.perm, self.start, self.rows, self.rptr, self.block, self.bptr, self.top,
               self.top_rows, self.top_supers, self.group_supers, self.group_ptr,
               self.split_panel, self._y, self._acc, self._work, self._tmp, out)
        return out
