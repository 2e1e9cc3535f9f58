r"""Validation case of the FEM x DEM solver (``fem``): a cantilever whose Gauss points are RVEs.

Every Gauss point of a plane-strain cantilever (:class:`fem.QuasiStaticSolver`,
quadratic quadrilaterals) is an RVE behind :class:`fem.rve.RVEPoint`, the
adapter the DEM RVEs use (state saved, restored and advanced through the RVE
interface); here the RVE is linear elastic (:class:`LinearElasticRVE`), so
that the two-scale solution has a closed form: Timoshenko & Goodier's
cantilever under a parabolic end shear. The relative L2 displacement error
converges as :math:`h^{p+1} = h^3` (Ciarlet 1978) on refined meshes.

References
----------
.. [1] Timoshenko, S. P., Goodier, J. N. (1970). Theory of Elasticity. McGraw-Hill, §21.
.. [2] Ciarlet, P. G. (1978). The Finite Element Method for Elliptic Problems. North-Holland.
.. [3] Guo, N., Zhao, J. (2014). A coupled FEM/DEM approach for hierarchical multiscale
       modelling of granular media. Int. J. Numer. Meth. Eng. 99:789-818.
"""
from __future__ import annotations

import numpy as np

from . import Case, Curve, Result, register

YOUNG, POISSON = 1e7, 0.3          # [Pa], [-]
LENGTH, DEPTH, LOAD = 4.0, 1.0, 1e3   # beam length, depth [m], end shear force [N/m]


def timoshenko_displacement(x, y, young=YOUNG, poisson=POISSON, length=LENGTH, depth=DEPTH, load=LOAD):
    r"""Displacement ``(u_x, u_y)`` [m] of Timoshenko & Goodier's cantilever (§21), shape (2, ...).

    Fixed at ``x = 0``, parabolic shear of resultant ``load`` [N/m] at ``x = length``,
    plane strain through :math:`E' = E/(1-\nu^2)`, :math:`\nu' = \nu/(1-\nu)`.
    """
    e, nu = young / (1 - poisson ** 2), poisson / (1 - poisson)
    inertia = depth ** 3 / 12
    ux = -load * y / (6 * e * inertia) * ((6 * length - 3 * x) * x + (2 + nu) * (y ** 2 - depth ** 2 / 4))
    uy = load / (6 * e * inertia) * (3 * nu * y ** 2 * (length - x) + (4 + 5 * nu) * depth ** 2 * x / 4
                                     + (3 * length - x) * x ** 2)
    return np.array([ux, uy])


def timoshenko_shear(y, depth=DEPTH, load=LOAD):
    """End shear traction [Pa] at height ``y`` [m] (parabolic, resultant ``load``)."""
    return load / (2 * depth ** 3 / 12) * (depth ** 2 / 4 - y ** 2)


def cantilever(n, material, cell="quad", order=2, young=YOUNG, poisson=POISSON):
    """Solve the cantilever on a ``4n x n`` mesh of ``cell`` ("quad" or "tri") of ``order``;
    returns ``(solver, relative L2 displacement error)``. ``material`` is the Gauss-point
    prototype (a point, or an :class:`fem.rve.RVEPoint`), linear elastic with ``young`` [Pa]
    and ``poisson``, the constants of the reference (and of the imposed clamp displacement)."""
    ref = dict(young=young, poisson=poisson)
    import skfem

    from fem import QuasiStaticSolver

    mesh_cls = skfem.MeshQuad if cell == "quad" else skfem.MeshTri
    mesh = mesh_cls.init_tensor(np.linspace(0, LENGTH, 4 * n + 1), np.linspace(-DEPTH / 2, DEPTH / 2, n + 1))
    mesh = mesh.with_boundaries({"clamped": lambda x: np.isclose(x[0], 0),
                                 "end": lambda x: np.isclose(x[0], LENGTH)})
    s = QuasiStaticSolver(mesh, material, order=order)
    s.fix("clamped", value=lambda x: timoshenko_displacement(x[:, 0], x[:, 1], **ref).T)
    s.traction("end", lambda x: np.column_stack([np.zeros(len(x)), timoshenko_shear(x[:, 1])]))
    s.solve(1.0)
    fine = skfem.Basis(mesh, s.element, intorder=2 * order + 4)
    u_h = np.asarray(fine.interpolate(s.displacement_dofs))
    xq = np.asarray(fine.global_coordinates())
    exact = timoshenko_displacement(xq[0], xq[1], **ref)
    error = np.sqrt((((u_h - exact) ** 2).sum(axis=0) * fine.dx).sum() / ((exact ** 2).sum(axis=0) * fine.dx).sum())
    return s, float(error)


class LinearElasticRVE:
    """A linear elastic micro model with the RVE interface (``solve``, ``save_state``,
    ``load_state``): its state, the stress [Pa], advances at every solve,
    :math:`\\sigma \\leftarrow \\sigma + D\\,\\Delta\\varepsilon`; the tangent is ``D``."""

    def __init__(self, young, poisson):
        from fem.points import isotropic_elasticity

        self.stiffness = isotropic_elasticity(young, poisson)
        self.stress = np.zeros(6)

    def solve(self, strain_increment, dt):
        self.stress = self.stress + self.stiffness @ np.asarray(strain_increment, dtype=float)
        return self.stress.copy(), self.stiffness.copy()

    def save_state(self):
        return {"stress": self.stress.copy()}

    def load_state(self, state):
        self.stress = np.array(state["stress"], dtype=float)


def _cantilever_rve(quick: bool) -> Result:
    from fem import RVEPoint

    sizes = [1, 2, 4] + ([] if quick else [8])
    errors, solver = [], None
    for n in sizes:
        solver, error = cantilever(n, RVEPoint(LinearElasticRVE(YOUNG, POISSON), dt=1.0))
        errors.append(error)
    rate = float(np.polyfit(np.log(1.0 / np.array(sizes)), np.log(errors), 1)[0])
    on_axis = np.isclose(solver.doflocs[:, 1], 0.0) & (solver.components == 1)
    x = solver.doflocs[on_axis, 0]
    order = np.argsort(x)
    grid = np.linspace(0.0, LENGTH, 100)
    return Result(errors[-1], [1.0 / n for n in sizes], errors, "element size / beam depth", [
        Curve(grid, timoshenko_displacement(grid, 0.0 * grid)[1] * 1e3, "Timoshenko & Goodier (1970)",
              reference=True),
        Curve(x[order], solver.displacement_dofs[on_axis][order] * 1e3,
              f"multigrain, {4 * sizes[-1]} x {sizes[-1]} Q2 elements of RVEs")],
        "x [m]", "deflection u_y(x, 0) [mm]",
        f"plane strain, E = {YOUNG:g} Pa, nu = {POISSON}; L2 error rate {rate:.2f} (theory 3)")


register(Case(
    name="femxdem_cantilever", package="fem",
    model="QuasiStaticSolver, Q2 elements, a linear elastic RVE (RVEPoint) at every Gauss point",
    reference="Timoshenko-Goodier cantilever under end shear (closed form)",
    citation=("Timoshenko, Goodier (1970). Theory of Elasticity, §21; Ciarlet (1978); "
              "Guo, Zhao (2014), Int. J. Numer. Meth. Eng. 99:789."),
    compared="relative L2 displacement error",
    tolerance=1e-3, run=_cantilever_rve))


# ------------------------------------------------------------ DEM RVEs
#: strain increment of the DEM-RVE case [-]: small, so that the secant modulus is within
#: ~ increment / (4 x prestrain) = 1.3e-3 of the tangent one
LATTICE_INCREMENT = 5e-6


def _lattice_rve(quick: bool) -> Result:
    """A 2 x 2 Q1 mesh of DEM RVEs (the simple cubic Hertz lattice of
    :mod:`multigrain.validation.periodic`) under plane-strain uniaxial compression:
    every Gauss point must carry the lattice's exact stress (see there). The
    sequence is the number of DEM steps each RVE spreads the increment over: the
    stress :meth:`PeriodicScene.apply_strain` returns is that of the contact forces
    of its last step, computed before that step's motion, so it misses ``1 / n_steps``
    of the increment."""
    import copy

    import skfem

    from fem import QuasiStaticSolver, RVEPoint
    from fem.rve import DEMRVE

    from .periodic import GRAIN, N_CELL, RADIUS, _lattice, _lattice_stress, hertz_lattice_modulus

    lattice, a0 = _lattice()
    sigma0 = lattice.probe_stress(np.zeros((3, 3)))[0, 0]
    reference = hertz_lattice_modulus(GRAIN["young"], GRAIN["poisson"], RADIUS, 2.0 * RADIUS - a0)
    de = LATTICE_INCREMENT
    sizes = [10, 40, 160, 640] + ([] if quick else [2560])
    errors, strains, stresses = [], [], []
    for n_steps in sizes:
        rve = DEMRVE(copy.deepcopy(lattice), n_steps)
        mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 3))
        s = QuasiStaticSolver(mesh, RVEPoint(rve, dt=n_steps * rve.max_time_step))
        s.fix(lambda x: np.isclose(x[:, 0], 0) | np.isclose(x[:, 0], 1), components=0,
              value=lambda x: -de * x[:, :2])
        s.fix(lambda x: np.isclose(x[:, 1], 0) | np.isclose(x[:, 1], 1), components=1)
        s.solve(1.0, tol=1e-8)
        sigma = s.stress[:, 0]
        errors.append(float(np.abs((sigma - sigma0) / -de / reference - 1.0).max()))
        strains.append(-de)
        stresses.append(float(sigma.mean()))
    grid = np.linspace(-de, 0.0, 50)
    curve = [_lattice_stress(GRAIN["young"], GRAIN["poisson"], RADIUS, a0 * np.array([1.0 + e, 1.0, 1.0]))
             for e in grid]
    return Result(errors[-1], sizes, errors, "DEM steps per FE increment", [
        Curve(grid * 1e6, np.array(curve) / 1e3, "Hertz lattice (exact)", reference=True),
        Curve(np.array(strains) * 1e6, np.array(stresses) / 1e3,
              f"multigrain FE stress, DEM RVEs, {sizes[0]} ... {sizes[-1]} steps")],
        "axial strain [1e-6]", "sigma_xx [kPa] (tension positive)",
        f"2 x 2 Q1 elements, 16 DEM RVEs of {N_CELL ** 3} spheres, increment {de:g}, Newton on the "
        f"contact tangent; C11 = {reference:.5g} Pa. The error is ~1 / n_steps: the RVE stress "
        "(PeriodicScene.apply_strain) is that of the forces of its last step, before that step's motion")


register(Case(
    name="femxdem_lattice_rve", package="fem",
    model="QuasiStaticSolver with a DEM RVE (DEMRVE, simple cubic Hertz lattice) at every Gauss point",
    reference="affine effective-medium modulus C11 = k_n / a0 of the lattice (exact for it)",
    citation=("Guo, Zhao (2014), Int. J. Numer. Meth. Eng. 99:789; Duffy, Mindlin (1957), "
              "J. Appl. Mech. 24:585."),
    compared="max rel. error of the secant C11 over the Gauss points",
    tolerance=1e-2, run=_lattice_rve))
