"""The coupling interface ``Scene.exchange`` (fields, read, write).

References: the exchange contract of ``coupling/exchange.py`` (``read``
returns a copy in the field's dtype; ``write`` checks name, access, shape and
finiteness and may broadcast one item), Newton's second law ``a = F/m`` for a free sphere under an
external force, and the moment of inertia of a solid sphere ``I = 2/5 m r^2``.
"""
import math

import numpy as np
import pytest

from dem_core import Field, Material, Scene

R = 1e-3
MATERIAL = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.5)

EXPECTED_FIELDS = {
    # name: (location, item shape, unit, extensive, access)
    "position": ("particles", (3,), "m", False, "rw"),
    "velocity": ("particles", (3,), "m/s", False, "rw"),
    "angular_velocity": ("particles", (3,), "rad/s", False, "rw"),
    "radius": ("particles", (), "m", False, "rw"),
    "mass": ("particles", (), "kg", True, "r"),
    "external_force": ("particles", (3,), "N", True, "rw"),
    "external_torque": ("particles", (3,), "N m", True, "rw"),
    "force": ("particles", (3,), "N", True, "r"),
    "torque": ("particles", (3,), "N m", True, "r"),
    "temperature": ("particles", (), "K", False, "rw"),
    "wall_force": ("walls", (3,), "N", True, "r"),
    "wall_velocity": ("walls", (3,), "m/s", False, "rw"),
    "wall_position": ("walls", (3,), "m", False, "r"),
    "contact_pairs": ("contacts", (2,), "", False, "r", np.int64),
    "contact_overlap": ("contacts", (), "m", False, "r"),
    "contact_normal_force": ("contacts", (), "N", False, "r"),
}


def scene_of(centers, radius=R, gravity=(0.0, 0.0, 0.0), walls=False):
    s = Scene(gravity=gravity)
    s.add_spheres(centers, radius, MATERIAL)
    if walls:
        s.add_box([-0.01, -0.01, -0.01], [0.01, 0.01, 0.01], MATERIAL)
    return s


def separated(n=4):
    """``n`` spheres in a row, 4 radii apart (no contacts)."""
    return scene_of(np.column_stack([4 * R * np.arange(n), np.zeros(n), np.zeros(n)]))


def test_fields_listing_matches_the_documented_table():
    ex = separated().exchange
    assert set(ex.fields) == set(EXPECTED_FIELDS)
    for name, description in EXPECTED_FIELDS.items():
        assert ex.fields[name] == Field(name, *description)
        assert name in ex
    assert "pressure" not in ex


def test_read_shapes_follow_the_item_shape():
    s = scene_of(np.zeros((1, 3)) + [0.0, 0.0, 0.0], walls=True)
    for name, f in s.exchange.fields.items():
        n = {"walls": s.walls.n, "contacts": 0}.get(f.location, s.particles.n)
        assert s.exchange.read(name).shape == (n, *f.shape), name


def test_read_returns_a_copy():
    s = separated()
    for name in s.exchange.fields:
        values = s.exchange.read(name)
        before = values.copy()
        values += 1                         # mutate the copy (int64 contact pairs too)
        assert np.array_equal(s.exchange.read(name), before), name
    # and the copy does not follow later changes of the scene either
    pos = s.exchange.read("position")
    s.exchange.write("position", pos + 1e-3)
    assert not np.array_equal(s.exchange.read("position"), pos)


def test_written_values_are_copied_in():
    s = separated()
    f = np.zeros((4, 3))
    s.exchange.write("external_force", f)
    f[:] = 7.0                              # mutating the caller's array later
    assert np.all(s.exchange.read("external_force") == 0.0)


def test_external_force_gives_newton_acceleration():
    """Free sphere, no gravity, F_ext = (1, -2, 0.5) mN: a = F/m exactly.

    The leapfrog update with constant force is exact up to round-off:
    ``v_n = v_0 + n dt F/m`` and ``x_n = x_0 + dt^2 (F/m) n (n + 1)/2``
    (velocities live at half steps). Tolerance 1e-12 relative: round-off of
    ``n`` additions only.
    """
    s = separated(2)
    m = s.exchange.read("mass")
    force = np.array([[1e-3, -2e-3, 5e-4], [0.0, 0.0, 0.0]])
    s.exchange.write("external_force", force)
    x0 = s.exchange.read("position")
    dt = 0.5 * s.critical_dt()
    n = 200
    s.run(n, dt, progress=False)
    a = force / m[:, None]
    assert np.allclose(s.exchange.read("velocity"), a * n * dt, rtol=1e-12, atol=0.0)
    assert np.allclose(s.exchange.read("position"), x0 + a * dt * dt * n * (n + 1) / 2,
                       rtol=1e-12, atol=1e-18)
    # Newton: the velocity change over the run is F t / m
    t = n * dt
    assert np.allclose(s.exchange.read("velocity")[0], force[0] * t / m[0], rtol=1e-12)
    # the external force is not part of the contact force field
    assert np.all(s.exchange.read("force") == 0.0)


def test_external_torque_gives_angular_acceleration_of_solid_sphere():
    """tau = I dw/dt with I = 2/5 m r^2; tolerance 1e-12 relative (round-off)."""
    s = separated(1)
    m = s.exchange.read("mass")[0]
    torque = np.array([0.0, 0.0, 1e-7])
    s.exchange.write("external_torque", torque)
    dt = 0.5 * s.critical_dt()
    s.run(50, dt, progress=False)
    inertia = 0.4 * m * R ** 2
    assert s.exchange.read("angular_velocity")[0] == pytest.approx(torque / inertia * 50 * dt, rel=1e-12)


def test_broadcast_write_of_one_item():
    s = separated(5)
    s.exchange.write("external_force", [0.0, 0.0, 1e-3])
    assert np.array_equal(s.exchange.read("external_force"), np.tile([0.0, 0.0, 1e-3], (5, 1)))
    s.exchange.write("temperature", 350.0)
    assert np.all(s.exchange.read("temperature") == 350.0)
    s.exchange.write("radius", 0.9 * R)
    assert np.all(s.exchange.read("radius") == 0.9 * R)


def test_write_radius_updates_inertia_critical_dt_and_triggers_rebuild():
    """Two spheres 3 r apart (gap r, above the Verlet margin 0.3 r): not candidates.

    Writing radius 1.6 r makes them overlap by 0.2 r; the next step must
    rebuild the candidate list and push them apart. The inertia follows
    ``I = 2/5 m r^2`` (mass is kept: ``mass`` is read-only), and the
    critical step ``r sqrt(rho/E)`` is recomputed with the new radius.
    """
    s = scene_of([[0.0, 0.0, 0.0], [3 * R, 0.0, 0.0]])
    m = s.exchange.read("mass")
    dt = 0.1 * s.critical_dt()
    s.step(dt)
    assert s.contacts.pair_i.size == 0
    rebuilds = s.rebuild_count
    crit = s.critical_dt()

    s.exchange.write("radius", [1.6 * R, 1.6 * R])
    assert np.array_equal(s.particles.inertia, 0.4 * m * (1.6 * R) ** 2)
    assert np.array_equal(s.exchange.read("mass"), m)
    assert s.critical_dt() == pytest.approx(1.6 * crit, rel=1e-12)
    s.step(dt)
    assert s.rebuild_count == rebuilds + 1
    assert list(zip(s.contacts.pair_i, s.contacts.pair_j)) == [(0, 1)]
    f = s.exchange.read("force")
    assert f[0, 0] < 0.0 < f[1, 0]           # repulsion along x
    assert f[0, 0] == -f[1, 0]

    # shrinking the radius lowers the critical step: a dt valid before is refused
    s.exchange.write("radius", 0.5 * R)
    assert s.critical_dt() == pytest.approx(0.5 * crit, rel=1e-12)
    with pytest.raises(ValueError, match=r"above the critical time step"):
        s.step(0.6 * crit)


def test_write_position_triggers_rebuild():
    s = scene_of([[0.0, 0.0, 0.0], [3 * R, 0.0, 0.0]])
    dt = 0.1 * s.critical_dt()
    s.step(dt)
    rebuilds = s.rebuild_count
    s.exchange.write("position", [[0.0, 0.0, 0.0], [1.9 * R, 0.0, 0.0]])
    s.step(dt)
    assert s.rebuild_count == rebuilds + 1
    assert np.count_nonzero(s.contact_mask()) == 1


def test_write_wall_velocity_moves_the_wall():
    s = scene_of(np.zeros((1, 3)), walls=True)
    v = np.zeros((6, 3))
    v[5] = [0.0, 0.0, -0.01]                 # the z+ wall moves down
    s.exchange.write("wall_velocity", v)
    dt = 0.5 * s.critical_dt()
    s.run(10, dt, progress=False)
    assert s.walls.point[5, 2] == pytest.approx(0.01 - 0.01 * 10 * dt, rel=1e-12)


@pytest.mark.parametrize("name", ["mass", "force", "torque", "wall_force", "wall_position"])
def test_read_only_fields_refuse_writes(name):
    s = scene_of(np.zeros((1, 3)), walls=True)
    before = s.exchange.read(name)
    with pytest.raises(ValueError, match=rf"field '{name}' is read-only"):
        s.exchange.write(name, before)
    assert np.array_equal(s.exchange.read(name), before)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["external_force", "position", "velocity", "radius", "temperature",
                                  "wall_velocity"])
def test_non_finite_values_are_refused(name, bad):
    s = scene_of(np.column_stack([4 * R * np.arange(3), np.zeros(3), np.zeros(3)]), walls=True)
    values = s.exchange.read(name)
    values.reshape(values.shape[0], -1)[1, 0] = bad
    before = s.exchange.read(name)
    with pytest.raises(ValueError, match=rf"field '{name}' has a non-finite value \S+ at index \(1,"):
        s.exchange.write(name, values)
    assert np.array_equal(s.exchange.read(name), before)


def test_advance_equals_repeated_steps_under_fixed_substeps():
    """A coupling manager with fixed DEM sub-steps calls ``Scene.advance(n, dt)``
    once per window; the trajectory equals n calls of ``step(dt)`` bit for bit
    (same kernels, same order), callbacks included."""
    from coupling import CouplingManager
    from dem_core.packing import random_cloud

    def build():
        lo, hi = np.zeros(3), np.full(3, 0.01)
        c, r = random_cloud(lo, hi, n=60, radius_range=(6e-4, 9e-4), seed=4)
        s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.1)
        m = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4)
        s.add_spheres(c, r, m)
        s.add_box(lo, hi, m)
        s.dt = s.max_dt()
        s.calls = []
        s.add_callback(lambda sc: sc.calls.append(sc.step_count), every=3)
        return s

    a, b = build(), build()
    manager = CouplingManager([a], [], window=5 * a.dt, substeps={"dem": 5})
    manager.run(n_windows=40, progress=False)
    for _ in range(200):
        b.step(b.dt)
    assert a.step_count == b.step_count == 200
    for key, value in a.particles.arrays().items():
        assert np.array_equal(value, b.particles.arrays()[key]), key
    assert a.calls == b.calls == list(range(3, 201, 3))


def test_contacts_are_the_touching_pairs_with_their_geometric_overlap():
    # three spheres on a line: 0-1 overlap by 0.1 R, 1-2 by 0.3 R, 0-2 apart
    x = np.array([[0.0, 0, 0], [1.9 * R, 0, 0], [3.6 * R, 0, 0]])
    s = scene_of(x)
    assert s.exchange.count("contacts") == 2
    pairs = s.exchange.read("contact_pairs")
    assert pairs.dtype == np.int64
    overlap = s.exchange.read("contact_overlap")
    assert pairs.tolist() == [[0, 1], [1, 2]]
    assert np.allclose(overlap, [0.1 * R, 0.3 * R], rtol=1e-12, atol=0)
    for name in ("contact_pairs", "contact_overlap", "contact_normal_force"):
        with pytest.raises(ValueError, match="read-only"):
            s.exchange.write(name, s.exchange.read(name))


def test_contact_normal_force_is_the_law_force_of_each_published_pair():
    r"""``contact_normal_force`` follows ``contact_pairs``: 0 before the first step (no
    force computed yet), then the linear law's :math:`k_n \delta`,
    :math:`k_n = E r` for two spheres of one material (Cundall & Strack 1979, YADE's
    FrictMat), on spheres held in place (every DOF blocked); 1e-12 relative (one
    product and a projection on the branch vector). A pair that stops touching leaves
    the list with its force."""
    x = np.array([[0.0, 0, 0], [1.9 * R, 0, 0], [3.6 * R, 0, 0], [9 * R, 0, 0]])
    s = scene_of(x)
    s.block(np.arange(4), "xyzrxryrz")
    assert s.exchange.read("contact_normal_force").tolist() == [0.0, 0.0]
    s.step(1e-7)
    overlap = s.exchange.read("contact_overlap")
    force = s.exchange.read("contact_normal_force")
    assert force.shape == (s.exchange.count("contacts"),) == (2,)
    np.testing.assert_allclose(force, MATERIAL.young * R * overlap, rtol=1e-12, atol=0)
    s.exchange.write("position", x * [1.0, 1.0, 1.0] + [[0.0, 0, 0], [0.0, 0, 0], [0.4 * R, 0, 0],
                                                        [0.0, 0, 0]])
    assert s.exchange.read("contact_pairs").tolist() == [[0, 1]]
    np.testing.assert_allclose(s.exchange.read("contact_normal_force"), force[:1], rtol=1e-12)
