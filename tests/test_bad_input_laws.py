"""Bad input to the contact-law registry (:mod:`dem_core.laws`) and to the law
parameters of a :class:`~dem_core.Material`: refused with an error naming the
value.

Reference: the error contract of the project style guide (section *Errors*): a
value of the wrong type is a ``TypeError``, a value out of range or unknown a
``ValueError``; every regex contains the parameter name and the bad value.
"""
import dataclasses

import pytest

from dem_core import Material, laws

pytestmark = pytest.mark.bad_input

LINEAR = laws.get("linear")


def _steel(**kw):
    return Material(young=2e11, poisson=0.3, density=7800.0, friction=0.3, **kw)


@pytest.mark.parametrize("name", ["hooke", "", "Linear"])
def test_unknown_law_lists_the_registered_laws(name):
    with pytest.raises(ValueError, match=rf"unknown contact law {name!r}; choose one of \[.*'linear'.*\]"):
        _steel(law=name)


@pytest.mark.parametrize("law, message", [
    (object(), r"law must be a dem_core.laws.ContactLaw, got object"),
    (dataclasses.replace(LINEAR, name="bad_kernels", kernels=(1, 2, 3)),
     r"kernels of the bad_kernels law must be a dem_core.laws.LawKernels, got tuple"),
])
def test_register_refuses_what_is_not_a_law(law, message):
    with pytest.raises(TypeError, match=message):
        laws.register(law)


@pytest.mark.parametrize("law, message", [
    (dataclasses.replace(LINEAR), r"a contact law named 'linear' is already registered"),
    (dataclasses.replace(LINEAR, name=""), r"a contact law needs a non-empty str name, got ''"),
    (dataclasses.replace(LINEAR, name="too_wide", columns=tuple("abcdefgh")),
     r"the too_wide law has 8 columns; at most 7"),
])
def test_register_refuses_bad_names_and_columns(law, message):
    with pytest.raises(ValueError, match=message):
        laws.register(law)
    assert laws.get("linear") is LINEAR


@pytest.mark.parametrize("kw, error, message", [
    (dict(law_parameters={"kn": 1.0}), ValueError,
     r"law_parameters\['kn'\] is not a parameter of the linear law .*got 1.0"),
    (dict(law_parameters={"kn": "1"}), TypeError, r"law_parameters\['kn'\]"),
    (dict(law_parameters={1: 1.0}), TypeError, r"law_parameters keys must be str, got 1"),
    (dict(law_parameters=3.0), TypeError, r"law_parameters must be a mapping of str to float, got 3.0"),
])
def test_bad_law_parameters_are_refused(kw, error, message):
    with pytest.raises(error, match=message):
        _steel(**kw)
