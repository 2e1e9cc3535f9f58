"""Tests of dem_core.preparation: servo isotropic compression and gravity deposition.

References
----------
* Static equilibrium of every sphere gives the exact boundary form of the
  Love–Weber stress (Christoffersen, Mehrabadi & Nemat-Nasser 1981, J. Appl.
  Mech. 48:339): ``sum_c f_c (x) l_c = sum_{wall contacts} f_w (x) x_p``.
* Statics of the whole sample: with frictionless walls the floor carries the
  total weight.

The scenes run on one Numba thread (restored afterwards): the tests check
physics, not parallel reductions (those are tested with the kernels), and a
1-thread run is fast and reproducible on a shared 2-core machine.
"""
import math

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud, regular_lattice
from dem_core.preparation import (
    ConvergenceError,
    gravity_deposition,
    isotropic_compression,
    wall_pressures,
)

R0 = 1e-3                 # mean radius [m]
TARGET = 1e5              # [Pa]; TARGET / E = 1e-3 keeps overlaps ~0.4 % of r
GRAIN = Material(young=1e8, poisson=0.3, density=2600.0, friction=0.3, name="grain")
#: frictionless walls: wall friction would add a shear traction on the faces
#: that the axis stress (normal forces only) does not see
WALL = Material(young=1e8, poisson=0.3, density=2600.0, friction=0.0, name="wall")


def loose_box_scene(n=500, porosity=0.7, seed=1):
    """Polydisperse (1:1.5) random loose cloud in a cube, no gravity."""
    side = (n * 4.0 / 3.0 * math.pi * R0 ** 3 / (1.0 - porosity)) ** (1.0 / 3.0)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(0.8 * R0, 1.2 * R0),
                                  seed=seed)
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=0.3)
    scene.add_spheres(centers, radii, GRAIN)
    scene.add_box((0, 0, 0), (side,) * 3, WALL)
    return scene


@pytest.fixture(scope="module")
def compressed():
    scene = loose_box_scene()
    summary = isotropic_compression(scene, TARGET, max_steps=40_000, progress=False)
    return scene, summary


def test_isotropic_compression_reaches_target_on_all_axes(compressed):
    scene, summary = compressed
    assert summary["converged"]
    sigma = wall_pressures(scene)
    np.testing.assert_allclose(sigma, TARGET, rtol=0.01)   # the requested tolerance
    np.testing.assert_allclose(summary["wall_pressures"], sigma)
    assert summary["pressure"] == TARGET and summary["mean_pressure"] == pytest.approx(sigma.mean())
    assert summary["unbalanced_force"] < 0.01
    assert scene.unbalanced_force() < 0.01
    assert np.all(scene.walls.velocity == 0.0)             # walls stopped at the end
    # a dense state: far below the initial porosity 0.7 of the box
    assert summary["porosity"] < 0.5
    assert summary["coordination_number"] > 3.5


def test_love_weber_equals_boundary_stress_in_equilibrium(compressed):
    """Volume average (Love–Weber) vs boundary average of the stress.

    In static equilibrium ``sum_c f (x) l`` over sphere–sphere contacts equals
    ``sum f_w (x) x_p`` over sphere–wall contacts (exactly, up to the
    unbalanced force of 1 %): checked to 1 %. The Love–Weber value differs from
    the wall stress F/A because its lever arm across the sample is the
    distance between the centres of the spheres touching opposite walls,
    ``L - d_lo - d_hi`` (d: centre-to-wall distance ~ r), not ``L``; with that
    lever arm they agree to 2 %. Uncorrected, the Love–Weber pressure is lower
    by about ``2 r / L`` (12 % for this 8-diameter box).
    """
    scene, _ = compressed
    ps, cs, ws = scene.particles, scene.contacts, scene.walls
    lo, hi = scene.box_bounds()
    span = hi - lo
    volume = float(np.prod(span))
    love_weber = scene.stress()                       # tension positive
    p_lw = -np.trace(love_weber) / 3.0

    # boundary form: wall contact forces times sphere centre (origin at the box centre)
    x = ps.position[cs.wall_particle] - 0.5 * (lo + hi)
    boundary = np.einsum("ka,kb->ab", cs.wall_force, x) / volume
    np.testing.assert_allclose(np.diag(love_weber), np.diag(boundary), rtol=0.01)

    # wall stress times the centre-to-centre lever arm fraction, per axis
    sigma_wall = wall_pressures(scene)
    nrm = ws.normal[cs.wall_index]
    dist = np.einsum("ij,ij->i", ps.position[cs.wall_particle] - ws.point[cs.wall_index], nrm)
    fn = np.einsum("ij,ij->i", cs.wall_force, nrm)
    arm = np.empty(3)
    for a in range(3):
        d = 0.0
        for w in scene.boxes[0][2 * a:2 * a + 2]:
            on = (cs.wall_index == w) & (fn > 0)
            d += np.sum(fn[on] * dist[on]) / np.sum(fn[on])   # force-weighted distance
        arm[a] = (span[a] - d) / span[a]
    np.testing.assert_allclose(-np.diag(love_weber), sigma_wall * arm, rtol=0.02)
    assert p_lw == pytest.approx(np.mean(sigma_wall * arm), rel=0.02)
    # and the uncorrected difference is the boundary layer, about 2 r / L
    assert 1.0 - p_lw / sigma_wall.mean() == pytest.approx(2 * ps.radius.mean() / span.mean(), rel=0.15)


def test_compression_max_steps_raises_and_stops_walls():
    scene = loose_box_scene(n=200)
    with pytest.raises(ConvergenceError, match="did not converge in 50 steps") as err:
        isotropic_compression(scene, TARGET, max_steps=50, progress=False)
    assert isinstance(err.value, RuntimeError)
    assert err.value.summary["converged"] is False
    assert err.value.summary["steps"] == 50
    assert np.all(scene.walls.velocity == 0.0)


def deposition_scene():
    """384 spheres on a loose cubic lattice (gap 0.2 r) with small random velocities.

    E = 1e5 Pa is soft (kn = E r = 100 N/m) but the overlaps stay below 1 % of
    the radius under this 6-layer bed, and the step is 30x that of E = 1e8.
    """
    soft = Material(young=1e5, poisson=0.3, density=2600.0, friction=0.3)
    soft_wall = Material(young=1e5, poisson=0.3, density=2600.0, friction=0.0)
    a = 2.2 * R0
    centers, radii = regular_lattice((0, 0, 0), (8 * a, 8 * a, 6 * a), R0, spacing=a)
    rng = np.random.default_rng(0)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=0.4)
    scene.add_spheres(centers, radii, soft, velocity=rng.normal(0.0, 0.02, (len(radii), 3)))
    walls = scene.add_box((0, 0, 0), (8 * a, 8 * a, 10 * a), soft_wall)
    return scene, walls


def test_gravity_deposition_floor_carries_weight():
    scene, walls = deposition_scene()
    out = gravity_deposition(scene, max_steps=50_000, progress=False)
    assert out["converged"]
    assert out["unbalanced_force"] < 0.01 and out["kinetic_ratio"] < 1e-4
    floor = walls[4]
    weight = scene.particles.mass.sum() * 9.81
    # frictionless walls: the floor carries the whole weight (statics; 1 % imbalance)
    assert -scene.walls.force[floor] @ scene.walls.normal[floor] == pytest.approx(weight, rel=0.01)
    # a random loose-to-dense bed with wall voids; the box above it is nearly empty
    assert 0.35 < out["porosity"] < 0.6
    assert out["box_porosity"] > out["porosity"]
    assert out["bed_height"] < 6 * 2.2 * R0


def test_gravity_deposition_max_steps_raises():
    scene, _ = deposition_scene()
    with pytest.raises(ConvergenceError, match="did not settle") as err:
        gravity_deposition(scene, max_steps=200, progress=False)
    assert err.value.summary["converged"] is False


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(pressure=0.0), ValueError, "pressure must be finite and > 0"),
    (dict(pressure=-1e5), ValueError, "compression positive"),
    (dict(pressure=float("nan")), ValueError, "pressure"),
    (dict(pressure="1e5"), TypeError, "pressure must be a real number"),
    (dict(box=1), ValueError, "no box 1"),
    (dict(tolerance=0.0), ValueError, "tolerance"),
    (dict(tolerance=1.5), ValueError, "tolerance is relative"),
    (dict(unbalanced=-0.1), ValueError, "unbalanced"),
    (dict(max_steps=0), ValueError, "max_steps must be >= 1"),
    (dict(max_steps=10.5), TypeError, "max_steps must be an int"),
    (dict(rate=-1.0), ValueError, "rate"),
    (dict(gain=2.0), ValueError, "gain must lie in"),
    (dict(dt=1.0), ValueError, "above the critical time step"),
], ids=lambda v: v.replace(" ", "-")[:32] if isinstance(v, str) else ("" if isinstance(v, type) else None))
def test_isotropic_compression_bad_input(kwargs, exc, match):
    scene = loose_box_scene(n=50)
    args = dict(pressure=TARGET, max_steps=100, progress=False)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        isotropic_compression(scene, **args)
    assert scene.step_count == 0           # validated before any step


def test_isotropic_compression_needs_a_box_and_spheres():
    scene = Scene(gravity=(0, 0, 0))
    scene.add_spheres([[0.0, 0.0, 0.0]], 1e-3, GRAIN)
    with pytest.raises(ValueError, match="no box"):
        isotropic_compression(scene, TARGET, max_steps=10, progress=False)
    empty = Scene(gravity=(0, 0, 0))
    empty.add_box((0, 0, 0), (1, 1, 1), WALL)
    with pytest.raises(ValueError, match="no spheres"):
        isotropic_compression(empty, TARGET, max_steps=10, progress=False)


def test_gravity_deposition_bad_input():
    scene, _ = deposition_scene()
    scene.gravity[:] = 0.0
    with pytest.raises(ValueError, match="non-zero scene.gravity"):
        gravity_deposition(scene, max_steps=10, progress=False)
    scene, _ = deposition_scene()
    with pytest.raises(ValueError, match="check_every must be >= 1"):
        gravity_deposition(scene, max_steps=10, check_every=0, progress=False)
    with pytest.raises(ValueError, match="kinetic"):
        gravity_deposition(scene, max_steps=10, kinetic=0.0, progress=False)
    with pytest.raises(TypeError, match="max_steps must be an int"):
        gravity_deposition(scene, max_steps=None, progress=False)
