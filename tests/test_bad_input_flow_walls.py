"""Bad input of the wall, flow-box, clamping and conductance-model options of flow:
names that do not exist list the valid ones, values name the parameter."""
import math
import re

import numpy as np
import pytest

from flow import FlowParticipant, PoreNetwork, permeability
from flow.conductance import (clamp_conductance, homogeneous_conductance, wall_hydraulic_radius,
                              yade_global_conductance)
from flow.triangulation import flow_box, regular_triangulation

pytestmark = pytest.mark.bad_input

LO, HI = np.zeros(3), np.full(3, 4e-3)


@pytest.fixture(scope="module")
def tri():
    """A jittered 4 x 4 x 4 simple-cubic packing of touching spheres (legitimate)."""
    a = 1e-3
    g = (np.arange(4) + 0.5) * a
    centers = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    centers += np.random.default_rng(3).uniform(-0.03 * a, 0.03 * a, centers.shape)
    return regular_triangulation(centers, np.full(len(centers), 0.5 * a), LO, HI)


def shown(value):
    return re.escape(repr(value))


@pytest.mark.parametrize("option, value", [
    ("wall_throats", "slip"), ("wall_throats", "YADE_SLIP"), ("wall_throats", 1),
    ("conductance_model", "darcy"), ("conductance_model", None),
    ("clamp_reference", "globalK"), ("clamp_reference", 0.5),
    ("hydraulic_radius", "yade"),
])
def test_unknown_model_names_list_the_valid_ones(tri, option, value):
    valid = {"wall_throats": "'symmetry', 'yade_slip', 'no_slip'",
             "conductance_model": "'poiseuille', 'homogeneous'",
             "clamp_reference": "'mean', 'yade_global'",
             "hydraulic_radius": "'volume', 'voronoi_edge', 'area'"}[option]
    with pytest.raises(ValueError, match=rf"{option} must be one of {re.escape(valid)}; "
                                         rf"got {shown(value)}"):
        PoreNetwork(tri, **{option: value})


@pytest.mark.parametrize("faces, error", [
    ("top", ValueError), (("x_lo", 7), ValueError), ((1.5,), TypeError), ((None,), TypeError),
])
def test_open_faces_must_be_faces(tri, faces, error):
    bad = faces if isinstance(faces, str) else [f for f in faces if f not in ("x_lo",)][0]
    with pytest.raises(error, match=rf"face must be one of .*x_lo.*z_hi.* got {shown(bad)}"):
        PoreNetwork(tri, wall_throats="no_slip", open_faces=faces)


@pytest.mark.parametrize("value, error", [
    (None, ValueError), (-1e-6, ValueError), (0.0, ValueError), (math.nan, ValueError),
    (math.inf, ValueError), (True, TypeError), ("1e-6", TypeError),
])
def test_homogeneous_conductivity_must_be_positive_and_finite(tri, value, error):
    shown_value = re.escape(str(value)) if error is ValueError else shown(value)
    match = "needs conductivity" if value is None else rf"conductivity.*{shown_value}"
    with pytest.raises(error, match=match):
        PoreNetwork(tri, conductance_model="homogeneous", conductivity=value)


def test_open_faces_must_be_iterable(tri):
    with pytest.raises(TypeError, match=r"open_faces must be an iterable of faces x_lo, .* "
                                        r"got 1\.5"):
        PoreNetwork(tri, wall_throats="no_slip", open_faces=1.5)


def test_conductivity_without_the_homogeneous_model_is_refused(tri):
    with pytest.raises(ValueError, match=r"conductivity=1e-06 is only used with "
                                         r"conductance_model='homogeneous'"):
        PoreNetwork(tri, conductivity=1e-6)


@pytest.mark.parametrize("treatment", ["yade_slip", "no_slip"])
def test_area_hydraulic_radius_takes_no_wall_treatment(tri, treatment):
    with pytest.raises(ValueError, match=rf"wall_throats='{treatment}' needs "
                                         r"hydraulic_radius='volume'"):
        PoreNetwork(tri, hydraulic_radius="area", wall_throats=treatment)


@pytest.mark.parametrize("value", [1, "yes", None, np.array([True])])
def test_cap_at_mean_must_be_a_bool(tri, value):
    with pytest.raises(TypeError, match=rf"cap_at_mean must be True or False, got "
                                        rf"{re.escape(repr(value))}"):
        PoreNetwork(tri, cap_at_mean=value)


@pytest.mark.parametrize("value, error, match", [
    (0.0, ValueError, r"reference .*0\.0"), (-1.0, ValueError, r"reference .*-1\.0"),
    (math.nan, ValueError, r"reference .*nan"), (True, TypeError, r"reference .*True"),
])
def test_clamp_reference_value_must_be_positive(value, error, match):
    with pytest.raises(error, match=match):
        clamp_conductance(np.ones(3), min_ratio=0.1, reference=value)


def test_yade_global_conductance_needs_solid_surface():
    with pytest.raises(ValueError, match=r"needs throats with solid surface, got 2 throats "
                                         r"and a total surface of 0\.0 m²"):
        yade_global_conductance(np.ones(2), np.ones(2), np.zeros(2), 1e-3)


@pytest.mark.parametrize("name, value, error", [
    ("viscosity", 0.0, ValueError), ("viscosity", True, TypeError),
    ("permeability_factor", -1.0, ValueError),
])
def test_yade_global_conductance_checks_its_scalars(name, value, error):
    kwargs = dict(viscosity=1e-3, permeability_factor=1.0)
    kwargs[name] = value
    mu = kwargs.pop("viscosity")
    with pytest.raises(error, match=rf"{name}.*{shown(value) if error is TypeError else ''}"):
        yade_global_conductance(np.ones(2), np.ones(2), np.ones(2), mu, **kwargs)


def test_wall_hydraulic_radius_unknown_treatment_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"wall_throats must be one of 'symmetry', 'yade_slip', "
                                         r"'no_slip'; got 'mirror'"):
        wall_hydraulic_radius(np.ones(1), np.ones(1), np.zeros((1, 6)), np.zeros(1, int), "mirror")


@pytest.mark.parametrize("value, error", [(0.0, ValueError), (math.inf, ValueError),
                                          ("2", TypeError)])
def test_homogeneous_conductance_checks_conductivity(value, error):
    with pytest.raises(error, match="conductivity"):
        homogeneous_conductance(np.ones(2), np.ones(2), value)


@pytest.mark.parametrize("value, error, match", [
    ("x_low", ValueError, r"face must be one of .* got 'x_low'"),
    (6, ValueError, r"face must be one of .* got 6"),
    ((0, 2.5), TypeError, r"face must be one of .* got 2\.5"),
    (1.0, TypeError, r"box_at_spheres must be True, False or an iterable of faces .* got 1\.0"),
])
def test_box_at_spheres_must_name_faces(tri, value, error, match):
    c, r = tri.centers, tri.radii
    with pytest.raises(error, match=match):
        flow_box(c, r, LO, HI, value)
    with pytest.raises(error, match=match):
        permeability(c, r, LO, HI, box_at_spheres=value)
    with pytest.raises(error, match=match):
        FlowParticipant(c, r, LO, HI, box_at_spheres=value)
