"""Bad input to the conductance model registry (``thermal.models``) and to the
functions that take a model name: refused with the offending value named."""
import numpy as np
import pytest

from coupling._jit import njit
from thermal import ThermalParticipant, contact_conductance, contact_radius, models

pytestmark = pytest.mark.bad_input


@njit
def _pipe_again(ks, a2, d, inv_d, ri, rj):
    return ks * a2 * inv_d


def _plain(ks, a2, d, inv_d, ri, rj):
    return ks * a2 * inv_d


@pytest.mark.parametrize("call, error, message", [
    (lambda: models.get("pipes"), ValueError,
     r"unknown contact conductance model 'pipes'; registered: 'sphere_prism', 'contact_prism', "
     r"'contact_cylinder_undeformed', 'contact_cylinder', 'disc_spreading'"),
    (lambda: models.get(None), ValueError, r"unknown contact conductance model None"),
    (lambda: models.get_radius("exact"), ValueError,
     r"unknown contact radius model 'exact'; registered: 'intersection', 'hertz'"),
    (lambda: contact_conductance([1e-4], [2e-3], [1.0], [1.0], model="pipes"), ValueError,
     r"unknown contact conductance model 'pipes'; registered: 'sphere_prism'"),
    (lambda: contact_radius([1e-5], [1e-3], [1e-3], model="exact"), ValueError,
     r"unknown contact radius model 'exact'"),
    (lambda: models.register("pipe"), TypeError,
     r"must be a thermal.models.ConductanceModel, got str"),
    (lambda: models.register(models.RadiusModel("r", _pipe_again)), TypeError,
     r"must be a thermal.models.ConductanceModel, got RadiusModel"),
    (lambda: models.register(models.ConductanceModel("sphere_prism", _pipe_again)), ValueError,
     r"contact conductance model named 'sphere_prism' is already registered"),
    (lambda: models.ConductanceModel("plain", _plain), TypeError,
     r"'plain': conductance must be an @njit function, got function"),
    (lambda: models.ConductanceModel("", _pipe_again), TypeError,
     r"name must be a non-empty str, got ''"),
    (lambda: models.RadiusModel(3, _pipe_again), TypeError,
     r"name must be a non-empty str, got 3"),
], ids=["get", "get_none", "get_radius", "conductance", "radius", "register_str",
        "register_radius_model", "register_taken_name", "plain_function", "empty_name",
        "int_name"])
def test_registry_refuses(call, error, message):
    with pytest.raises(error, match=message):
        call()


@pytest.mark.parametrize("name, bad", [("contact_model", "pipes"), ("contact_radius", "exact")])
def test_participant_lists_registered_models(name, bad):
    x = np.array([[1e-3, 1e-3, 1e-3], [2.9e-3, 1e-3, 1e-3]])
    with pytest.raises(ValueError, match=rf"{name} must be one of '.*', got '{bad}'"):
        ThermalParticipant(x, 1e-3, [0, 0, 0], [4e-3, 2e-3, 2e-3], density=2500.0,
                           heat_capacity=800.0, conductivity=1.0, **{name: bad})


@pytest.mark.parametrize("call, message", [
    (lambda: models.unregister("pipes"), r"unknown contact conductance model 'pipes'"),
    (lambda: models.unregister_radius("exact"), r"unknown contact radius model 'exact'"),
], ids=["unregister", "unregister_radius"])
def test_unregister_refuses_unknown_names(call, message):
    with pytest.raises(ValueError, match=message):
        call()
