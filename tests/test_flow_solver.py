"""Steady pressure solve: mass conservation, factor reuse, errors (flow.solver)."""
import numpy as np
import pytest

from flow import PoreNetwork, StokesSolver
from flow.network import laplacian

LO, HI = np.zeros(3), np.full(3, 1e-2)


def random_network(n=300, seed=0):
    rng = np.random.default_rng(seed)
    centers = LO + 0.05e-2 + rng.random((n, 3)) * (HI - LO - 0.1e-2)
    radii = 3e-4 + 4e-4 * rng.random(n)
    return PoreNetwork.from_packing(centers, radii, LO, HI, viscosity=1e-3)


def test_laplacian_has_zero_row_sums_and_is_symmetric():
    lap = laplacian(4, np.array([[0, 1], [1, 2], [2, 3], [0, 3]]), np.array([1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_allclose(lap @ np.ones(4), 0.0)
    np.testing.assert_allclose((lap - lap.T).toarray(), 0.0)
    assert lap[0, 0] == 5.0 and lap[0, 1] == -1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_boundary_fluxes_sum_to_zero(seed):
    """Mass conservation (OpenPNM SubclassedTransportTest idea): inflow + outflow = 0
    to solver precision (1e-10 of the largest face flux) for random packings,
    with pressure, flux and pore-pressure conditions mixed."""
    net = random_network(seed=seed)
    solver = StokesSolver(net)
    solver.set_face_pressure("x_lo", 3.0)
    solver.set_face_pressure("z_hi", -1.0)
    solver.set_face_flux("y_lo", 2e-9)
    solver.set_pore_pressure([net.n_pores // 2], 5.0)
    p = solver.solve()
    assert np.all(np.isfinite(p))
    fluxes = solver.face_fluxes()
    scale = max(abs(v) for v in fluxes.values())
    assert abs(sum(fluxes.values())) < 1e-10 * scale
    assert fluxes["y_lo"] == 2e-9 and fluxes["x_hi"] == 0.0
    # the balance of every free pore holds: its net outflow equals its source
    inflow = solver.pore_inflow()
    free = ~solver._fixed
    np.testing.assert_allclose(inflow[free], solver._source_last[free], atol=1e-12 * scale)


def test_factor_is_reused_when_only_values_change():
    net = random_network(seed=4)
    solver = StokesSolver(net, method="direct")
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    p1 = solver.solve()
    solver.set_face_pressure("y_lo", 2.0)
    solver.set_face_flux("x_lo", 1e-10)
    p2 = solver.solve()
    assert solver.n_factorizations == 1
    solver.set_no_flow("x_lo")
    np.testing.assert_allclose(solver.solve(), 2 * p1, rtol=1e-10)   # linearity, same factor
    assert solver.n_factorizations == 1
    solver.set_face_pressure("z_lo", 0.0)                            # new Dirichlet set
    solver.solve()
    assert solver.n_factorizations == 2
    assert not np.allclose(p1, p2)


def test_cg_fallback_matches_direct():
    net = random_network(seed=5)
    results = []
    for method in ("direct", "cg"):
        solver = StokesSolver(net, method=method)
        solver.set_face_pressure("z_lo", 1.0)
        solver.set_face_pressure("z_hi", 0.0)
        results.append(solver.solve())
    np.testing.assert_allclose(results[1], results[0], atol=1e-8)


def test_no_imposed_pressure_is_singular():
    solver = StokesSolver(random_network(seed=6))
    with pytest.raises(ValueError, match="singular"):
        solver.solve()
    solver.set_face_flux("x_lo", 1e-9)
    solver.set_face_flux("x_hi", -1e-9)
    with pytest.raises(ValueError, match="singular"):
        solver.solve()


def test_bad_arguments():
    net = random_network(seed=7)
    with pytest.raises(ValueError, match="face"):
        StokesSolver(net).set_face_pressure("w_lo", 1.0)
    with pytest.raises(ValueError, match="method"):
        StokesSolver(net, method="lu")
    with pytest.raises(ValueError, match="pore indices"):
        StokesSolver(net).set_pore_pressure([net.n_pores], 1.0)
    with pytest.raises(ValueError, match="viscosity"):
        PoreNetwork.from_packing(net.triangulation.centers, net.triangulation.radii, LO, HI,
                                 viscosity=-1.0)


def test_series_throats_flux_is_pressure_drop_over_summed_resistance():
    """A chain of 5 pores (4 throats in series), pressures on both ends:
    Q = dp / sum(1/g_i) exactly (series hydraulic resistances; 1e-12 round-off)."""
    from types import SimpleNamespace
    g = np.array([1e-12, 3e-12, 0.5e-12, 2e-12])
    throats = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    lap = laplacian(5, throats, g)
    chain = SimpleNamespace(n_pores=5, throats=throats, conductance=g,
                            boundary=np.zeros((5, 6), bool), wall_area=np.zeros((5, 6)),
                            cells=np.arange(5), geometry=dict(centre=np.c_[np.arange(5.0),
                                                                          np.zeros((5, 2))]),
                            laplacian=lambda: lap)
    solver = StokesSolver(chain)
    solver.set_pore_pressure([0, 4], [10.0, 0.0])
    solver.solve()
    q = 10.0 / (1.0 / g).sum()
    np.testing.assert_allclose(solver.throat_flux(), q, rtol=1e-12)
    assert solver.face_fluxes()["pores"] == pytest.approx(0.0, abs=1e-12 * q)


@pytest.mark.parametrize("backend", ["superlu", "cholmod"])
def test_direct_backends_agree(backend):
    """CHOLMOD (scikit-sparse) and SuperLU give the same pressures on a random
    packing to 1e-10 of the pressure drop (both are direct solves of the same SPD
    system, round-off only). CHOLMOD is optional at runtime: without scikit-sparse
    the cholmod case is skipped and asking for it is a clear error."""
    from dem_core.packing import random_cloud
    from flow import PoreNetwork, StokesSolver
    from flow import solver as solver_module

    if backend == "cholmod" and not solver_module.cholmod_available():
        with pytest.raises(ValueError, match="scikit-sparse"):
            solver_module.factorize(np.eye(2), backend="cholmod")
        pytest.skip("scikit-sparse is not installed (CI installs it)")
    lo, hi = np.zeros(3), np.full(3, 8e-3)
    centers, radii = random_cloud(lo, hi, n=200, radius_range=(4e-4, 7e-4), seed=5)
    net = PoreNetwork.from_packing(centers, radii, lo, hi)
    results = {}
    for b in ("superlu", backend):
        old = solver_module.BACKEND
        solver_module.BACKEND = b
        try:
            s = StokesSolver(net, method="direct")
            s.set_face_pressure("x_lo", 1.0)
            s.set_face_pressure("x_hi", 0.0)
            results[b] = s.solve().copy()
        finally:
            solver_module.BACKEND = old
    np.testing.assert_allclose(results[backend], results["superlu"], rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="backend must be"):
        solver_module.factorize(np.eye(2), backend="umfpack")


def test_geometric_and_metis_orderings_give_the_same_pressures():
    """The two CHOLMOD orderings (METIS for reused factors, nested dissection of the
    pore centres for one-shot solves) factorise the same SPD system: pressures agree
    to 1e-10 of the pressure drop; a permutation bug would be O(1). Bad ordering
    names and a geometric ordering without positions are errors."""
    from flow import solver as solver_module

    net = random_network(n=400, seed=3)
    p = {}
    for ordering in ("metis", "geometric"):
        s = StokesSolver(net, method="direct", ordering=ordering)
        s.set_face_pressure("y_lo", 1.0)
        s.set_face_pressure("y_hi", 0.0)
        p[ordering] = s.solve().copy()
    np.testing.assert_allclose(p["geometric"], p["metis"], rtol=0, atol=1e-10)
    assert np.ptp(p["metis"]) > 0.5
    with pytest.raises(ValueError, match="ordering must be"):
        StokesSolver(net, ordering="amd")
    with pytest.raises(ValueError, match="needs the node positions"):
        solver_module.factorize(np.eye(3), ordering="geometric")


def test_nested_dissection_is_a_permutation():
    from flow.solver import nested_dissection
    net = random_network(n=300, seed=4)
    centre = net.geometry["centre"][net.cells]
    for leaf in (8, 32, 128):
        perm = nested_dissection(net.laplacian(), centre, leaf_size=leaf)
        assert np.array_equal(np.sort(perm), np.arange(net.n_pores))


def _backend_installed(name):
    from flow.solver import backend_available
    return backend_available(name)


@pytest.fixture(scope="module")
def packing_system():
    """Reduced pressure Laplacian of a 300-sphere packing (y drop), its pore centres,
    its rhs and the plain SuperLU solution (its own COLAMD ordering)."""
    import scipy.sparse.linalg as spla
    net = random_network(n=300, seed=8)
    solver = StokesSolver(net, method="direct")
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    solver.factorize()
    fixed, values = solver._dirichlet()
    a_uu = solver._a_uu
    rhs = -(solver._a_uk @ values[fixed])
    centre = net.geometry["centre"][net.cells][~fixed]
    reference = spla.splu(a_uu.tocsc()).solve(rhs)
    return a_uu, centre, rhs, reference


@pytest.mark.parametrize("backend", ["cvxopt", "cholmod", "superlu"])
@pytest.mark.parametrize("ordering", ["auto", "metis", "geometric"])
def test_every_backend_and_ordering_gives_the_pressures_of_the_plain_direct_solve(
        packing_system, backend, ordering):
    """Each direct backend with each ordering solves the same SPD system as SciPy's
    SuperLU with its own COLAMD ordering: pressures agree to 1e-10 relative (round-off
    of a system of condition ~1e5; a permutation bug would be O(1)); the ``info`` dict
    names what ran and counts the factor's entries."""
    from flow.solver import factorize, predict_factor_nnz
    if not _backend_installed(backend):
        pytest.skip(f"backend {backend} is not installed")
    a_uu, centre, rhs, reference = packing_system
    info = {}
    solve = factorize(a_uu, centre, backend=backend, ordering=ordering, info=info)
    p = solve(rhs)
    assert np.abs(p - reference).max() <= 1e-10 * np.abs(reference).max()
    assert np.ptp(reference) > 0.5
    assert info["backend"] == backend and info["n"] == a_uu.shape[0]
    assert info["ordering"] == (ordering if ordering != "auto" else "geometric")
    for key in ("order_time", "symbolic_time", "numeric_time"):
        assert info[key] >= 0.0
    assert info["nnz_factor"] == predict_factor_nnz(a_uu, centre, ordering=info["ordering"])
    assert a_uu.shape[0] < info["nnz_factor"] <= info["flops"]


def test_column_counts_are_those_of_a_dense_cholesky():
    """Symbolic column counts (elimination tree + row subtrees) equal the nonzero
    pattern of a dense Cholesky factor for random SPD patterns and orderings, exactly
    (random values: no accidental cancellation)."""
    import scipy.sparse as sp
    from flow.ordering import column_counts
    rng = np.random.default_rng(1)
    for n, density in ((40, 0.05), (120, 0.02), (200, 0.01)):
        a = sp.random(n, n, density=density, random_state=rng)
        a = sp.csr_matrix(a + a.T + n * sp.eye(n))
        perm = rng.permutation(n)
        lower = np.linalg.cholesky(a[perm][:, perm].toarray())
        np.testing.assert_array_equal(column_counts(a, perm), (lower != 0).sum(axis=0))


def test_geometric_ordering_fill_is_close_to_metis():
    """Nested dissection with vertex-cover separators on a 1 500-sphere packing: a
    permutation whose factor costs less than 2.05x the flops of METIS' (measured 1.85x;
    one-sided boundary separators: 2.26x; 1.3-1.4x at 1e4-1e5 spheres) and far less
    than the natural order of the pores (245x), so broken separators fail."""
    from flow.ordering import column_counts, metis_available, metis_ordering, nested_dissection
    net = random_network(n=1500, seed=2)
    lap = net.laplacian()
    centre = net.geometry["centre"][net.cells]
    flops = {}
    for name in ("geometric", "natural", "metis"):
        if name == "geometric":
            perm = nested_dissection(lap, centre, leaf_size=64)
            assert np.array_equal(np.sort(perm), np.arange(net.n_pores))
        elif name == "natural":
            perm = np.arange(net.n_pores)
        else:
            if not metis_available():
                continue
            perm = metis_ordering(lap)
        c = column_counts(lap, perm).astype(float)
        flops[name] = float(c @ c)
    assert flops["geometric"] * 20 < flops["natural"]
    if "metis" in flops:
        assert flops["geometric"] < 2.05 * flops["metis"]


def test_stokes_solver_reports_its_factorisation():
    """``factor_info``: None before the first factorisation, then the ``info`` of
    :func:`flow.solver.factorize` (the auto choices, and the entries of L)."""
    solver = StokesSolver(random_network(n=200, seed=9), method="direct")
    assert solver.factor_info is None
    solver.set_face_pressure("x_lo", 1.0)
    solver.set_face_pressure("x_hi", 0.0)
    solver.solve()
    info = solver.factor_info
    assert info["ordering"] == "geometric" and info["n"] == int((~solver._fixed).sum())
    assert info["nnz_factor"] >= info["n"]
