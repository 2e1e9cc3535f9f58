r"""Sparse matrix-vector products of fixed operators on all Numba threads.

The operators of a coupled PFV step (pore volume rates :math:`\mathsf B\dot x`,
fluid forces :math:`\mathsf F p`, the residual of the pressure solve) are built
once per triangulation and applied every DEM step. SciPy applies them on one
core; :class:`ParallelCSR` splits the rows into blocks of equal numbers of
entries (fixed when it is built) and sums each row in the order of its stored
entries, as SciPy does, so the product is bitwise SciPy's for any number of
threads (with one Numba thread it calls SciPy).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from coupling._jit import JIT_PARALLEL, njit

__all__ = ["ParallelCSR"]

N_BLOCKS = 16
"""Row blocks per product (a multiple of the thread counts of interest)."""


@njit(**JIT_PARALLEL)
def _csr_matvec(bounds, indptr, indices, data, x, out):
    for b in numba.prange(bounds.size - 1):
        for i in range(bounds[b], bounds[b + 1]):
            acc = 0.0
            for q in range(indptr[i], indptr[i + 1]):
                acc += data[q] * x[indices[q]]
            out[i] = acc


class ParallelCSR:
    """``A @ x`` for a fixed sparse matrix ``A`` (any SciPy format), threaded.

    Parameters
    ----------
    matrix : sparse matrix, shape (m, n)
        The operator, in the unit of its use (e.g. [m²] for a volume-rate operator).

    Attributes
    ----------
    shape : tuple
    matrix : scipy.sparse.csr_matrix
        The operator (a canonical copy: duplicates summed, indices sorted).
    """

    def __init__(self, matrix):
        if not sp.issparse(matrix):
            raise TypeError(f"matrix must be a SciPy sparse matrix, got {type(matrix).__name__}")
        a = sp.csr_matrix(matrix, dtype=np.float64, copy=True)
        a.sum_duplicates()
        self.matrix = a
        self.shape = a.shape
        self._indptr = a.indptr.astype(np.int64)
        self._indices = a.indices.astype(np.uint32)     # unsigned: no wrap-around test
        self._data = a.data
        m = a.shape[0]
        targets = np.linspace(0, a.nnz, N_BLOCKS + 1)
        bounds = np.searchsorted(self._indptr, targets, side="left")
        bounds[0], bounds[-1] = 0, m
        self._bounds = np.unique(np.clip(bounds, 0, m)).astype(np.int64)
        if self._bounds.size < 2:
            self._bounds = np.array([0, m], dtype=np.int64)

    @property
    def nnz(self) -> int:
        """Number of stored entries of the matrix."""
        return self.matrix.nnz

    def __matmul__(self, x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.shape[1],):
            raise ValueError(f"vector must have shape ({self.shape[1]},), got {x.shape}")
        if numba.get_num_threads() == 1:             # SciPy's loop is ~20 % faster on one core
            return self.matrix @ x
        out = np.empty(self.shape[0])
        _csr_matvec(self._bounds, self._indptr, self._indices, self._data, x, out)
        return out
