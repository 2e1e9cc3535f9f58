"""Gravity deposition of frictional spheres into a box.

References
----------
* Random packings of frictional spheres: random loose packing, porosity
  0.40-0.45 (Scott & Kilgour 1969, J. Phys. D 2:863; Onoda & Liniger 1990,
  Phys. Rev. Lett. 64:2727, phi_RLP = 0.555 solid fraction at vanishing gravity),
  down to random close packing, porosity ~0.36 (Scott & Kilgour 1969;
  Song, Wang & Makse 2008, Nature 453:629). Accepted band: 0.36-0.46 for a
  central sub-box at least two diameters away from walls and free surface
  (wall layering extends ~2 diameters; the band is the published spread,
  the measurement itself is exact, :mod:`dem_core.measures_geometry`).
* Static equilibrium: once the packing is at rest (unbalanced force < 1e-3,
  YADE's criterion), the walls carry the total weight sum(m g). With
  frictionless walls the side walls carry no vertical load, so the bottom
  wall alone carries it; with frictional walls part of it goes to the sides
  (Janssen 1895) and bottom + side vertical components carry it. Tolerance
  0.5 %: the residual momentum change of a packing whose unbalanced force is
  1e-3 is ~0.1 % of its weight, averaged over 200 steps.
"""
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud

R = 1e-3                  # mean radius [m]
D = 2 * R
G = 9.81
POROSITY_BAND = (0.36, 0.46)
WEIGHT_RTOL = 5e-3
UNBALANCED = 1e-3


def deposit(n=1500, width=12, wall_friction=0.0, seed=1, max_blocks=120):
    """Narrow polydisperse spheres (r = 1 mm +- 5 %, mu = 0.5) rained from a loose
    cloud (porosity 0.7) into a ``width`` x ``width`` diameter box and settled with
    local damping 0.3 until the unbalanced force is below 1e-3."""
    volume = n * 4.0 / 3.0 * np.pi * R ** 3
    lo = np.zeros(3)
    hi = np.array([width * D, width * D, volume / 0.3 / (width * D) ** 2])
    centers, radii = random_cloud(lo, hi, n=n, radius_range=(0.95 * R, 1.05 * R), seed=seed)
    spheres = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.5, name="glass")
    walls = Material(young=1e6, poisson=0.3, density=2500.0, friction=wall_friction, name="wall")
    s = Scene(gravity=(0.0, 0.0, -G), damping=0.3)
    s.add_spheres(centers, radii, spheres)
    ids = s.add_box(lo, hi, walls)
    dt = 0.5 * s.critical_dt()
    for block in range(max_blocks):
        s.run(500, dt, progress=False)
        if block > 4 and s.unbalanced_force() < UNBALANCED:
            break
    return s, ids, dt


def mean_wall_forces(s, dt, n_steps=200):
    forces = np.zeros_like(s.walls.force)
    for _ in range(n_steps):
        s.step(dt)
        forces += s.walls.force
    return forces / n_steps


@pytest.fixture(scope="module")
def frictionless_walls():
    return deposit(wall_friction=0.0)


def test_deposit_reaches_static_equilibrium(frictionless_walls):
    s, _, _ = frictionless_walls
    assert s.unbalanced_force() < UNBALANCED
    assert s.coordination_number(mechanical=True) > 4.0     # frictional isostatic Z -> 4


def test_porosity_vs_scott_kilgour_random_packing_band(frictionless_walls):
    """Central sub-box 2 d from the side walls, the floor and the top of the packing."""
    s, _, _ = frictionless_walls
    lo_box, hi_box = s.box_bounds()
    top = float(np.max(s.particles.position[:, 2] + s.particles.radius))
    assert top > 8 * D                                        # the sub-box is several d tall
    for margin in (2, 3):
        lo = np.array([lo_box[0] + margin * D, lo_box[1] + margin * D, lo_box[2] + margin * D])
        hi = np.array([hi_box[0] - margin * D, hi_box[1] - margin * D, top - margin * D])
        porosity = s.porosity(lo, hi)
        assert POROSITY_BAND[0] <= porosity <= POROSITY_BAND[1], (margin, porosity)


def test_bottom_wall_carries_the_weight_with_frictionless_walls(frictionless_walls):
    s, ids, dt = frictionless_walls
    weight = G * float(np.sum(s.particles.mass))
    f = mean_wall_forces(s, dt)
    sides = ids[:4]
    assert np.all(f[sides, 2] == 0.0)          # a frictionless vertical wall takes no vertical load
    bottom = -f[ids[4], 2]                     # the spheres push the floor down
    assert bottom == pytest.approx(weight, rel=WEIGHT_RTOL)
    assert np.all(f[ids[5]] == 0.0)            # nothing touches the lid


def test_walls_carry_the_weight_with_janssen_friction():
    """Frictional walls (mu_wall = 0.5): bottom + side vertical components = weight."""
    s, ids, dt = deposit(n=1200, width=10, wall_friction=0.5, seed=2)
    assert s.unbalanced_force() < UNBALANCED
    weight = G * float(np.sum(s.particles.mass))
    f = mean_wall_forces(s, dt)
    vertical = -float(np.sum(f[ids[:5], 2]))
    assert vertical == pytest.approx(weight, rel=WEIGHT_RTOL)
    side_share = -float(np.sum(f[ids[:4], 2])) / weight
    assert side_share > 0.0                    # friction on the side walls carries part of it
