r"""Steady incompressible pore-network (PFV) pressure solver.

Contract
--------
Mass balance of every pore, :math:`\sum_j g_{ij}(p_i - p_j) = s_i`
(:math:`s_i` [m³/s]: fluid injected into pore i through an imposed-flux wall),
i.e. :math:`\mathsf{L} p = s` with the Laplacian of :mod:`flow.network`.
Pores with imposed pressure (Dirichlet, [Pa]) are eliminated:

.. math:: \mathsf{L}_{uu}\, p_u = s_u - \mathsf{L}_{uk}\, p_k .

Boundary conditions per box face (order :data:`flow.triangulation.FACES`):
imposed pressure on all pores touching the face, imposed total flux into the
box distributed over the face's pores by their wall area, or no-flow (the
default); plus imposed pressure on chosen pores, which overrides the faces.
A pore on an edge between two pressure faces gets the mean of their values.

The factorisation of :math:`\mathsf{L}_{uu}` depends only on the conductances
and on *which* pores are Dirichlet; it is kept on the solver and reused when
only values (pressures, fluxes) change. Changing the set of Dirichlet pores
refactorises; a new packing needs a new :class:`~flow.network.PoreNetwork`
and solver. ``n_factorizations`` counts the factorisations.

:func:`solve_reduced` and :func:`reduce_system` are pure; :class:`StokesSolver`
is the thin stateful layer the transient and coupled solvers will extend.
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._checks import index_array, real_array, real_number
from .network import PoreNetwork, open_components
from .ordering import column_counts, metis_available, metis_ordering, nested_dissection
from .triangulation import FACES, face_index

logger = logging.getLogger("flow")


def _available_memory() -> int:
    """MemAvailable of ``/proc/meminfo`` [bytes]; elsewhere the physical memory, or 8 GiB."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


DIRECT_MEMORY_BUDGET = int(0.5 * _available_memory())
"""Largest predicted memory of a direct factorisation [bytes] that ``method="auto"`` of
:class:`StokesSolver` factorises; a larger one is solved by
:func:`flow.iterative.solve_iterative`. Default half the memory available (Linux
``MemAvailable``) when :mod:`flow.solver` is imported, leaving the other half to the
network and the rest of the run; set it to change the switch."""

FACTOR_MEMORY_OVERHEAD = 2.0
"""Memory of a direct factorisation per predicted entry of :math:`L`, in units of
8 bytes. Measured with cvxopt's CHOLMOD (supernodal, METIS and geometric orderings):
the resident memory added by the factorisation is 13.7-16.3 bytes per entry of
:math:`L` at 60 348 unknowns, and the whole solver setup at 626 343 unknowns (100 000
spheres, 1.4e8 entries) adds 1.86 GB, 13.3 bytes per entry."""

SINGLE_SOLVE_CG_MIN = 200_000
"""Unknowns from which ``method="auto"`` of a :class:`StokesSolver` made with
``single_solve=True`` (a field solved once, as :func:`flow.permeability` does) takes
:func:`flow.iterative.solve_iterative` instead of a direct factorisation: its CG then
costs less than ordering and factorising. Measured one thread, quiet 2-core AMD EPYC, on
``bench/flow.py``'s packings: 60 348 unknowns (1e4 spheres): direct 0.29 s (order, symbolic,
numeric, solve) against CG 0.47 s (133 iterations to 1e-14); 626 343 unknowns (1e5
spheres): direct 18.6 s (METIS) against CG 10.7 s (193 iterations). The two fitted power
laws (exponents 1.77 and 1.34) cross near 1.7e5 unknowns."""

FILL_SCREEN = 1.0
r"""Lower bound :math:`c` of the fill :math:`\mathrm{nnz}(L) \ge c\, n^{4/3}` used to skip
the symbolic analysis of :func:`predict_factor_nnz` when even that bound is over
:data:`DIRECT_MEMORY_BUDGET` (nested dissection in 3-D: :math:`O(n^{4/3})`). Measured on
``bench/flow.py``'s packings with METIS (the least fill): :math:`c` = 2.3 at 60 348
unknowns, 2.8 at 626 343."""


def direct_memory(matrix, position=None, ordering="auto"):
    """``(bytes, nnz)``: predicted memory of :func:`factorize` of `matrix` (8 bytes x
    :data:`FACTOR_MEMORY_OVERHEAD` per entry of :math:`L`) and the entries of :math:`L`
    (from :func:`predict_factor_nnz`, or the :data:`FILL_SCREEN` bound when that alone
    exceeds :data:`DIRECT_MEMORY_BUDGET`, or the dense count when even that fits)."""
    n = matrix.shape[0]
    per_entry = 8.0 * FACTOR_MEMORY_OVERHEAD
    dense = n * (n + 1) // 2
    if dense * per_entry <= DIRECT_MEMORY_BUDGET:
        return dense * per_entry, dense
    screen = int(FILL_SCREEN * float(n) ** (4.0 / 3.0))
    if screen * per_entry > DIRECT_MEMORY_BUDGET:
        return screen * per_entry, screen
    nnz = predict_factor_nnz(matrix, position, ordering=ordering)
    return nnz * per_entry, nnz


THREADED_SOLVE_MAX_NNZ = 400_000_000
"""Largest factor (entries of :math:`L`) that :func:`factorize` also copies into a
:class:`~flow.trisolve.SupernodalSolve` for re-solves (8 bytes per entry, plus the zero
upper triangles of the diagonal blocks, 20 % more at 1e5 spheres; cvxopt's CHOLMOD
factor is freed once copied, scikit-sparse's is kept). 1e5 spheres: 1.5e8 entries."""

THREADED_SOLVE = True
"""Whether a METIS factor re-solved many times switches to its copy
(:class:`~flow.trisolve.SupernodalSolve`), on any number of Numba threads (the copy
gives the same bits on 1 and 2 threads). On the 2-core development machine (loaded,
process CPU time per solve, one thread): 9.2-10 ms against 11-14 ms for cvxopt's
CHOLMOD solve of the 10 000-sphere factor (6.6e6 entries), 163 ms against 192 ms at
100 000 spheres (1.5e8 entries); a second thread adds the subtree parallelism
(:mod:`flow.trisolve`). Off: CHOLMOD's own solve throughout."""

THREADED_SOLVE_AFTER = 16
"""CHOLMOD solves of a METIS factor before :func:`factorize` builds its copy and solves
with it (from solve THREADED_SOLVE_AFTER + 1 on; the count is ``solve.state["solves"]``,
saved and restored by :class:`FactorRecord`). The copy costs about 50 CHOLMOD solves of
the factor (reading it out of CHOLMOD and blocking it) and saves 15-25 % of each later
one on one thread; building it only for a factor already used this often bounds the
loss for a network that is soon re-triangulated."""


def cholmod_available() -> bool:
    """Whether CHOLMOD (scikit-sparse, ``sksparse.cholmod``) can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


_CONTROLLER = None


def single_blas_thread():
    """Context holding the BLAS libraries (NumPy's, and the system one CHOLMOD links)
    at one thread. Triangular solves and CG vector updates are memory bound: BLAS
    threads only add spin-waiting, which becomes a 10-50x slowdown when the cores
    are busy (e.g. Numba DEM threads of a coupled run). ``threadpoolctl``."""
    global _CONTROLLER
    if _BLAS_DEPTH[0] > 0:               # already inside: entering again costs ~0.3 ms
        return _Nested()
    from threadpoolctl import ThreadpoolController

    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _Outer(_CONTROLLER.limit(limits=1, user_api="blas"))


_BLAS_DEPTH = [0]


class _Nested:
    def __enter__(self):
        _BLAS_DEPTH[0] += 1

    def __exit__(self, *exc):
        _BLAS_DEPTH[0] -= 1


class _Outer(_Nested):
    def __init__(self, limiter):
        self._limiter = limiter              # threadpoolctl applies the limit on creation

    def __exit__(self, *exc):
        super().__exit__(*exc)
        self._limiter.restore_original_limits()


BACKENDS = ("auto", "cvxopt", "cholmod", "superlu")
"""Names of the direct solvers of :func:`factorize`."""

ORDERINGS = ("auto", "metis", "geometric")
"""Names of the fill-reducing orderings of :func:`factorize`."""

#: direct solver of :func:`factorize` when none is given: one of :data:`BACKENDS`, from the
#: environment variable ``MULTIGRAIN_FLOW_BACKEND`` if set (to run the flow tests with each
#: backend); tests switch it to check that every path gives the same pressures
BACKEND = os.environ.get("MULTIGRAIN_FLOW_BACKEND", "auto")

_PIP_PACKAGE = {"cvxopt": "cvxopt", "cholmod": "scikit-sparse"}

AUTO_BACKENDS = ("cvxopt", "cholmod", "superlu")
"""Preference of ``backend="auto"``: the first installed. Numeric factorisation of the
pressure Laplacian of 10 000 spheres (60 348 unknowns, nested-dissection ordering, one
thread, the one-sided geometric ordering of 5.2 GFlop): cvxopt's CHOLMOD (its wheel
bundles CHOLMOD and a single-threaded OpenBLAS) 0.29 s, scikit-sparse with Debian's
CHOLMOD and OpenBLAS 0.64 s (0.40 s on two BLAS threads), SciPy's SuperLU in symmetric
mode 1.3 s. With the vertex-cover geometric ordering and with METIS, interleaved in one
process (loaded machine): cvxopt 1.7-2.9x faster than scikit-sparse; its OpenBLAS is
built single-threaded (threadpoolctl: threading layer "disabled"), so a second BLAS
thread changes nothing there."""

AUTO_GEOMETRIC_MAX = 300_000
"""``ordering="auto"`` with node positions: :func:`nested_dissection` up to this many
unknowns (about 50 000 spheres), METIS above. cvxopt, one thread, flops = sum of the
squared column counts of :math:`L`: 60 348 unknowns (10 000 spheres): geometric order
0.03 s, 3.9 GFlop; METIS 0.45 s, 2.75 GFlop, numeric 0.18 s (about 1.25x that with the
geometric ordering): the geometric ordering is 0.3 s faster in all. 626 343 unknowns
(100 000 spheres): geometric 0.9 s, 422 GFlop; METIS 6.6 s, 326 GFlop, numeric 9.3 s,
but 1.3-1.9x that with the geometric ordering (best of 5 interleaved runs each on a
loaded machine: 29.0 against 15.9 s), more than the flops say: METIS is 1-2 s faster in
all. Without positions ``"auto"`` is METIS when pymetis (or scikit-sparse) is installed,
else the backend's own ordering (AMD in CHOLMOD, COLAMD in SuperLU)."""

GEOMETRIC_LEAF = 64
"""``leaf_size`` of the :func:`nested_dissection` ordering of :func:`factorize`."""


def backend_available(name: str) -> bool:
    """Whether the direct solver `name` of :data:`BACKENDS` can be used here."""
    if name in ("auto", "superlu"):
        return True
    if name == "cvxopt":
        try:
            import cvxopt.cholmod  # noqa: F401
        except ImportError:
            return False
        return True
    if name == "cholmod":
        return cholmod_available()
    raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {name!r}")


def _backend(backend):
    """The backend to use for `backend` (None: :data:`BACKEND`); errors name the choices
    and the pip package of a backend asked for but not installed."""
    backend = BACKEND if backend is None else backend
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, "
                         f"got {backend!r}")
    if backend == "auto":
        return next(b for b in AUTO_BACKENDS if backend_available(b))
    if not backend_available(backend):
        hint = (" (scikit-sparse builds against SuiteSparse: apt libsuitesparse-dev first)"
                if backend == "cholmod" else "")
        raise ValueError(f"backend {backend!r} needs {_PIP_PACKAGE[backend]} "
                         f"(pip install {_PIP_PACKAGE[backend]}){hint}")
    return backend


def _ordering(ordering, n, position, backend):
    """The ordering for `ordering` ("geometric", "metis", or None: the backend's own)."""
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering must be one of {', '.join(map(repr, ORDERINGS))}, "
                         f"got {ordering!r}")
    if ordering == "geometric" and position is None:
        raise ValueError("ordering 'geometric' needs the node positions")
    metis = metis_available() or backend == "cholmod"
    if ordering == "metis" and not metis:
        raise ValueError("ordering 'metis' needs pymetis (pip install pymetis)")
    if ordering == "auto":
        if position is not None and (n <= AUTO_GEOMETRIC_MAX or not metis):
            return "geometric"
        return "metis" if metis else None
    return ordering


def _position_array(position, n):
    if position is None:
        return None
    position = np.asarray(position, dtype=np.float64)
    if position.shape != (n, 3):
        raise ValueError(f"position must have shape ({n}, 3), got {position.shape}")
    return position


_ORDER_CACHE = [None]          # (key, perm, seconds, fill): the last ordering computed


def _fill(matrix, perm):
    """``(nnz, flops)`` of the factor of `matrix` with `perm` (:func:`column_counts`),
    kept with the cached ordering. A post-order of the elimination tree (CHOLMOD's final
    permutation) permutes the column counts: the same figures."""
    cached = _ORDER_CACHE[0]
    if cached is not None and cached[1] is perm:
        if cached[3] is None:
            counts = column_counts(matrix, perm).astype(np.float64)
            _ORDER_CACHE[0] = cached[:3] + ((int(counts.sum()), float(counts @ counts)),)
        return _ORDER_CACHE[0][3]
    counts = column_counts(matrix, perm).astype(np.float64)
    return int(counts.sum()), float(counts @ counts)


def _permutation(matrix, position, ordering, leaf_size):
    """``(perm, seconds, cached)``: a "geometric" or "metis" ordering of the csr `matrix`
    and the time it took; the last one is kept (``cached``: taken from there), so that
    :func:`predict_factor_nnz` followed by :func:`factorize` of the same matrix orders
    once."""
    import hashlib
    import time

    digest = hashlib.blake2b(digest_size=16)
    for part in (matrix.indptr, matrix.indices) + (() if ordering == "metis" else (position,)):
        digest.update(np.ascontiguousarray(part).view(np.uint8))
    key = (ordering, leaf_size, matrix.shape, digest.digest())
    cached = _ORDER_CACHE[0]
    if cached is not None and cached[0] == key:
        return cached[1], cached[2], True
    t0 = time.perf_counter()
    if ordering == "metis":
        perm = metis_ordering(matrix)
    else:
        perm = nested_dissection(matrix, position, leaf_size=leaf_size)
    seconds = time.perf_counter() - t0
    perm.setflags(write=False)
    _ORDER_CACHE[0] = (key, perm, seconds, None)
    return perm, seconds, False


def predict_factor_nnz(matrix, position=None, ordering="auto") -> int:
    r"""Entries of the Cholesky factor :math:`L` that :func:`factorize` would build.

    Parameters
    ----------
    matrix : sparse matrix, shape (n, n)
        Symmetric positive definite matrix (any unit, e.g. a conductance Laplacian [m³/(Pa s)]).
    position : ndarray, shape (n, 3), optional
        Node positions [m], as for :func:`factorize`.
    ordering : {"auto", "metis", "geometric"}
        As for :func:`factorize` (with its default backend).

    Returns
    -------
    int
        Entries of :math:`L` (diagonal included) with that ordering, from a symbolic
        analysis only (:func:`flow.ordering.column_counts`, 0.03 s for 60 000
        unknowns beside the ordering itself; the ordering is kept for the next
        :func:`factorize` of the same matrix). CHOLMOD's supernodal factor stores
        about 10 % more (explicit zeros of the merged supernodes); 8 bytes each.
    """
    matrix = sp.csr_matrix(matrix)
    n = matrix.shape[0]
    position = _position_array(position, n)
    chosen = _ordering(ordering, n, position, _backend(None))
    if chosen is None:
        raise ValueError("predict_factor_nnz needs the node positions or pymetis "
                         "(pip install pymetis) for an ordering")
    if chosen == "metis" and not metis_available():
        raise ValueError("ordering 'metis' needs pymetis (pip install pymetis)")
    perm, _, _ = _permutation(matrix, position, chosen, GEOMETRIC_LEAF)
    return _fill(matrix, perm)[0]


def factorize(matrix, position=None, backend=None, ordering="auto", info=None):
    r"""Sparse Cholesky factorisation of a symmetric positive definite matrix.

    Parameters
    ----------
    matrix : sparse matrix, shape (n, n)
        The matrix, in any unit (e.g. a conductance Laplacian [m³/(Pa s)]).
    position : ndarray, shape (n, 3), optional
        Node positions [m] for a :func:`nested_dissection` ordering.
    backend : {"auto", "cvxopt", "cholmod", "superlu"}, optional
        Default :data:`BACKEND`. ``"cvxopt"``: CHOLMOD's supernodal Cholesky as
        bundled by the cvxopt wheel (a default dependency); ``"cholmod"``: CHOLMOD
        through scikit-sparse (the solver of YADE's FlowEngine; optional, it builds
        against a system SuiteSparse); ``"superlu"``: SciPy's SuperLU in symmetric
        mode. ``"auto"`` takes the first installed of :data:`AUTO_BACKENDS`
        (measured there).
    ordering : {"auto", "metis", "geometric"}
        Fill-reducing ordering: METIS (:func:`~flow.ordering.metis_ordering`, the
        least fill and the fastest factorisation and re-solves, but 4x the ordering
        time), for a factor that is reused many times (from its
        :data:`THREADED_SOLVE_AFTER`-th solve on, re-solved on all Numba threads by
        its copy in :class:`~flow.trisolve.SupernodalSolve`, :data:`THREADED_SOLVE`), or
        :func:`nested_dissection` of ``position`` (cheap to compute, 1.7-2x the
        flops of METIS); ``"auto"`` picks by size what is the fastest for one
        solve, :data:`AUTO_GEOMETRIC_MAX`.
    info : dict, optional
        Filled with ``backend``, ``ordering`` (the ones used; ``ordering`` is
        ``"amd"``/``"colamd"`` when the backend ordered), ``order_time`` (also when
        the ordering was kept from :func:`predict_factor_nnz`: then ``order_cached``
        is True),
        ``symbolic_time``, ``numeric_time`` [s] (SuperLU: its whole factorisation in
        ``numeric_time``), ``nnz_factor`` (entries of :math:`L`, symbolic count),
        ``flops`` (:math:`\sum_j c_j^2` of the column counts of :math:`L`), ``n``.

    Returns
    -------
    callable
        ``solve(b)`` for right-hand sides of shape (n,); with the CHOLMOD backends
        and METIS it has ``solve.state`` (``"solves"`` so far, and the threaded copy)
        for :class:`FactorRecord`.
    """
    name = _backend(backend)
    n = matrix.shape[0]
    if matrix.shape != (n, n):
        raise ValueError(f"matrix must be square, got shape {matrix.shape}")
    position = _position_array(position, n)
    chosen = _ordering(ordering, n, position, name)
    matrix = sp.csr_matrix(matrix)
    perm, order_time, cached = None, 0.0, False
    if chosen == "geometric" or (chosen == "metis" and metis_available()):
        perm, order_time, cached = _permutation(matrix, position, chosen, GEOMETRIC_LEAF)
    record = dict(backend=name, ordering=chosen, order_time=order_time,
                  order_cached=cached, n=int(n))
    if name == "cvxopt":
        solve, final = _cvxopt_factor(matrix, perm, record)
    elif name == "cholmod":
        solve, final = _cholmod_factor(matrix, perm, record)
    else:
        solve, final = _superlu_factor(matrix, perm, record)
    threaded = record.pop("_threaded", None)
    if info is not None:
        if record["ordering"] is None:
            record["ordering"] = dict(cvxopt="amd", cholmod="amd", superlu="colamd")[name]
        if final is not None:
            record["nnz_factor"], record["flops"] = _fill(matrix,
                                                          final if perm is None else perm)
        info.update(record)
    if chosen == "metis" and name != "superlu":
        return _counted_solve(solve, threaded)
    return solve


def _counted_solve(direct, threaded_factor):
    """``solve(b)`` counting its calls in ``solve.state``: `direct` (CHOLMOD's solve,
    one BLAS thread) until the :data:`THREADED_SOLVE_AFTER`-th solve, then, with
    :data:`THREADED_SOLVE`, a :class:`~flow.trisolve.SupernodalSolve` of
    ``threaded_factor()`` (``(L, perm)``, or None when the factor is too large) on all
    Numba threads."""
    state = dict(solves=0, threaded=None)

    def solve_cholmod(b):
        # the choice depends on the solve count only (restored by
        # FactorRecord.resume_factor), so a restored run switches at the same solve
        threaded = state["threaded"]
        due = THREADED_SOLVE and state["solves"] >= THREADED_SOLVE_AFTER
        if threaded is None and due:
            threaded = False
            factor = threaded_factor()
            if factor is not None:
                from .trisolve import SupernodalSolve

                threaded = SupernodalSolve(*factor)
            state["threaded"] = threaded
        if threaded and due:
            state["solves"] += 1
            return threaded(b)
        with single_blas_thread():
            x = direct(np.ascontiguousarray(b, dtype=np.float64))
        state["solves"] += 1
        return x
    solve_cholmod.state = state               # solves so far, threaded copy (False: too large)
    return solve_cholmod


def _cvxopt_factor(matrix, perm, record):
    """CHOLMOD (cvxopt's wheel) supernodal :math:`L L^T` of the csr `matrix` with `perm`
    (None: CHOLMOD's AMD); returns ``(solve, final permutation)``."""
    import time

    import cvxopt
    from cvxopt import cholmod

    n = matrix.shape[0]
    # lower triangle by columns = upper triangle of the symmetric csr by rows (scipy's
    # tril costs 10x more)
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(matrix.indptr))
    upper = matrix.indices >= rows
    a = cvxopt.spmatrix(cvxopt.matrix(np.asarray(matrix.data[upper], dtype=np.float64)),
                        cvxopt.matrix(matrix.indices[upper].astype(np.int64)),
                        cvxopt.matrix(rows[upper]), (n, n))
    del rows, upper
    p = None if perm is None else cvxopt.matrix(perm.astype(np.int32))

    def build():
        saved = dict(cholmod.options)
        # only the given ordering (by default CHOLMOD also tries AMD: 2.5x the symbolic
        # time); supernodal LL'
        cholmod.options.update(nmethods=1 if perm is not None else 0, supernodal=2,
                               postorder=True)
        try:
            t0 = time.perf_counter()
            factor = cholmod.symbolic(a, p=p)
            t1 = time.perf_counter()
            with _blas_threads(FACTOR_BLAS_THREADS):
                cholmod.numeric(a, factor)
            t2 = time.perf_counter()
        except ArithmeticError as err:
            raise ValueError("the matrix is not positive definite (CHOLMOD stopped at "
                             f"column {err})") from None
        finally:
            cholmod.options.clear()
            cholmod.options.update(saved)
        return factor, t1 - t0, t2 - t1

    factor, symbolic_time, numeric_time = build()
    record.update(symbolic_time=symbolic_time, numeric_time=numeric_time)
    holder = [factor]
    # the permutation CHOLMOD used (it post-orders the elimination tree): P applied to 0..n-1
    final = cvxopt.matrix(np.arange(n, dtype=np.float64))
    cholmod.solve(factor, final, sys=7)
    final = np.rint(np.asarray(final).ravel()).astype(np.int64)

    def solve(b):
        if holder[0] is None:               # read out by threaded(): the same factor again
            holder[0] = build()[0]
        x = cvxopt.matrix(np.asarray(b, dtype=np.float64))
        cholmod.solve(holder[0], x)
        return np.asarray(x).ravel()

    def threaded():
        # getfactor converts the factor in place, after which cvxopt cannot solve with it;
        # solve() rebuilds it if it is needed again (a restored solve count)
        if _fill(matrix, final if perm is None else perm)[0] > THREADED_SOLVE_MAX_NNZ:
            return None
        ccs = cholmod.getfactor(holder[0]).CCS
        holder[0] = None
        lower_factor = sp.csc_matrix((np.asarray(ccs[2]).ravel(), np.asarray(ccs[1]).ravel(),
                                      np.asarray(ccs[0]).ravel()), shape=(n, n))
        return lower_factor, final
    record["_threaded"] = threaded
    return solve, final


def _cholmod_factor(matrix, perm, record):
    """CHOLMOD (scikit-sparse) of the csr `matrix`: with `perm` as a natural ordering of
    the permuted matrix, else CHOLMOD's METIS (ordering "metis") or AMD."""
    import time

    from sksparse.cholmod import analyze

    if perm is None:
        method = "metis" if record["ordering"] == "metis" else "amd"
        t0 = time.perf_counter()
        a = sp.csc_matrix(matrix)
        factor = analyze(a, ordering_method=method)
        t1 = time.perf_counter()
        record.update(order_time=t1 - t0)      # CHOLMOD orders inside its analysis
        with _blas_threads(FACTOR_BLAS_THREADS):
            factor.cholesky_inplace(a)
        t2 = time.perf_counter()
        record.update(symbolic_time=0.0, numeric_time=t2 - t1)
        final = factor.P().astype(np.int64)
        record["_threaded"] = lambda: _small(factor.L(), final)
        if method == "metis":
            return factor, final

        def solve_amd(b):
            with single_blas_thread():
                return factor(np.ascontiguousarray(b, dtype=np.float64))
        return solve_amd, final
    t0 = time.perf_counter()
    a = sp.csc_matrix(matrix[perm][:, perm])
    factor = analyze(a, ordering_method="natural")
    t1 = time.perf_counter()
    with _blas_threads(FACTOR_BLAS_THREADS):
        factor.cholesky_inplace(a)
    t2 = time.perf_counter()
    record.update(symbolic_time=t1 - t0, numeric_time=t2 - t1)
    final = perm[factor.P()]
    record["_threaded"] = lambda: _small(factor.L(), final)

    def solve(b):
        x = np.empty_like(b, dtype=np.float64)
        x[perm] = factor(np.ascontiguousarray(b[perm], dtype=np.float64))
        return x
    if record["ordering"] != "metis":
        def solve_one_thread(b):
            with single_blas_thread():
                return solve(b)
        return solve_one_thread, final
    return solve, final


def _small(lower, perm):
    """``(lower, perm)`` if the factor is small enough for a threaded copy, else None."""
    return (lower, perm) if lower.nnz <= THREADED_SOLVE_MAX_NNZ else None


def _superlu_factor(matrix, perm, record):
    """SciPy's SuperLU in symmetric mode (diagonal pivots) of the csr `matrix`."""
    import time

    options = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    record.update(symbolic_time=0.0)
    t0 = time.perf_counter()
    if perm is None:
        lu = spla.splu(matrix.tocsc(), **options)
        record.update(numeric_time=time.perf_counter() - t0)
        lower = lu.L
        counts = np.diff(lower.indptr).astype(np.float64)
        record.update(nnz_factor=int(lower.nnz), flops=float(np.dot(counts, counts)))
        return lu.solve, None
    lu = spla.splu(matrix[perm][:, perm].tocsc(), permc_spec="NATURAL", **options)
    record.update(numeric_time=time.perf_counter() - t0)

    def solve(b):
        x = np.empty_like(b, dtype=np.float64)
        x[perm] = lu.solve(np.ascontiguousarray(b[perm], dtype=np.float64))
        return x
    return solve, perm


FACTOR_BLAS_THREADS = None
"""BLAS threads of the numeric factorisations (None: the library's default). The
OpenBLAS bundled with cvxopt is built single-threaded (one thread whatever the limit);
Debian's (scikit-sparse) uses all cores: 0.64 s on one thread, 0.40 s on two for 60 348
unknowns. Solves always run on one BLAS thread (:func:`single_blas_thread`)."""


def _blas_threads(count):
    """Context holding the BLAS libraries at `count` threads (None: unchanged)."""
    import contextlib

    if count is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(count), user_api="blas")


def reduce_system(lap, fixed, fixed_values, source):
    r"""Eliminate Dirichlet nodes from :math:`\mathsf{L} p = s`.

    Parameters
    ----------
    lap : scipy.sparse matrix, shape (n, n)
        Laplacian [m³/(Pa s)].
    fixed : ndarray of bool, shape (n,)
        Dirichlet nodes.
    fixed_values : ndarray, shape (n,)
        Imposed values on fixed nodes (others ignored) [Pa].
    source : ndarray, shape (n,)
        Source :math:`s` [m³/s].

    Returns
    -------
    a_uu : csr_matrix
        :math:`\mathsf{L}_{uu}`.
    rhs : ndarray
        :math:`s_u - \mathsf{L}_{uk} p_k` [m³/s].
    a_uk : csr_matrix
        :math:`\mathsf{L}_{uk}` (to rebuild the rhs for new values).
    """
    free = ~fixed
    rows = lap[free]
    a_uu = rows[:, free].tocsr()
    a_uk = rows[:, fixed].tocsr()
    rhs = source[free] - a_uk @ fixed_values[fixed]
    return a_uu, rhs, a_uk


def solve_reduced(solve, a_uu, rhs, *, method="direct", x0=None, rtol=1e-12, maxiter=None):
    """Solve :math:`\\mathsf{L}_{uu} x = b` with a factor ``solve`` or, for ``method="cg"``,
    :func:`flow.iterative.solve_iterative` (incomplete-Cholesky CG, no coarse level)."""
    if method == "direct":
        return solve(rhs)
    from .iterative import solve_iterative

    return solve_iterative(a_uu, rhs, x0=x0, rtol=rtol, maxiter=maxiter)


class FactorRecord:
    """Which factor a solver holds and how often it was solved, as a state tree.

    The solve count decides when a METIS factor of :func:`factorize` switches to its
    threaded copy (whose rounding differs from CHOLMOD's solve), so a solver restored
    from :meth:`factor_state` continues bit for bit only with the count restored.
    Expects ``self._factor_key`` (None: no factor), ``self._factor`` (a solve of
    :func:`factorize`, or None), :meth:`_key_tree` and :meth:`_key_of`, and calls
    :meth:`_counted` on each factor it builds.
    """

    _resume = None

    def factor_state(self):
        """The current factor: ``key`` (``fixed`` mask of the reduced system, ``dt`` [s]
        or None) and ``solves`` (solves with it so far); None before the first factor."""
        if self._factor_key is None:
            return None
        counter = getattr(self._factor, "state", None)
        return dict(key=self._key_tree(self._factor_key),
                    solves=0 if counter is None else int(counter["solves"]))

    def resume_factor(self, tree) -> None:
        """Continue from :meth:`factor_state` `tree` of a solver of the same network.

        A factor held for the saved key keeps its factorisation and takes the saved
        solve count; otherwise it is dropped, and the next one built for the saved key
        (the same matrix, hence the same factor) starts from the saved count.
        """
        if tree is None:
            key, solves = None, 0
        else:
            key, solves = self._key_of(tree["key"]), int(tree["solves"])
        if key is not None and key == self._factor_key:
            counter = getattr(self._factor, "state", None)
            if counter is not None:
                counter["solves"] = solves
            self._resume = None
        else:
            self._factor_key = None
            self._factor = None
            self._resume = None if key is None else (key, solves)

    def _counted(self, key) -> None:
        """Give the factor just built for `key` the count of :meth:`resume_factor`."""
        resume, self._resume = self._resume, None
        counter = getattr(self._factor, "state", None)
        if resume is not None and resume[0] == key and counter is not None:
            counter["solves"] = resume[1]


class BoundaryConditions:
    """Face and pore boundary conditions shared by the steady and transient solvers.

    Expects ``self.network`` (a :class:`PoreNetwork`) and initialises
    ``face_pressure``, ``face_flux`` (one entry per box face, ``None`` = no flow)
    and ``pore_pressure`` (pore index -> Pa) through :meth:`_init_boundary_conditions`.
    """

    def _init_boundary_conditions(self):
        self.face_pressure = [None] * 6
        self.face_flux = [None] * 6
        self.pore_pressure = {}

    def set_face_pressure(self, face, pressure):
        """Impose ``pressure`` [Pa] on every pore touching ``face`` (name or 0..5)."""
        f = face_index(face)
        pressure = real_number(pressure, f"pressure on {FACES[f]}", "Pa")
        self.face_pressure[f] = pressure
        self.face_flux[f] = None

    def set_face_flux(self, face, flux):
        """Impose the total volumetric flux ``flux`` [m³/s] *into* the box through ``face``."""
        f = face_index(face)
        flux = real_number(flux, f"flux on {FACES[f]}", "m³/s")
        self.face_flux[f] = flux
        self.face_pressure[f] = None

    def set_no_flow(self, face):
        """Make ``face`` impermeable (the default)."""
        f = face_index(face)
        self.face_pressure[f] = None
        self.face_flux[f] = None

    def set_pore_pressure(self, pores, pressure):
        """Impose pressures [Pa] on chosen pores (overrides face pressures)."""
        pores = np.atleast_1d(index_array(pores, "pores"))
        values = real_array(pressure, "pore pressure")
        try:
            values = np.broadcast_to(values, pores.shape)
        except ValueError:
            raise ValueError(f"pore pressure of shape {values.shape} does not match the "
                             f"{pores.size} pores") from None
        n = self.network.n_pores
        if pores.size and (pores.min() < 0 or pores.max() >= n):
            raise ValueError(f"pore indices must be in 0..{n - 1}, "
                             f"got {pores.min()}..{pores.max()}")
        for p, v in zip(pores.tolist(), values.tolist()):
            self.pore_pressure[p] = v

    def clear_pore_pressure(self):
        """Remove all pore pressures set with :meth:`set_pore_pressure`."""
        self.pore_pressure = {}

    def _imposed_pressures(self):
        """``(fixed, values)``: pores with an imposed pressure and the pressures [Pa]
        (a pore on several pressure faces takes their mean; pore pressures win).
        Read-only arrays, cached while the boundary conditions are unchanged."""
        key = (tuple(self.face_pressure), tuple(self.pore_pressure.items()))
        cached = getattr(self, "_imposed_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        fixed, values = self._assemble_imposed_pressures()
        fixed.setflags(write=False)
        values.setflags(write=False)
        self._imposed_cache = (key, fixed, values)
        return fixed, values

    def _assemble_imposed_pressures(self):
        net = self.network
        n = net.n_pores
        total = np.zeros(n)
        count = np.zeros(n)
        for f, value in enumerate(self.face_pressure):
            if value is not None:
                on = net.boundary[:, f]
                total[on] += value
                count[on] += 1.0
        fixed = count > 0
        values = np.where(fixed, total / np.maximum(count, 1.0), 0.0)
        if self.pore_pressure:
            idx = np.fromiter(self.pore_pressure.keys(), dtype=np.int64)
            fixed[idx] = True
            values[idx] = np.fromiter(self.pore_pressure.values(), dtype=np.float64)
        return fixed, values

    def _source(self, fixed):
        """Imposed face fluxes [m³/s] spread over the free pores of each face by wall area."""
        net = self.network
        source = np.zeros(net.n_pores)
        for f, flux in enumerate(self.face_flux):
            if flux is None or flux == 0.0:
                continue
            area = np.where(fixed, 0.0, net.wall_area[:, f])
            if area.sum() <= 0.0:
                raise ValueError(f"flux imposed on {FACES[f]} but none of its pores is free "
                                 "(all carry an imposed pressure)")
            source += flux * area / area.sum()
        return source


class StokesSolver(FactorRecord, BoundaryConditions):
    """Steady pressure field of a :class:`~flow.network.PoreNetwork`.

    Parameters
    ----------
    network : PoreNetwork
    method : {"auto", "direct", "cg"}
        ``"direct"``: a factor (:func:`factorize`) reused across solves; ``"cg"``:
        conjugate gradients preconditioned by an incomplete Cholesky factor and a coarse
        level of pore aggregates (:mod:`flow.iterative`, the preconditioner kept like a
        factor), warm-started
        from the last solution; ``"auto"``: direct unless the predicted memory of the
        factor (:func:`direct_memory`) exceeds :data:`DIRECT_MEMORY_BUDGET`.
        ``factor_info["method"]`` says which ran.
    single_solve : bool
        The field is solved once (a permeability): ``method="auto"`` then also takes CG
        from :data:`SINGLE_SOLVE_CG_MIN` unknowns, where it is faster than factorising.
        Default False (a factor reused by later solves).
    rtol : float
        Relative (preconditioned) residual tolerance of CG [-],
        :func:`flow.iterative.solve_iterative`; the default 1e-14 keeps the pressures
        within 1e-10 (relative to the largest) of the direct solve (1e-13 gives 7.1e-11
        at 1e5 spheres, and the error grows about 7x per 10x unknowns).
    ordering : {"auto", "geometric", "metis"}
        Ordering of the factor (:func:`factorize`): ``"auto"`` (the default: the
        cheapest for one or a few solves by size, e.g. :func:`flow.permeability`),
        ``"geometric"`` or ``"metis"`` (for a factor re-solved many times, as the
        coupled :class:`~flow.engine.FlowParticipant` does).

    Attributes
    ----------
    factor_info : dict or None
        The ``info`` of :func:`factorize` for the last factorisation (None before), with
        ``method`` "direct"; or, on the iterative path, ``method`` "cg",
        ``preconditioner`` ("ic0+coarse" or "ic0", :class:`flow.iterative.Preconditioner`),
        ``n_coarse``, ``setup_time`` [s], and after each solve that solve's
        ``iterations``, ``solve_time`` [s], ``residual``.

    Notes
    -----
    Set boundary conditions with :meth:`set_face_pressure`,
    :meth:`set_face_flux`, :meth:`set_pore_pressure`; then :meth:`solve`.
    Preconditions of :meth:`solve`: a pressure is imposed somewhere, otherwise
    the system is singular and ``ValueError`` is raised. Groups of pores
    connected (through throats of non-zero conductance) to no imposed pressure
    -- pores sealed by overlapping spheres -- carry no flow; they are listed in
    the mask ``isolated``, get pressure 0 and receive no imposed flux.
    """

    def __init__(self, network: PoreNetwork, method="auto", rtol=1e-14, ordering="auto", *,
                 single_solve=False):
        if method not in ("auto", "direct", "cg"):
            raise ValueError(f"method must be 'auto', 'direct' or 'cg', got {method!r}")
        if not isinstance(single_solve, (bool, np.bool_)):
            raise TypeError(f"single_solve must be True or False, got {single_solve!r}")
        self.single_solve = bool(single_solve)
        if ordering not in ORDERINGS:
            raise ValueError(f"ordering must be one of {', '.join(map(repr, ORDERINGS))}, "
                             f"got {ordering!r}")
        self.network = network
        self.method = method
        self.ordering = ordering
        self.rtol = real_number(rtol, "rtol", positive=True)
        self._init_boundary_conditions()
        self.pressure = None
        self.n_factorizations = 0
        self._factor_key = None
        self._factor = None
        self.factor_info = None
        self._a_uu = None
        self._a_uk = None
        self.isolated = None
        self._volume_source_last = None

    # -- assembly ------------------------------------------------------------------------
    def _dirichlet(self):
        fixed, values = self._imposed_pressures()
        split = self._split(fixed)
        self.isolated = split[0]
        return split[1], values

    def _split(self, imposed):
        """``(isolated, fixed, free_index, fixed_index)`` of the imposed-pressure mask
        `imposed`: the isolated pores, the eliminated ones (imposed or isolated) and the
        indices of the free and eliminated pores. Read-only arrays, cached while the
        imposed set is unchanged (its values may change: the factor is kept then too)."""
        key = imposed.tobytes()
        cached = getattr(self, "_split_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        isolated = self._isolated(imposed)
        fixed = imposed | isolated
        split = (isolated, fixed, np.flatnonzero(~fixed), np.flatnonzero(fixed))
        for a in split:
            a.setflags(write=False)
        self._split_cache = (key, split)
        return split

    def _isolated(self, fixed):
        """Pores in groups connected to no imposed pressure; ``ValueError`` if all are."""
        net = self.network
        if not np.any(fixed):
            raise ValueError("no pressure imposed anywhere: the incompressible system is "
                             "singular; impose a pressure on a face or a pore")
        comp = open_components(net)
        has = np.zeros(comp.max() + 1, dtype=bool)
        has[comp[fixed]] = True
        return ~has[comp]

    def _method(self, n_free, position=None):
        """"direct" or "cg" for the reduced matrix ``self._a_uu`` (``method="auto"``:
        direct unless :func:`direct_memory` is over :data:`DIRECT_MEMORY_BUDGET`)."""
        if self.method != "auto":
            return self.method
        if self.single_solve and n_free >= SINGLE_SOLVE_CG_MIN:
            logger.info("%d unknowns solved once: CG (from %d)", n_free, SINGLE_SOLVE_CG_MIN)
            return "cg"
        memory, nnz = direct_memory(self._a_uu, position, ordering=self.ordering)
        choice = "direct" if memory <= DIRECT_MEMORY_BUDGET else "cg"
        logger.info("%d unknowns: direct factor of ~%d entries needs ~%.3g GB, budget "
                    "%.3g GB: %s", n_free, nnz, memory / 1e9, DIRECT_MEMORY_BUDGET / 1e9,
                    choice)
        return choice

    def factorize(self):
        """Assemble and factorise :math:`\\mathsf{L}_{uu}` for the current Dirichlet set.

        Called by :meth:`solve` when needed; a no-op while the Dirichlet set is unchanged.
        """
        fixed, _ = self._dirichlet()
        key = fixed.tobytes()
        if key == self._factor_key:
            return
        lap = self.network.laplacian()
        free = ~fixed
        zeros = np.zeros(lap.shape[0])
        self._a_uu, _, self._a_uk = reduce_system(lap, fixed, zeros, zeros)
        self._chosen = "direct"
        if not free.any():                      # every pore imposed: nothing to solve
            self._factor = None
        else:
            centre = self.network.geometry["centre"][self.network.cells][free]
            self._chosen = self._method(int(free.sum()), centre)
            if self._chosen == "direct":
                info = dict(method="direct")
                self._factor = factorize(self._a_uu, centre, ordering=self.ordering,
                                         info=info)
            else:                               # the preconditioner, kept like a factor
                from .iterative import Preconditioner

                t0 = time.perf_counter()
                self._factor = Preconditioner(self._a_uu, centre)
                info = dict(method="cg", preconditioner=self._factor.name, n=int(free.sum()),
                            n_coarse=self._factor.n_coarse,
                            setup_time=time.perf_counter() - t0, shift=self._factor.shift)
                self._a_uu = None               # the preconditioner holds its own copy
            self.factor_info = info
            self.n_factorizations += 1
        self._factor_key = key
        self._counted(key)

    @staticmethod
    def _key_tree(key):
        return dict(fixed=np.frombuffer(key, dtype=bool).copy(), dt=None)

    @staticmethod
    def _key_of(tree):
        return np.asarray(tree["fixed"], dtype=bool).tobytes()

    def solve(self, source=None):
        r"""Solve for the pore pressures [Pa], shape (n_pores,); also stored as ``pressure``.

        Parameters
        ----------
        source : array_like, shape (n_pores,), optional
            Volume source [m³/s] added to :math:`s_i` of the free pores (fluid
            appearing in pore i), e.g. :math:`-\dot V_i` of a deforming packing
            (the quasi-static consolidation of :class:`~flow.engine.FlowParticipant`);
            ignored on imposed-pressure and isolated pores. Default 0.
        """
        imposed, values = self._imposed_pressures()
        self.isolated, fixed, free, eliminated = self._split(imposed)
        extra = None
        if source is not None:
            extra = real_array(source, "source")
            if extra.shape != (self.network.n_pores,):
                raise ValueError(f"source must have shape ({self.network.n_pores},), "
                                 f"got {extra.shape}")
        for f in range(6):
            if self.face_pressure[f] is not None and self.face_flux[f] is not None:
                raise ValueError(f"face {FACES[f]} has both a pressure and a flux")
        self.factorize()
        source = self._source(fixed)
        if extra is not None:
            source = source + np.where(fixed, 0.0, extra)
        rhs = source[free] - self._lifted(values, eliminated)
        p = values.copy()
        if free.size:
            if self._chosen == "direct":
                p[free] = self._factor(rhs)
            else:
                x0 = None if self.pressure is None else self.pressure[free]
                p[free] = self._factor.solve(rhs, x0, self.rtol, info=self.factor_info)
        self.pressure = p
        self._fixed = fixed
        self._source_last = source
        # the volume change of an imposed-pressure pore is fed from (drains to) the outside
        self._volume_source_last = None if extra is None else np.where(self.isolated, 0.0, extra)
        return p

    def _lifted(self, values, eliminated):
        r""":math:`\mathsf{L}_{uk}\, p_k` [m³/s] of the imposed `values` [Pa], kept while
        the values (the cached array of :meth:`_imposed_pressures`) and the factor are
        the same."""
        cached = getattr(self, "_lifted_cache", None)
        if cached is not None and cached[0] is values and cached[1] is self._a_uk:
            return cached[2]
        lifted = self._a_uk @ values[eliminated]
        self._lifted_cache = (values, self._a_uk, lifted)
        return lifted

    # -- results ---------------------------------------------------------------------------
    def pore_inflow(self):
        r"""Net inflow from outside the network into each pore [m³/s]:
        :math:`(\mathsf{L}p)_i`, minus the volume ``source`` of the last :meth:`solve`
        (0 on isolated pores): the fluid a free pore's own volume change gives or takes
        is not an inflow, that of an imposed-pressure pore comes from (or goes to) the
        outside, so the inflows sum to minus the total source."""
        if self.pressure is None:
            raise RuntimeError("call solve() first")
        inflow = self.network.laplacian() @ self.pressure
        extra = self._volume_source_last
        return inflow if extra is None else inflow - extra

    def external_inflow(self):
        r"""Fluid entering the network from outside, per pore [m³/s].

        :math:`(\mathsf{L}p)_i` on the pores touching a box face, 0 inside (where
        it vanishes to solver precision: interior pores exchange nothing with the
        outside). Free face pores of a flux face carry their share of the imposed
        flux to solver precision.
        """
        on_face = self.network.boundary.any(axis=1)
        return np.where(on_face, self.pore_inflow(), 0.0)

    def throat_flux(self):
        """Flux through each throat from ``throats[:, 0]`` to ``throats[:, 1]`` [m³/s]."""
        if self.pressure is None:
            raise RuntimeError("call solve() first")
        t = self.network.throats
        return self.network.conductance * (self.pressure[t[:, 0]] - self.pressure[t[:, 1]])

    def face_fluxes(self) -> dict:
        """Volumetric flux *into* the box through each face [m³/s], and through ``"pores"``.

        Pressure faces: the sum over their pores of :meth:`pore_inflow` (a pore
        on two pressure faces counts half for each); flux faces: the imposed
        flux that reached free pores; no-flow faces: 0. ``"pores"``: inflow at
        pores with an individually imposed pressure. The values sum to zero up
        to solver precision (mass conservation).
        """
        inflow = self.pore_inflow()
        net = self.network
        fixed = self._fixed
        on_pressure_face = np.zeros(net.n_pores)
        for f, v in enumerate(self.face_pressure):
            if v is not None:
                on_pressure_face += net.boundary[:, f]
        chosen = np.zeros(net.n_pores, dtype=bool)
        if self.pore_pressure:
            chosen[np.fromiter(self.pore_pressure.keys(), dtype=np.int64)] = True
        out = {}
        for f, name in enumerate(FACES):
            if self.face_pressure[f] is not None:
                on = net.boundary[:, f] & fixed & ~chosen
                out[name] = float((inflow[on] / on_pressure_face[on]).sum())
            elif self.face_flux[f] is not None:
                area = np.where(fixed, 0.0, net.wall_area[:, f])
                out[name] = float(self.face_flux[f]) if area.sum() > 0 else 0.0
            else:
                out[name] = 0.0
        out["pores"] = float(inflow[chosen].sum())
        return out
