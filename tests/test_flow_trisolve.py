"""Threaded supernodal re-solves and sparse products (flow.trisolve, flow.sparse).

The factor's substitution must give the same solution as a dense solve (1e-10
relative; the matrices have condition numbers up to ~1e5) and CHOLMOD's own
solve (1e-9), for any number of Numba threads bitwise.
"""
import numba
import numpy as np
import pytest
import scipy.sparse as sp

from flow import PoreNetwork, StokesSolver
from flow.solver import THREADED_SOLVE_AFTER, cholmod_available, factorize, nested_dissection
from flow.sparse import ParallelCSR, _csr_matvec
from flow.trisolve import SupernodalSolve

LO, HI = np.zeros(3), np.full(3, 1e-2)


@pytest.fixture(autouse=True)
def threaded_solve(monkeypatch):
    """The factor's copy for re-solves switched on (flow.solver.THREADED_SOLVE, the
    default), whatever the environment set; these tests check it."""
    import flow.solver

    monkeypatch.setattr(flow.solver, "THREADED_SOLVE", True)


def grid_laplacian(m=10, seed=0):
    """SPD 3-D grid Laplacian with random conductances and a Dirichlet diagonal shift,
    and the grid points (for a nested-dissection ordering)."""
    rng = np.random.default_rng(seed)
    idx = np.arange(m ** 3).reshape(m, m, m)
    edges = np.concatenate([np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
                            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                            np.stack([idx[:, :, :-1].ravel(), idx[:, :, 1:].ravel()], 1)])
    g = 10.0 ** rng.uniform(-1, 1, len(edges))
    n = m ** 3
    a = sp.coo_matrix((np.concatenate([-g, -g]), (np.r_[edges[:, 0], edges[:, 1]],
                                                  np.r_[edges[:, 1], edges[:, 0]])), (n, n))
    a = sp.csr_matrix(a)
    a = a - sp.diags(np.asarray(a.sum(axis=1)).ravel())
    a = a + sp.diags(np.r_[np.full(m * m, 1.0), np.zeros(n - m * m)])   # Dirichlet face
    points = np.stack(np.unravel_index(np.arange(n), (m, m, m)), 1).astype(float)
    return sp.csr_matrix(a), points


def dense_factor(a, points):
    perm = nested_dissection(a, points, leaf_size=16)
    lower = np.linalg.cholesky(a[perm][:, perm].toarray())
    return sp.csc_matrix(np.tril(lower)), perm


def test_supernodal_solve_matches_a_dense_solve():
    a, pts = grid_laplacian()
    lower, perm = dense_factor(a, pts)
    solve = SupernodalSolve(lower, perm)
    assert solve.n_supernodes < a.shape[0]            # some columns were merged
    assert np.diff(solve.start).max() > 4
    assert 0.3 < solve.parallel_fraction < 1.0         # two subtrees and a top set
    rng = np.random.default_rng(3)
    for _ in range(3):
        b = rng.standard_normal(a.shape[0])
        x = solve(b)
        ref = np.linalg.solve(a.toarray(), b)
        assert np.abs(x - ref).max() <= 1e-10 * np.abs(ref).max()


@pytest.mark.parametrize("groups, split_panel", [(1, 32768), (2, 32768), (2, 1), (3, 1), (5, 64)])
def test_any_number_of_groups_and_threads_gives_the_same_solution(groups, split_panel):
    """Also with the top-set panels split between the groups (``split_panel`` small)."""
    a, pts = grid_laplacian(m=8, seed=groups)
    lower, perm = dense_factor(a, pts)
    solve = SupernodalSolve(lower, perm, n_groups=groups, split_panel=split_panel)
    b = np.random.default_rng(0).standard_normal(a.shape[0])
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = solve(b)
        numba.set_num_threads(threads)
        many = solve(b)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(one, many)
    ref = np.linalg.solve(a.toarray(), b)
    assert np.abs(one - ref).max() <= 1e-10 * np.abs(ref).max()


@pytest.mark.skipif(not cholmod_available(), reason="needs scikit-sparse (CI installs it)")
def test_supernodal_solve_matches_cholmod_on_a_pore_network():
    from sksparse.cholmod import cholesky

    rng = np.random.default_rng(1)
    n = 1500
    centers = LO + 0.05e-2 + rng.random((n, 3)) * (HI - LO - 0.1e-2)
    radii = 2e-4 + 2e-4 * rng.random(n)
    net = PoreNetwork.from_packing(centers, radii, LO, HI, viscosity=1e-3)
    stokes = StokesSolver(net, method="direct")
    stokes.set_face_pressure("y_lo", 1.0)
    stokes.set_face_pressure("y_hi", 0.0)
    stokes.factorize()
    a_uu = stokes._a_uu
    f = cholesky(sp.csc_matrix(a_uu), ordering_method="metis")
    solve = SupernodalSolve(f.L(), f.P())
    b = rng.standard_normal(a_uu.shape[0])
    ref = f(b)
    x = solve(b)
    assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max()   # two roundings of a cond ~1e6 system
    assert np.linalg.norm(a_uu @ x - b) <= 1e-10 * np.linalg.norm(b)
    # factorize(): CHOLMOD's solve until the THREADED_SOLVE_AFTER-th, then the copy (on
    # any number of threads); the two agree
    threads = numba.get_num_threads()
    fac = factorize(a_uu)
    try:
        numba.set_num_threads(1)
        single = fac(b)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        for _ in range(THREADED_SOLVE_AFTER):
            fac(b)
        threaded = fac(b)
    finally:
        numba.set_num_threads(threads)
    assert fac.state["threaded"] is not None
    assert np.abs(single - threaded).max() <= 1e-9 * np.abs(single).max()


def test_supernodal_solve_rejects_bad_input():
    a, pts = grid_laplacian(m=4)
    lower, perm = dense_factor(a, pts)
    with pytest.raises(ValueError, match="permutation"):
        SupernodalSolve(lower, np.zeros_like(perm))
    with pytest.raises(ValueError, match="square"):
        SupernodalSolve(lower[:, :-1], perm)
    with pytest.raises(ValueError, match="n_groups"):
        SupernodalSolve(lower, perm, n_groups=0)
    bad = lower.tolil()
    bad[0, 0] = -1.0
    with pytest.raises(ValueError, match="diagonal"):
        SupernodalSolve(bad.tocsc(), perm)
    with pytest.raises(ValueError, match="lower triangular"):
        SupernodalSolve(lower.T.tocsc(), perm)
    solve = SupernodalSolve(lower, perm)
    with pytest.raises(ValueError, match="shape"):
        solve(np.ones(3))


def test_parallel_csr_is_bitwise_scipy_for_one_and_two_threads():
    rng = np.random.default_rng(2)
    a = sp.random(700, 300, density=0.03, format="coo", random_state=rng)
    a = sp.coo_matrix((np.r_[a.data, a.data], (np.r_[a.row, a.row], np.r_[a.col, a.col])),
                      a.shape)                         # duplicates are summed first
    op = ParallelCSR(a)
    x = rng.standard_normal(300)
    ref = sp.csr_matrix(a) @ x
    threads = numba.get_num_threads()
    try:
        for nt in (1, 2):
            numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
            out = np.empty(700)                   # the kernel itself (op @ x calls SciPy on 1)
            _csr_matvec(op._bounds, op._indptr, op._indices, op._data, x, out)
            assert np.array_equal(out, ref)
            assert np.array_equal(op @ x, ref)
    finally:
        numba.set_num_threads(threads)
    assert op.shape == (700, 300) and op.nnz == sp.csr_matrix(a).nnz
    with pytest.raises(ValueError, match="shape"):
        op @ np.ones(299)
    with pytest.raises(TypeError, match="sparse"):
        ParallelCSR(np.eye(3))


@pytest.mark.parametrize("backend", ["cvxopt", "cholmod"])
def test_threaded_copy_of_each_cholmod_backend(backend):
    """The factor L and the permutation CHOLMOD used (cvxopt: read from its factor,
    whose own solve is gone once copied) give a :class:`SupernodalSolve` that agrees with
    the backend's solve to 1e-9 relative from the (THREADED_SOLVE_AFTER + 1)-th solve on,
    on two threads and after dropping to one."""
    from flow.solver import backend_available
    if not backend_available(backend):
        pytest.skip(f"backend {backend} is not installed")
    a, pts = grid_laplacian(m=9, seed=4)
    b = np.random.default_rng(5).standard_normal(a.shape[0])
    fac = factorize(a, pts, backend=backend, ordering="metis")
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        first = fac(b)
        for _ in range(THREADED_SOLVE_AFTER - 1):
            fac(b)
        after = fac(b)
        numba.set_num_threads(1)
        again = fac(b)
    finally:
        numba.set_num_threads(threads)
    assert fac.state["solves"] == THREADED_SOLVE_AFTER + 2
    assert isinstance(fac.state["threaded"], SupernodalSolve)
    ref = np.linalg.solve(a.toarray(), b)
    for x in (first, after, again):
        assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max()
