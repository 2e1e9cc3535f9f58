r"""Fill-reducing orderings and the symbolic analysis of a sparse Cholesky factor.

A Cholesky factor :math:`P A P^T = L L^T` of a pore-pressure Laplacian costs
memory in proportion to the entries of :math:`L` and time in proportion to
:math:`\sum_j c_j^2` (:math:`c_j`: entries of column :math:`j` of :math:`L`),
both set by the ordering :math:`P`.

* :func:`nested_dissection`: geometric nested dissection of the pore centres.
* :func:`metis_ordering`: METIS' multilevel nested dissection (pymetis).
* :func:`column_counts`: :math:`c_j` without computing :math:`L`, from the
  elimination tree (Gilbert, Ng & Peyton 1994), in time nearly linear in the
  entries of :math:`A`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from coupling._jit import JIT, njit

__all__ = ["column_counts", "metis_available", "metis_ordering", "nested_dissection"]


def nested_dissection(adjacency, position, leaf_size=32, n_cuts=1):
    r"""Geometric nested-dissection ordering of a sparse graph.

    Parameters
    ----------
    adjacency : sparse matrix, shape (n, n)
        Symmetric sparsity pattern (values ignored) [-].
    position : ndarray, shape (n, 3)
        A point per node [m] (pore centres).
    leaf_size : int
        Sets of at most this many nodes are not split further.
    n_cuts : int
        Candidate cut planes per split, across the widest axis at the quantiles
        0.5, 0.5 +- 0.05, 0.5 +- 0.1, ...; the one with the smallest separator is
        kept (1: the median only).

    Returns
    -------
    ndarray of int64, shape (n,)
        Permutation: eliminate ``perm[0]`` first.

    Notes
    -----
    Recursive coordinate bisection at the median of the widest axis [1]_. The
    separator is a minimum vertex cover of the graph edges cut by the plane: by
    König's theorem [2]_ its size is that of a maximum matching of the
    bipartite cut graph (augmenting paths), and it is found from the nodes
    reachable by alternating paths from the unmatched ones. It is numbered
    after both halves; the nodes of a leaf are numbered along its widest axis.
    On the pressure Laplacians of 10 000 / 100 000 spheres it needs 3.9 / 422
    GFlop (sum of squared column counts of :math:`L`) against 4.9 / 552 for the
    smaller one-sided boundary of the cut as separator, and 2.75 / 326 for
    METIS, ordering in 0.03 / 0.9 s (METIS 0.45 / 6.6 s).

    References
    ----------
    .. [1] George, A. (1973). Nested dissection of a regular finite element
       mesh. SIAM J. Numer. Anal. 10, 345-363.
    .. [2] Pothen, A. & Fan, C.-J. (1990). Computing the block triangular form
       of a sparse matrix. ACM Trans. Math. Softw. 16, 303-324 (vertex
       separators from bipartite matchings).
    """
    a = sp.csr_matrix(adjacency)
    n = a.shape[0]
    position = np.ascontiguousarray(position, dtype=np.float64)
    if position.shape != (n, 3):
        raise ValueError(f"position must have shape ({n}, 3), got {position.shape}")
    leaf_size = int(leaf_size)
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be >= 1, got {leaf_size!r}")
    n_cuts = int(n_cuts)
    if n_cuts < 1:
        raise ValueError(f"n_cuts must be >= 1, got {n_cuts!r}")
    if not np.all(np.isfinite(position)):
        raise ValueError("position must be finite")
    k = np.arange(n_cuts)
    offsets = 0.05 * np.where(k % 2 == 1, (k + 1) // 2, -(k // 2)).astype(np.float64)
    return _nested_dissection(a.indptr.astype(np.int64), a.indices.astype(np.int64),
                              position, leaf_size, offsets)


def metis_available() -> bool:
    """Whether pymetis (METIS wheels, ``pip install pymetis``) can be imported."""
    try:
        import pymetis  # noqa: F401
    except ImportError:
        return False
    return True


def _graph(matrix):
    """CSR arrays of the symmetric pattern of ``matrix`` without its diagonal (int32)."""
    a = sp.csr_matrix(matrix)
    n = a.shape[0]
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(a.indptr))
    keep = a.indices != rows
    counts = np.bincount(rows[keep], minlength=n)
    xadj = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=xadj[1:])
    return xadj, a.indices[keep].astype(np.int32)


def metis_ordering(matrix):
    """METIS nested-dissection ordering (``METIS_NodeND`` through pymetis).

    Parameters
    ----------
    matrix : sparse matrix, shape (n, n)
        Symmetric matrix; only its pattern off the diagonal is used [-].

    Returns
    -------
    ndarray of int64, shape (n,)
        Permutation: eliminate ``perm[0]`` first (row ``i`` of :math:`P A P^T`
        is row ``perm[i]`` of :math:`A`).

    References
    ----------
    Karypis, G. & Kumar, V. (1998). A fast and high quality multilevel scheme
    for partitioning irregular graphs. SIAM J. Sci. Comput. 20, 359-392.
    """
    try:
        import pymetis
    except ImportError:
        raise ValueError("ordering 'metis' needs pymetis (pip install pymetis)") from None
    n = matrix.shape[0]
    if n <= 1:
        return np.arange(n, dtype=np.int64)
    xadj, adjncy = _graph(matrix)
    if hasattr(pymetis, "CSRAdjacency"):
        perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(xadj, adjncy))
    else:                                       # pymetis before 2025.2
        perm, _ = pymetis.nested_dissection(xadj=xadj, adjncy=adjncy)
    return np.asarray(perm, dtype=np.int64)


@njit(**JIT)
def _column_counts(indptr, indices, perm):
    """Entries per column of L (diagonal included) of the permuted pattern, and the
    elimination tree (``parent``, -1 at roots). Gilbert, Ng & Peyton (1994)."""
    n = perm.size
    iperm = np.empty(n, np.int64)
    for k in range(n):
        iperm[perm[k]] = k
    parent = np.full(n, -1, np.int64)
    ancestor = np.full(n, -1, np.int64)
    for k in range(n):                              # elimination tree, path compression
        o = perm[k]
        for p in range(indptr[o], indptr[o + 1]):
            i = iperm[indices[p]]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    head = np.full(n, -1, np.int64)                 # children lists, then a post-order
    nxt = np.full(n, -1, np.int64)
    for j in range(n - 1, -1, -1):
        if parent[j] != -1:
            nxt[j] = head[parent[j]]
            head[parent[j]] = j
    post = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    k = 0
    for root in range(n):
        if parent[root] != -1:
            continue
        top = 0
        stack[0] = root
        while top >= 0:
            j = stack[top]
            c = head[j]
            if c == -1:
                top -= 1
                post[k] = j
                k += 1
            else:
                head[j] = nxt[c]
                top += 1
                stack[top] = c
    first = np.full(n, -1, np.int64)
    delta = np.empty(n, np.int64)
    for k in range(n):
        j = post[k]
        delta[j] = 1 if first[j] == -1 else 0       # a leaf of the tree
        while j != -1 and first[j] == -1:
            first[j] = k
            j = parent[j]
    maxfirst = np.full(n, -1, np.int64)
    prevleaf = np.full(n, -1, np.int64)
    for j in range(n):
        ancestor[j] = j
    for k in range(n):
        j = post[k]
        if parent[j] != -1:
            delta[parent[j]] -= 1
        o = perm[j]
        for p in range(indptr[o], indptr[o + 1]):
            i = iperm[indices[p]]
            if i <= j or first[j] <= maxfirst[i]:
                continue                            # j is not a leaf of row i's subtree
            maxfirst[i] = first[j]
            jprev = prevleaf[i]
            prevleaf[i] = j
            delta[j] += 1
            if jprev != -1:                         # subsequent leaf: subtract the overlap
                q = jprev
                while q != ancestor[q]:
                    q = ancestor[q]
                s = jprev
                while s != q:
                    s_next = ancestor[s]
                    ancestor[s] = q
                    s = s_next
                delta[q] -= 1
        if parent[j] != -1:
            ancestor[j] = parent[j]
    for j in range(n):                              # parent[j] > j: children come first
        if parent[j] != -1:
            delta[parent[j]] += delta[j]
    return delta, parent


def column_counts(matrix, perm):
    r"""Entries of each column of the Cholesky factor of :math:`P A P^T`.

    Parameters
    ----------
    matrix : sparse matrix, shape (n, n)
        Symmetric matrix (its pattern, both triangles stored) [-].
    perm : array_like of int, shape (n,)
        Ordering: row ``i`` of :math:`P A P^T` is row ``perm[i]`` of :math:`A`.

    Returns
    -------
    ndarray of int64, shape (n,)
        :math:`c_j`, diagonal included: ``counts.sum()`` is the number of
        entries of :math:`L` and ``(counts ** 2).sum()`` its flop count.

    Notes
    -----
    Symbolic only (no numerical cancellation is assumed). Elimination tree
    with path compression (Liu 1986), then the row-subtree leaves of
    Gilbert, Ng & Peyton (1994), SIAM J. Matrix Anal. Appl. 15, 1075-1091.
    """
    a = sp.csr_matrix(matrix)
    perm = np.asarray(perm, dtype=np.int64)
    counts, _ = _column_counts(a.indptr.astype(np.int64), a.indices.astype(np.int64), perm)
    return counts


@njit(**JIT)
def _cover(lo, hi, buf, indptr, indices, side, loc, bl, bh, eptr, eadj, match_l, match_r,
           stamp, queue, stack):
    """Mark with side 3 a minimum vertex cover of the cut edges between side 1 and side 2
    nodes of ``buf[lo:hi]`` (König's theorem); returns its size."""
    nl = 0
    nh = 0
    for k in range(lo, hi):                         # boundary nodes of each side
        v = buf[k]
        s = side[v]
        for p in range(indptr[v], indptr[v + 1]):
            if side[indices[p]] == 3 - s:
                if s == 1:
                    loc[v] = nl
                    bl[nl] = v
                    nl += 1
                else:
                    loc[v] = nh
                    bh[nh] = v
                    nh += 1
                break
    ne = 0                                          # cut edges, compressed by left node
    for i in range(nl):
        v = bl[i]
        eptr[i] = ne
        for p in range(indptr[v], indptr[v + 1]):
            u = indices[p]
            if side[u] == 2 and loc[u] < nh and bh[loc[u]] == u:   # (a symmetric pattern)
                eadj[ne] = loc[u]
                ne += 1
    eptr[nl] = ne
    for i in range(nl):
        match_l[i] = -1
    for j in range(nh):
        match_r[j] = -1
    for i in range(nl):                             # greedy start
        for p in range(eptr[i], eptr[i + 1]):
            j = eadj[p]
            if match_r[j] == -1:
                match_l[i] = j
                match_r[j] = i
                break
    phase = 0
    for j in range(nh):
        stamp[j] = -1
    while True:                                     # augmenting paths, depth first
        found = False
        for root in range(nl):
            if match_l[root] != -1:
                continue
            top = 0
            stack[0] = root
            queue[0] = eptr[root]                   # next edge to try, per stack level
            while top >= 0:
                i = stack[top]
                p = queue[top]
                if p == eptr[i + 1]:
                    top -= 1
                    continue
                queue[top] = p + 1
                j = eadj[p]
                if stamp[j] == phase:
                    continue
                stamp[j] = phase
                if match_r[j] == -1:                # augment along the stack
                    for t in range(top, -1, -1):
                        i = stack[t]
                        jn = match_l[i]
                        match_l[i] = j
                        match_r[j] = i
                        j = jn
                    found = True
                    break
                top += 1
                stack[top] = match_r[j]
                queue[top] = eptr[match_r[j]]
        phase += 1
        if not found:
            break
    # König: Z = nodes reachable from free left nodes by alternating paths;
    # cover = (left not in Z) + (right in Z)
    for i in range(nl):
        loc[bl[i]] = 0                              # 0: not reached, 1: reached
    for j in range(nh):
        loc[bh[j]] = 0
    head = 0
    tail = 0
    for i in range(nl):
        if match_l[i] == -1:
            queue[tail] = i
            tail += 1
            loc[bl[i]] = 1
    while head < tail:
        i = queue[head]
        head += 1
        for p in range(eptr[i], eptr[i + 1]):
            j = eadj[p]
            if loc[bh[j]] == 0:
                loc[bh[j]] = 1
                i2 = match_r[j]
                if i2 != -1 and loc[bl[i2]] == 0:
                    loc[bl[i2]] = 1
                    queue[tail] = i2
                    tail += 1
    size = 0
    for i in range(nl):
        if loc[bl[i]] == 0:
            side[bl[i]] = 3
            size += 1
    for j in range(nh):
        if loc[bh[j]] == 1:
            side[bh[j]] = 3
            size += 1
    return size


@njit(**JIT)
def _sort_leaf(lo, hi, buf, coord, tmp):
    """Order ``buf[lo:hi]`` by ``coord[:hi - lo]`` (stable)."""
    m = hi - lo
    order = np.argsort(coord[:m], kind="mergesort")
    for k in range(m):
        tmp[k] = buf[lo + order[k]]
    buf[lo:hi] = tmp[:m]


@njit(**JIT)
def _nested_dissection(indptr, indices, position, leaf_size, offsets):
    """Permutation of geometric nested dissection with König separators (see
    :func:`nested_dissection`): each range of ``buf`` becomes [low | high | separator]."""
    n = position.shape[0]
    buf = np.arange(n)
    side = np.zeros(n, np.int8)
    loc = np.zeros(n, np.int64)
    bl = np.empty(n, np.int64)
    bh = np.empty(n, np.int64)
    eptr = np.empty(n + 1, np.int64)
    eadj = np.empty(indices.size, np.int64)
    match_l = np.empty(n, np.int64)
    match_r = np.empty(n, np.int64)
    stamp = np.empty(n, np.int64)
    queue = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    coord = np.empty(n)
    tmp = np.empty(n, np.int64)
    tasks = np.empty((2 * n + 2, 2), np.int64)
    tasks[0, 0] = 0
    tasks[0, 1] = n
    n_tasks = 1
    while n_tasks > 0:
        n_tasks -= 1
        lo = tasks[n_tasks, 0]
        hi = tasks[n_tasks, 1]
        m = hi - lo
        if m <= 1:
            continue
        axis = 0
        width = -1.0
        for d in range(3):
            cmin = np.inf
            cmax = -np.inf
            for k in range(lo, hi):
                c = position[buf[k], d]
                cmin = min(cmin, c)
                cmax = max(cmax, c)
            if cmax - cmin > width:
                width = cmax - cmin
                axis = d
        for k in range(lo, hi):
            coord[k - lo] = position[buf[k], axis]
        if m <= leaf_size or width <= 0.0:          # a leaf: along its widest axis
            _sort_leaf(lo, hi, buf, coord, tmp)
            continue
        # candidate planes across the widest axis, at the quantiles 0.5 + offsets
        best_size = -1
        best_axis = axis
        best_cut = 0.0
        n_cand = offsets.size
        for cand in range(n_cand + (1 if n_cand > 1 else 0)):
            if cand < n_cand:
                ax = axis
                for k in range(lo, hi):
                    coord[k - lo] = position[buf[k], ax]
                cut = np.quantile(coord[:m], 0.5 + offsets[cand])
            else:                                   # the best candidate again, kept
                ax = best_axis
                cut = best_cut
                for k in range(lo, hi):
                    coord[k - lo] = position[buf[k], ax]
            n_low = 0
            for k in range(lo, hi):
                if coord[k - lo] > cut:
                    side[buf[k]] = 2
                else:
                    side[buf[k]] = 1
                    n_low += 1
            if n_low == 0 or n_low == m:
                continue
            size = _cover(lo, hi, buf, indptr, indices, side, loc, bl, bh, eptr, eadj,
                          match_l, match_r, stamp, queue, stack)
            if cand < n_cand and (best_size < 0 or size < best_size):
                best_size = size
                best_axis = ax
                best_cut = cut
            if n_cand == 1 or cand == n_cand:
                break
            for k in range(lo, hi):
                side[buf[k]] = 0
        if best_size < 0:                           # no plane splits the set: a leaf
            for k in range(lo, hi):
                side[buf[k]] = 0
                coord[k - lo] = position[buf[k], axis]
            _sort_leaf(lo, hi, buf, coord, tmp)
            continue
        a = 0                                       # stable partition: low, high, separator
        for s in (1, 2, 3):
            for k in range(lo, hi):
                if side[buf[k]] == s:
                    tmp[a] = buf[k]
                    a += 1
            if s == 1:
                n1 = a
            elif s == 2:
                n2 = a
        for k in range(lo, hi):
            side[buf[k]] = 0
        buf[lo:hi] = tmp[:m]
        tasks[n_tasks, 0] = lo + n1                 # high first, low last: low is popped first
        tasks[n_tasks, 1] = lo + n2
        tasks[n_tasks + 1, 0] = lo
        tasks[n_tasks + 1, 1] = lo + n1
        n_tasks += 2
    return buf
