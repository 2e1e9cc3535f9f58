"""FEM alone: patch test, Timoshenko cantilever convergence, Newton convergence, step cutting."""
import numpy as np
import pytest
import skfem

from fem import ConvergenceError, DruckerPragerPoint, LinearElasticPoint, QuasiStaticSolver
from fem.points import PointFailure
from multigrain.validation.fem_cases import cantilever

E, NU = 1e7, 0.3


def _distorted(mesh, amplitude, seed=0):
    """Same topology, interior nodes moved randomly (a distorted patch)."""
    rng = np.random.default_rng(seed)
    p = mesh.p.copy()
    interior = np.setdiff1d(np.arange(p.shape[1]), mesh.boundary_nodes())
    p[:, interior] += rng.uniform(-amplitude, amplitude, (mesh.dim(), interior.size))
    return type(mesh)(p, mesh.t)


PATCH_CASES = [("quad", 1), ("quad", 2), ("tri", 1), ("tri", 2), ("tet", 1), ("tet", 2), ("hex", 1), ("hex", 2)]


@pytest.mark.parametrize("cell,order", PATCH_CASES, ids=[f"{c}{o}" for c, o in PATCH_CASES])
def test_patch_test_linear_field_exact(cell, order):
    """Patch test (Zienkiewicz & Taylor 2014, ch. 9): a linear displacement field imposed on
    the boundary of a distorted patch is reproduced exactly inside, with uniform stress.
    Tolerance: round-off (1e-12 of the boundary displacement, 1e-12 relative stress spread)."""
    mesh = {"quad": skfem.MeshQuad().refined(2), "tri": skfem.MeshTri().refined(2),
            "tet": skfem.MeshTet().refined(2), "hex": skfem.MeshHex().refined(1)}[cell]
    mesh = _distorted(mesh, 0.04)
    dim = mesh.dim()
    A = np.array([[1e-3, 2e-4, 1e-4], [-3e-4, 5e-4, 0.0], [2e-4, 0.0, -4e-4]])[:dim, :dim]
    c = np.array([1e-4, -2e-4, 3e-4])[:dim]
    s = QuasiStaticSolver(mesh, LinearElasticPoint(E, NU), order=order)
    on_boundary = lambda x: (np.isclose(x[:, :dim], 0) | np.isclose(x[:, :dim], 1)).any(axis=1)
    s.fix(on_boundary, value=lambda x: x[:, :dim] @ A.T + c)
    (report,) = s.solve(1.0)
    exact = (s.doflocs[:, :dim] @ A.T + c)[np.arange(s.basis.N), s.components]
    assert np.abs(s.displacement_dofs - exact).max() < 1e-12 * np.abs(exact).max()
    stress = s.stress
    assert np.abs(stress - stress.mean(axis=0)).max() < 1e-12 * np.abs(stress).max()
    eps = np.zeros(6)
    full = np.zeros((3, 3))
    full[:dim, :dim] = A
    eps[:3] = np.diag(full)
    eps[3:] = [full[1, 2] + full[2, 1], full[0, 2] + full[2, 0], full[0, 1] + full[1, 0]]
    np.testing.assert_allclose(stress.mean(axis=0), LinearElasticPoint(E, NU).stiffness @ eps,
                               rtol=0, atol=1e-12 * np.abs(stress).max())
    assert report.iterations == 1 and report.residuals[-1] < 1e-12


# Timoshenko & Goodier (1970), Theory of Elasticity, sect. 21: cantilever of length L,
# depth D, fixed at x = 0, parabolic shear P at x = L; plane strain via E' = E/(1-nu^2), nu' = nu/(1-nu).
def _cantilever_error(n, cell, order):
    """Relative L2 displacement error of the cantilever on a 4n x n mesh of linear elastic
    points (:func:`multigrain.validation.fem_cases.cantilever`, E = 1e7 Pa, nu = 0.3)."""
    return cantilever(n, LinearElasticPoint(E, NU), cell, order)[1]


@pytest.mark.parametrize("cell,order,rate", [("quad", 1, 2.0), ("quad", 2, 3.0), ("tri", 2, 3.0)])
def test_cantilever_l2_convergence_vs_timoshenko(cell, order, rate):
    """L2 displacement error vs the Timoshenko–Goodier cantilever converges at h^(p+1)
    (Ciarlet 1978); slope by polyfit over 3 refinements, tolerance 0.15 on the rate."""
    ns = [4, 8, 16] if order == 1 else [1, 2, 4]
    errors = [_cantilever_error(n, cell, order) for n in ns]
    slope = np.polyfit(np.log(1.0 / np.array(ns)), np.log(errors), 1)[0]
    assert slope > rate - 0.15, (errors, slope)
    assert errors[-1] < (5e-3 if order == 1 else 1e-3)


def _biaxial(point, nx=4, ny=8, top=-0.06):
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, nx + 1), np.linspace(0, 2, ny + 1)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 2),
         "left": lambda x: np.isclose(x[0], 0), "right": lambda x: np.isclose(x[0], 1)})
    s = QuasiStaticSolver(mesh, point)
    s.fix("bottom", 1, 0.0)
    s.fix(lambda x: np.isclose(x[:, 0], 0) & np.isclose(x[:, 1], 0), 0, 0.0)
    s.fix("top", 1, top)
    s.traction("left", [1e5, 0.0], proportional=False)     # 100 kPa confinement: t = sigma n
    s.traction("right", [-1e5, 0.0], proportional=False)   # in equilibrium with the initial stress
    return s


CONFINED = -1e5 * np.array([1, 1, 1, 0, 0, 0.0])


def _dp(**kw):
    args = dict(young=E, poisson=NU, cohesion=2e3, friction_angle=np.radians(30),
                dilatancy_angle=np.radians(5), initial_stress=CONFINED)
    args.update(kw)
    return DruckerPragerPoint(**args)


def _quadratic_pairs(residuals, lo=1e-13, hi=1e-2):
    r = np.asarray(residuals)
    return [(a, b) for a, b in zip(r[:-1], r[1:]) if lo < a < hi and b > lo]


def test_newton_quadratic_with_drucker_prager_tangent():
    """Consistent tangent => quadratic convergence (Simo & Taylor 1985): once r_k < 1e-2,
    r_{k+1} <= 50 r_k^2 (relative residuals above round-off); every step converges in <= 6."""
    s = _biaxial(_dp())
    reports = s.solve(1.0, n_steps=5)
    assert s.measures()["yielding"].mean() == 1.0      # all points plastic: tangent matters
    pairs = [p for r in reports for p in _quadratic_pairs(r.residuals)]
    assert len(pairs) >= 5
    for a, b in pairs:
        assert b <= 50 * a * a, (a, b)
    assert max(r.iterations for r in reports) <= 6


class _SwitchableTangentDP(DruckerPragerPoint):
    """DP point returning the elastic instead of the consistent tangent when the class flag is set."""
    elastic_tangent = False

    def update(self, de):
        s, d = super().update(de)
        return s, (self.elastic if type(self).elastic_tangent else d)


def test_newton_with_elastic_tangent_of_plastic_points_is_not_quadratic(monkeypatch):
    """Control for the test above: the last step of the same problem with the elastic tangent
    does not reach the tolerance in 8 iterations (the consistent tangent needs <= 6), so the
    quadratic check can fail."""
    def make():
        return _biaxial(_SwitchableTangentDP(young=E, poisson=NU, cohesion=2e3, friction_angle=np.radians(30),
                                             dilatancy_angle=np.radians(5), initial_stress=CONFINED))
    s = make()
    s.solve(0.8, n_steps=4)
    (report,) = s.solve(1.0, n_steps=1, max_iter=8)
    assert report.cuts == 0 and report.iterations <= 6
    s = make()
    s.solve(0.8, n_steps=4)
    monkeypatch.setattr(_SwitchableTangentDP, "elastic_tangent", True)
    with pytest.raises(ConvergenceError, match="no convergence in 8 iterations"):
        s.solve(1.0, n_steps=1, max_iter=8, min_increment=0.2)


def test_linear_elastic_converges_in_one_iteration():
    """Linear problem: one Newton solve reaches round-off (relative residual < 1e-13)."""
    for r in _biaxial(LinearElasticPoint(E, NU, initial_stress=CONFINED)).solve(1.0, n_steps=3):
        assert r.iterations == 1 and r.residuals[-1] < 1e-13


def test_step_cutting_recovers_a_too_large_step():
    """One step with max_iter = 4 fails; halved steps converge. The result equals (to 1e-12)
    a run taking the same converged increments directly: a cut leaves no trace in the points."""
    s = _biaxial(_dp())
    reports = s.solve(1.0, n_steps=1, max_iter=4)
    assert reports[0].cuts >= 1 and reports[0].failed_residuals
    assert s.load_factor == 1.0 and len(reports) >= 2
    ref = _biaxial(_dp())
    for r in reports:
        ref.solve(r.load_factor, n_steps=1, max_iter=4)
    np.testing.assert_allclose(s.displacement_dofs, ref.displacement_dofs, rtol=0,
                               atol=1e-12 * np.abs(ref.displacement_dofs).max())
    np.testing.assert_allclose(s.stress, ref.stress, rtol=0, atol=1e-12 * np.abs(ref.stress).max())


def _same_states(a, b):
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(a, b))


def test_failing_step_rolls_back_to_last_commit():
    """Traction above the limit load of a perfectly plastic strip (phi = 0: sqrt(J2) <= c): the
    solver advances while it can, then ConvergenceError is raised and the solver and its points
    are exactly at the last converged step (recorded by the callback)."""
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 3)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 1)})
    s = QuasiStaticSolver(mesh, DruckerPragerPoint(E, NU, cohesion=1e4, friction_angle=0.0))
    s.fix("bottom")
    s.traction("top", [5e4, 0.0])      # shear 5x the strength c = 1e4 Pa at load factor 1
    last = {}

    def record(solver, report):
        last.update(lam=solver.load_factor, u=solver.displacement_dofs.copy(),
                    stress=solver.stress.copy(), states=solver.evaluator.save_state())

    with pytest.raises(ConvergenceError, match="still at load factor"):
        s.solve(1.0, n_steps=10, max_iter=8, callback=record)
    assert 0.1 <= last["lam"] < 0.2     # limit load at load factor 0.2
    assert s.load_factor == last["lam"]
    np.testing.assert_array_equal(s.displacement_dofs, last["u"])
    np.testing.assert_array_equal(s.stress, last["stress"])
    assert _same_states(s.evaluator.save_state(), last["states"])


def test_point_failure_cuts_the_step():
    """A point that refuses increments above a size forces cuts until the increments fit."""
    class Brittle(LinearElasticPoint):
        def update(self, de):
            if np.abs(de).max() > 2.6e-3:
                raise PointFailure("increment too large")
            return super().update(de)

    s = _biaxial(Brittle(E, NU, initial_stress=CONFINED), top=-0.02)   # 1 % axial strain
    reports = s.solve(1.0, n_steps=1)
    assert s.load_factor == 1.0 and sum(r.cuts for r in reports) >= 2
    ref = _biaxial(LinearElasticPoint(E, NU, initial_stress=CONFINED), top=-0.02)
    ref.solve(1.0)
    np.testing.assert_allclose(s.displacement_dofs, ref.displacement_dofs, rtol=0,
                               atol=1e-12 * np.abs(ref.displacement_dofs).max())


def test_body_force_column_vs_analytical():
    """Laterally confined column under gravity (oedometric): u_y(y) = rho g (H y - y^2/2) / M,
    M = E (1-nu)/((1+nu)(1-2nu)); quadratic elements are exact (round-off tolerance)."""
    H, rho_g = 2.0, 2e4
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 0.5, 2), np.linspace(0, H, 5)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0)})
    s = QuasiStaticSolver(mesh, LinearElasticPoint(E, NU), order=2)
    s.fix("bottom")
    s.fix(lambda x: np.isclose(x[:, 0], 0) | np.isclose(x[:, 0], 0.5), components=0)
    s.body_force([0.0, -rho_g])
    s.solve(1.0)
    M = E * (1 - NU) / ((1 + NU) * (1 - 2 * NU))
    y = s.doflocs[:, 1]
    exact = -rho_g * (H * y - y ** 2 / 2) / M
    uy = s.displacement_dofs[s.components == 1]
    assert np.abs(uy - exact[s.components == 1]).max() < 1e-12 * np.abs(exact).max()


def test_drucker_prager_plane_strain_limit_equals_mohr_coulomb():
    """Associative DP with the plane-strain match reaches the Mohr–Coulomb limit in plane strain
    (de Souza Neto et al. 2008, sect. 6.4.6): sigma_1 = Kp sigma_3 + 2 c sqrt(Kp),
    Kp = (1 + sin phi)/(1 - sin phi). Tolerance 1e-5 relative (approached asymptotically; 10 %
    axial strain)."""
    phi, c = np.radians(30), 2e3
    s = _biaxial(_dp(cohesion=c, friction_angle=phi, dilatancy_angle=phi), top=-0.2)
    s.solve(1.0, n_steps=20)
    kp = (1 + np.sin(phi)) / (1 - np.sin(phi))
    limit = kp * 1e5 + 2 * c * np.sqrt(kp)
    assert abs(-s.stress[:, 1].mean() - limit) < 1e-5 * limit
    assert np.ptp(s.stress[:, 1]) < 1e-9 * limit          # homogeneous


@pytest.mark.parametrize("cell", ["hex", "tet"])
def test_3d_uniaxial_traction_exact(cell):
    """3D bar under traction t on x = 1 with symmetry supports: sigma = (t, 0, 0, 0, 0, 0),
    eps_xx = t/E, eps_yy = eps_zz = -nu t/E, exactly (round-off)."""
    mesh = (skfem.MeshHex if cell == "hex" else skfem.MeshTet).init_tensor(*[np.linspace(0, 1, 3)] * 3)
    mesh = mesh.with_boundaries({"x0": lambda x: np.isclose(x[0], 0), "y0": lambda x: np.isclose(x[1], 0),
                                 "z0": lambda x: np.isclose(x[2], 0), "x1": lambda x: np.isclose(x[0], 1)})
    t = 3e4
    s = QuasiStaticSolver(mesh, LinearElasticPoint(E, NU))
    s.fix("x0", components=0)
    s.fix("y0", components=1)
    s.fix("z0", components=2)
    s.traction("x1", [t, 0.0, 0.0])
    s.solve(1.0)
    assert np.abs(s.stress - [t, 0, 0, 0, 0, 0]).max() < 1e-9 * t
    np.testing.assert_allclose(s.strain[:, :3], np.tile([t / E, -NU * t / E, -NU * t / E], (s.n_gauss, 1)),
                               rtol=1e-9)


class _ScaledTangentElastic(LinearElasticPoint):
    """Linear elasticity returning its stiffness times `scale` as the tangent (a wrong tangent)."""
    scale = 3.0

    def update(self, de):
        s, d = super().update(de)
        return s, self.scale * d


def test_anderson_with_uniformly_scaled_tangent_converges_in_two_iterations():
    """Tangent = 3 x the stiffness: plain iteration contracts the residual by 2/3 per solve
    (about 55 solves to 1e-10). The preconditioned operator is I/3, so Anderson mixing of
    depth >= 1 (Walker & Ni 2011: GMRES-equivalent on linear maps) finds the solution at
    its second solve, to round-off (< 1e-10)."""
    def make():
        return _biaxial(_ScaledTangentElastic(E, NU, initial_stress=CONFINED))
    plain = make().solve(1.0, n_steps=1, max_iter=100)[0]
    assert plain.iterations > 40
    r = np.asarray(plain.residuals)
    assert abs(r[-1] / r[-2] - 2 / 3) < 1e-3       # the reference norm settles: ratio -> 2/3
    fast = make()
    (r,) = fast.solve(1.0, n_steps=1, acceleration=3)
    assert r.iterations == 2 and r.residuals[-1] < 1e-10
    ref = _biaxial(LinearElasticPoint(E, NU, initial_stress=CONFINED))
    ref.solve(1.0, n_steps=1)
    assert np.allclose(fast.displacement_dofs, ref.displacement_dofs, rtol=0, atol=1e-12 * np.abs(ref.displacement_dofs).max())


def test_anderson_converges_with_the_elastic_tangent_of_plastic_points():
    """Drucker–Prager points (all yielding) with the elastic tangent, stiffer than the response
    like the unrelaxed contact tangent of a DEM RVE: plain iteration does not reach 1e-8 in 40
    solves even after cutting the step to a fifth; Anderson mixing of depth 5 does in one
    attempt, and reaches the state of the consistent-tangent solution (stresses to 1e-6 of
    their largest magnitude)."""
    def make(elastic):
        _SwitchableTangentDP.elastic_tangent = False
        s = _biaxial(_SwitchableTangentDP(young=E, poisson=NU, cohesion=2e3, friction_angle=np.radians(30),
                                          dilatancy_angle=np.radians(5), initial_stress=CONFINED))
        s.solve(0.8, n_steps=4)
        _SwitchableTangentDP.elastic_tangent = elastic
        return s
    try:
        ref = make(False)
        ref.solve(1.0, n_steps=1)
        plain = make(True)
        with pytest.raises(ConvergenceError, match="no convergence in 40 iterations"):
            plain.solve(1.0, n_steps=1, max_iter=40, tol=1e-8, min_increment=0.04)
        s = make(True)
        (r,) = s.solve(1.0, n_steps=1, max_iter=40, tol=1e-8, acceleration=5)
    finally:
        _SwitchableTangentDP.elastic_tangent = False
    assert r.cuts == 0 and r.iterations <= 40
    assert np.allclose(s.stress, ref.stress, rtol=0, atol=1e-6 * np.abs(ref.stress).max())


def test_secant_predictor_is_exact_for_proportional_linear_loading():
    """Linear elasticity under proportional loading: u(lambda) is linear, so the secant predictor
    u_n + (u_n - u_{n-1}) already satisfies equilibrium; every step after the first
    converges with zero solves (the first needs one)."""
    s = _biaxial(LinearElasticPoint(E, NU, initial_stress=CONFINED))
    # dead-load confinement in equilibrium with the initial stress: the response to the top
    # displacement is proportional to lambda
    reports = s.solve(1.0, n_steps=4, predictor=True)
    assert [r.iterations for r in reports] == [1, 0, 0, 0]


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_bad_acceleration_depth(bad):
    s = _biaxial(LinearElasticPoint(E, NU, initial_stress=CONFINED))
    with pytest.raises(ValueError, match="acceleration"):
        s.solve(1.0, acceleration=bad)
