"""The one place where Numba options are set (every kernel imports from here).

``cache=True`` writes compiled kernels to disk so a second process starts
without recompiling; ``fastmath`` is left off so that results do not depend on
instruction reordering and 1- and 2-thread runs agree to round-off.

Numba keys a cached function by the source file that defines it only: a
kernel that calls a changed function of another file would be loaded stale.
Unless the user set ``NUMBA_CACHE_DIR``, the cache therefore lives in a folder
named after a hash of every source file of ``dem_core``
(``~/.cache/multigrain/numba-<hash>``, or ``$XDG_CACHE_HOME``), so any change of
a kernel recompiles everything that may depend on it.
"""
import hashlib
import os
import pathlib

import numba
from numba import get_num_threads, njit, prange, set_num_threads  # noqa: F401


def _source_hash() -> str:
    root = pathlib.Path(__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    h.update(numba.__version__.encode())
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    folder = base / "multigrain" / f"numba-{_source_hash()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # read-only home: Numba's default (__pycache__ beside the modules)
    numba.config.CACHE_DIR = str(folder)


_configure_cache()

JIT = dict(cache=True, nogil=True)
JIT_PARALLEL = dict(cache=True, nogil=True, parallel=True)
# For branch-free arithmetic loops meant to be vectorized by LLVM: the "python" error
# model puts a zero check (and an exception exit) on every float division, which keeps
# such a loop scalar; with "numpy" a division by zero gives inf/nan (IEEE results are
# otherwise identical), so these kernels must select such values away.
JIT_VECTOR = dict(cache=True, nogil=True, error_model="numpy")

__all__ = ["JIT", "JIT_PARALLEL", "JIT_VECTOR", "njit", "prange", "get_num_threads", "set_num_threads"]
