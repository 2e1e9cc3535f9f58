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


def nested_dissection(adjacency, position, leaf_size=32):
    r"""Geometric nested-dissection ordering of a sparse graph.

    Parameters
    ----------
    adjacency : scipy.sparse.csr_matrix, shape (n, n)
        Symmetric sparsity pattern (values ignored) [-].
    position : ndarray, shape (n, 3)
        A point per node [m] (pore centres).
    leaf_size : int
        Sets of at most this many nodes are not split further.

    Returns
    -------
    ndarray of int64, shape (n,)
        Permutation: eliminate ``perm[0]`` first.

    Notes
    -----
    Recursive coordinate bisection at the median of the widest axis; the
    nodes of one half adjacent to the other half (the smaller of the two such
    sets) form the separator, numbered after both halves [1]_; the nodes of a
    leaf are numbered along its widest axis. On 3-D pore networks it gives
    several times less fill than SuperLU's minimum-degree orderings, and about
    1.5 times the fill of METIS at a quarter of its ordering time.

    References
    ----------
    .. [1] George, A. (1973). Nested dissection of a regular finite element
       mesh. SIAM J. Numer. Anal. 10, 345-363.
    """
    adjacency = sp.csr_matrix(adjacency)
    indptr, indices = adjacency.indptr, adjacency.indices
    n = position.shape[0]
    side = np.zeros(n, dtype=np.int8)
    out = []
    stack = [(np.arange(n), False)]
    while stack:                                # explicit stack: post-order L, R, separator
        nodes, done = stack.pop()
        if done:
            out.append(nodes)
            continue
        if nodes.size <= leaf_size:             # a leaf: along its widest axis
            p = position[nodes]
            out.append(nodes[np.argsort(p[:, int(np.argmax(np.ptp(p, axis=0)))], kind="stable")])
            continue
        p = position[nodes]
        axis = int(np.argmax(p.max(axis=0) - p.min(axis=0)))
        upper = p[:, axis] > np.median(p[:, axis])
        low, high = nodes[~upper], nodes[upper]
        if low.size == 0 or high.size == 0:
            out.append(nodes)
            continue
        seps = []
        for mine, theirs in ((low, high), (high, low)):
            side[theirs] = 2
            starts = indptr[mine]
            count = indptr[mine + 1] - starts
            rows = np.repeat(np.arange(mine.size), count)
            offsets = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
            neighbour = indices[np.repeat(starts, count) + offsets]
            hit = np.zeros(mine.size, dtype=bool)
            hit[rows[side[neighbour] == 2]] = True
            side[theirs] = 0
            seps.append(hit)
        if seps[0].sum() <= seps[1].sum():      # the smaller one-sided separator
            low, high, hit = low, high, seps[0]
        else:
            low, high, hit = high, low, seps[1]
        stack.append((low[hit], True))          # popped last: numbered last
        stack.append((high, False))
        stack.append((low[~hit], False))
    return np.concatenate(out)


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
