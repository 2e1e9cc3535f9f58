"""The fast path (linear law, elastic Hertz-Mindlin) gives the trajectory of the generic
contact kernel.

Reference: the same run with the generic sphere–sphere kernel
(:func:`dem_core.kernels.forces.sphere_sphere_forces` with ``fast_linear`` off,
forced here by patching :meth:`Scene._fast_path`). The fast path
(:func:`~dem_core.kernels.forces.block_sphere_sphere_forces`) performs the same
floating-point operations in the same order and sums the forces in the same
order, so the runs agree bit for bit; the tolerance asserted,
``|a - b| <= 1e-12 max|a|`` per array after 100 steps, leaves room only for
round-off (a compiler that reassociated one operation would stay within it
for the first steps; the chaotic packing amplifies round-off by ~1e5 in 100 steps).

The packings are compressed by a moving lid with spinning spheres, so the
compared steps exercise the spring rotation (twist and tilt of the normal),
Coulomb sliding, contacts that open and close, and sphere–wall contacts; a
colliding gas exercises the kernel's mode for blocks with few contacts.
"""
import copy

import numba
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud

RTOL = 1e-12
N_STEPS = 100


def _packing(two_materials: bool, law: str = "linear"):
    """~630 spheres settled under gravity, a lid moving down onto them, random spins."""
    lo, hi = np.zeros(3), np.array([0.015, 0.015, 0.04])
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(0.8e-3, 1.2e-3), seed=5)
    soft = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4, law=law)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.2)
    if two_materials:
        hard = Material(young=3e6, poisson=0.2, density=2000.0, friction=0.2, stiffness_ratio=0.5)
        half = len(radii) // 2
        s.add_spheres(centers[:half], radii[:half], soft)
        s.add_spheres(centers[half:], radii[half:], hard)
    else:
        s.add_spheres(centers, radii, soft)
    wall = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.3, law=law)
    ids = s.add_box(lo, hi, wall)
    s.parallel_threshold = 0
    dt = 0.5 * s.critical_dt()
    s.run(5000, dt, progress=False)
    top = float(np.max(s.particles.position[:, 2] + s.particles.radius))
    s.walls.point[ids[5], 2] = top + 1e-4
    s.set_wall_velocity(ids[5], [0.0, 0.0, -0.1])
    rng = np.random.default_rng(1)
    s.particles.angular_velocity[:] = rng.normal(0.0, 20.0, (s.particles.n, 3))
    s.rebuild()
    return s, dt


def _gas():
    """~2200 spheres in a loose cloud with random velocities: few touching candidates, so
    the fast path runs its blocks in ``sparse`` mode."""
    lo, hi = np.zeros(3), np.array([0.04, 0.04, 0.04])
    centers, radii = random_cloud(lo, hi, porosity=0.85, radius_range=(0.8e-3, 1.2e-3), seed=7)
    m = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.5)
    s = Scene(gravity=(0.0, 0.0, 0.0), damping=0.0)
    rng = np.random.default_rng(2)
    s.add_spheres(centers, radii, m, velocity=rng.normal(0.0, 0.2, (len(radii), 3)))
    s.add_box(lo, hi, m)
    s.parallel_threshold = 0
    dt = 0.5 * s.critical_dt()
    s.run(200, dt, progress=False)
    s.particles.angular_velocity[:] = rng.normal(0.0, 50.0, (s.particles.n, 3))
    return s, dt


@pytest.fixture(scope="module", params=["one_material", "two_materials", "gas", "hertz_elastic"])
def packing(request):
    before = numba.get_num_threads()
    if request.param == "gas":
        scene = _gas()
    elif request.param == "hertz_elastic":       # Hertz-Mindlin without dashpots
        scene = _packing(False, law="hertz_mindlin")
    else:
        scene = _packing(request.param == "two_materials")
    numba.set_num_threads(before)
    return scene


def _run(packing, n_threads, generic, monkeypatch):
    scene, dt = packing
    s = copy.deepcopy(scene)
    numba.set_num_threads(n_threads)
    with monkeypatch.context() as m:
        if generic:
            m.setattr(Scene, "_fast_path", lambda self, use_rolling, predict: False)
        s.run(N_STEPS, dt, progress=False)
    return s


@pytest.mark.parametrize("n_threads", [1, 2])
def test_fast_path_matches_generic_kernel(packing, n_threads, restore_threads, monkeypatch):
    if n_threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("needs 2 Numba threads")
    scene, _ = packing
    assert scene._fast_path(False, False), "the scene must qualify for the fast path"
    fast = _run(packing, n_threads, False, monkeypatch)
    ref = _run(packing, n_threads, True, monkeypatch)
    assert np.array_equal(fast.contacts.pair_i, ref.contacts.pair_i)
    cs = ref.contacts
    touching = np.any(cs.pair_force != 0.0, axis=1)
    assert touching.sum() >= 20, "enough contacts to test"
    # some contacts slide: spring at the Coulomb limit (fn from the normal part of the pair force)
    d = ref.particles.position[cs.pair_j] - ref.particles.position[cs.pair_i]
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    fn = -np.einsum("ij,ij->i", cs.pair_force, nrm)
    mu = ref._table[ref.particles.material[cs.pair_i], ref.particles.material[cs.pair_j], 1]
    sliding = touching & np.isclose(np.linalg.norm(cs.shear, axis=1), mu * fn, rtol=1e-9)
    assert sliding.sum() > 0, "some contacts must slide"
    for name in ("position", "velocity", "angular_velocity", "orientation", "force", "torque"):
        a, b = getattr(ref.particles, name), getattr(fast.particles, name)
        scale = float(np.max(np.abs(a)))
        assert scale > 0.0, name
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= RTOL, f"{name}: max |generic - fast| / max|generic| = {err:.3g}"
    for name in ("shear", "pair_force", "wall_shear", "wall_force"):
        a, b = getattr(ref.contacts, name), getattr(fast.contacts, name)
        scale = float(np.max(np.abs(a)))
        assert scale > 0.0, name
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= RTOL, f"{name}: max |generic - fast| / max|generic| = {err:.3g}"


def test_fast_path_only_for_scenes_without_dashpots_rolling_or_energy():
    """Energy tracking, rolling resistance, dashpots and laws without a block path keep the
    generic kernel; the linear law and the elastic Hertz-Mindlin law take the fast path."""
    m = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4)
    s = Scene(track_energy=True)
    s.add_spheres(np.zeros((1, 3)), 1e-3, m)
    assert not s._fast_path(False, False)
    s = Scene()
    s.add_spheres(np.zeros((1, 3)), 1e-3, Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4,
                                                    law="hertz_mindlin", restitution=0.5))
    s.rebuild()
    assert not s._fast_path(False, s._has_dashpots())       # dashpots: the generic loop
    s = Scene()
    s.add_spheres(np.zeros((1, 3)), 1e-3, Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4,
                                                    law="hertz_mindlin"))
    s.rebuild()
    assert s._fast_path(False, s._has_dashpots())            # elastic Hertz: the block path
    s = Scene()
    s.add_spheres(np.zeros((1, 3)), 1e-3, m)
    s.rebuild()
    assert s._fast_path(False, False)
    assert not s._fast_path(True, False)
