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


# -- YADE's Hertz variant by name: the contact radius from the DEM's normal forces --------
HERTZ = dict(contacts="exchange", contact_model="contact_cylinder_undeformed",
             contact_radius="yade_hertz_force", young=1e6, poisson=0.5)


def hertz_participant(**kw):
    return participant(**{**HERTZ, **kw})


@pytest.mark.parametrize("kw, message", [
    (dict(contacts="detect"), r"contact_radius='yade_hertz_force' takes the contact radius "
                              r"from the contact normal force.*contacts='exchange'.*"
                              r"thermal\.routes_with_dem\(\.\.\., normal_force=True\)"),
    (dict(young=None), r"contact_radius='yade_hertz_force' needs the elastic moduli of the "
                       r"solid: give young \("),
    (dict(young=None, poisson=None), r"give young and poisson"),
    (dict(poisson=None), r"give poisson \("),
])
def test_force_radius_without_what_it_needs_is_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        hertz_participant(**kw)


@pytest.mark.parametrize("name, bad, error, message", [
    ("young", 0.0, ValueError, r"young must be > 0 Pa, got 0\.0"),
    ("young", [1e6, -1e6], ValueError, r"young must be > 0 Pa, got -1000000\.0"),
    ("young", "1e6", TypeError, r"young must be a real number \[Pa\], got '1e6'"),
    ("young", [1e6, 1e6, 1e6], ValueError, r"young"),
    ("poisson", 0.6, ValueError, r"poisson must be in \(-1, 0\.5\], got 0\.6"),
    ("poisson", -1.0, ValueError, r"poisson must be in \(-1, 0\.5\], got -1\.0"),
    ("poisson", math.nan, ValueError, r"poisson must be in \(-1, 0\.5\], got nan"),
    ("poisson", "0.3", TypeError, r"poisson must be a real number, got '0\.3'"),
])
def test_elastic_moduli_are_checked(name, bad, error, message):
    with pytest.raises(error, match=message):
        hertz_participant(**{name: bad})


def _written(th, pairs=((0, 1),), overlap=(2e-5,), force=None):
    th.exchange.write("contact_pairs", np.array(pairs, dtype=np.int64).reshape(-1, 2))
    th.exchange.write("contact_overlap", np.array(overlap, dtype=np.float64))
    if force is not None:
        th.exchange.write("contact_normal_force", np.array(force, dtype=np.float64))
    return th


def test_step_without_normal_forces_names_the_field_and_the_route():
    th = _written(hertz_participant())
    with pytest.raises(ValueError, match=r"contact_normal_force was not written into the "
                                         r"exchange: route the DEM's contact_normal_force.*"
                                         r"thermal\.routes_with_dem\(\.\.\., normal_force=True\)"):
        th.step(1e-3)


@pytest.mark.parametrize("force, message", [
    ([-1e-3], r"field 'contact_normal_force' is a force magnitude and must be >= 0 N, got "
              r"-0\.001"),
    ([math.nan], r"field 'contact_normal_force' has a non-finite value"),
])
def test_bad_normal_force_is_refused(force, message):
    th = hertz_participant()
    with pytest.raises(ValueError, match=message):
        th.exchange.write("contact_normal_force", np.array(force))


@pytest.mark.parametrize("force", [[], [1e-3, 1e-3]])
def test_normal_forces_of_another_state_are_refused(force):
    th = _written(hertz_participant(), force=force)
    with pytest.raises(ValueError, match=rf"contact_pairs has 1 rows but contact_normal_force "
                                         rf"{len(force)}: write the contact fields of one state "
                                         rf"together"):
        th.step(1e-3)


def test_force_radius_is_refused_by_the_overlap_function():
    from thermal.conductance import contact_radius
    with pytest.raises(ValueError, match=r"contact radius model 'yade_hertz_force' takes the "
                                         r"radius from the contact normal force.*"
                                         r"yade_hertz_contact_radius"):
        contact_radius(1e-8, 3e-3, 3e-3, model="yade_hertz_force")


@pytest.mark.parametrize("bad", ["hertz_force", "yade_hertz", None])
def test_unknown_radius_model_lists_the_force_one(bad):
    with pytest.raises(ValueError, match=rf"contact_radius must be one of 'intersection', "
                                         rf"'hertz', 'yade_hertz_force'.*got {bad!r}"):
        participant(contact_radius=bad)


@pytest.mark.parametrize("kw, error, message", [
    (dict(normal_force=1), TypeError, r"normal_force must be True or False, got 1"),
    (dict(normal_force="yes"), TypeError, r"normal_force must be True or False, got 'yes'"),
    (dict(normal_force=True, contacts=False), ValueError,
     r"normal_force=True needs contacts=True"),
])
def test_normal_force_route_option_is_checked(kw, error, message):
    from thermal import routes_with_dem
    with pytest.raises(error, match=message):
        routes_with_dem(**kw)
