"""Darcy permeability of a dense random packing (flow.permeability)."""
import math

import numpy as np
import pytest

from dem_core.materials import Material
from dem_core.packing import random_cloud
from dem_core.preparation import isotropic_compression
from dem_core.scene import Scene
from flow import permeability

R0 = 1e-3                                   # mean radius [m]
GRAIN = Material(young=1e8, poisson=0.3, density=2600.0, friction=0.0, name="grain")


@pytest.fixture(scope="module")
def dense_packing():
    """500 polydisperse (1:1.5) frictionless spheres compressed isotropically to
    1e5 Pa (sigma/E = 1e-3, overlaps ~0.1 % of d) from a loose cloud (porosity 0.7)."""
    n, porosity = 500, 0.7
    side = (n * 4.0 / 3.0 * math.pi * R0 ** 3 / (1.0 - porosity)) ** (1.0 / 3.0)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=n,
                                  radius_range=(0.8 * R0, 1.2 * R0), seed=1)
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=0.3)
    scene.add_spheres(centers, radii, GRAIN)
    scene.add_box((0, 0, 0), (side,) * 3, GRAIN)
    summary = isotropic_compression(scene, 1e5, max_steps=40_000, tolerance=0.05,
                                    unbalanced=0.05, progress=False)
    return (scene.particles.position.copy(), scene.particles.radius.copy(),
            np.asarray(summary["box_lo"]), np.asarray(summary["box_hi"]))


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_permeability_vs_kozeny_carman(dense_packing, axis):
    """Kozeny-Carman k = d^2 phi^3 / (180 (1 - phi)^2) with the Sauter diameter
    d = 2 sum r^3 / sum r^2 and the porosity of the box; PFV agrees within a
    factor of 2 (Chareyre et al. 2012 report agreement of this order)."""
    centers, radii, lo, hi = dense_packing
    k, out = permeability(centers, radii, lo, hi, axis=axis, full_output=True)
    phi = out["network"].porosity()
    assert 0.36 < phi < 0.45
    d = 2 * (radii ** 3).sum() / (radii ** 2).sum()
    kozeny_carman = d ** 2 * phi ** 3 / (180 * (1 - phi) ** 2)
    assert 0.5 < k / kozeny_carman < 2.0


def test_darcy_law_is_linear_in_pressure_drop(dense_packing):
    """Q(2 dp) = 2 Q(dp) to 1e-10 (linear Stokes network); k independent of viscosity."""
    centers, radii, lo, hi = dense_packing
    k1, out1 = permeability(centers, radii, lo, hi, pressure_drop=1.0, full_output=True)
    k2, out2 = permeability(centers, radii, lo, hi, pressure_drop=2.0, full_output=True)
    assert out2["flux"] == pytest.approx(2 * out1["flux"], rel=1e-10)
    assert k2 == pytest.approx(k1, rel=1e-10)
    assert permeability(centers, radii, lo, hi, viscosity=0.1) == pytest.approx(k1, rel=1e-10)
    fluxes = out1["face_fluxes"]
    assert abs(sum(fluxes.values())) < 1e-10 * fluxes["y_lo"]
    assert fluxes["y_lo"] > 0 and fluxes["x_lo"] == 0.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(viscosity=-1e-3), "viscosity"), (dict(pressure_drop=0.0), "pressure_drop"),
    (dict(axis="w"), "axis")])
def test_permeability_bad_input(dense_packing, kwargs, message):
    centers, radii, lo, hi = dense_packing
    with pytest.raises(ValueError, match=message):
        permeability(centers, radii, lo, hi, **kwargs)
