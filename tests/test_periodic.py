"""Periodic cell: broad phase, servo, homogenised response, persistence, bad input."""
import copy
import pickle

import numpy as np
import pytest

from dem_core import Material
from dem_core.cell import PeriodicScene, check_cell_matrix, finite_difference_tangent
from dem_core.packing import random_cloud
from dem_core.periodic_control import periodic_isotropic_compression, stress_strain_control
from dem_core.preparation import ConvergenceError

PRESSURE = 1e4      # [Pa]; sigma / E = 1e-3
SIDE = 0.019        # [m], 400 spheres of r in [0.8, 1.2] mm at porosity ~0.7
GRAIN = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.3)


def _dense(damping=0.3, seed=1):
    c, r = random_cloud((0, 0, 0), (SIDE,) * 3, n=400, radius_range=(0.8e-3, 1.2e-3), seed=seed)
    s = PeriodicScene(np.diag([SIDE] * 3), damping=damping)
    s.add_spheres(c, r, GRAIN)
    out = periodic_isotropic_compression(s, PRESSURE, max_steps=100_000)
    return s, out


@pytest.fixture(scope="module")
def dense():
    return _dense()


def _image_pairs_brute(scene):
    """Every (i < j, S) with gap < margin, by brute force over images -5..5."""
    ps = scene.particles
    h = scene.cell.hsize
    x = ps.position
    out = set()
    shifts = np.array([(a, b, c) for a in range(-5, 6) for b in range(-5, 6) for c in range(-5, 6)])
    for i in range(ps.n):
        for j in range(i + 1, ps.n):
            d = x[j][None, :] + shifts @ h.T - x[i][None, :]
            ok = np.einsum("ij,ij->i", d, d) < (ps.radius[i] + ps.radius[j] + scene.verlet_distance) ** 2
            for s in shifts[ok]:
                out.add((i, j, *map(int, s)))
    return out


def test_broad_phase_matches_brute_force_in_sheared_cell():
    """Candidates (i, j, S) of a sheared, unwrapped cell equal the brute-force image search."""
    rng = np.random.default_rng(3)
    h = np.array([[0.01, 0.004, -0.002], [0.0, 0.011, 0.003], [0.001, 0.0, 0.009]])
    s = PeriodicScene(h, verlet_distance=3e-4)
    n = 150
    frac = rng.random((n, 3)) + rng.integers(-2, 3, (n, 3))   # bodies far outside the cell
    s.add_spheres(frac @ h.T, rng.uniform(0.5e-3, 1.0e-3, n), GRAIN)
    s.rebuild()
    got = {(int(i), int(j), *map(int, sh)) for i, j, sh in zip(s.contacts.pair_i, s.contacts.pair_j, s.pair_shift)}
    assert got == _image_pairs_brute(s)
    assert any(sh.any() for sh in s.pair_shift)


def test_isotropic_compression_reaches_target_pressure(dense):
    """PeriIsoCompressor: every normal stress within 1 % of -p, unbalanced force < 0.01."""
    s, out = dense
    assert out["converged"]
    sigma = s.stress()
    assert np.all(np.abs(np.diag(sigma) + PRESSURE) <= 0.01 * PRESSURE), np.diag(sigma)
    assert abs(s.pressure() - PRESSURE) <= 0.01 * PRESSURE
    assert s.unbalanced_force() < 0.01
    assert 0.3 < s.porosity() < 0.45   # dense random packing of mu = 0.3 spheres
    fab = s.fabric()
    assert abs(np.trace(fab) - 1.0) < 1e-12
    assert np.abs(fab - np.eye(3) / 3).max() < 0.05      # isotropic fabric


def test_porosity_with_a_box_is_refused():
    """A periodic cell has no box: ``porosity(lo, hi)`` raises, ``porosity()`` is the cell's.

    Two spheres of r = 1 mm in a 10 mm cube: 1 - 2 (4/3 pi r^3) / L^3, exact up to rounding.
    """
    s = PeriodicScene(np.diag([0.01] * 3))
    s.add_spheres(np.array([[0.002, 0.005, 0.005], [0.007, 0.005, 0.005]]), 1e-3, GRAIN)
    assert s.porosity() == pytest.approx(1.0 - 2 * 4.0 / 3.0 * np.pi * 1e-9 / 1e-6, rel=1e-12)
    with pytest.raises(ValueError, match=r"periodic cell has no box.*lo=\(0, 0, 0\)"):
        s.porosity((0, 0, 0), (0.005, 0.005, 0.005))


def test_stress_strain_control_progress_bar(capsys, monkeypatch):
    """``progress=True`` shows a tqdm bar on stderr (nothing on stdout; forced onto pytest's
    pipe by ``MULTIGRAIN_PROGRESS=1``), ``progress=False`` none."""
    monkeypatch.setenv("MULTIGRAIN_PROGRESS", "1")
    c, r = random_cloud((0, 0, 0), (SIDE,) * 3, n=50, radius_range=(0.8e-3, 1.2e-3), seed=3)
    for progress in (False, True):
        s = PeriodicScene(np.diag([SIDE] * 3), damping=0.3)
        s.add_spheres(c, r, GRAIN)
        with pytest.raises(ConvergenceError):      # 20 steps of a loose cloud: not yet at 10 kPa
            stress_strain_control(s, -PRESSURE * np.eye(3), np.eye(3, dtype=bool), max_steps=20,
                                  progress=progress)
        captured = capsys.readouterr()
        assert captured.out == ""
        assert ("periodic stress control" in captured.err) == progress


def test_mixed_control_holds_lateral_stress():
    """PeriTriaxController mix: L_zz prescribed (compression), sigma_xx = sigma_yy = -p servoed."""
    s, _ = _dense(seed=2)
    rate = 2.0   # [1/s]: inertial number ~ 2e-4 at p = 1e4 Pa
    target = -PRESSURE * np.eye(3)
    mask = np.zeros((3, 3), bool)
    mask[0, 0] = mask[1, 1] = True
    lgrad = np.zeros((3, 3))
    lgrad[2, 2] = -rate
    s.cell.reset_reference()
    with pytest.raises(ConvergenceError) as err:   # never converges: z keeps being compressed
        stress_strain_control(s, target, mask, velocity_gradient=lgrad, max_steps=3000, tolerance=0.01,
                              unbalanced=1e-9, keep_running=True)
    summary = err.value.summary
    sig = np.array(summary["stress"])
    assert abs(sig[0, 0] + PRESSURE) < 0.03 * PRESSURE and abs(sig[1, 1] + PRESSURE) < 0.03 * PRESSURE
    assert sig[2, 2] < -1.2 * PRESSURE                  # axial stress grew
    assert np.array(summary["strain"])[2, 2] < -1e-3    # the cell was compressed along z
    assert np.array(summary["strain"])[0, 0] > 0.0      # and widened laterally to hold sigma_xx


def test_shear_stress_component_servo():
    """An off-diagonal target: sigma_xz = +0.2 p (with sigma_aa = -p, other L_ab = 0) reached to 1 %
    of p with unbalanced force < 0.01; the cell shears (H_xz grows) to carry it."""
    s, _ = _dense(seed=3)
    target = -PRESSURE * np.eye(3)
    target[0, 2] = 0.2 * PRESSURE
    mask = np.eye(3, dtype=bool)
    mask[0, 2] = True
    h0 = s.cell.hsize.copy()
    out = stress_strain_control(s, target, mask, max_steps=100_000, tolerance=0.01)
    sig = s.stress()
    assert out["converged"] and abs(sig[0, 2] - 0.2 * PRESSURE) <= 0.01 * PRESSURE
    assert np.all(np.abs(np.diag(sig) + PRESSURE) <= 0.01 * PRESSURE)
    assert s.cell.hsize[0, 2] - h0[0, 2] > 0.0


def _rotation(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def test_simple_shear_equals_rotated_equivalent(dense):
    """Simple shear of an assembly and of its rotated copy give sigma' = R sigma R^T.

    Objectivity of the periodic implementation (image shifts, sheared and
    rotated cell in the broad phase, affine field, springs): the rotated copy
    sees ``H' = R H``, ``x' = R x``, every vector rotated, ``L' = R L R^T``.
    Undamped (Cundall's local damping acts per Cartesian component, so it is
    frame dependent). Tolerance 1e-6 of |sigma|: round-off differences grow in
    the dense packing over the 600 steps, but stay far below that (at most 1e-10
    of |sigma| on the eight runs below).

    That the shear loaded the sample is checked where the answer does not depend
    on the trajectory: over the first five steps (one contact time,
    ``sqrt(m / k_n)`` ~ 5 dt) the particles have barely relaxed, so the sheared copy
    gains ``C_xzxz * gamma`` over an unsheared copy of the same state (which takes
    out the drift of the slightly unbalanced packing, a few Pa), with ``C`` the
    affine contact tangent (Guo & Zhao 2014). Measured: 0.94-0.98 of it on four
    packings, each also with numpy's AVX2/AVX-512 code paths disabled (another
    round-off, as on another CPU); the 15 % tolerance leaves room for the start of
    the relaxation. Later the response depends on the trajectory: the 0.4 % shear
    makes this packing yield, and the gain in sigma_xz after 600 steps ranged over
    270-890 Pa on three packings, so no threshold there holds for every packing.
    """
    base, _ = dense
    a = copy.deepcopy(base)
    a.damping = 0.0
    b = copy.deepcopy(a)
    rot = _rotation((1.0, 2.0, 3.0), 0.7)
    ps = b.particles
    for name in ("position", "velocity", "angular_velocity"):
        getattr(ps, name)[:] = getattr(ps, name) @ rot.T
    b.cell.hsize[:] = rot @ b.cell.hsize
    b.cell.reference[:] = rot @ b.cell.reference
    b.contacts.shear[:] = b.contacts.shear @ rot.T
    b.contacts.pair_force[:] = b.contacts.pair_force @ rot.T
    b._need_rebuild = True
    gamma_rate = 1.0   # [1/s]
    lgrad = np.zeros((3, 3))
    lgrad[0, 2] = gamma_rate
    dt = a._default_dt()
    a.velocity_gradient = lgrad
    b.velocity_gradient = rot @ lgrad @ rot.T
    unsheared = copy.deepcopy(a)
    unsheared.velocity_gradient = np.zeros((3, 3))
    c_xzxz = a.tangent()[4, 4]           # Voigt xz, engineering shear strain
    n_affine = 5
    a.run(n_affine, dt, progress=False)
    unsheared.run(n_affine, dt, progress=False)
    gain = (a.stress() - unsheared.stress())[0, 2]
    assert gain == pytest.approx(c_xzxz * gamma_rate * n_affine * dt, rel=0.15)   # shear loads it
    a.run(600 - n_affine, dt, progress=False)
    b.run(600, dt, progress=False)
    sa, sb = a.stress(), b.stress()
    np.testing.assert_allclose(rot @ sa @ rot.T, sb, rtol=0, atol=1e-6 * np.linalg.norm(sa))
    np.testing.assert_allclose(b.cell.hsize, rot @ a.cell.hsize, rtol=0, atol=1e-12)


def test_particle_crossing_the_boundary_keeps_its_contact():
    """Two spheres touching through the y face both run out of the cell through the x face:
    the contact (image shift S) and its tangential spring survive every list rebuild."""
    side = 0.01
    r = 1e-3
    mat = Material(young=1e7, poisson=0.3, density=2600.0, friction=10.0)
    s = PeriodicScene(np.diag([side] * 3), verlet_distance=2e-4)
    delta = 1e-5
    x0 = side - 0.5e-3
    ids = s.add_spheres([[x0, 0.5e-3, 0.005], [x0, 0.5e-3 - 2 * r + delta + side, 0.005]], r, mat)
    vx, vz = 1.0, 0.01     # [m/s]: common drift along x, relative sliding along z
    s.block([ids[0]], "xyzrxryrz", velocity=(vx, 0.0, 0.0))
    s.block([ids[1]], "xyzrxryrz", velocity=(vx, 0.0, vz))
    s.particles.velocity[:] = s.particles.prescribed_velocity
    dt = s._default_dt()
    s.rebuild()
    shift0 = s.pair_shift[s.contact_mask()].copy()
    assert shift0.shape == (1, 3) and abs(shift0[0, 1]) == 1 and shift0[0, 0] == shift0[0, 2] == 0
    n_steps = 400
    ks = 2 * (0.3 * 1e7 * r) ** 2 / (2 * 0.3 * 1e7 * r)   # linear law, ks = nu E r for equal spheres
    for k in range(1, n_steps + 1):
        s.step(dt)
        touch = s.contact_mask()
        assert touch.sum() == 1
        assert np.array_equal(s.pair_shift[touch], shift0)
        spring = np.linalg.norm(s.contacts.shear[touch])
        # spring = ks * vz * t, never reset (1e-3: the normal tilts slowly as sphere 1 slides along z)
        assert spring == pytest.approx(ks * vz * k * dt, rel=1e-3)
    assert s.particles.position[:, 0].min() > side + 0.5 * (n_steps * dt * vx)  # both left the cell
    assert s.rebuild_count > 3


def test_exchange_contacts_through_the_boundary():
    r"""Two spheres touching through the y face of the cell: the ``contacts`` exchange
    location lists their pair with the overlap of the image (1e-5 m, 1e-9 relative: the
    image shift of 1e-2 m rounds at 1e-18 m) and, after a step, the linear law's normal
    force :math:`k_n \delta`, :math:`k_n = E r` (1e-9 relative), on spheres held in
    place."""
    side, r, delta = 0.01, 1e-3, 1e-5
    mat = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.3)
    s = PeriodicScene(np.diag([side] * 3))
    s.add_spheres([[0.005, 0.5e-3, 0.005], [0.005, 0.5e-3 - 2 * r + delta + side, 0.005]], r, mat)
    s.block([0, 1], "xyzrxryrz")
    assert s.exchange.read("contact_pairs").tolist() == [[0, 1]]
    assert s.exchange.read("contact_overlap") == pytest.approx([delta], rel=1e-9)
    assert s.exchange.read("contact_normal_force").tolist() == [0.0]
    s.step(s._default_dt())
    assert s.exchange.read("contact_normal_force") == pytest.approx([1e7 * r * delta], rel=1e-9)


def test_contact_tangent_matches_finite_difference(dense):
    """Guo & Zhao (2014) contact tangent vs central differences of affine probes (h = 1e-6):
    within 5 % (Frobenius norm, and on every diagonal entry) on the dense packing."""
    s, _ = dense
    c = s.tangent()
    c_fd = finite_difference_tangent(s, 1e-6)
    assert np.linalg.norm(c - c_fd) <= 0.05 * np.linalg.norm(c)
    np.testing.assert_allclose(np.diag(c), np.diag(c_fd), rtol=0.05)
    assert np.allclose(c, c.T, atol=1e-3 * np.abs(c).max())     # major symmetry of an elastic tangent


def test_hertz_mindlin_with_dashpots_compression_and_tangent():
    """Generic (non-linear, dashpot) periodic kernel: PeriIsoCompressor to 1 %, and the tangent
    with the Hertz–Mindlin tangent stiffnesses S_n = 2 E* sqrt(R* delta), S_t = 8 G* sqrt(R* delta)
    within 5 % of the finite-difference tangent (elastic probes: dashpots off)."""
    hertz = Material(young=5e8, poisson=0.3, density=2600.0, friction=0.3, law="hertz_mindlin",
                     restitution=0.5)
    c, r = random_cloud((0, 0, 0), (SIDE,) * 3, n=400, radius_range=(0.8e-3, 1.2e-3), seed=7)
    s = PeriodicScene(np.diag([SIDE] * 3), damping=0.3)
    s.add_spheres(c, r, hertz)
    periodic_isotropic_compression(s, PRESSURE, max_steps=100_000)
    assert np.all(np.abs(np.diag(s.stress()) + PRESSURE) <= 0.01 * PRESSURE)
    c_t = s.tangent()
    c_fd = finite_difference_tangent(s, 1e-6)
    assert np.linalg.norm(c_t - c_fd) <= 0.05 * np.linalg.norm(c_t)


def test_apply_strain_state_pickle_and_checkpoint(dense, tmp_path):
    """RVE API: apply_strain returns (stress, tangent); save_state/load_state, pickle and
    HDF5 restarts continue bit for bit."""
    s = copy.deepcopy(dense[0])
    inc = np.zeros((3, 3))
    inc[2, 2] = -1e-4
    state = s.save_state()
    blob = pickle.dumps(s)
    s.save(tmp_path / "rve.h5")
    stress, tangent = s.apply_strain(inc, 50)
    assert stress.shape == (3, 3) and tangent.shape == (6, 6)
    assert stress[2, 2] < -PRESSURE and np.all(np.isfinite(tangent))
    assert s.cell.deformation_gradient()[2, 2] < 1.0
    np.testing.assert_array_equal(s.velocity_gradient, np.zeros((3, 3)))
    for other in (pickle.loads(blob), PeriodicScene.load(tmp_path / "rve.h5")):
        st2, tg2 = other.apply_strain(inc, 50)
        np.testing.assert_array_equal(st2, stress)
        np.testing.assert_array_equal(tg2, tangent)
    s.load_state(state)
    st3, _ = s.apply_strain(inc, 50)
    np.testing.assert_array_equal(st3, stress)


@pytest.mark.parametrize("h, message", [
    (np.zeros((3, 3)), "singular"),
    (np.array([[1, 0, 0], [0, 1, 0], [1, 0, 1e-12]]), "singular"),
    (np.diag([0.01, 0.01, -0.01]), "inverted"),
    (np.array([[0, 0.01, 0], [0.01, 0, 0], [0, 0, 0.01]]), "inverted"),
    (np.full((3, 3), np.nan), "finite"),
    (np.ones((2, 2)), "shape"),
], ids=["zero", "degenerate", "reflected", "swapped-axes", "nan", "shape"])
def test_bad_cell_matrix(h, message):
    with pytest.raises(ValueError, match=message):
        PeriodicScene(h)
    with pytest.raises(ValueError, match=message):
        check_cell_matrix(h)


def test_bad_periodic_input(dense, tmp_path):
    s = copy.deepcopy(dense[0])
    with pytest.raises(ValueError, match="tension positive"):
        s.set_stress_control(1e4 * np.eye(3), np.eye(3, dtype=bool))
    with pytest.raises(ValueError, match="compression positive"):
        periodic_isotropic_compression(s, -1e4, max_steps=10)
    with pytest.raises(TypeError):
        periodic_isotropic_compression(s, "1e4", max_steps=10)
    with pytest.raises(ValueError, match="no component"):
        stress_strain_control(s, np.zeros((3, 3)), np.zeros((3, 3)), max_steps=10)
    with pytest.raises(ValueError, match="no walls"):
        s.add_wall((0, 0, 0), (0, 0, 1), GRAIN)
    with pytest.raises(ValueError, match="no box"):
        s.add_box((0, 0, 0), (1, 1, 1), GRAIN)
    with pytest.raises(ValueError, match="shape"):
        s.apply_strain(np.zeros(3), 10)
    with pytest.raises(ValueError, match="n_steps"):
        s.apply_strain(np.zeros((3, 3)), 0)
    small = PeriodicScene(np.diag([0.002, 0.01, 0.01]))
    small.add_spheres([[0.001, 0.005, 0.005]], 1e-3, GRAIN)
    small.add_spheres([[0.001, 0.002, 0.005]], 1e-3, GRAIN)
    with pytest.raises(ValueError, match="too small"):
        small.step()
    from dem_core import Scene

    Scene().save(tmp_path / "plain.h5")
    with pytest.raises(ValueError, match="not of a periodic scene"):
        PeriodicScene.load(tmp_path / "plain.h5")
    s.save(tmp_path / "periodic.h5")
    with pytest.raises(ValueError, match="PeriodicScene.load"):
        Scene.load(tmp_path / "periodic.h5")


@pytest.mark.skipif(__import__("numba").config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_one_and_two_threads_agree(dense, restore_threads):
    """The prange kernels (broad phase, forces, affine map) give the same run on 1 and 2 threads
    to round-off (per-thread force sums are added in a different order)."""
    import numba

    results = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        s = copy.deepcopy(dense[0])
        s.parallel_threshold = 0
        s._need_rebuild = True
        lgrad = np.zeros((3, 3))
        lgrad[0, 1] = 1.0
        s.velocity_gradient = lgrad
        s.run(300, progress=False)
        results.append((s.stress(), s.particles.position.copy()))
    np.testing.assert_allclose(results[0][0], results[1][0], rtol=0, atol=1e-8 * PRESSURE)
    np.testing.assert_allclose(results[0][1], results[1][1], rtol=0, atol=1e-12)
