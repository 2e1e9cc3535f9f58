"""Bad input to the box servo, radius-growth compaction, the stiffness time step and the
triaxial test's new options: refused with an error naming the value.

Reference: the error contract of the project style guide (section *Errors*): a value of
the wrong type is a ``TypeError``, a value out of range or unknown a ``ValueError``; every
regex contains the parameter name and the bad value. A goal of the wrong sign names the
convention (pressure compression positive, stress tension positive); a face that is not
one of the six lists those that exist.
"""
import re

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.servo import BoxServo, face_pressures, radius_growth_compaction
from dem_core.timestep import StiffnessTimeStep
from dem_core.triaxial import triaxial_test

pytestmark = pytest.mark.bad_input

FACES = r"\('x_lo', 'x_hi', 'y_lo', 'y_hi', 'z_lo', 'z_hi'\)"


def _scene():
    s = Scene(gravity=(0, 0, 0))
    m = Material(1e7, 0.3, 2600.0, 0.3)
    s.add_spheres([[0.005, 0.005, 0.005]], 1e-3, m)
    s.add_box((0, 0, 0), (0.01, 0.01, 0.01), m)
    return s


@pytest.fixture
def servo():
    return BoxServo(_scene())


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"gain": 0.0}, ValueError, r"gain must .* got 0\.0"),
    ({"gain": 1.5}, ValueError, r"gain must lie in \(0, 1\] \(it is 1 - YADE's stressDamping\), got 1\.5"),
    ({"gain": "0.5"}, TypeError, r"gain must be a real number, got '0\.5'"),
    ({"max_strain_rate": -1.0}, ValueError, r"max_strain_rate must be .*> 0.*got -1\.0"),
    ({"max_wall_speed": 0.0}, ValueError, r"max_wall_speed must be .*> 0.*got 0\.0"),
    ({"integral_gain": 0.5}, ValueError, r"integral_gain must lie in \[0, 0\.2\], got 0\.5"),
    ({"stiffness_every": 0}, ValueError, r"stiffness_every .*0"),
    ({"servo_every": 2.5}, TypeError, r"servo_every .*2\.5"),
    ({"box": 3}, ValueError, r"no box 3"),
])
def test_box_servo_settings(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        BoxServo(_scene(), **kwargs)


@pytest.mark.parametrize("where, value, match", [
    ("x", -1e4, r"pressure goal of 'x' is -10000 Pa: names with 'pressure' are compression positive.*"
                r"e\.g\. 10000 Pa"),
    ("z_hi", 0.0, r"pressure goal of 'z_hi' is 0 Pa: names with 'pressure' are compression positive"),
    ("y", float("nan"), r"pressure must be finite, got nan"),
])
def test_pressure_goal_of_the_wrong_sign_names_the_convention(servo, where, value, match):
    with pytest.raises(ValueError, match=match):
        servo.set_pressure(where, value)


@pytest.mark.parametrize("where, value", [("x", 1e4), ("z_lo", 0.0), (2, 5.0)])
def test_stress_goal_of_the_wrong_sign_names_the_convention(servo, where, value):
    with pytest.raises(ValueError, match=rf"target stress of '[xyz_lohi]+' is {value:g} Pa: .*tension positive"):
        servo.set_stress(where, value)


@pytest.mark.parametrize("method", ["set_pressure", "fix", "release"])
@pytest.mark.parametrize("bad", ["top", "X_LO", "xy"])
def test_bad_face_lists_the_faces(servo, method, bad):
    args = (bad, 1e4) if method == "set_pressure" else (bad,)
    with pytest.raises(ValueError, match=rf"where must be an axis \('x', 'y', 'z'\) or a face {FACES}, "
                                         rf"got {re.escape(repr(bad))}"):
        getattr(servo, method)(*args)


@pytest.mark.parametrize("bad, exc", [(1.0, TypeError), (None, TypeError), (["x"], TypeError)])
def test_bad_face_type(servo, bad, exc):
    with pytest.raises(exc, match=rf"where must be an axis name .* or a face name .*got {re.escape(repr(bad))}"):
        servo.set_pressure(bad, 1e4)


@pytest.mark.parametrize("bad, exc", [("x", ValueError), ("top", ValueError), (6, ValueError), (1.5, TypeError)])
def test_pressure_reading_of_a_bad_face(servo, bad, exc):
    with pytest.raises(exc, match=rf"face must be one of {FACES} or an integer 0\.\.5, got {re.escape(repr(bad))}"):
        servo.pressure(bad)


@pytest.mark.parametrize("kwargs, match", [
    ({}, r"give exactly one of strain and time, got strain=None, time=None"),
    ({"strain": 0.01, "time": 1.0}, r"give exactly one of strain and time, got strain=0\.01, time=1\.0"),
    ({"strain": -0.01}, r"strain must be .*> 0.*got -0\.01"),
    ({"time": 0.0}, r"time must be .*> 0.*got 0\.0"),
])
def test_bad_rate_ramp(servo, kwargs, match):
    servo.set_strain_rate("z", -0.1)
    with pytest.raises(ValueError, match=match):
        servo.set_rate_ramp("z", **kwargs)


def test_rate_ramp_needs_a_strain_axis_and_a_rate(servo):
    servo.set_pressure("x", 1e4)
    with pytest.raises(ValueError, match=r"axis 'x' is stress-controlled; set_strain_rate first"):
        servo.set_rate_ramp("x", time=1.0)
    with pytest.raises(ValueError, match=r"the strain rate of axis 'y' is 0"):
        servo.set_rate_ramp("y", strain=0.01)


@pytest.mark.parametrize("mask, goals, exc, match", [
    (8, [1e4, 1e4, 1e4], ValueError, r"stress_mask .*8"),
    ([True, False], [1e4, 1e4, 1e4], ValueError, r"stress_mask must be an int 0\.\.7 or three bools, got \[True, False\]"),
    (7, [1e4, 1e4], ValueError, r"goals must hold three values \(one per axis\), got shape \(2,\)"),
    (7, [1e4, -1e4, 1e4], ValueError, r"pressure goal of 'y' is -10000 Pa: .*compression positive"),
    (["yes", False, True], [1e4, 0.0, 1e4], TypeError, r"stress_mask\[0\] .*'yes'"),
])
def test_bad_stress_mask(servo, mask, goals, exc, match):
    with pytest.raises(exc, match=match):
        servo.set_mask(mask, goals)


@pytest.mark.parametrize("axis, rate, exc, match", [
    ("w", -0.1, ValueError, r"axis must be 'x', 'y', 'z' or an integer 0, 1, 2, got 'w'"),
    ("x", float("nan"), ValueError, r"strain rate must be finite, got nan"),
])
def test_bad_strain_rate(servo, axis, rate, exc, match):
    with pytest.raises(exc, match=match):
        servo.set_strain_rate(axis, rate)


def test_face_pressures_bad_box():
    with pytest.raises(ValueError, match=r"no box 1; the scene has 1 box\(es\)"):
        face_pressures(_scene(), box=1)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"pressure": -1e4}, ValueError, r"pressure must be finite and > 0 Pa \(compression positive\), got -10000"),
    ({"max_multiplier": 0.9}, ValueError, r"max_multiplier must lie in \(1, 2\], got 0\.9"),
    ({"final_max_multiplier": 1.0}, ValueError, r"final_max_multiplier must lie in \(1, 2\], got 1\.0"),
    ({"interval": 0}, ValueError, r"interval .*0"),
    ({"tolerance": 1.5}, ValueError, r"tolerance is relative and must lie in \(0, 1\), got 1\.5"),
    ({"max_steps": 0}, ValueError, r"max_steps .*0"),
    ({"box": 2}, ValueError, r"no box 2"),
])
def test_bad_radius_growth_compaction(kwargs, exc, match):
    args = {"pressure": 1e4, "max_steps": 10, **kwargs}
    with pytest.raises(exc, match=match):
        radius_growth_compaction(_scene(), args.pop("pressure"), **args)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"safety": 0.0}, ValueError, r"safety must lie in \(0, 1\], got 0\.0"),
    ({"safety": 1.2}, ValueError, r"safety must lie in \(0, 1\], got 1\.2"),
    ({"interval": 0}, ValueError, r"interval .*0"),
    ({"max_growth": 0.9}, ValueError, r"max_growth must be finite and >= 1, got 0\.9"),
    ({"safety": "0.8"}, TypeError, r"safety must be a real number, got '0\.8'"),
])
def test_bad_stiffness_time_step(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        StiffnessTimeStep(**kwargs)


def test_stiffness_time_step_refuses_a_step_above_its_estimate():
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres([[0, 0, 0], [2e-3 - 1e-7, 0, 0]], 1e-3, Material(1e8, 0.3, 2600.0, 0.0))
    s.time_stepper = StiffnessTimeStep()
    bad = 1.5 * s.critical_dt()
    with pytest.raises(ValueError, match=rf"dt = {bad:.4g} s is above the critical time step"):
        s.run(1, dt=bad)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"ramp_strain": -0.01}, ValueError, r"ramp_strain must be .*> 0.*got -0\.01"),
    ({"ramp_time": 0.0}, ValueError, r"ramp_time must be .*> 0.*got 0\.0"),
    ({"ramp_strain": 0.01, "ramp_time": 1.0}, ValueError,
     r"give at most one of ramp_strain and ramp_time, got ramp_strain=0\.01, ramp_time=1\.0"),
    ({"zero_velocities": "yes"}, TypeError, r"zero_velocities .*'yes'"),
    ({"gain": 2.0}, ValueError, r"gain must lie in \(0, 1\] \(it is 1 - YADE's stressDamping\), got 2\.0"),
])
def test_bad_triaxial_options(kwargs, exc, match):
    s = _scene()
    steps = s.step_count
    with pytest.raises(exc, match=match):
        triaxial_test(s, 1e4, **kwargs)
    assert s.step_count == steps and np.all(s.walls.velocity == 0.0)
