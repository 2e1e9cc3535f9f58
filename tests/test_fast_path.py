"""The fast path (linear law, Hertz-Mindlin elastic and with dashpots, viscoelastic law)
gives the trajectory of the generic contact kernel.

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
colliding gas exercises the kernel's mode for blocks with few contacts. With
dashpots (Hertz-Mindlin with restitution 0.5, the viscoelastic law) the normal
dashpots see the predicted velocities, which the fast path computes once per
sphere and step and the generic loop per pair, from the same expression; the wall and
facet loops read the fast path's per-sphere values (a box of facets is compared too).
"""
import copy

import numba
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud

RTOL = 1e-12
N_STEPS = 100


#: material parameters of each law (restitution 0.5 for the laws with dashpots)
LAW_PARAMETERS = {"linear": {}, "hertz_mindlin": {}, "hertz_damped": dict(law="hertz_mindlin", restitution=0.5),
                  "viscoelastic": dict(law="viscoelastic", restitution=0.5, contact_time=5e-4)}


def _material(law, **kw):
    kw.update(LAW_PARAMETERS.get(law, dict(law=law)))
    return Material(young=1e6, poisson=0.3, density=2500.0, **kw)


def _packing(two_materials: bool, law: str = "linear", settle: int = 5000):
    """~630 spheres settled under gravity, a lid moving down onto them, random spins."""
    lo, hi = np.zeros(3), np.array([0.015, 0.015, 0.04])
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(0.8e-3, 1.2e-3), seed=5)
    soft = _material(law, friction=0.4)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.2)
    if two_materials:
        hard = Material(young=3e6, poisson=0.2, density=2000.0, friction=0.2, stiffness_ratio=0.5)
        half = len(radii) // 2
        s.add_spheres(centers[:half], radii[:half], soft)
        s.add_spheres(centers[half:], radii[half:], hard)
    else:
        s.add_spheres(centers, radii, soft)
    wall = _material(law, friction=0.3)
    ids = s.add_box(lo, hi, wall)
    s.parallel_threshold = 0
    dt = 0.5 * s.critical_dt()
    s.run(settle, dt, progress=False)
    top = float(np.max(s.particles.position[:, 2] + s.particles.radius))
    s.walls.point[ids[5], 2] = top + 1e-4
    s.set_wall_velocity(ids[5], [0.0, 0.0, -0.1])
    rng = np.random.default_rng(1)
    s.particles.angular_velocity[:] = rng.normal(0.0, 20.0, (s.particles.n, 3))
    s.rebuild()
    return s, dt


def _gas(law: str = "linear"):
    """~2200 spheres in a loose cloud with random velocities: few touching candidates, so
    the fast path runs its blocks in ``sparse`` mode."""
    lo, hi = np.zeros(3), np.array([0.04, 0.04, 0.04])
    centers, radii = random_cloud(lo, hi, porosity=0.85, radius_range=(0.8e-3, 1.2e-3), seed=7)
    m = _material(law, friction=0.5)
    s = Scene(gravity=(0.0, 0.0, 0.0), damping=0.0)
    rng = np.random.default_rng(2)
    s.add_spheres(centers, radii, m, velocity=rng.normal(0.0, 0.2, (len(radii), 3)))
    s.add_box(lo, hi, m)
    s.parallel_threshold = 0
    dt = 0.5 * s.critical_dt()
    s.run(200, dt, progress=False)
    s.particles.angular_velocity[:] = rng.normal(0.0, 50.0, (s.particles.n, 3))
    return s, dt


@pytest.fixture(scope="module", params=["one_material", "two_materials", "gas", "hertz_elastic",
                                        "hertz_damped", "viscoelastic", "hertz_damped_gas",
                                        "viscoelastic_gas"])
def packing(request):
    before = numba.get_num_threads()
    if request.param == "gas":
        scene = _gas()
    elif request.param.endswith("_gas"):         # with dashpots
        scene = _gas(request.param[:-4])
    elif request.param == "hertz_elastic":       # Hertz-Mindlin without dashpots
        scene = _packing(False, law="hertz_mindlin")
    elif request.param in ("hertz_damped", "viscoelastic"):
        scene = _packing(False, law=request.param, settle=2500)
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
    assert scene._fast_path(False, scene._has_dashpots()), "the scene must qualify for the fast path"
    fast = _run(packing, n_threads, False, monkeypatch)
    ref = _run(packing, n_threads, True, monkeypatch)
    assert np.array_equal(fast.contacts.pair_i, ref.contacts.pair_i)
    cs = ref.contacts
    touching = np.any(cs.pair_force != 0.0, axis=1)
    assert touching.sum() >= 20, "enough contacts to test"
    # some contacts slide: spring at the Coulomb limit. A sliding contact's force is -fn n + s
    # with the spring s in the tangent plane of the step's normal n (no tangential dashpot
    # while sliding), so fn = sqrt(|F|^2 - |s|^2) exactly, without the normal
    s2 = np.einsum("ij,ij->i", cs.shear, cs.shear)
    fn = np.sqrt(np.maximum(np.einsum("ij,ij->i", cs.pair_force, cs.pair_force) - s2, 0.0))
    mu = ref._table[ref.particles.material[cs.pair_i], ref.particles.material[cs.pair_j], 1]
    sliding = touching & np.isclose(np.sqrt(s2), mu * fn, rtol=1e-9)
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


def test_fast_path_only_for_scenes_without_rolling_or_energy():
    """Energy tracking, rolling resistance and laws without a block path keep the generic
    kernel; the linear, Hertz-Mindlin (with and without dashpots) and viscoelastic laws take
    the fast path."""
    m = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4)
    s = Scene(track_energy=True)
    s.add_spheres(np.zeros((1, 3)), 1e-3, m)
    assert not s._fast_path(False, False)
    s = Scene()
    s.add_spheres(np.zeros((1, 3)), 1e-3, Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4,
                                                    law="hertz_mindlin", restitution=0.5))
    s.rebuild()
    assert s._has_dashpots()
    assert s._fast_path(False, True)                         # dashpots: the block path too
    s = Scene()
    s.add_spheres(np.zeros((1, 3)), 1e-3, _material("viscoelastic", friction=0.4))
    s.rebuild()
    assert s._has_dashpots() and s._fast_path(False, True)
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


def test_predict_velocities_is_predicted_velocity():
    """The per-sphere prediction of the fast path is the generic loop's per-pair one, bit for
    bit, blocked degrees of freedom included (random states, every blocked-bit pattern)."""
    from dem_core.kernels.forces import predict_velocities, predicted_velocity

    rng = np.random.default_rng(3)
    n = 64
    velocity, omega, force, torque = (rng.normal(size=(n, 3)) for _ in range(4))
    mass = rng.uniform(0.5, 2.0, n) * 1e-5
    inertia = rng.uniform(0.5, 2.0, n) * 1e-12
    blocked = np.arange(n, dtype=np.uint8) % 64
    gravity = np.array([0.1, -0.2, -9.81])
    dt = 3.7e-6
    for n_threads in (1, 2):
        out = np.zeros((n, 6))
        predict_velocities(velocity, omega, force, torque, mass, inertia, blocked, gravity, dt, out, n_threads)
        for k in range(n):
            ref = predicted_velocity(k, velocity, omega, force, torque, mass, inertia, blocked, gravity, dt)
            assert np.array_equal(out[k], np.array(ref)), k


def _box_triangles(lo, hi):
    """The 12 triangles of the box [lo, hi] (vertices, triangles)."""
    c = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1], lo[2] if i & 4 == 0 else hi[2]]
                  for i in range(8)])
    quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return c, np.array([t for q in quads for t in ([q[0], q[1], q[2]], [q[0], q[2], q[3]])])


@pytest.fixture(scope="module", params=["hertz_damped", "viscoelastic"])
def facet_box(request):
    """~250 spheres thrown into a box of facets (a law with dashpots), spinning: the facet
    contacts see the predicted velocities, read by the fast path from the per-sphere array of
    the block loop and computed per contact by the generic one."""
    before = numba.get_num_threads()
    lo, hi = np.zeros(3), np.array([0.012, 0.012, 0.03])
    centers, radii = random_cloud(lo, hi, porosity=0.75, radius_range=(0.8e-3, 1.2e-3), seed=11)
    m = _material(request.param, friction=0.4)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.0)
    rng = np.random.default_rng(4)
    s.add_spheres(centers, radii, m, velocity=rng.normal(0.0, 0.3, (len(radii), 3)))
    s.particles.angular_velocity[:] = rng.normal(0.0, 50.0, (s.particles.n, 3))
    s.add_facets(*_box_triangles(lo, hi), m)
    s.parallel_threshold = 0
    dt = 0.5 * s.critical_dt()
    s.run(300, dt, progress=False)
    numba.set_num_threads(before)
    return s, dt


@pytest.mark.parametrize("n_threads", [1, 2])
def test_fast_path_matches_generic_kernel_with_facets(facet_box, n_threads, restore_threads, monkeypatch):
    """Sphere–facet contacts with dashpots: the run of the fast path is that of the generic
    kernel bit for bit (rtol 1e-12 as above); the facet loop reads the predicted velocities
    of the block loop's per-sphere array instead of computing them per contact."""
    if n_threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("needs 2 Numba threads")
    scene, _ = facet_box
    assert scene._has_dashpots() and scene._fast_path(False, True)
    fast = _run(facet_box, n_threads, False, monkeypatch)
    ref = _run(facet_box, n_threads, True, monkeypatch)
    assert int((ref.facets.dist > 0.0).sum()) >= 10, "enough facet contacts to test"
    for name in ("position", "velocity", "angular_velocity", "force", "torque"):
        a, b = getattr(ref.particles, name), getattr(fast.particles, name)
        scale = float(np.max(np.abs(a)))
        assert scale > 0.0, name
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= RTOL, f"{name}: max |generic - fast| / max|generic| = {err:.3g}"
    for name in ("shear", "contact_force", "force"):
        a, b = getattr(ref.facets, name), getattr(fast.facets, name)
        scale = float(np.max(np.abs(a)))
        assert scale > 0.0, name
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= RTOL, f"facets.{name}: max |generic - fast| / max|generic| = {err:.3g}"


def test_wall_forces_do_not_depend_on_energy_tracking():
    """The wall loop computes its energy terms only with ``track_energy``; the forces are the
    same either way, bit for bit (one thread; energy tracking takes the generic sphere–sphere
    loop, which the fast path matches bit for bit)."""
    lo, hi = np.zeros(3), np.array([0.01, 0.01, 0.02])
    centers, radii = random_cloud(lo, hi, porosity=0.75, radius_range=(0.8e-3, 1.2e-3), seed=12)
    runs = []
    for track in (False, True):
        s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.0, track_energy=track)
        s.add_spheres(centers, radii, _material("hertz_damped", friction=0.4),
                      velocity=np.random.default_rng(5).normal(0.0, 0.3, (len(radii), 3)))
        s.add_box(lo, hi, _material("hertz_damped", friction=0.3))
        s.parallel_threshold = 10 ** 9
        s.run(300, 0.5 * s.critical_dt(), progress=False)
        assert np.any(s.contacts.wall_force != 0.0)
        runs.append((s.particles.position.tobytes(), s.particles.angular_velocity.tobytes(),
                     s.contacts.wall_force.tobytes(), s.walls.force.tobytes()))
    assert runs[0] == runs[1]
