"""Iterative pressure solve (flow.iterative) and the automatic direct/iterative choice of
StokesSolver(method="auto") (flow.solver.DIRECT_MEMORY_BUDGET)."""
import numpy as np
import pytest
import scipy.sparse as sp

import flow.solver as flow_solver
from flow import PoreNetwork, StokesSolver
from flow.iterative import Preconditioner, solve_iterative
from flow.solver import direct_memory, predict_factor_nnz, reduce_system

LO, HI = np.zeros(3), np.full(3, 1e-2)


def random_network(n=300, seed=0, **options):
    rng = np.random.default_rng(seed)
    centers = LO + 0.05e-2 + rng.random((n, 3)) * (HI - LO - 0.1e-2)
    radii = 3e-4 + 4e-4 * rng.random(n)
    return PoreNetwork.from_packing(centers, radii, LO, HI, viscosity=1e-3, **options)


def reduced(net, axis="y"):
    solver = StokesSolver(net, method="direct")
    solver.set_face_pressure(f"{axis}_lo", 1.0)
    solver.set_face_pressure(f"{axis}_hi", 0.0)
    fixed, values = solver._dirichlet()
    a_uu, rhs, _ = reduce_system(net.laplacian(), fixed, values, np.zeros(net.n_pores))
    return a_uu, rhs, solver


# the pressures of the iterative path agree with the direct solve to 1e-10 of the largest:
# the requirement; with the default rtol they agree to ~1e-12 on these packings
@pytest.mark.parametrize("seed, options", [
    (0, {}),
    (1, {}),
    (2, dict(min_ratio=1e-4, max_ratio=100.0)),          # YADE's clamped conductances
    (3, dict(hydraulic_radius="voronoi_edge", wall_throats="yade_slip")),
])
def test_iterative_pressures_agree_with_direct(seed, options):
    net = random_network(seed=seed, **options)
    direct = StokesSolver(net, method="direct")
    cg = StokesSolver(net, method="cg")
    for s in (direct, cg):
        s.set_face_pressure("x_lo", 2.0)
        s.set_face_pressure("x_hi", 0.0)
        s.set_face_flux("z_lo", 1e-9)
    p_direct, p_cg = direct.solve(), cg.solve()
    assert cg.factor_info["method"] == "cg" and cg.factor_info["iterations"] > 0
    assert cg.factor_info["preconditioner"] == "ic0"      # too small for a coarse level
    assert np.abs(p_cg - p_direct).max() <= 1e-10 * np.abs(p_direct).max()


def test_solve_iterative_agrees_with_spsolve_and_fills_info():
    a_uu, rhs, _ = reduced(random_network(seed=4))
    exact = sp.linalg.spsolve(a_uu.tocsc(), rhs)
    info = {}
    x = solve_iterative(a_uu, rhs, rtol=1e-13, info=info)
    assert np.abs(x - exact).max() <= 1e-10 * np.abs(exact).max()
    assert info["method"] == "cg/ic0" and info["residual"] <= 1e-13
    assert info["iterations"] >= 1 and info["setup_time"] >= 0 and info["solve_time"] >= 0


def test_incomplete_cholesky_is_exact_without_fill():
    """IC(0) of a tridiagonal matrix is its Cholesky factor (no fill to drop): CG
    preconditioned by it converges in one iteration (Meijerink & van der Vorst 1977)."""
    n = 200
    rng = np.random.default_rng(0)
    g = 10.0 ** rng.uniform(-3, 0, n + 1)                # conductances over 3 decades
    a = sp.diags([-g[1:n], g[:n] + g[1:], -g[1:n]], [-1, 0, 1], format="csr")
    b = rng.standard_normal(n)
    info = {}
    x = solve_iterative(a, b, rtol=1e-10, info=info)      # one step leaves eps * cond(A)
    assert info["iterations"] == 1
    np.testing.assert_allclose(a @ x, b, rtol=0, atol=1e-9 * np.abs(b).max())


def test_warm_start_from_the_solution_needs_no_iteration():
    a_uu, rhs, _ = reduced(random_network(seed=5))
    x = solve_iterative(a_uu, rhs, rtol=1e-13)
    info = {}
    solve_iterative(a_uu, rhs, x0=x, rtol=1e-10, info=info)
    assert info["iterations"] == 0


def test_zero_rhs_gives_zero():
    a_uu, rhs, _ = reduced(random_network(seed=5))
    np.testing.assert_array_equal(solve_iterative(a_uu, np.zeros_like(rhs)), 0.0)


def test_non_convergence_names_the_residual():
    a_uu, rhs, _ = reduced(random_network(seed=6))
    with pytest.raises(RuntimeError, match=r"relative residual \d\.\d+e[-+]\d+ after 2 "
                                           r"iterations \(rtol 1e-13, maxiter 2\)"):
        solve_iterative(a_uu, rhs, rtol=1e-13, maxiter=2)


def test_stokes_solver_reuses_the_preconditioner():
    net = random_network(seed=7)
    solver = StokesSolver(net, method="cg")
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    p1 = solver.solve()
    assert isinstance(solver._factor, Preconditioner)
    solver.set_face_pressure("y_lo", 3.0)
    p3 = solver.solve()
    assert solver.n_factorizations == 1
    np.testing.assert_allclose(p3, 3.0 * p1, rtol=0, atol=1e-11 * 3.0)


def test_auto_takes_the_iterative_path_over_the_memory_budget(monkeypatch):
    net = random_network(seed=8)
    results = {}
    for budget in (1 << 60, 1000):
        monkeypatch.setattr(flow_solver, "DIRECT_MEMORY_BUDGET", budget)
        solver = StokesSolver(net)                              # method="auto"
        solver.set_face_pressure("z_lo", 1.0)
        solver.set_face_pressure("z_hi", 0.0)
        p = solver.solve()
        results[budget] = (solver.factor_info["method"], p)
    assert results[1 << 60][0] == "direct"
    assert results[1000][0] == "cg"
    p_direct = results[1 << 60][1]
    assert np.abs(results[1000][1] - p_direct).max() <= 1e-10 * np.abs(p_direct).max()


def test_auto_switches_at_the_predicted_factor_memory(monkeypatch):
    """Between the dense and the n^(4/3) bounds the choice is the symbolic prediction
    of predict_factor_nnz times 8 bytes times FACTOR_MEMORY_OVERHEAD."""
    net = random_network(n=600, seed=9)
    a_uu, _, solver = reduced(net)
    centre = net.geometry["centre"][net.cells][~solver._dirichlet()[0]]
    nnz = predict_factor_nnz(a_uu, centre)
    need = nnz * 8.0 * flow_solver.FACTOR_MEMORY_OVERHEAD
    n = a_uu.shape[0]
    assert flow_solver.FILL_SCREEN * n ** (4 / 3) < nnz < n * (n + 1) // 2
    for budget, method in ((int(need), "direct"), (int(need) - 1, "cg")):
        monkeypatch.setattr(flow_solver, "DIRECT_MEMORY_BUDGET", budget)
        assert direct_memory(a_uu, centre)[1] == nnz
        s = StokesSolver(net)
        s.set_face_pressure("y_lo", 1.0)
        s.set_face_pressure("y_hi", 0.0)
        s.solve()
        assert s.factor_info["method"] == method



@pytest.mark.parametrize("seed", [10, 11])
def test_coarse_level_agrees_with_direct_and_cuts_iterations(seed):
    """The two-level preconditioner (IC(0) + aggregates, Nicolaides 1987) gives the
    direct pressures to 1e-10 of the largest, in fewer iterations than IC(0) alone (the
    coarse space carries the smooth error): 140-150 instead of 300-320 on these
    1 200-sphere packings (~7 000 unknowns, ~300 aggregates)."""
    net = random_network(n=1200, seed=seed, min_ratio=1e-4, max_ratio=100.0)
    a_uu, rhs, solver = reduced(net)
    centre = net.geometry["centre"][net.cells][~solver._dirichlet()[0]]
    exact = solver.solve()[~solver._dirichlet()[0]]
    runs = {}
    for name, position in (("coarse", centre), ("ic0", None)):
        info = {}
        x = solve_iterative(a_uu, rhs, position=position, rtol=1e-14, info=info)
        assert np.abs(x - exact).max() <= 1e-10 * np.abs(exact).max()
        runs[name] = info
    assert runs["coarse"]["method"] == "cg/ic0+coarse" and runs["coarse"]["n_coarse"] > 10
    assert runs["ic0"]["method"] == "cg/ic0" and runs["ic0"]["n_coarse"] == 0
    assert runs["coarse"]["iterations"] < 0.7 * runs["ic0"]["iterations"]


def test_single_solve_takes_cg_from_its_threshold(monkeypatch):
    """A field solved once (flow.permeability) is solved by CG from SINGLE_SOLVE_CG_MIN
    unknowns and gives the same permeability as the direct factor (1e-10, the agreement
    the iterative path guarantees); below the threshold and without single_solve the
    factor is used."""
    import flow

    rng = np.random.default_rng(11)
    centers = LO + 0.05e-2 + rng.random((300, 3)) * (HI - LO - 0.1e-2)
    radii = 3e-4 + 4e-4 * rng.random(300)
    net = PoreNetwork.from_packing(centers, radii, LO, HI, viscosity=1e-3)
    monkeypatch.setattr(flow_solver, "DIRECT_MEMORY_BUDGET", 1 << 60)
    methods = {}
    for threshold in (1 << 40, 10):
        monkeypatch.setattr(flow_solver, "SINGLE_SOLVE_CG_MIN", threshold)
        for single in (False, True):
            s = StokesSolver(net, single_solve=single)
            s.set_face_pressure("x_lo", 1.0)
            s.set_face_pressure("x_hi", 0.0)
            s.solve()
            methods[threshold, single] = s.factor_info["method"]
        k, out = flow.permeability(centers, radii, LO, HI, "x", check=False, full_output=True)
        methods[threshold, "permeability"] = (out["solver"].factor_info["method"], k)
    assert methods[1 << 40, False] == methods[1 << 40, True] == "direct"
    assert methods[10, False] == "direct" and methods[10, True] == "cg"
    (m_direct, k_direct), (m_cg, k_cg) = methods[1 << 40, "permeability"], methods[10, "permeability"]
    assert (m_direct, m_cg) == ("direct", "cg")
    assert abs(k_cg - k_direct) <= 1e-10 * abs(k_direct)


def test_sweeps_beside_the_coarse_solve_give_the_same_bits(monkeypatch):
    """The IC(0) sweeps run in a worker thread while the coarse system is solved
    (flow.iterative.OVERLAP_COARSE, with two Numba threads or more): the two parts are
    independent, so the pressures are bit for bit those of the sequential order."""
    import flow.iterative as iterative

    net = random_network(n=1200, seed=12)
    a_uu, rhs, solver = reduced(net)
    centre = net.geometry["centre"][net.cells][~solver._dirichlet()[0]]
    pre = Preconditioner(a_uu, centre)
    assert pre.name == "ic0+coarse"
    monkeypatch.setattr(iterative, "get_num_threads", lambda: 2)
    runs = {}
    for overlap in (False, True):
        monkeypatch.setattr(iterative, "OVERLAP_COARSE", overlap)
        info = {}
        runs[overlap] = pre.solve(rhs, rtol=1e-14, info=info), info["iterations"]
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    assert runs[True][1] == runs[False][1] > 0


def test_stored_lower_triangle_is_that_of_the_reordered_matrix():
    """The preconditioner stores the lower triangle of P A P^T (reverse Cuthill-McKee P)
    in CSC with rows ascending and the diagonal first: entry for entry SciPy's tril of
    the permuted matrix, also from a CSR input whose duplicates must be summed."""
    a_uu, _, _ = reduced(random_network(seed=13))
    csr = sp.csr_matrix(a_uu)
    duplicated = sp.csr_matrix((np.repeat(csr.data / 2.0, 2), np.repeat(csr.indices, 2),
                                2 * csr.indptr), shape=csr.shape)   # every entry split in two
    assert not duplicated.has_canonical_format
    for matrix in (a_uu, duplicated):
        pre = Preconditioner(matrix)
        ref = sp.tril(sp.csr_matrix(a_uu)[pre.perm][:, pre.perm]).tocsc()
        ref.sort_indices()
        np.testing.assert_array_equal(pre.indptr, ref.indptr)
        np.testing.assert_array_equal(pre.indices, ref.indices)
        np.testing.assert_allclose(pre.lower, ref.data, rtol=1e-15, atol=0)


def test_threaded_product_gives_the_bits_of_one_thread(monkeypatch):
    """The product of CG runs on fixed row blocks (flow.iterative.PRODUCT_BLOCKS), each
    row and each block's share of p.q summed in a fixed order: on all Numba threads
    (up to 2 here) the pressures are bit for bit those of one thread."""
    import numba

    import flow.iterative as iterative

    net = random_network(n=1200, seed=14)
    a_uu, rhs, solver = reduced(net)
    centre = net.geometry["centre"][net.cells][~solver._dirichlet()[0]]
    pre = Preconditioner(a_uu, centre)
    runs = {}
    threads = numba.get_num_threads()
    try:
        for count in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(count)
            for threaded in (False, True):
                monkeypatch.setattr(iterative, "THREADED_PRODUCT", threaded)
                runs[count, threaded] = pre.solve(rhs, rtol=1e-14)
    finally:
        numba.set_num_threads(threads)
    first = runs[1, False]
    for x in runs.values():
        np.testing.assert_array_equal(x, first)
