"""Bad input to the capillary bridges of a scene: clear errors naming the parameter and the value."""
import math

import pytest

from dem_core import CapillaryParameters, Material, Scene
from dem_core.cell import PeriodicScene

pytestmark = pytest.mark.bad_input

R = 1e-3
MAT = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.3)


def scene(**kwargs):
    s = Scene(gravity=(0.0, 0.0, 0.0), **kwargs)
    s.add_spheres([[0.0, 0.0, 0.0], [2 * R, 0.0, 0.0]], R, MAT)
    return s


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(surface_tension=-0.072), ValueError, r"surface_tension.*-0\.072"),
    (dict(surface_tension=0.0), ValueError, r"surface_tension.*0"),
    (dict(surface_tension="water"), TypeError, r"surface_tension.*water"),
    (dict(contact_angle=-0.1), ValueError, r"contact_angle.*-0\.1"),
    (dict(contact_angle=math.pi / 2), ValueError, r"contact_angle.*1\.57.*90 degrees"),
    (dict(contact_angle=2.0), ValueError, r"contact_angle.*2\.0"),
    (dict(model="kelvin"), ValueError, r"model 'kelvin'.*laplace_young, willett, rabinovich"),
    (dict(model=3), TypeError, r"model.*3"),
    (dict(mode="film"), ValueError, r"mode 'film'.*suction, volume"),
    (dict(mode="suction", suction=None), ValueError, r"suction is required.*suction=None"),
    (dict(mode="suction", suction=-5.0), ValueError, r"suction.*-5\.0"),
    (dict(mode="volume", liquid_volume=None), ValueError, r"liquid_volume is required.*None"),
    (dict(mode="volume", liquid_volume=-1e-12), ValueError, r"liquid_volume.*-1e-12"),
    (dict(mode="volume", liquid_volume=1e-12, film_volume=-1.0), ValueError, r"film_volume.*-1\.0"),
])
def test_bad_parameters(kwargs, error, match):
    args = dict(surface_tension=0.072, model="willett", mode="suction", suction=1000.0)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        CapillaryParameters(**args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(mode="volume", liquid_volume=1.0), r"liquid_volume 1\.0 m\^3 cannot form a willett bridge"),
    (dict(mode="volume", liquid_volume=1e-40), r"liquid_volume 1e-40 m\^3 cannot form"),
    (dict(mode="suction", suction=1e-3), r"suction 0\.001 Pa cannot form a willett bridge"),
])
def test_liquid_that_cannot_form_a_bridge(kwargs, match):
    p = CapillaryParameters(0.072, model="willett", **kwargs)
    with pytest.raises(ValueError, match=match):
        scene().add_capillary(p)


def test_set_suction_checks():
    s = scene()
    with pytest.raises(ValueError, match="no capillary bridges"):
        s.set_suction(1000.0)
    s.add_capillary(CapillaryParameters(0.072, model="willett", mode="volume", liquid_volume=1e-11))
    with pytest.raises(ValueError, match="set_suction needs mode 'suction'.*'volume'"):
        s.set_suction(1000.0)
    t = scene()
    t.add_capillary(CapillaryParameters(0.072, model="willett", suction=1000.0))
    with pytest.raises(ValueError, match=r"suction.*-1\.0"):
        t.set_suction(-1.0)
    with pytest.raises(ValueError, match=r"suction 1e-06 Pa cannot form"):
        t.set_suction(1e-6)


def test_scenes_and_arguments_refused():
    p = CapillaryParameters(0.072, model="willett", suction=1000.0)
    with pytest.raises(TypeError, match="parameters must be a dem_core.CapillaryParameters, got dict"):
        scene().add_capillary({"surface_tension": 0.072})
    with pytest.raises(ValueError, match="energy tracking"):
        scene(track_energy=True).add_capillary(p)
    with pytest.raises(ValueError, match="PeriodicScene"):
        PeriodicScene([0.01, 0.01, 0.01]).add_capillary(p)
    with pytest.raises(ValueError, match="no spheres"):
        Scene().add_capillary(p)
    s = scene()
    with pytest.raises(ValueError, match=r"particle index out of range 0..1: \[5\]"):
        s.add_capillary(p, ids=[5])
    s.add_capillary(p)
    with pytest.raises(ValueError, match="one set of capillary parameters per scene"):
        s.add_capillary(CapillaryParameters(0.05, model="willett", suction=1000.0))
    s.track_energy = True
    with pytest.raises(ValueError, match="energy tracking does not include the work of capillary bridges"):
        s.step(1e-7)
