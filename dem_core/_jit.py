"""The one place where Numba options are set (every kernel imports from here).

``cache=True`` writes compiled kernels next to their modules (or to
``NUMBA_CACHE_DIR``) so a second process starts without recompiling;
``fastmath`` is left off so that results do not depend on instruction
reordering and 1- and 2-thread runs agree to round-off.
"""
from numba import njit, prange, get_num_threads, set_num_threads  # noqa: F401

JIT = dict(cache=True, nogil=True)
JIT_PARALLEL = dict(cache=True, nogil=True, parallel=True)

__all__ = ["JIT", "JIT_PARALLEL", "njit", "prange", "get_num_threads", "set_num_threads"]
