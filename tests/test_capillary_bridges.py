"""Capillary bridges in the DEM scene (dem_core.capillary_bridges, dem_core.kernels.capillary).

References: the bridge model of dem_core.capillary (Willett et al. 2000 closed form, rupture
at Lian et al. 1993: (1 + theta/2) V^(1/3)); liquid migration after Mani et al. (2013, 2015)
as documented in dem_core.capillary_bridges; wet granular strength (Scholtès et al. 2009:
capillary cohesion raises the strength of a pendular packing with suction).
"""
import copy
import math

import numba
import numpy as np
import pytest

from dem_core import CapillaryParameters, Material, Scene

R = 1e-3                       # smaller radius [m]
GAMMA = 0.072                  # water [N/m]
THETA = 0.2                    # contact angle [rad]
MAT = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.3)


def pair(r2=1.5 * R, gap=-1e-4 * R):
    """Two spheres on the x axis, blocked, the second one driven."""
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres([[0.0, 0.0, 0.0], [R + r2 + gap, 0.0, 0.0]], [R, r2], MAT)
    s.block([0, 1], "xyzrxryrz")
    return s


def pull(s, speed, n_steps, dt=4e-6):
    """Drive sphere 1 along x at `speed` [m/s]; per step: gap before it [m], bridge force of the
    step [N] (0 without a bridge), x force on sphere 1 [N], bridge volume [m^3]."""
    s.particles.prescribed_velocity[1] = [speed, 0.0, 0.0]
    out = []
    for _ in range(n_steps):
        x = s.particles.position
        gap = float(np.linalg.norm(x[1] - x[0]) - s.particles.radius.sum())
        s.step(dt)
        b = s.capillary_bridges()
        out.append((gap, float(b["force"][0]) if b["i"].size else 0.0, float(s.particles.force[1, 0]),
                    float(b["volume"][0]) if b["i"].size else 0.0))
    return np.array(out)


@pytest.mark.parametrize("mode, model", [("volume", "willett"), ("suction", "willett"),
                                         ("volume", "laplace_young")])
def test_pull_apart_follows_the_model_and_ruptures(mode, model):
    """Two spheres pulled apart at constant speed: the bridge force of every step is the
    model's F*(s/R1, x, R1/R2) gamma R1 at that step's gap (the same lookup: 1e-12), the
    force on the sphere is minus it once the spheres are apart, and it drops to 0 at the
    rupture distance (within the 8e-8 m the sphere moves per step; at constant volume
    Lian's (1 + theta/2) V^(1/3) for Willett's form). Re-approach: no force until contact, then a new bridge
    (at constant volume with the liquid of the old one: liquid conserved)."""
    v0 = 0.01 * R ** 3
    p = CapillaryParameters(GAMMA, THETA, model=model, mode=mode, liquid_volume=v0, suction=2000.0)
    s = pair()
    s.add_capillary(p)
    liquid = s.liquid_volume()
    x = v0 / R ** 3 if mode == "volume" else 2000.0 * R / GAMMA
    kappa = 1.0 / 1.5
    rec = pull(s, 0.02, 3300)
    gap, force, on_sphere, volume = rec.T
    alive = force > 0
    assert alive[0] and not alive[-1]
    last = np.flatnonzero(alive)[-1]
    assert alive[:last + 1].all()                          # one bridge, until it breaks
    f, y, sc = p.bridge.force(np.maximum(gap[:last + 1], 0.0) / R, x, kappa)
    np.testing.assert_allclose(force[:last + 1], f * GAMMA * R, rtol=1e-12)
    apart = gap[:last + 1] > 0
    np.testing.assert_allclose(on_sphere[:last + 1][apart], -force[:last + 1][apart], rtol=1e-12)
    assert np.all(on_sphere[last + 1:] == 0.0)
    s_c = sc[0] * R
    assert gap[last] < s_c <= gap[last + 1] + 1e-15
    if mode == "volume":
        if model == "willett":
            assert s_c == pytest.approx((1.0 + THETA / 2.0) * v0 ** (1.0 / 3.0), rel=1e-12)
        assert np.all(volume[:last + 1] == v0)
    else:
        np.testing.assert_allclose(volume[:last + 1], y * R ** 3, rtol=1e-12)
    assert f[0] > 2.0 * f[last]                           # the force decays with the gap
    # back: no force until the surfaces touch, then a bridge again
    rec = pull(s, -0.02, 3400)
    gap, force, on_sphere, volume = rec.T
    before = gap > 0
    assert before[0] and not before[-1]
    assert np.all(force[before] == 0.0) and np.all(on_sphere[before] == 0.0)
    assert force[-1] > 0.0
    assert s.capillary_bridges()["i"].size == 1
    if mode == "volume":
        assert s.liquid_volume() == pytest.approx(liquid, rel=1e-14)
        assert s.capillary_bridges()["volume"][0] == pytest.approx(v0, rel=1e-14)


def test_sphere_wall_bridge_force_and_reaction():
    """A sphere pulled off a wall: the bridge force is the model's at ratio 0 (a plane), the
    wall gets the opposite force, and the bridge breaks at the rupture distance."""
    v0 = 0.02 * R ** 3
    p = CapillaryParameters(GAMMA, 0.0, model="willett", mode="volume", liquid_volume=v0)
    s = Scene(gravity=(0.0, 0.0, 0.0))
    w = s.add_wall([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], MAT)
    s.add_spheres([[0.0, 0.0, R * (1 - 1e-4)]], R, MAT)
    s.block([0], "xyzrxryrz", velocity=(0.0, 0.0, 0.02))
    s.add_capillary(p)
    assert s.capillary_bridges()["wall"].tolist() == [True]
    rows = []
    for _ in range(2000):
        gap = float(s.particles.position[0, 2] - R)
        s.step(8e-6)
        b = s.capillary_bridges()
        rows.append((gap, float(b["force"][0]) if b["i"].size else 0.0, float(s.walls.force[w, 2])))
    gap, force, wall = np.array(rows).T
    last = np.flatnonzero(force > 0)[-1]
    assert last < len(force) - 1
    f, _, sc = p.bridge.force(np.maximum(gap[:last + 1], 0.0) / R, v0 / R ** 3, 0.0)
    np.testing.assert_allclose(force[:last + 1], f * GAMMA * R, rtol=1e-12)
    apart = gap[:last + 1] > 0
    np.testing.assert_allclose(wall[:last + 1][apart], force[:last + 1][apart], rtol=1e-12)   # pulled up
    assert gap[last] < sc[0] * R <= gap[last + 1] + 1e-15


def shaken_gas(mode="volume", n_side=3, seed=0):
    """27 wet spheres on a touching lattice in a box, kicked with random velocities (no
    gravity, no damping): bridges break and form many times."""
    rng = np.random.default_rng(seed)
    s = Scene(gravity=(0.0, 0.0, 0.0))
    g = np.arange(n_side) * 2.0 * R * (1 - 1e-4)
    c = np.array([[a, b, h] for a in g for b in g for h in g])
    lo, hi = c.min(0) - 3 * R, c.max(0) + 3 * R
    s.add_box(lo, hi, MAT)
    s.add_spheres(c, R * rng.uniform(1.0, 1.01, len(c)), MAT, velocity=rng.normal(0.0, 0.3, c.shape))
    s.add_capillary(CapillaryParameters(GAMMA, THETA, model="willett", mode=mode, liquid_volume=0.02 * R ** 3,
                                        film_volume=0.005 * R ** 3, suction=3000.0))
    return s


def test_liquid_migration_conserves_liquid():
    """Volume mode: across hundreds of ruptures and formations (sphere–sphere and
    sphere–wall), the total liquid (bridges + films) stays at its initial value to 1e-12
    relative (every migration step adds and subtracts the same amounts: round-off only)."""
    s = shaken_gas()
    total = s.liquid_volume()
    assert s.capillary_bridges()["i"].size > 20
    for _ in range(20):
        s.run(200, 1e-5, progress=False)
        assert s.liquid_volume() == pytest.approx(total, rel=1e-12, abs=0.0)
    formed, broken = s.capillary.events
    assert broken > 100 and formed > 50, (formed, broken)
    b = s.capillary_bridges()
    assert b["wall"].any()
    assert np.all(b["volume"] > 0) and np.all(s.capillary.film >= 0)
    # the liquid moved: bridges of different volumes now
    assert b["volume"].max() > 1.5 * b["volume"].min()


def test_restart_is_bit_for_bit(tmp_path):
    """save -> load in the middle of a shaken wet gas: the restored scene continues bit for bit."""
    for mode in ("volume", "suction"):
        s = shaken_gas(mode)
        s.run(300, 1e-5, progress=False)
        path = tmp_path / f"{mode}.h5"
        s.save(path)
        t = Scene.load(path)
        u = copy.deepcopy(s)
        u.load_state(s.save_state())
        for scene in (s, t, u):
            scene.run(700, 1e-5, progress=False)
        for other in (t, u):
            assert other.particles.position.tobytes() == s.particles.position.tobytes()
            a, b = other.capillary_bridges(), s.capillary_bridges()
            for key in a:
                assert a[key].tobytes() == b[key].tobytes(), key
            assert other.liquid_volume() == s.liquid_volume()


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs at least 2 Numba threads")
def test_one_and_two_threads_give_the_same_forces():
    """The bridge forces of one step with 1 and 2 threads agree to round-off (1e-12 relative:
    each thread sums its chunk of bridges into its own buffer row)."""
    out = []
    before = numba.get_num_threads()
    for threads in (1, 2):
        s = shaken_gas()
        s.parallel_threshold = 0
        s.run(5, 1e-5, progress=False)
        numba.set_num_threads(threads)
        try:
            s.run(1, 1e-5, progress=False)
        finally:
            numba.set_num_threads(before)
        out.append((s.particles.force.copy(), s.capillary_bridges()["force"]))
    np.testing.assert_allclose(out[1][1], out[0][1], rtol=1e-12)
    scale = np.abs(out[0][0]).max()
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=0, atol=1e-12 * scale)


def test_bridges_survive_rebuilds_and_vtk(tmp_path):
    """A stretched bridge beyond the Verlet margin keeps its force across candidate-list
    rebuilds, and write_vtk writes a bridges.pvd series."""
    p = CapillaryParameters(GAMMA, 0.0, model="willett", mode="volume", liquid_volume=0.05 * R ** 3)
    s = pair(r2=R)
    s.verlet_distance = 0.05 * R
    s.add_capillary(p)
    rec = pull(s, 0.05, 900, dt=2e-6)
    gap, force = rec[:, 0], rec[:, 1]
    assert s.rebuild_count > 3
    stretched = gap > 0.05 * R
    assert stretched.any() and np.all(force[stretched & (gap < 0.3 * R)] > 0)
    s.write_vtk(str(tmp_path))
    text = (tmp_path / "bridges.pvd").read_text()
    assert "bridges_000000.vtu" in text


def test_suction_changes_force_and_liquid():
    """set_suction: a higher suction holds less liquid in the same bridge (y of the model)."""
    p = CapillaryParameters(GAMMA, THETA, model="willett", mode="suction", suction=1000.0)
    s = pair(gap=0.001 * R)
    s.particles.position[1, 0] -= 0.002 * R            # touching
    s.add_capillary(p)
    s.step(1e-6)
    v1 = s.liquid_volume()
    s.set_suction(4000.0)
    s.step(1e-6)
    assert 0 < s.liquid_volume() < v1
    assert s.capillary_parameters().suction == 4000.0


def test_scene_without_bridges_is_unchanged():
    """A dry scene has no capillary state and a zero liquid volume."""
    s = pair()
    s.step(1e-6)
    assert s.capillary_bridges()["i"].size == 0 and s.liquid_volume() == 0.0
    assert s.capillary_parameters() is None


@pytest.mark.slow
def test_wet_strength_exceeds_dry_strength():
    """Wet granular strength (Scholtès et al. 2009): drained triaxial compression
    (dem_core.triaxial.triaxial_test) of one 150-sphere packing consolidated to
    sigma3 = 100 Pa, dry and with capillary bridges (water, theta = 0) at two suctions.
    The bridges add a tensile force of about 2 pi R gamma = 4.5e-4 N at each contact,
    comparable to the contact forces at 100 Pa (sigma3 d^2 ~ 4e-4 N), so the peak deviator
    rises well beyond the scatter of such a small sample (measured: 153 Pa dry, 263 Pa and
    224 Pa at 2 and 8 kPa): required, q_peak(wet) > 1.25 q_peak(dry) at both suctions, the
    peak taken past 0.5 % axial strain (the start-up transient of the servo). Between the two suctions the pendular force at contact barely changes
    (2 pi R gamma cos(theta) to first order), so their order is not asserted."""
    from dem_core.packing import random_cloud
    from dem_core.preparation import isotropic_compression
    from dem_core.triaxial import triaxial_test

    sigma3 = 100.0
    side = 0.0158 * 0.5 ** (1.0 / 3.0)
    c, r = random_cloud((0, 0, 0), (side,) * 3, n=150, radius_range=(0.8e-3, 1.2e-3), seed=5)
    grain = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.1, name="grain")
    wall = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.0, name="wall")
    s = Scene(gravity=(0, 0, 0), damping=0.2)
    s.add_spheres(c, r, grain)
    s.add_box((0, 0, 0), (side,) * 3, wall)
    isotropic_compression(s, sigma3, max_steps=300_000, progress=False)
    peaks = {}
    for suction in (None, 2000.0, 8000.0):
        u = copy.deepcopy(s)
        if suction is not None:
            u.add_capillary(CapillaryParameters(GAMMA, 0.0, model="willett", mode="suction", suction=suction))
        res = triaxial_test(u, sigma3, friction=0.5, axial_strain=0.05, inertial_number=2e-3,
                            record_every=200, progress=False)
        path = res["path"]
        strain, q = np.array(path["axial_strain"]), np.array(path["q"])
        peaks[suction] = float(q[strain >= 0.005].max())    # past the start-up transient
        assert suction is None or u.capillary.n > 100
    assert peaks[2000.0] > 1.25 * peaks[None], peaks
    assert peaks[8000.0] > 1.25 * peaks[None], peaks


@pytest.mark.parametrize("law", [dict(law="linear"), dict(law="hertz_mindlin", restitution=0.5),
                                 pytest.param(dict(law="viscoelastic", contact_time=1e-4, restitution=0.5),
                                              marks=pytest.mark.slow)])   # one more stepper to compile
def test_bridge_force_adds_to_any_contact_law(law):
    """A touching wet pair feels the force of its contact law (the same as the dry pair's,
    to round-off) plus the bridge force along the centre line, whatever the law."""
    mat = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.3, **law)
    out = []
    for wet in (False, True):
        s = Scene(gravity=(0.0, 0.0, 0.0))
        s.add_spheres([[0.0, 0.0, 0.0], [1.999 * R, 0.0, 0.0]], R, mat)
        s.block([0], "xyz")                                    # the same path, wet or dry
        s.block([1], "xyz", velocity=(-0.01, 0.002, 0.0))   # closing: the dashpots push too
        if wet:
            s.add_capillary(CapillaryParameters(GAMMA, THETA, model="willett", mode="volume",
                                                liquid_volume=0.01 * R ** 3))
        s.run(3, 1e-7, progress=False)
        x = s.particles.position.copy()                        # where the forces of the step act
        s.step(1e-7)
        out.append((x, s.particles.force.copy(),
                    s.capillary_bridges()["force"]))
    (x0, f_dry, _), (x1, f_wet, fb) = out
    assert fb.size == 1 and fb[0] > 0
    n = (x1[1] - x1[0]) / np.linalg.norm(x1[1] - x1[0])
    assert x0.tobytes() == x1.tobytes()
    np.testing.assert_allclose(f_wet[0] - fb[0] * n, f_dry[0], rtol=0, atol=1e-12 * np.abs(f_dry).max())
    np.testing.assert_allclose(f_wet[1] + fb[0] * n, f_dry[1], rtol=0, atol=1e-12 * np.abs(f_dry).max())


def test_stress_counts_the_bridges():
    """Love-Weber stress of two spheres held apart by a bridge and nothing else: the
    bridge's attractive force F along the branch l gives sigma_xx = F |l| / V (tension
    positive, Scholtès et al. 2009), the other components 0 (to round-off); a wall bridge
    is in the wall force, not in the stress."""
    s = pair(r2=R, gap=-1e-6 * R)
    s.add_capillary(CapillaryParameters(GAMMA, THETA, model="willett", mode="volume",
                                        liquid_volume=0.01 * R ** 3))
    pull(s, 0.02, 200)                                      # apart now, the bridge holds
    b = s.capillary_bridges()
    x = s.particles.position
    d = float(np.linalg.norm(x[1] - x[0]))
    assert b["i"].size == 1 and d > 2 * R and s.contact_mask().sum() == 0
    sigma = s.stress(volume=1.0, kinetic=False)
    assert sigma[0, 0] == pytest.approx(float(b["force"][0]) * d, rel=1e-12)
    assert sigma[0, 0] > 0.0
    np.testing.assert_allclose(np.delete(sigma.ravel(), 0), 0.0, atol=1e-12 * sigma[0, 0])
