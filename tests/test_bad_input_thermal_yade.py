"""Bad input to the YADE-parity parts of ``thermal``: the Nusselt correlation by name,
face conditions with nothing to act on, fluid face temperatures, the temperature probe
and YADE's Hertz contact radius; refused with the offending value named."""
import math

import numpy as np
import pytest

from thermal import Fluid, ThermalParticipant
from thermal.conductance import nusselt, yade_hertz_contact_radius

pytestmark = pytest.mark.bad_input

LO, HI = np.zeros(3), np.array([8e-3, 4e-3, 4e-3])


def participant(**kw):
    """Two touching spheres along x, 2 mm from the x faces (which they do not touch)."""
    x = np.array([[3e-3, 2e-3, 2e-3], [4.98e-3, 2e-3, 2e-3]])
    return ThermalParticipant(x, 1e-3, LO, HI, density=2500.0, heat_capacity=800.0,
                              conductivity=1.0, **kw)


@pytest.mark.parametrize("bad", ["ranz", "Ranz_Marshall", None, 2])
def test_unknown_nusselt_correlation_lists_the_valid_ones(bad):
    with pytest.raises(ValueError, match=rf"nusselt must be one of 'wakao_kaguei', "
                                         rf"'ranz_marshall', 'tavassoli', got {bad!r}"):
        participant(nusselt=bad, fluid=Fluid())
    with pytest.raises(ValueError, match=rf"unknown Nusselt correlation {bad!r}; valid: "
                                         rf"'wakao_kaguei', 'ranz_marshall', 'tavassoli'"):
        nusselt(bad, 1.0, 7.0)


@pytest.mark.parametrize("porosity, error, message", [
    (None, ValueError, r"the 'tavassoli' Nusselt correlation needs the bed porosity"),
    (1.5, ValueError, r"porosity must be in \[0, 1\], got 1\.5"),
    (-0.1, ValueError, r"porosity must be in \[0, 1\], got -0\.1"),
    ("0.4", TypeError, r"porosity must be a real number, got '0\.4'"),
    (math.nan, ValueError, r"porosity must be finite"),
])
def test_tavassoli_needs_a_porosity(porosity, error, message):
    with pytest.raises(error, match=message):
        nusselt("tavassoli", 1.0, 7.0, porosity)


@pytest.mark.parametrize("setter, value, what", [
    ("set_face_temperature", 300.0, "temperature"),
    ("set_face_flux", 10.0, "heat flux"),
])
@pytest.mark.parametrize("face", ["x_lo", "x_hi"])
def test_face_condition_on_a_face_no_sphere_touches_is_refused(setter, value, what, face):
    th = participant()
    getattr(th, setter)(face, value)
    with pytest.raises(ValueError, match=rf"a {what} on face {face}, but no sphere touches "
                                         rf"{face} \(the nearest sphere, [01], is 0\.002(02)? m "
                                         rf"from it\).*nearest=True"):
        th.step(1e-3)


@pytest.mark.parametrize("setter", ["set_face_temperature", "set_face_flux"])
@pytest.mark.parametrize("bad", ["yes", 1, None, np.array([True])])
def test_nearest_must_be_a_bool(setter, bad):
    with pytest.raises(TypeError, match=rf"nearest must be True or False, got "):
        getattr(participant(), setter)("x_lo", 300.0, nearest=bad)


@pytest.mark.parametrize("bad, error, message", [
    (-1.0, ValueError, r"fluid temperature on x_lo must be > 0 K, got -1\.0"),
    (0.0, ValueError, r"fluid temperature on x_lo must be > 0 K, got 0\.0"),
    (math.nan, ValueError, r"fluid temperature on x_lo must be finite"),
    ("300", TypeError, r"fluid temperature on x_lo must be a real number \[K\], got '300'"),
])
def test_fluid_face_temperature_value_is_refused(bad, error, message):
    with pytest.raises(error, match=message):
        participant(fluid=Fluid()).set_fluid_face_temperature("x_lo", bad)


@pytest.mark.parametrize("face", ["w_lo", 6, "x"])
def test_fluid_face_temperature_face_is_refused(face):
    with pytest.raises((ValueError, TypeError), match=r"face"):
        participant(fluid=Fluid()).set_fluid_face_temperature(face, 300.0)


@pytest.mark.parametrize("face", ["x_lo", "z_hi"])
def test_fluid_face_temperature_without_network_is_refused_at_the_step(face):
    th = participant(fluid=Fluid())
    th.set_fluid_face_temperature(face, 300.0)
    with pytest.raises(ValueError, match=rf"a fluid temperature on face {face}, but no pore "
                                         rf"network is held"):
        th.step(1e-3)


@pytest.mark.parametrize("point, error, message", [
    ([1.0, 2e-3, 2e-3], ValueError, r"point \[1\.0, 0\.002, 0\.002\] m is outside the box"),
    ([math.nan, 0.0, 0.0], ValueError, r"point must be 3 finite coordinates \[m\], got \[nan"),
    ([1e-3, 1e-3], ValueError, r"point must be 3 finite coordinates \[m\], got \[0\.001, 0\.001\]"),
    (["a", 0, 0], TypeError, r"point must be a real number \[m\], got 'a'"),
    ([7.5e-3, 0.5e-3, 0.5e-3], ValueError,
     r"point \[0\.0075, 0\.0005, 0\.0005\] m lies in no sphere and no pore network is held"),
])
@pytest.mark.parametrize("probe", ["node_at", "temperature_at"])
def test_probe_point_is_refused(point, error, message, probe):
    with pytest.raises(error, match=message):
        getattr(participant(), probe)(point)


@pytest.mark.parametrize("name, bad, error, message", [
    ("normal_force", -1.0, ValueError, r"normal_force must be >= 0 N, got -1\.0"),
    ("radius_i", 0.0, ValueError, r"radius_i must be > 0 m, got 0\.0"),
    ("radius_j", "1e-3", TypeError, r"radius_j must be a real number \[m\], got '1e-3'"),
    ("young_i", -1e6, ValueError, r"young_i must be > 0 Pa, got -1000000\.0"),
    ("young_j", math.inf, ValueError, r"young_j must be finite"),
    ("poisson_i", 1.0, ValueError, r"poisson_i must be in \(-1, 1\), got 1\.0"),
    ("poisson_j", math.nan, ValueError, r"poisson_j must be in \(-1, 1\), got nan"),
])
def test_yade_hertz_contact_radius_input_is_refused(name, bad, error, message):
    kw = dict(normal_force=3e-5, radius_i=3e-3, radius_j=3e-3, young_i=1e6, young_j=1e6,
              poisson_i=0.5, poisson_j=0.5)
    kw[name] = bad
    with pytest.raises(error, match=message):
        yade_hertz_contact_radius(**kw)
