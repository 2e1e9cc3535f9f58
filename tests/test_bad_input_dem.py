"""Bad input to the public API of dem_core: refused with an error naming the value,
or, where the input is legitimate, the right answer.

Reference: the error contract of the project style guide (section *Errors*) and
``dem_core/_checks.py``: a complex number, a string (even ``"0.3"``), a bool
where a number is expected, or a float with a fractional part where an integer
is expected is a ``TypeError``; a value out of range, of the wrong shape, or a
geometry no step can handle (coincident centres, a centre behind a wall, a
sphere wider than its box, a write through the exchange that would launch the
spheres) is a ``ValueError``. Every regex contains the parameter name (or the
body index) and the bad value.
"""
import json
import re

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core import _checks, laws
from dem_core.cell import PeriodicScene
from dem_core.packing import random_cloud, regular_lattice
from dem_core.periodic_control import stress_strain_control
from dem_core.scene import MAX_NEW_OVERLAP, MAX_RADIUS_FACTOR
from dem_core.triaxial import TriaxialCell, set_friction, triaxial_test

pytestmark = pytest.mark.bad_input

R = 1e-3                                  # sphere radius [m]
BOX = ([0.0, 0.0, 0.0], [0.01, 0.01, 0.01])


def steel(**kw):
    params = dict(young=2e8, poisson=0.3, density=7800.0, friction=0.5)
    params.update(kw)
    return Material(**params)


def pair(gap=R):
    """Two spheres on x, ``gap`` apart (surface to surface), no gravity."""
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres([[0.0, 0.0, 0.0], [2 * R + gap, 0.0, 0.0]], R, steel())
    return s


def boxed(n=1):
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_box(*BOX, steel())
    s.add_spheres([[0.002 + 0.003 * k, 0.005, 0.005] for k in range(n)], R, steel())
    return s


# =========================================================================== silent coercions
# --------------------------------------------------------------- complex numbers
@pytest.mark.parametrize("call, message", [
    (lambda: steel(young=2e8 + 1j), r"young must be a real number, got \(200000000\+1j\) \(a complex"),
    (lambda: steel(poisson=np.complex128(0.3)), r"poisson must be a real number, got \(0.3\+0j\)"),
    (lambda: Scene(gravity=np.array([0, 0, -9.81 + 1j])), r"gravity must be real numbers, got complex"),
    (lambda: Scene(damping=0.1 + 0j), r"damping must be a real number, got \(0.1\+0j\)"),
    (lambda: Scene().add_spheres(np.array([[0, 0, 1j]]), R, steel()), r"centers must be real numbers, got complex"),
    (lambda: Scene().add_spheres([[0, 0, 0]], np.array([R + 1j]), steel()), r"radii must be real numbers, got complex values \(e.g. \(0.001\+1j\)"),
    (lambda: Scene().add_wall(np.array([0, 0, 1j]), [0, 0, 1], steel()), r"point must be real numbers, got complex"),
    (lambda: pair().exchange.write("external_force", np.array([[1j, 0, 0], [0, 0, 0]])), r"values for field 'external_force' must hold real numbers, got complex numbers \(first value 1j"),
    (lambda: pair().step(1e-7 + 0j), r"dt must be a real number, got \(1e-07\+0j\)"),
    (lambda: PeriodicScene(np.eye(3) * (0.01 + 0j)), r"cell matrix H must be real numbers, got complex"),
])
def test_complex_numbers_are_refused_not_truncated(call, message):
    """NumPy would drop the imaginary part (``ComplexWarning``) and go on."""
    with pytest.raises(TypeError, match=message):
        call()


# --------------------------------------------------------------- integers given as fractions
@pytest.mark.parametrize("call, message", [
    (lambda: Scene().add_spheres([[0, 0, 0]], R, steel(), group_mask=1.9), r"group_mask must be an integer, got 1.9"),
    (lambda: Scene().add_wall([0, 0, 0], [0, 0, 1], steel(), group_mask=2.5), r"group_mask must be an integer, got 2.5"),
    (lambda: Scene().add_box(*BOX, steel(), group_mask=0.5), r"group_mask must be an integer, got 0.5"),
    (lambda: pair().block([0.7]), r"ids must be integer particle indices, got 0.7"),
    (lambda: pair().add_callback(print, every=2.5), r"every must be an integer, got 2.5"),
    (lambda: boxed().set_wall_velocity(0.5, [0, 0, 1]), r"wall must be an integer, got 0.5"),
    (lambda: boxed().box_bounds(0.5), r"box must be an integer, got 0.5"),
    (lambda: pair().run(2.5, progress=False), r"n_steps must be an integer, got 2.5"),
    (lambda: triaxial_test(Scene(), 1e4, axis=1.7), r"axis must be 'x', 'y', 'z' or an integer 0, 1, 2, got 1.7"),
])
def test_fractional_integers_are_refused_not_truncated(call, message):
    """``int(1.9)`` is 1: mask 1, sphere 0, wall 0, axis y would be used silently."""
    with pytest.raises(TypeError, match=message):
        call()


def test_block_of_fraction_blocks_nothing():
    s = pair()
    with pytest.raises(TypeError, match=r"ids must be integer particle indices, got 0.7"):
        s.block([0, 0.7])
    assert np.all(s.particles.blocked == 0)


def test_integral_float_counts_are_accepted():
    """``1e2`` steps is 100 steps (no fractional part is lost)."""
    s = pair()
    s.run(1e2, progress=False)
    assert s.step_count == 100


def test_block_with_a_boolean_mask_blocks_where_true():
    """A mask of shape (n,) selects; before, ``[False, True]`` became ids [0, 1] (both blocked)."""
    s = pair()
    s.block(np.array([False, True]), "xyz")
    assert s.particles.blocked.tolist() == [0, 7]


@pytest.mark.parametrize("ids, error, message", [
    (True, TypeError, r"ids must be particle indices or a boolean mask of shape \(2,\), got True"),
    (np.array([True, False, True]), ValueError, r"ids is a boolean mask of shape \(3,\); .* shape \(2,\)"),
    ([[0, 1]], ValueError, r"ids must be a 1-D sequence of particle indices, got shape \(1, 2\)"),
])
def test_block_with_bad_ids_is_refused(ids, error, message):
    with pytest.raises(error, match=message):
        pair().block(ids)


# --------------------------------------------------------------- numeric strings
@pytest.mark.parametrize("call, name, shown", [
    (lambda: steel(poisson="0.3"), "poisson", "'0.3'"),
    (lambda: Scene(damping="0.1"), "damping", "'0.1'"),
    (lambda: Scene(verlet_distance="1e-4"), "verlet_distance", "'1e-4'"),
    (lambda: Scene(gravity=["0", "0", "-9.81"]), "gravity", "'0'"),
    (lambda: Scene().add_spheres([["0", "0", "0"]], R, steel()), "centers", "'0'"),
    (lambda: Scene().add_spheres([[0, 0, 0]], "0.001", steel()), "radii", "'0.001'"),
    (lambda: Scene().add_spheres([[0, 0, 0]], R, steel(), temperature="300"), "temperature", "'300'"),
    (lambda: Scene().add_spheres([[0, 0, 0]], R, steel(), group_mask="3"), "group_mask", "'3'"),
    (lambda: Scene().add_box(["0", "0", "0"], BOX[1], steel()), "lo", "'0'"),
    (lambda: pair().add_callback(print, every="2"), "every", "'2'"),
    (lambda: boxed().set_wall_velocity("0", [0, 0, 1]), "wall", "'0'"),
    (lambda: TriaxialCell(Scene(), integral_gain="0.01"), "integral_gain", "'0.01'"),
    (lambda: set_friction(Scene(), "0.3"), "friction", "'0.3'"),
    (lambda: PeriodicScene(np.eye(3) * 0.01).set_stress_control(-np.eye(3), np.eye(3), gain="0.3"), "gain", "'0.3'"),
])
def test_numeric_strings_are_refused(call, name, shown):
    """``float("0.3")`` parses; a string where a number belongs is a mistake to report."""
    with pytest.raises(TypeError, match=rf"{re.escape(name)} must be .*{re.escape(shown)}"):
        call()


@pytest.mark.parametrize("kw, name, shown", [
    (dict(porosity="0.7", radius=R), "porosity", "'0.7'"),
    (dict(n=3, radius="0.001"), "radius", "'0.001'"),
    (dict(n=3, radius_range="ab"), "radius_range", "'ab'"),
    (dict(n=3, radius=R, seed="1"), "seed", "'1'"),
    (dict(n=3, radius=R, seed=1.5), "seed", "1.5"),
    (dict(n=3, radius=R, seed=-1), "seed", "-1"),
    (dict(n=3, radius=R, seed=True), "seed", "True"),
    (dict(porosity=True, radius=R), "porosity", "True"),
    (dict(n=3, radius=True), "radius", "True"),
])
def test_random_cloud_refuses_strings_bools_and_bad_seeds(kw, name, shown):
    """random_cloud's contract: every invalid input is a ValueError naming the value."""
    with pytest.raises(ValueError, match=rf"{name} must be .*{re.escape(shown)}"):
        random_cloud(*BOX, **kw)


@pytest.mark.parametrize("kw, name, shown", [
    (dict(radius="0.001"), "radius", "'0.001'"),
    (dict(radius=R, spacing="0.003"), "spacing", "'0.003'"),
])
def test_regular_lattice_refuses_strings(kw, name, shown):
    with pytest.raises(ValueError, match=rf"{name} must be .*{re.escape(shown)}"):
        regular_lattice(*BOX, **kw)


# --------------------------------------------------------------- bools as numbers
@pytest.mark.parametrize("call, name", [
    (lambda: steel(friction=True), "friction"),
    (lambda: Scene(verlet_distance=True), "verlet_distance"),
    (lambda: Scene().add_spheres([[0, 0, 0]], R, steel(), group_mask=True), "group_mask"),
    (lambda: pair().add_callback(print, every=True), "every"),
    (lambda: pair().step(True), "dt"),
])
def test_bools_are_not_numbers(call, name):
    with pytest.raises(TypeError, match=rf"{re.escape(name)} must be .*True \(a bool\)"):
        call()


@pytest.mark.parametrize("values, kind, shown", [
    (["300", "300"], "strings", "'300'"), ([True, True], "bools", "True"),
])
def test_exchange_values_that_are_not_real_numbers_are_refused(values, kind, shown):
    with pytest.raises(TypeError, match=rf"values for field 'temperature' must hold real numbers, "
                                        rf"got {kind} \(first value {re.escape(shown)}\)"):
        pair().exchange.write("temperature", values)


@pytest.mark.parametrize("bad", ["no", 2, None])
def test_track_energy_must_be_a_bool(bad):
    with pytest.raises(TypeError, match=rf"track_energy must be True or False, got {re.escape(repr(bad))}"):
        Scene(track_energy=bad)


# --------------------------------------------------------------- NumPy scalars
@pytest.mark.parametrize("nu", [np.float32(0.3), np.float16(0.3), np.float64(0.3), 0.3])
def test_poisson_as_numpy_float_is_accepted_and_stored_as_float(nu):
    """float32 0.3 is 0.30000001192...: converted by float() before the (-1, 0.5] check.

    Right answer: the Hertz pair modulus E* = E / (2 (1 - nu^2)) of two equal
    materials, with nu the float value of the input (exact to round-off), and
    the material is JSON-serialisable for checkpoints (a float32 is not).
    """
    m = steel(law="hertz_mindlin", poisson=nu)
    assert type(m.poisson) is float and m.poisson == float(nu)
    s = Scene()
    s.add_spheres([[0, 0, 0]], R, m)
    e_star = 2e8 / (2 * (1 - float(nu) ** 2))
    assert s._table[0, 0, laws.get("hertz_mindlin").column("e_star")] == pytest.approx(e_star, rel=1e-15)
    json.dumps(m.to_dict())


def test_poisson_numpy_float_out_of_range_shows_its_value():
    with pytest.raises(ValueError, match=r"poisson must lie in \(-1, 0.5\], got 0.7$"):
        steel(poisson=np.float32(0.7))


def test_damping_as_numpy_float32_is_accepted():
    assert Scene(damping=np.float32(0.25)).damping == 0.25


# --------------------------------------------------------------- a sphere behind a wall
@pytest.mark.parametrize("build, message", [
    (lambda s: (s.add_wall([0, 0, 0], [0, 0, 1], steel()), s.add_spheres([[0, 0, R], [0, 0, -0.01]], R, steel())),
     r"sphere 1 \(centre \[0, 0, -0.01\] m\) is behind wall 0 .* 0.01 m on the wrong side"),
    (lambda s: (s.add_spheres([[0, 0, -0.01]], R, steel()), s.add_wall([0, 0, 0], [0, 0, 1], steel())),
     r"sphere 0 \(centre \[0, 0, -0.01\] m\) is behind the new wall 0 "),
    (lambda s: (s.add_box(*BOX, steel()), s.add_spheres([[0.005, 0.005, 0.02]], R, steel())),
     r"sphere 0 \(centre \[0.005, 0.005, 0.02\] m\) is outside box 0: behind its z_hi wall 5"),
    (lambda s: (s.add_spheres([[0.005, -0.003, 0.005]], R, steel()), s.add_box(*BOX, steel())),
     r"sphere 0 \(centre \[0.005, -0.003, 0.005\] m\) is outside the box .* behind its y_lo wall"),
    (lambda s: (s.add_box(*BOX, steel()), s.add_spheres([[0.005] * 3], 0.006, steel())),
     r"sphere 0 \(radius 0.006 m\) does not fit in box 0: its diameter 0.012 m exceeds the box size 0.01 m"),
    (lambda s: (s.add_spheres([[0.005] * 3], 0.006, steel()), s.add_box(*BOX, steel())),
     r"sphere 0 \(radius 0.006 m\) does not fit in the box"),
])
def test_sphere_behind_a_wall_or_outside_its_box_is_refused(build, message):
    """Before: a centre behind a plane by more than r was ignored by the wall, one
    behind by less was shot through it; neither is a scene anyone means."""
    s = Scene()
    with pytest.raises(ValueError, match=message):
        build(s)


def test_refused_box_adds_no_wall():
    s = Scene()
    s.add_spheres([[0.005, 0.005, 0.02]], R, steel())
    with pytest.raises(ValueError, match=r"sphere 0 .* outside the box"):
        s.add_box(*BOX, steel())
    assert s.walls.n == 0 and s.boxes == []


def test_sphere_behind_a_wall_of_another_group_is_accepted():
    """Group masks that share no bit do not interact: the wall does not see the sphere."""
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_wall([0, 0, 0], [0, 0, 1], steel(), group_mask=2)
    s.add_spheres([[0, 0, -0.01]], R, steel(), group_mask=1)
    s.step()
    assert np.all(s.particles.force == 0.0)


# =========================================================================== coincident spheres
@pytest.mark.parametrize("first, second, message", [
    ([[0, 0, 0], [0, 0, 0]], None, r"spheres 0 and 1 have the same centre \[0, 0, 0\] m"),
    ([[0, 0, 0], [4 * R, 0, 0]], [[4 * R, 0, 0]], r"spheres 1 and 2 have the same centre \[0.004, 0, 0\] m"),
    ([[0.0, 0, 0]], [[-0.0, 0, 0]], r"spheres 0 and 1 have the same centre"),
])
def test_coincident_spheres_are_refused_at_add(first, second, message):
    """Identical centres: the contact normal is undefined, the kernels skip the pair (zero force)."""
    s = Scene()
    if second is None:
        with pytest.raises(ValueError, match=message):
            s.add_spheres(first, R, steel())
        assert s.particles.n == 0
        return
    s.add_spheres(first, R, steel())
    with pytest.raises(ValueError, match=message):
        s.add_spheres(second, R, steel())
    assert s.particles.n == len(first)


@pytest.mark.parametrize("n_new", [1, 200])     # one-by-one path and sort path of coincident_pair
def test_coincident_pair_finds_a_duplicate_among_many(n_new):
    """Reference: brute force over a lattice of 1000 distinct centres plus one copy."""
    x, _ = regular_lattice([0, 0, 0], [0.01, 0.01, 0.01], 5e-4)
    assert _checks.coincident_pair(x) is None
    dup = np.concatenate([x, x[[637]]])
    rows = np.arange(dup.shape[0] - n_new, dup.shape[0])
    assert _checks.coincident_pair(dup, rows) == (637, x.shape[0])


def test_coincident_centres_written_through_the_exchange_are_refused():
    s = pair()
    before = s.exchange.read("position")
    with pytest.raises(ValueError, match=r"position of particle 1 would move from \[0.003, 0, 0\] m to "
                                         r"\[0, 0, 0\] m, the centre of particle 0"):
        s.exchange.write("position", [[0, 0, 0], [0, 0, 0]])
    assert np.array_equal(s.exchange.read("position"), before)


# =========================================================================== exchange writes
@pytest.mark.parametrize("factor", [5.0, 1.0 / 5.0, 1000.0])
def test_radius_jump_through_the_exchange_is_refused(factor):
    """Mass is kept on a radius write: a factor 5 would change the density 125 times."""
    s = pair()
    new = factor * R
    shown = re.escape(f"to {new:.6g} m, by a factor {factor:.3g};")
    with pytest.raises(ValueError, match=rf"radius of particle 0 would change from 0.001 m {shown} "
                                         rf".* at most {MAX_RADIUS_FACTOR:g}"):
        s.exchange.write("radius", [new, R])
    assert np.all(s.exchange.read("radius") == R)


def test_radius_of_one_metre_in_a_one_centimetre_box_is_refused():
    """Before: the write was taken, the first step launched every sphere at ~1e13 m/s,
    positions overflowed to NaN and the grid of the next rebuild had 'negative dimensions'."""
    s = boxed(3)
    with pytest.raises(ValueError, match=r"radius of particle 0 would change from 0.001 m to 1 m: the sphere "
                                         r"would not fit in box 0 \(diameter 2 m > box size 0.01 m along x\)"):
        s.exchange.write("radius", 1.0)


@pytest.mark.parametrize("write, message", [
    (("position", [[0, 0, 0], [1.1 * R, 0, 0]]),
     r"push particles 0 and 1 into an overlap of 0.0009 m, 90 % of the smaller radius 0.001 m \(it was 0 m\)"
     r" \(particle 0: .*; particle 1: position \[0.003, 0, 0\] -> \[0.0011, 0, 0\] m"),
    (("radius", [1.9 * R, 1.9 * R]),
     r"push particles 0 and 1 into an overlap of 0.0008 m, 42 % of the smaller radius 0.0019 m"
     r" .*radius 0.001 -> 0.0019 m"),
])
def test_deep_overlap_written_through_the_exchange_refuses_the_next_step(write, message):
    """Linear law: the elastic energy of a 90 % overlap releases at about 0.6 sqrt(E/rho)
    = 100 m/s here, km/s for real steel. The step is refused, nothing advances."""
    s = pair()
    s.step()
    t, n = s.time, s.step_count
    s.exchange.write(*write)
    with pytest.raises(ValueError, match=message):
        s.step()
    with pytest.raises(ValueError, match=message):
        s.run(10, progress=False)
    assert (s.time, s.step_count) == (t, n)


def test_deep_overlap_with_a_wall_written_through_the_exchange_refuses_the_next_step():
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_wall([0, 0, 0], [0, 0, 1], steel())
    s.add_spheres([[0, 0, 2 * R]], R, steel())
    s.exchange.write("position", [[0, 0, 0.3 * R]])
    with pytest.raises(ValueError, match=r"push particle 0 0.0007 m, 70 % of its radius, into wall 0 "
                                         r"\(it was 0 m\) \(particle 0: position \[0, 0, 0.002\] -> "
                                         r"\[0, 0, 0.0003\] m"):
        s.step()


def test_centre_written_behind_a_wall_is_refused():
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_wall([0, 0, 0], [0, 0, 1], steel())
    s.add_spheres([[0, 0, 2 * R]], R, steel())
    with pytest.raises(ValueError, match=r"position of particle 0 would move from \[0, 0, 0.002\] m: sphere 0 "
                                         r"\(centre \[0, 0, -0.0003\] m\) is behind wall 0"):
        s.exchange.write("position", [[0, 0, -0.3 * R]])


def test_overlap_corrected_by_a_second_write_lets_the_step_go():
    """The bound is on the writes between two steps, against the state of the last step."""
    s = pair()
    s.exchange.write("position", [[0, 0, 0], [1.1 * R, 0, 0]])
    with pytest.raises(ValueError, match=r"overlap of 0.0009 m"):
        s.step()
    s.exchange.write("position", [[0, 0, 0], [1.95 * R, 0, 0]])   # 5 % overlap
    s.step()
    v = s.particles.velocity[:, 0]
    assert v[0] < 0.0 < v[1] and v[0] == -v[1]                   # pushed apart, momentum kept


@pytest.mark.parametrize("fraction", [0.05, 0.2])
def test_overlap_within_the_bound_is_accepted(fraction):
    """A write that overlaps by less than MAX_NEW_OVERLAP of the radius steps normally."""
    assert fraction < MAX_NEW_OVERLAP
    s = pair()
    s.step()
    s.exchange.write("position", [[0, 0, 0], [(2 - fraction) * R, 0, 0]])
    s.step()
    assert s.step_count == 2 and s.particles.velocity[1, 0] > 0.0


def test_thermal_expansion_through_the_exchange_is_accepted():
    """Radius growth by 1e-4 per write (thermal expansion, alpha dT ~ 1e-4): every step
    goes on, mass is kept and the inertia follows I = 2/5 m r^2 exactly."""
    s = pair(gap=0.0)                        # touching spheres: every growth deepens the contact
    m = s.exchange.read("mass")
    for _ in range(5):
        r = s.exchange.read("radius") * (1.0 + 1e-4)
        s.exchange.write("radius", r)
        s.step()
    assert s.step_count == 5
    assert np.array_equal(s.exchange.read("mass"), m)
    assert np.array_equal(s.particles.inertia, 0.4 * m * r ** 2)


def test_deep_overlap_written_for_a_geometric_query_is_accepted_without_a_step():
    """Writes are set-up: candidate lists of any geometry can be built (tests of the broad
    phase do this); only the step that would integrate the overlap is refused."""
    s = pair()
    s.exchange.write("position", [[0, 0, 0], [0.5 * R, 0, 0]])
    s.rebuild()
    assert np.count_nonzero(s.contact_mask()) == 1


# =========================================================================== unclear errors
@pytest.mark.parametrize("box, message", [
    (3, r"no box 3: the scene has 1 box \(indices 0..0\)"),
    (-1, r"no box -1: the scene has 1 box \(indices 0..0\)"),
])
def test_box_bounds_of_a_missing_box_says_which_exist(box, message):
    """Before: IndexError 'list index out of range'; -1 silently gave the last box."""
    with pytest.raises(ValueError, match=message):
        boxed().box_bounds(box)


@pytest.mark.parametrize("call", [lambda s: s.step(), lambda s: s.run(3, progress=False)])
def test_empty_scene_step_says_add_spheres(call):
    """Before: 'dt must be finite and > 0 s, got inf'."""
    with pytest.raises(ValueError, match=r"the scene has no particles, so there is no default time step: "
                                         r"add spheres with Scene.add_spheres first"):
        call(Scene())


def test_empty_scene_with_dt_moves_its_walls():
    """Right answer: a wall at 1 m/s moves 1e-3 m in 10 steps of 1e-4 s (exact to round-off)."""
    s = Scene()
    s.add_wall([0, 0, 0], [0, 0, 1], steel(), velocity=(0, 0, 1.0))
    s.run(10, 1e-4, progress=False)
    assert s.walls.point[0, 2] == pytest.approx(1e-3, rel=1e-12)


@pytest.mark.parametrize("call, error, message", [
    (lambda s: s.add_spheres(None, R, steel()), TypeError, r"centers must be real numbers, got None"),
    (lambda s: s.add_spheres([[0.005, 0.005, 0.005], [0.008, 0.005, 0.005]], R, steel(), temperature=[300.0] * 3), ValueError,
     r"temperature must be a number or have shape \(2,\), got \(3,\)"),
    (lambda s: s.set_wall_velocity(None, [0, 0, 1]), TypeError, r"wall must be an integer, got None"),
    (lambda s: s.block([0], 3), TypeError, r"dofs must be a str .*, got 3"),
    (lambda s: s.block([0], ""), ValueError, r"dofs names no DOF, got ''"),
])
def test_wrong_argument_types_get_clear_errors(call, error, message):
    """Before: raw NumPy broadcast errors, 'int() argument must be ...', 'argument of type int is not iterable'."""
    s = boxed()
    with pytest.raises(error, match=message):
        call(s)


# =========================================================================== more entry points
@pytest.mark.parametrize("kw, message", [
    (dict(restitution=0.5), r"restitution is not a parameter of the linear law .*got restitution=0.5"),
    (dict(law="hertz_mindlin", shear_restitution=0.5), r"shear_restitution is not a parameter of the hertz_mindlin law"),
    (dict(law="hertz_mindlin", stiffness_ratio=0.5), r"stiffness_ratio is not a parameter of the hertz_mindlin law"),
    (dict(law="viscoelastic", kn=1e4, restitution=0.5), r"kn given directly: restitution is not used .*got restitution=0.5"),
])
def test_material_parameter_the_law_ignores_is_refused(kw, message):
    """Before: accepted and ignored (a linear material with restitution 0.5 stayed elastic)."""
    with pytest.raises(ValueError, match=message):
        steel(**kw)


def test_material_name_must_be_a_string():
    with pytest.raises(TypeError, match=r"name must be a str, got 3"):
        steel(name=3)


@pytest.mark.parametrize("mask, error, message", [
    (np.full((3, 3), 0.5), ValueError, r"stress_mask must hold bools \(or 0/1\), got 0.5"),
    (np.full((3, 3), "False"), TypeError, r"stress_mask must be an array of bools \(or 0/1\), got <U5"),
])
def test_periodic_stress_mask_must_be_bools(mask, error, message):
    """Before: ``astype(bool)`` made 0.5 and the string 'False' True (stress-controlled)."""
    s = PeriodicScene(np.eye(3) * 0.01)
    s.add_spheres([[0.005, 0.005, 0.005]], R, steel())
    with pytest.raises(error, match=message):
        stress_strain_control(s, -1e4 * np.eye(3), mask, max_steps=10)


def test_periodic_gain_and_keep_running_are_checked():
    s = PeriodicScene(np.eye(3) * 0.01)
    s.add_spheres([[0.005, 0.005, 0.005]], R, steel())
    with pytest.raises(ValueError, match=r"gain must lie in \(0, 1\], got 0.0"):
        stress_strain_control(s, -1e4 * np.eye(3), np.eye(3, dtype=bool), max_steps=10, gain=0.0)
    with pytest.raises(TypeError, match=r"keep_running must be True or False, got 'yes'"):
        stress_strain_control(s, -1e4 * np.eye(3), np.eye(3, dtype=bool), max_steps=10, keep_running="yes")
    assert s.step_count == 0


def test_dt_as_numpy_float32_is_checked_on_its_value():
    with pytest.raises(ValueError, match=r"dt must be finite and > 0 s, got -1e-07"):
        pair().step(np.float32(-1e-7))
