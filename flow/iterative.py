r"""Iterative solve of the reduced pressure system: conjugate gradients preconditioned
by an incomplete Cholesky factorisation and a coarse level of pore aggregates.

:func:`solve_iterative` solves :math:`\mathsf{L}_{uu} x = b` for the symmetric positive
definite reduced Laplacian of :mod:`flow.solver` when its direct factor would not fit in
memory (:class:`~flow.solver.StokesSolver` ``method="auto"``). It stores the lower
triangle once with two value arrays (20 bytes per entry), the full matrix by rows for
the product (24 more) and a few vectors, against
13-16 bytes per entry of a Cholesky factor with :math:`\sim 2.8\, n^{4/3}` entries
(26 GB of factor for the 6.4e6 unknowns of 1e6 spheres).

Method
------
:class:`Preconditioner`: the matrix is reordered by reverse Cuthill-McKee (locality of
the sweeps); its lower triangle (CSC, int32 row indices) gives the incomplete factor,
which has the same pattern (IC(0), [1]_: for the M-matrix of
a conductance Laplacian it exists; a pivot lost to rounding is retried with the diagonal
shifted by :data:`SHIFTS`). With node positions a coarse level is added [3]_: the nodes
are grouped into aggregates (cells of a grid over their bounding box,
:data:`AGGREGATE_NODES` nodes each or more, :func:`aggregate_size`), :math:`R` sums
over an aggregate, and the Galerkin matrix :math:`A_c = R A R^\mathsf{T}` is
factorised directly (:func:`flow.solver.factorize`, geometric ordering of the
aggregates' centroids); the preconditioner is the additive two-level

.. math:: M^{-1} r = (\tilde L \tilde L^\mathsf{T})^{-1} r + R^\mathsf{T} A_c^{-1} R r .

IC(0) damps the local error; the piecewise-constant coarse space carries the smooth
error that IC(0) leaves and whose share makes its iteration count grow with size.
Conjugate gradients [2]_ run as a Python loop over three fused Numba kernels per
iteration: the direction :math:`p = z + R^\mathsf{T} c + \beta p` formed before the
product :math:`q = A p` (which also returns :math:`p^\mathsf{T} q`; by rows of the full
matrix kept in CSR, :data:`PRODUCT_BLOCKS` fixed row blocks on the Numba threads,
:data:`THREADED_PRODUCT`, the same bits for any thread count; by rows it took 5.0 ms
against 5.8 ms by the columns of the lower triangle at 1e5, one thread); the updates of
:math:`x` and :math:`r` with the restriction :math:`R r`; the two IC(0) sweeps giving
:math:`z` and :math:`r^\mathsf{T} z`. The preconditioned residual is kept as its two
parts :math:`z` and :math:`c = A_c^{-1} R r`, so
:math:`r^\mathsf{T} M^{-1} r = r^\mathsf{T} z + (R r)^\mathsf{T} c` needs no extra pass.
The sweeps and the coarse solve are independent: with two Numba threads or more
(:data:`OVERLAP_COARSE`) a worker thread runs the sweeps while the calling thread
solves the coarse system, with the same result bit for bit.

Measured on the reduced Laplacians of ``bench/flow.py``'s packings (conductances
spanning ~1e6 after clamping), one thread, loaded machine (load 6-10 on 2 cores), to a
preconditioned residual of 1e-13:

=================  =================  ===================  ============================
spheres (unknowns)  Jacobi CG          IC(0) CG             IC(0) + coarse CG
=================  =================  ===================  ============================
1e4 (60 348)       1905 it (1e-12)    396 it, 4.1 s        122 it (4 096 coarse), 2.2 s
1e5 (626 343)      --                 868 it, 99 s         177 it (39 304), 16 + 39 s
1e6 (6 370 994)    --                 --                   366 it (97 336), rtol 1e-14
=================  =================  ===================  ============================

The last column is for 16-node aggregates. With :data:`AGGREGATE_NODES` = 24 and
rtol 1e-14: 150 iterations at 1e4 (2 744 aggregates) and 184 at 1e5 (27 000); an
iteration at 1e5 costs, in CPU time of one thread on the loaded machine, 5 ms for the
product, 1 ms for the update, 11 ms for the two sweeps and 9 ms for the coarse solve
(16 ms with 16-node aggregates), the last hidden behind the sweeps with two threads.

At 1e6 spheres the setup took 38 s and the solve 373 s wall (136 s of CPU: the job had
31 % of a core), the whole staged run peaked at 6.9 GB of resident memory (before the
rows of the full matrix were kept for the product: about 0.4 GB more at 1e6).

pyamg 5.4.1 smoothed aggregation (symmetric strength 0.02, energy-minimised
prolongation, symmetric Gauss-Seidel, as a CG preconditioner) took 58 (1e4) and 76
(1e5) iterations but 2x the time of IC(0) CG at 1e4 (same process) and 6 s setup and
0.43 s per iteration at 1e5: not used (and not a dependency). Modified IC (row sums
kept) broke down or converged slower on these heterogeneous conductances.

Stopping test
-------------
:math:`\sqrt{r^\mathsf{T} M^{-1} r} \le \mathrm{rtol}\,\sqrt{b^\mathsf{T} M^{-1} b}` (the
preconditioned residual, free in PCG; less dominated by the highest conductances than
:math:`\lVert r\rVert_2`).

References
----------
.. [1] Meijerink, J. A. & van der Vorst, H. A. (1977). An iterative solution method for
   linear systems of which the coefficient matrix is a symmetric M-matrix. Math. Comp.
   31, 148-162.
.. [2] Hestenes, M. R. & Stiefel, E. (1952). Methods of conjugate gradients for solving
   linear systems. J. Res. Nat. Bur. Stand. 49, 409-436.
.. [3] Nicolaides, R. A. (1987). Deflation of conjugate gradients with applications to
   boundary value problems. SIAM J. Numer. Anal. 24, 355-365.
"""

from __future__ import annotations

import contextlib
import logging
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from coupling._jit import JIT, JIT_PARALLEL, get_num_threads, njit, prange, set_num_threads
from coupling._jit import get_num_threads as _product_threads

logger = logging.getLogger("flow")

#: diagonal shifts (relative) tried in turn when an IC(0) pivot is not positive
SHIFTS = (0.0, 1e-3, 1e-2, 1e-1)

#: fewest unknowns for which a coarse level is built (given node positions)
COARSE_MIN_UNKNOWNS = 2000

#: run the IC(0) sweeps in a worker thread while the coarse system is solved (with two
#: Numba threads or more); the result is the same either way
OVERLAP_COARSE = True

#: fixed row blocks of the threaded product (a multiple of the thread counts of interest)
PRODUCT_BLOCKS = 16

#: run the product on all Numba threads (else on one); the result is the same either way.
#: Off: with the second core busy (load 3.5-10 on 2 cores) the threaded product made the
#: 2-thread solve at 1e5 spheres 1.4x slower; a quiet machine may gain from it
THREADED_PRODUCT = False

#: nodes per aggregate: at 1e5 spheres (626 343 unknowns) 24 against 16 gave 184
#: iterations against 175 and a coarse solve of 9 ms against 16 ms (27 000 against
#: 39 304 aggregates, one thread)
AGGREGATE_NODES = 24

#: most coarse unknowns: the aggregates grow beyond :data:`AGGREGATE_NODES` nodes above
#: :data:`AGGREGATE_NODES` x this many
COARSE_MAX_UNKNOWNS = 100_000


@contextlib.contextmanager
def _sweep_worker(coarse):
    """A one-thread pool for :meth:`Preconditioner._apply` (the IC(0) sweeps beside the
    coarse solve) when there is a coarse level, :data:`OVERLAP_COARSE` is set and Numba
    may use two threads or more; else None."""
    if not (coarse and OVERLAP_COARSE and get_num_threads() >= 2):
        yield None
        return
    with ThreadPoolExecutor(1, thread_name_prefix="flow-ic0") as pool:
        yield pool


def aggregate_size(n):
    """Target nodes per aggregate of the coarse level for `n` unknowns:
    :data:`AGGREGATE_NODES`, or more so
    that there are at most :data:`COARSE_MAX_UNKNOWNS` aggregates."""
    return max(AGGREGATE_NODES, -(-n // COARSE_MAX_UNKNOWNS))


@njit(**JIT)
def _count_lower(indptr, indices, inverse, out_indptr):
    """Column pointers of the lower triangle of P A P^T (CSC) for the CSR ``A`` (no
    duplicates) and ``inverse[i]``, the new index of row i: entry (i, k) lands in column
    inverse[k] when inverse[i] >= inverse[k]."""
    n = inverse.size
    for k in range(n + 1):
        out_indptr[k] = 0
    for i in range(n):
        ii = inverse[i]
        for p in range(indptr[i], indptr[i + 1]):
            kk = inverse[indices[p]]
            if ii >= kk:
                out_indptr[kk + 1] += 1
    for k in range(n):
        out_indptr[k + 1] += out_indptr[k]


@njit(**JIT)
def _fill_lower(indptr, indices, data, inverse, out_indptr, out_indices, out_data):
    """Rows and values of :func:`_count_lower`'s columns, rows ascending in each."""
    n = inverse.size
    fill = out_indptr[:n].copy()
    for i in range(n):
        ii = inverse[i]
        for p in range(indptr[i], indptr[i + 1]):
            kk = inverse[indices[p]]
            if ii >= kk:
                q = fill[kk]
                out_indices[q] = ii
                out_data[q] = data[p]
                fill[kk] = q + 1
    for k in range(n):                      # insertion sort of each (short) column
        for q in range(out_indptr[k] + 1, out_indptr[k + 1]):
            row, value = out_indices[q], out_data[q]
            t = q - 1
            while t >= out_indptr[k] and out_indices[t] > row:
                out_indices[t + 1] = out_indices[t]
                out_data[t + 1] = out_data[t]
                t -= 1
            out_indices[t + 1] = row
            out_data[t + 1] = value


@njit(**JIT)
def ic0_factor(n, indptr, indices, lower, out):
    """IC(0) of the matrix whose lower triangle is the CSC ``(indptr, indices, lower)``
    (rows sorted, the diagonal first in each column): fills ``out`` (same pattern) with
    the factor :math:`\\tilde L`, :math:`\\tilde L \\tilde L^T \\approx A`. Returns -1, or
    the column whose pivot was not positive."""
    diag = np.empty(n)
    for p in range(indptr[n]):
        out[p] = lower[p]
    for j in range(n):
        diag[j] = lower[indptr[j]]
    for k in range(n):
        dk = diag[k]
        if not dk > 0.0:
            return k
        lkk = np.sqrt(dk)
        start, end = indptr[k] + 1, indptr[k + 1]
        out[indptr[k]] = lkk
        for p in range(start, end):
            out[p] /= lkk
        for p in range(start, end):
            j = indices[p]
            ljk = out[p]
            diag[j] -= ljk * ljk
            q0, q1 = indptr[j] + 1, indptr[j + 1]
            for pp in range(p + 1, end):         # rows i > j of column k: entry (i, j)
                i = indices[pp]
                lo, hi = q0, q1
                while lo < hi:
                    mid = (lo + hi) >> 1
                    if indices[mid] < i:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo < q1 and indices[lo] == i:
                    out[lo] -= out[pp] * ljk
                    q0 = lo + 1                  # rows ascend: search on from here
    return -1


@njit(**JIT)
def _sweeps(indptr, indices, factor, r, z):
    """z = (L L^T)^{-1} r for the CSC lower factor L (forward sweep by columns, backward
    by gathers); returns r.z."""
    n = r.size
    for i in range(n):
        z[i] = r[i]
    for j in range(n):
        s = indptr[j]
        x = z[j] / factor[s]
        z[j] = x
        for p in range(s + 1, indptr[j + 1]):
            z[indices[p]] -= factor[p] * x
    rz = 0.0
    for j in range(n - 1, -1, -1):
        s = indptr[j]
        acc = z[j]
        for p in range(s + 1, indptr[j + 1]):
            acc -= factor[p] * z[indices[p]]
        zj = acc / factor[s]
        z[j] = zj
        rz += r[j] * zj
    return rz


@njit(**JIT_PARALLEL)
def _product(blocks, indptr, indices, data, beta, z, coarse, aggregate, p, q, part):
    """The CG direction and its product: p = z + coarse[aggregate] + beta p, then
    q = A p by rows of the full matrix (CSR), the fixed row `blocks` on the Numba
    threads, each row summed in its stored order and p.q summed per block, then over the
    blocks in order: the same bits for any number of threads. Returns p.q."""
    for i in range(p.size):
        p[i] = z[i] + coarse[aggregate[i]] + beta * p[i]
    n_blocks = blocks.size - 1
    for b in prange(n_blocks):
        pq = 0.0
        for i in range(blocks[b], blocks[b + 1]):
            acc = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                acc += data[k] * p[indices[k]]
            q[i] = acc
            pq += p[i] * acc
        part[b] = pq
    total = 0.0
    for b in range(n_blocks):
        total += part[b]
    return total


@njit(**JIT)
def _update(alpha, p, q, x, r, aggregate, restricted):
    """x += alpha p; r -= alpha q; restricted = R r (the sums of r over the aggregates)."""
    for a in range(restricted.size):
        restricted[a] = 0.0
    for i in range(x.size):
        x[i] += alpha * p[i]
        ri = r[i] - alpha * q[i]
        r[i] = ri
        restricted[aggregate[i]] += ri


@njit(**JIT)
def _sum_over(aggregate, r, restricted):
    """restricted = R r."""
    for a in range(restricted.size):
        restricted[a] = 0.0
    for i in range(r.size):
        restricted[aggregate[i]] += r[i]


@njit(**JIT)
def _dot(u, v):
    acc = 0.0
    for i in range(u.size):
        acc += u[i] * v[i]
    return acc


@njit(**JIT)
def _add_gathered(values, index, z):
    """z += values[index]."""
    for i in range(z.size):
        z[i] += values[index[i]]


class Preconditioner:
    """The reordered lower triangle of a matrix, its IC(0) factor and, with node
    positions, the coarse level (module docstring); :meth:`solve` runs CG with them.

    Parameters
    ----------
    matrix : sparse matrix, shape (n, n)
        Symmetric positive definite (only the lower triangle is read) [any unit].
    position : ndarray, shape (n, 3), optional
        Node positions [m]; a coarse level is built from :data:`COARSE_MIN_UNKNOWNS`
        unknowns on.

    Attributes
    ----------
    perm : ndarray of int64
        Reverse Cuthill-McKee order: row ``k`` of the stored matrix is ``perm[k]``.
    shift : float
        Relative diagonal shift the factor needed (0 for an M-matrix in practice).
    aggregate : ndarray of int64 or None
        Aggregate of each stored row (None without a coarse level).
    n_coarse : int
        Aggregates (0 without a coarse level).
    """

    def __init__(self, matrix, position=None):
        matrix = sp.csr_matrix(matrix)
        n = matrix.shape[0]
        self.n = n
        self.perm = reverse_cuthill_mckee(matrix, symmetric_mode=True).astype(np.int64)
        inverse = np.empty(n, dtype=np.int64)
        inverse[self.perm] = np.arange(n)
        if not matrix.has_canonical_format:          # duplicates summed, on a copy
            matrix = matrix.copy()
            matrix.sum_duplicates()
        index = np.int32 if n < 2 ** 31 else np.int64
        self.indptr = np.zeros(n + 1, dtype=np.int64)
        _count_lower(matrix.indptr.astype(np.int64), matrix.indices, inverse, self.indptr)
        self.indices = np.empty(self.indptr[n], dtype=index)
        self.lower = np.empty(self.indptr[n])
        _fill_lower(matrix.indptr.astype(np.int64), matrix.indices,
                    np.ascontiguousarray(matrix.data, dtype=np.float64), inverse,
                    self.indptr, self.indices, self.lower)
        first = self.indices[np.minimum(self.indptr[:-1], max(self.indptr[-1] - 1, 0))]
        missing = (np.diff(self.indptr) == 0) | (first != np.arange(n))
        if np.any(missing):
            row = int(self.perm[np.argmax(missing)])
            raise ValueError(f"matrix has a zero on its diagonal (row {row}): "
                             "not positive definite")
        self.factor = np.empty_like(self.lower)
        self.shift = None
        for shift in SHIFTS:
            diag_at = self.indptr[:-1]
            work = self.lower.copy() if shift else self.lower
            if shift:
                work[diag_at] *= 1.0 + shift
            if ic0_factor(n, self.indptr, self.indices, work, self.factor) < 0:
                self.shift = shift
                break
        if self.shift is None:
            raise ValueError("incomplete Cholesky failed with every diagonal shift "
                             f"{SHIFTS}: the matrix is not positive definite")
        if self.shift:
            logger.info("IC(0) needed a relative diagonal shift of %g", self.shift)
        self.aggregate = None
        self.n_coarse = 0
        self._coarse = None
        if position is not None and n >= COARSE_MIN_UNKNOWNS:
            self._coarse_level(np.asarray(position, dtype=np.float64)[self.perm])
        # the kernels' view of "no coarse level": one aggregate whose correction is 0
        self._aggregate = self.aggregate if self._coarse is not None else np.zeros(n, np.int64)
        self._zero_coarse = np.zeros(max(self.n_coarse, 1))
        self._rows()

    def _coarse_level(self, position):
        """Aggregates (cells of a grid over the bounding box of `position`, about
        :func:`aggregate_size` nodes each) and the factor of the Galerkin coarse matrix
        :math:`R A R^T` (:func:`flow.solver.factorize`)."""
        from .solver import factorize

        n = self.n
        size = aggregate_size(n)
        k = max(1, int(round((n / size) ** (1.0 / 3.0))))
        lo, span = position.min(axis=0), np.ptp(position, axis=0)
        span[span <= 0.0] = 1.0
        cell = np.minimum(((position - lo) / span * k).astype(np.int64), k - 1)
        key = (cell[:, 0] * k + cell[:, 1]) * k + cell[:, 2]
        _, aggregate = np.unique(key, return_inverse=True)
        aggregate = aggregate.astype(np.int64).ravel()
        nc = int(aggregate.max()) + 1
        restrict = sp.csr_matrix((np.ones(n), (aggregate, np.arange(n))), shape=(nc, n))
        lower = sp.csc_matrix((self.lower, self.indices, self.indptr), shape=(n, n))
        half = (restrict @ lower @ restrict.T).tocsr()
        diag = np.bincount(aggregate, weights=self.lower[self.indptr[:-1]], minlength=nc)
        coarse = (half + half.T - sp.diags(diag)).tocsr()
        del lower, half, restrict
        count = np.bincount(aggregate, minlength=nc)[:, None]
        centre = np.stack([np.bincount(aggregate, weights=position[:, d], minlength=nc)
                           for d in range(3)], axis=1) / count
        self._coarse = factorize(coarse, centre)       # geometric ordering of the aggregates
        self.aggregate = aggregate
        self.n_coarse = nc

    @property
    def name(self):
        """"ic0+coarse" with a coarse level, else "ic0"."""
        return "ic0" if self._coarse is None else "ic0+coarse"

    def _rows(self):
        """The full matrix by rows (CSR, int32 columns) and :data:`PRODUCT_BLOCKS` row
        blocks of about equal entries, for :func:`_product`."""
        n = self.n
        lower = sp.csc_matrix((self.lower, self.indices, self.indptr), shape=(n, n))
        full = (lower + sp.tril(lower, -1).T).tocsr()
        full.sort_indices()
        self._rows_indptr = full.indptr.astype(np.int64)
        self._rows_indices = full.indices.astype(self.indices.dtype)
        self._rows_data = np.ascontiguousarray(full.data, dtype=np.float64)
        cut = np.searchsorted(self._rows_indptr[1:], np.linspace(0, self._rows_indptr[-1],
                                                                   PRODUCT_BLOCKS + 1)[1:-1])
        self._blocks = np.concatenate(([0], cut, [n])).astype(np.int64)
        self._block_sums = np.zeros(PRODUCT_BLOCKS)

    def _product(self, beta, z, coarse, p, q):
        """:func:`_product` on the stored rows: the direction into `p`, A p into `q`;
        returns p.q."""
        args = (self._blocks, self._rows_indptr, self._rows_indices, self._rows_data,
                beta, z, coarse, self._aggregate, p, q, self._block_sums)
        threads = _product_threads()
        if THREADED_PRODUCT or threads == 1:
            return _product(*args)
        set_num_threads(1)
        try:
            return _product(*args)
        finally:
            set_num_threads(threads)

    def _restrict(self, r, restricted):
        """restricted = R r (the sums of `r` over the aggregates; one sum without a coarse
        level)."""
        _sum_over(self._aggregate, r, restricted)

    def _apply(self, r, z, restricted, pool=None):
        """z = (L L^T)^{-1} r and the coarse solution c = A_c^{-1} R r (`restricted`
        holding R r), the two at once with a `pool` (a worker thread runs the sweeps while
        this thread solves the coarse system: independent, so the result is the same).
        Returns c (zeros without a coarse level) and r.M^{-1}r = r.z + (R r).c."""
        if self._coarse is None:
            return self._zero_coarse, _sweeps(self.indptr, self.indices, self.factor, r, z)
        if pool is None:
            rz = _sweeps(self.indptr, self.indices, self.factor, r, z)
            coarse = np.ascontiguousarray(self._coarse(restricted), dtype=np.float64)
        else:
            sweeps = pool.submit(_sweeps, self.indptr, self.indices, self.factor, r, z)
            coarse = np.ascontiguousarray(self._coarse(restricted), dtype=np.float64)
            rz = sweeps.result()
        return coarse, rz + _dot(restricted, coarse)

    def precondition(self, r, z):
        """z = M^{-1} r: the IC(0) solve, plus the coarse correction
        :math:`R^T (R A R^T)^{-1} R r` when there is a coarse level. Returns r.z."""
        r = np.ascontiguousarray(r, dtype=np.float64)
        restricted = np.empty(max(self.n_coarse, 1))
        self._restrict(r, restricted)
        coarse, rz = self._apply(r, z, restricted)
        _add_gathered(coarse, self._aggregate, z)
        return rz

    def _pcg(self, b, x, rtol, maxiter, out, pool=None):
        """Preconditioned conjugate gradients [2]_ on A x = b, x holding the start
        (overwritten). Stops when the preconditioned residual norm is at most ``rtol``
        times that of ``b``. Fills ``out`` with iterations, the relative preconditioned
        residual and the relative 2-norm residual; returns True when converged.

        The preconditioned residual is kept as its IC(0) part ``z`` and its coarse part
        ``c`` (:meth:`_apply`); :func:`_product` forms the direction from them while it
        multiplies, :func:`_update` restricts the new residual while it updates it, so
        an iteration reads the matrix once, the factor twice and each vector a few
        times."""
        n = self.n
        agg = self._aggregate
        r, z, p, q = np.empty(n), np.empty(n), np.zeros(n), np.empty(n)
        restricted = np.empty(max(self.n_coarse, 1))
        self._restrict(b, restricted)
        _, bnorm = self._apply(b, z, restricted, pool)
        bb = _dot(b, b)
        if not bnorm > 0.0:                     # b = 0: x = 0 is the solution
            x[:] = 0.0
            out[:] = 0.0
            return True
        self._product(0.0, x, self._zero_coarse, p, q)
        np.subtract(b, q, out=r)
        self._restrict(r, restricted)
        coarse, rz = self._apply(r, z, restricted, pool)
        target = rtol * rtol * bnorm
        it = 0
        beta = 0.0
        converged = rz <= target
        while not converged and it < maxiter:
            pq = self._product(beta, z, coarse, p, q)
            if not pq > 0.0:                    # lost positive definiteness to rounding
                break
            _update(rz / pq, p, q, x, r, agg, restricted)
            coarse, rz_new = self._apply(r, z, restricted, pool)
            it += 1
            beta = rz_new / rz
            rz = rz_new
            converged = rz <= target
        out[0] = it
        out[1] = np.sqrt(max(rz, 0.0) / bnorm)
        out[2] = np.sqrt(_dot(r, r) / bb) if bb > 0.0 else 0.0
        return converged

    def solve(self, rhs, x0=None, rtol=1e-12, maxiter=None, info=None):
        """Conjugate gradients on the stored matrix preconditioned by its factor.

        Arguments as :func:`solve_iterative` (checked there); ``info`` gets
        ``iterations``, ``solve_time``, ``residual``, ``residual_2norm``. Raises
        ``RuntimeError`` naming the residual reached when not converged."""
        n = self.n
        limit = 10 * n + 100 if maxiter is None else int(maxiter)
        t0 = time.perf_counter()
        b = np.ascontiguousarray(rhs, dtype=np.float64)[self.perm]
        x = np.zeros(n) if x0 is None else np.ascontiguousarray(x0, dtype=np.float64)[self.perm]
        out = np.zeros(3)
        from .solver import single_blas_thread

        with single_blas_thread(), _sweep_worker(self._coarse is not None) as pool:
            ok = self._pcg(b, x, float(rtol), limit, out, pool)
        del b
        result = np.empty(n)
        result[self.perm] = x
        iterations, residual = int(out[0]), float(out[1])
        seconds = time.perf_counter() - t0
        if info is not None:
            info.update(iterations=iterations, solve_time=seconds, residual=residual,
                        residual_2norm=float(out[2]))
        logger.debug("IC-CG: n=%d, %d iterations, residual %.3g, %.3f s",
                     n, iterations, residual, seconds)
        if not ok:
            raise RuntimeError(f"IC-preconditioned conjugate gradients did not converge: "
                               f"relative residual {residual:.3e} after {iterations} "
                               f"iterations (rtol {rtol:g}, maxiter {limit})")
        return result


def solve_iterative(a_uu, rhs, *, position=None, x0=None, rtol=1e-12, maxiter=None, info=None):
    r"""Solve :math:`\mathsf{L}_{uu} x = b` by preconditioned conjugate gradients
    (:class:`Preconditioner`: IC(0), and a coarse level when `position` is given).

    Parameters
    ----------
    a_uu : sparse matrix, shape (n, n)
        Symmetric positive definite matrix, e.g. the reduced Laplacian [m³/(Pa s)].
    rhs : array_like, shape (n,)
        Right-hand side [m³/s].
    position : ndarray, shape (n, 3), optional
        Node positions [m] (pore centres): with them, from
        :data:`COARSE_MIN_UNKNOWNS` unknowns on, the preconditioner has a coarse level
        of spatial aggregates (module docstring), 3-6x fewer iterations; without them
        IC(0) alone.
    x0 : array_like, shape (n,), optional
        Starting guess [Pa] (default 0).
    rtol : float
        Relative tolerance of the preconditioned residual [-] (module docstring), in
        (0, 1). Largest pressure difference to the direct solve, relative to the
        largest pressure, on ``bench/flow.py``'s packings: with the coarse level rtol
        1e-12 gives 1.1e-10 (1e4 spheres), 1e-13 gives 9.9e-12 (1e4) and 7.1e-11 (1e5),
        1e-14 gives 1.1e-12 (1e4) for 10 % more iterations; IC(0) alone: 1e-12 gives
        1.6e-10 (1e4) and 2.2e-10 (1e5), 1e-13 gives 8.5e-12 and 2.8e-11. Hence the
        1e-14 of :class:`~flow.solver.StokesSolver` (the error grows about 7x per 10x
        unknowns at fixed rtol).
    maxiter : int, optional
        Iteration limit (default 10 n + 100).
    info : dict, optional
        Filled with ``method`` ("cg/ic0+coarse" or "cg/ic0"), ``iterations``,
        ``setup_time`` and ``solve_time`` [s], ``residual`` (relative preconditioned
        residual reached), ``residual_2norm``, ``shift`` and ``n_coarse`` (coarse
        unknowns, 0 without a coarse level).

    Returns
    -------
    ndarray, shape (n,)
        The solution [Pa].

    Raises
    ------
    ValueError
        A matrix that is not square, a right-hand side or start of the wrong shape, a
        bad ``rtol`` or ``maxiter``, a matrix not positive definite.
    RuntimeError
        No convergence within ``maxiter``: the message names the residual reached.
    """
    if not sp.issparse(a_uu) or a_uu.ndim != 2 or a_uu.shape[0] != a_uu.shape[1]:
        raise ValueError(f"a_uu must be a square sparse matrix, got "
                         f"{type(a_uu).__name__} of shape {getattr(a_uu, 'shape', None)}")
    n = a_uu.shape[0]
    rhs = _vector(rhs, "rhs", n)
    if x0 is not None:
        x0 = _vector(x0, "x0", n)
    if isinstance(rtol, (bool, np.bool_)) or not isinstance(rtol, (int, float, np.integer,
                                                                   np.floating)):
        raise TypeError(f"rtol must be a real number, got {rtol!r}")
    if not (np.isfinite(rtol) and 0.0 < rtol < 1.0):
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    if maxiter is not None:
        if isinstance(maxiter, (bool, np.bool_)) or not isinstance(maxiter, (int, np.integer)):
            raise TypeError(f"maxiter must be an integer, got {maxiter!r}")
        if maxiter < 1:
            raise ValueError(f"maxiter must be >= 1, got {maxiter!r}")
        maxiter = int(maxiter)
    if position is not None:
        position = np.asarray(position)
        if position.shape != (n, 3):
            raise ValueError(f"position must have shape ({n}, 3), got {position.shape}")
    t0 = time.perf_counter()
    if n == 0:
        if info is not None:
            info.update(method="cg/ic0", iterations=0, setup_time=0.0, solve_time=0.0,
                        residual=0.0, residual_2norm=0.0, shift=0.0, n_coarse=0)
        return np.zeros(0)
    pre = Preconditioner(a_uu, position)
    if info is not None:
        info.update(method=f"cg/{pre.name}", setup_time=time.perf_counter() - t0,
                    shift=pre.shift, n_coarse=pre.n_coarse)
    return pre.solve(rhs, x0, float(rtol), maxiter, info)


def _vector(values, name, n):
    if isinstance(values, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got {values!r}")
    arr = np.asarray(values)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {float(arr[~np.isfinite(arr)][0])!r}")
    return arr
