r"""Validation case of the periodic cell (``dem_core.cell``): the elastic modulus of a lattice.

A simple cubic lattice of equal Hertz spheres, compressed isotropically to a
cell side :math:`a_0 = 2r - \delta_0` per sphere, is strained along x by
:meth:`PeriodicScene.apply_strain`. Every sphere is equivalent, so the motion is
affine and the effective-medium (affine) theory of regular arrays is exact:
one contact per sphere and axis, :math:`\sigma_{xx} = -F(2r - a_x)/(a_y a_z)`
(tension positive, Love's formula, evaluated by :meth:`PeriodicScene.probe_stress` on
the strained configuration) with Hertz's
:math:`F(\delta) = \tfrac43 E^*\sqrt{R^*}\,\delta^{3/2}`, hence the modulus

.. math:: C_{11} = \frac{\partial\sigma_{xx}}{\partial\varepsilon_{xx}}
    = \frac{k_n(\delta_0)}{a_0},\qquad k_n = 2E^*\sqrt{R^*\delta_0}

(:math:`E^* = E/(2(1-\nu^2))`, :math:`R^* = r/2`). The secant modulus of an
increment :math:`\Delta\varepsilon` tends to it as :math:`\Delta\varepsilon \to 0`
(error :math:`\approx \Delta\varepsilon\, a_0 / (4\delta_0)`).

References
----------
.. [1] Duffy, J., Mindlin, R. D. (1957). Stress-strain relations and vibrations of a
       granular medium. J. Appl. Mech. 24:585-593.
.. [2] Walton, K. (1987). The effective elastic moduli of a random packing of spheres.
       J. Mech. Phys. Solids 35:213-226.
.. [3] Johnson, K. L. (1985). Contact Mechanics. CUP.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from . import Case, Curve, Result, register

RADIUS = 1e-3                           # [m]
GRAIN = dict(young=1e8, poisson=0.3, density=2600.0, friction=0.3)
PRESTRAIN = 1e-3                        # isotropic overlap / diameter, delta_0 / (2 r)
N_CELL = 3                              # spheres per cell side


def hertz_lattice_modulus(young, poisson, radius, overlap):
    """``C11`` [Pa] of a simple cubic Hertz lattice at the overlap ``overlap`` [m] (module docstring)."""
    e_star = young / (2.0 * (1.0 - poisson ** 2))
    k_n = 2.0 * e_star * math.sqrt(radius / 2.0 * overlap)
    return k_n / (2.0 * radius - overlap)


def _lattice_stress(young, poisson, radius, side):
    """Exact sigma_xx [Pa] of the lattice at the per-sphere cell sides ``side`` (3,) [m]."""
    e_star = young / (2.0 * (1.0 - poisson ** 2))
    delta = np.maximum(2.0 * radius - side[0], 0.0)
    return -4.0 / 3.0 * e_star * math.sqrt(radius / 2.0) * delta ** 1.5 / (side[1] * side[2])


def _lattice():
    from dem_core import Material
    from dem_core.cell import PeriodicScene

    a0 = 2.0 * RADIUS * (1.0 - PRESTRAIN)
    grid = (np.arange(N_CELL) + 0.5) * a0
    centers = np.array([[x, y, z] for x in grid for y in grid for z in grid])
    scene = PeriodicScene(np.diag([N_CELL * a0] * 3))
    scene.add_spheres(centers, RADIUS, Material(**GRAIN, law="hertz_mindlin"))
    return scene, a0


def _lattice_modulus(quick: bool) -> Result:
    scene, a0 = _lattice()
    sigma0 = scene.probe_stress(np.zeros((3, 3)))[0, 0]
    reference = hertz_lattice_modulus(GRAIN["young"], GRAIN["poisson"], RADIUS, 2.0 * RADIUS - a0)
    increments = [1e-4, 5e-5, 2.5e-5, 1.25e-5] + ([] if quick else [6.25e-6, 3.125e-6])
    errors, strains, stresses, exact = [], [], [], []
    for de in increments:
        s = copy.deepcopy(scene)
        s.apply_strain(np.diag([-de, 0.0, 0.0]), 20)
        sigma = s.probe_stress(np.zeros((3, 3)))[0, 0]      # contact stress of this configuration
        side = np.diag(s.cell.hsize) / N_CELL
        strain = side[0] / a0 - 1.0
        errors.append(abs((sigma - sigma0) / strain / reference - 1.0))
        strains.append(strain)
        stresses.append(sigma)
        exact.append(_lattice_stress(GRAIN["young"], GRAIN["poisson"], RADIUS, side))
    grid = np.linspace(min(strains), 0.0, 50)
    curve = [_lattice_stress(GRAIN["young"], GRAIN["poisson"], RADIUS, a0 * np.array([1.0 + e, 1.0, 1.0]))
             for e in grid]
    worst = max(abs(m / e - 1.0) for m, e in zip(stresses, exact))
    return Result(errors[-1], increments, errors, "strain increment", [
        Curve(grid * 1e6, np.array(curve) / 1e3, "Hertz lattice (exact)", reference=True),
        Curve(np.array(strains) * 1e6, np.array(stresses) / 1e3, "multigrain PeriodicScene")],
        "axial strain [1e-6]", "sigma_xx [kPa] (tension positive)",
        f"{N_CELL ** 3} spheres, simple cubic, overlap {PRESTRAIN:g} of the diameter: C11 = "
        f"{reference:.5g} Pa (affine theory); stresses match the exact Hertz lattice to {worst:.1e}")


register(Case(
    name="periodic_lattice_modulus", package="dem_core",
    model="PeriodicScene.apply_strain on a simple cubic Hertz lattice: secant modulus C11",
    reference="affine effective-medium modulus C11 = k_n / a0 (exact for the lattice)",
    citation=("Duffy, Mindlin (1957), J. Appl. Mech. 24:585; Walton (1987), J. Mech. Phys. "
              "Solids 35:213; Johnson (1985), Contact Mechanics, CUP."),
    compared="rel. error of the secant C11",
    tolerance=1e-2, run=_lattice_modulus))
