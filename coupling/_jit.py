"""The one place where Numba options are set: every kernel of ``dem_core``,
``flow`` and ``thermal`` takes its decorator options from here.

This module is part of the coupling base layer: it imports no physics package
(it reads their source files, it does not import them), so each of them may
import it.

Options
-------
``cache=True`` writes compiled kernels to disk so a second process starts
without recompiling; ``fastmath`` is left off (except for the reductions of
``JIT_DOT``) so that results do not depend on instruction reordering and 1- and
2-thread runs agree to round-off.

Stale-cache protection
----------------------
Numba keys a cached function by the source file that defines it only: a
kernel that calls a changed function of another file (a flow kernel calling a
geometry helper, a thermal kernel compiled against a changed DEM kernel) would
be loaded stale. Unless the user set ``NUMBA_CACHE_DIR``, the cache therefore
lives in a folder named after a hash of every source file of the packages that
hold kernels (``dem_core``, ``flow``, ``thermal``), of this file and of the
Numba version: ``~/.cache/multigrain/numba-<hash>`` (or under
``$XDG_CACHE_HOME``). Any change of any of these files recompiles every kernel
once, which is the price of never loading a stale one. A package that gains
kernels must be added to ``_KERNEL_PACKAGES``.

Kernels taking compiled functions
---------------------------------
A kernel that receives an ``@njit`` function as an argument (a contact law, a
conductance model) is cached under a key that holds the argument's Numba type,
and the type of a dispatcher is only equal to itself within one process: with
plain ``cache=True`` such a kernel is compiled again, and a new cache entry
written, in every process. :func:`kernel` fixes this with
:class:`StableFunctionCache`; see there for what the key holds.

Compilation notice
------------------
Importing this module says :data:`coupling.progress.COMPILE_NOTICE` at once when the
cache folder holds none of our kernels (a first run: every kernel will compile), before
Numba itself is imported, and installs
:func:`coupling.progress.install_compile_notice`, so that otherwise the first kernel
compiled for want of a cached version says it; once per process either way.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import inspect
import os
import pathlib

from .progress import install_compile_notice, say_compiling

_KERNEL_PACKAGES = ("dem_core", "flow", "thermal")
"""Top-level packages, beside ``coupling``, whose sources key the cache folder."""


def _numba_version() -> str:
    """The installed Numba version, read without importing Numba."""
    try:
        return importlib.metadata.version("numba")
    except importlib.metadata.PackageNotFoundError:   # pragma: no cover - a Numba without metadata
        import numba
        return numba.__version__


def _source_hash(roots) -> str:
    """First 16 hex digits of the SHA-256 of the ``*.py`` files under each
    folder of `roots` (names and contents), of this file and of the Numba
    version. A missing folder counts as empty."""
    h = hashlib.sha256()
    for root in roots:
        root = pathlib.Path(root)
        for path in sorted(root.rglob("*.py")):
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}".encode())
            h.update(path.read_bytes())
    h.update(pathlib.Path(__file__).read_bytes())
    h.update(_numba_version().encode())
    return h.hexdigest()[:16]


def _kernel_roots() -> list[pathlib.Path]:
    top = pathlib.Path(__file__).resolve().parents[1]
    return [top / name for name in _KERNEL_PACKAGES]


def _cache_folder() -> pathlib.Path | None:
    """The cache folder named after the sources (created), or None: ``NUMBA_CACHE_DIR``
    is set, or the home is read-only (then Numba's default, ``__pycache__`` beside the
    modules)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    folder = base / "multigrain" / f"numba-{_source_hash(_kernel_roots())}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder


def _holds_kernels(cache_dir) -> bool:
    """Whether ``cache_dir`` holds a cached kernel of ours: an index file in the folder
    Numba gives one of our source folders there (``<name>_<sha1 of its path>``, Numba's
    ``_CacheLocator.get_suitable_cache_subpath``). A folder that cannot be read counts
    as holding kernels (no notice from here; the compile listener still speaks)."""
    try:
        cache_dir = pathlib.Path(cache_dir)
        if not cache_dir.is_dir():
            return False
        for root in _kernel_roots():
            for folder in {path.parent for path in root.rglob("*.py")}:
                path = os.path.abspath(folder)
                sub = f"{os.path.basename(path)}_{hashlib.sha1(path.encode()).hexdigest()}"
                if any((cache_dir / sub).glob("*.nbi")):
                    return True
        return False
    except OSError:
        return True


_CACHE_FOLDER = _cache_folder()
# An empty cache means that this run compiles its kernels: say so now, before Numba is
# even imported, rather than at the first compilation seconds later (coupling.progress).
_CACHE_DIR = _CACHE_FOLDER if _CACHE_FOLDER is not None else os.environ.get("NUMBA_CACHE_DIR")
if _CACHE_DIR and os.environ.get("NUMBA_DISABLE_JIT", "0").strip() in ("", "0") \
        and not _holds_kernels(_CACHE_DIR):
    say_compiling()

import numba  # noqa: E402
from numba import get_num_threads, njit, prange, set_num_threads  # noqa: E402,F401

# Threading layer: OpenMP first, then Numba's workqueue, TBB last. The parallel kernels
# split their loops statically (the README's note on busy cores), and TBB's finaliser was
# seen to spin forever at interpreter exit (Debian's libtbb12 with numba 0.68). A layer
# chosen by the user (NUMBA_THREADING_LAYER or NUMBA_THREADING_LAYER_PRIORITY) is kept.
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

if _CACHE_FOLDER is not None:
    numba.config.CACHE_DIR = str(_CACHE_FOLDER)

# any later first compilation of a cached kernel in this process says so too
install_compile_notice()

JIT = dict(cache=True, nogil=True)
# Holds the GIL while it runs (the flow kernels that never released it).
JIT_GIL = dict(cache=True)
JIT_PARALLEL = dict(cache=True, nogil=True, parallel=True)
# For branch-free arithmetic loops meant to be vectorized by LLVM: the "python" error
# model puts a zero check (and an exception exit) on every float division, which keeps
# such a loop scalar; with "numpy" a division by zero gives inf/nan (IEEE results are
# otherwise identical), so these kernels must select such values away.
JIT_VECTOR = dict(cache=True, nogil=True, error_model="numpy")
# The dot products of a block row are reductions: LLVM vectorises them only when it
# may reassociate the sum. The order is fixed by the code, not by the threads.
JIT_DOT = dict(cache=True, nogil=True, fastmath={"reassoc", "contract"})


# --- stable cache keys for kernels taking compiled functions -------------------------
# Uses Numba's private caching API (numba.core.caching.FunctionCache._index_key and
# Dispatcher._cache), checked against numba 0.68. tests/test_jit_cache.py fails if a
# Numba release changes it; kernel() then falls back to plain caching (correct, but
# such kernels recompile in every process).
try:
    from numba.core import serialize as _serialize
    from numba.core import types as _types
    from numba.core.dispatcher import Dispatcher as _Dispatcher
    from numba.core.caching import FunctionCache as _FunctionCache
    from numba.core.typing.templates import Signature as _Signature
    from numba.core.typing.templates import signature as _signature
    _HAVE_PRIVATE_CACHE_API = hasattr(_FunctionCache, "_index_key")
except ImportError:   # pragma: no cover - only with an incompatible Numba
    _HAVE_PRIVATE_CACHE_API = False


def _function_key(dispatcher) -> tuple:
    """A key of a compiled function that is equal across processes: module,
    qualified name, Numba options, hash of its whole source file (so a change
    of a global constant of that file counts too) and of its closure (an
    unpicklable closure value makes the key unique to this process)."""
    py_func = dispatcher.py_func
    h = hashlib.sha256()
    try:
        h.update(pathlib.Path(inspect.getsourcefile(py_func)).read_bytes())
    except (TypeError, OSError):
        h.update(py_func.__code__.co_code)
        h.update(repr(py_func.__code__.co_consts).encode())
    for cell in py_func.__closure__ or ():
        value = cell.cell_contents
        if isinstance(value, _Dispatcher):
            h.update(repr(_function_key(value)).encode())
        else:
            try:
                h.update(_serialize.dumps(value))
            except Exception:   # unpicklable: a key of this process only (never loads)
                h.update(os.urandom(16))
    options = repr(sorted((k, repr(v)) for k, v in dispatcher.targetoptions.items()))
    return ("dispatcher", py_func.__module__, py_func.__qualname__, options,
            h.hexdigest()[:16])


def _stable(t):
    """`t` with every dispatcher type (also inside tuples and named tuples)
    replaced by :func:`_function_key`; other types unchanged."""
    if isinstance(t, _types.Dispatcher):
        return _function_key(t.dispatcher)
    if isinstance(t, _types.BaseNamedTuple):
        cls = t.instance_class
        return ("namedtuple", cls.__module__, cls.__qualname__, tuple(t.fields),
                tuple(_stable(x) for x in t.types))
    if isinstance(t, _types.BaseTuple):
        return ("tuple", tuple(_stable(x) for x in t.types))
    return t


if _HAVE_PRIVATE_CACHE_API:
    class StableFunctionCache(_FunctionCache):
        """Numba's function cache with dispatcher types in the index key
        replaced by keys that are equal across processes (see
        :func:`_function_key`).

        A loaded kernel has the passed function inlined; its own callees are
        covered when they live in ``dem_core``, ``flow`` or ``thermal`` (the
        cache folder changes with their sources) or in the function's own file.
        A law calling a helper in another file outside these packages is not
        rechecked: clear the cache after editing such a helper.
        """

        def _index_key(self, sig, codegen):
            key = super()._index_key(sig, codegen)
            sig = key[0]
            if isinstance(sig, _Signature):
                stable = ("signature", tuple(_stable(t) for t in sig.args),
                          _stable(sig.return_type))
            else:
                stable = tuple(_stable(t) for t in sig)
            return (stable,) + tuple(key[1:])

        def load_overload(self, sig, target_context):
            # The loaded signature holds the dispatcher types of the process that
            # saved it; with them the overload would never match a call of this
            # process (and every call would load it again). Put this process's in.
            cres = super().load_overload(sig, target_context)
            if cres is not None and isinstance(sig, tuple):
                cres = cres._replace(signature=_signature(cres.signature.return_type, *sig))
                # the descriptor's argument types register the implementation that a caller
                # compiled in this process looks up to lower its call: this process's types too
                cres.fndesc.argtypes = tuple(sig)
            return cres
else:   # pragma: no cover
    StableFunctionCache = None


def kernel(**options):
    """Decorator of a kernel: :func:`numba.njit` with :data:`JIT` updated by
    `options`, cached with :class:`StableFunctionCache` so that a kernel taking
    ``@njit`` functions as arguments loads from the cache in a new process.

    Examples
    --------
    >>> @kernel(parallel=True)
    ... def apply(law, x, out):
    ...     for i in prange(x.size):
    ...         out[i] = law(x[i])
    """
    settings = {**JIT, **options}

    def wrap(py_func):
        dispatcher = njit(**settings)(py_func)
        # (with NUMBA_DISABLE_JIT=1 njit returns the Python function itself: nothing to cache)
        if settings.get("cache") and StableFunctionCache is not None and hasattr(dispatcher, "py_func"):
            dispatcher._cache = StableFunctionCache(dispatcher.py_func)
        return dispatcher
    return wrap


__all__ = ["JIT", "JIT_DOT", "JIT_GIL", "JIT_PARALLEL", "JIT_VECTOR", "StableFunctionCache", "kernel",
           "njit", "prange", "get_num_threads", "set_num_threads"]
