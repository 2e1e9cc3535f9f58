"""The shared input checks (:mod:`coupling.checks`) that every package's API uses.

Reference: the error contract of the project style guide (section *Errors*): a
``TypeError`` for an unusable type, a ``ValueError`` for a value out of range,
the message naming the parameter and showing the value; NumPy would silently
read ``"3"`` as 3.0, ``True`` as 1.0, ``None`` as NaN and drop an imaginary
part. Both message styles are checked: explained (the default, DEM) and terse
(``repr`` and type name, flow and thermal). The packages' own bad-input tests
check the same functions through their public calls.
"""
import math
import re
from fractions import Fraction

import numpy as np
import pytest

from coupling import checks

pytestmark = pytest.mark.bad_input

NOT_NUMBERS = [("0.3", "a string"), (True, "a bool"), (np.True_, "a bool"), (0.3 + 0j, "a complex number"),
               (np.complex64(1), "a complex number"), (None, "None"), ([0.3], "a list")]


@pytest.mark.parametrize("bad, why", NOT_NUMBERS, ids=[repr(b) for b, _ in NOT_NUMBERS])
def test_real_scalar_refuses_what_is_not_a_number(bad, why):
    with pytest.raises(TypeError, match=rf"^young must be a real number, got .*{re.escape(why)}"):
        checks.real_scalar("young", bad, lo=0.0, unit="Pa")
    with pytest.raises(TypeError, match=rf"^young must be a real number \[Pa\], got {re.escape(repr(bad))} \("):
        checks.real_scalar("young", bad, lo=0.0, unit="Pa", terse=True)


@pytest.mark.parametrize("good", [0.3, 3, np.float32(0.25), np.int8(2), Fraction(1, 4), np.array(0.5)],
                         ids=["float", "int", "float32", "int8", "Fraction", "0-d array"])
def test_real_scalar_accepts_real_numbers_as_float(good):
    x = checks.real_scalar("x", good)
    assert type(x) is float and x == float(np.asarray(good))


@pytest.mark.parametrize("bad, kw, message", [
    (math.nan, {}, r"x must be finite, got nan"),
    (math.inf, {}, r"x must be finite, got inf"),
    (-1.0, dict(lo=0.0, lo_open=True, unit="m"), r"x must be finite and > 0 m, got -1\.0"),
    (0.0, dict(lo=0.0, lo_open=True), r"x must be finite and > 0, got 0\.0"),
    (1.5, dict(lo=0.0, hi=1.0), r"x must lie in \[0, 1\], got 1\.5"),
    (np.float32(0.7), dict(lo=-1.0, hi=0.5, lo_open=True), r"x must lie in \(-1, 0\.5\], got 0\.7$"),
])
def test_real_scalar_range_names_interval_and_value(bad, kw, message):
    with pytest.raises(ValueError, match=message):
        checks.real_scalar("x", bad, **kw)


def test_terse_range_message_shows_the_repr():
    with pytest.raises(ValueError, match=r"^dt must be finite and > 0 s, got np\.float64\(-1\.0\)$"):
        checks.real_scalar("dt", np.float64(-1.0), lo=0.0, lo_open=True, unit="s", terse=True)


ARRAYS = [(["1", "2"], "string", "strings", "'1'"), ([True, False], "bool", "bools", "True"),
          (np.array([1j, 0]), "complex", "complex numbers", "1j"), ([1.0, None], None, None, "None"),
          ([[1.0, 2.0], [3.0]], None, None, None)]


@pytest.mark.parametrize("values, what, kinds, first", ARRAYS, ids=["strings", "bools", "complex", "None", "ragged"])
def test_real_array_refuses_non_numbers_naming_the_first(values, what, kinds, first):
    with pytest.raises(TypeError, match=r"^centers must be (real numbers|an array of real numbers)") as info:
        checks.real_array("centers", values)
    if what:
        assert f"got {what} values (e.g. {first}" in str(info.value)
    with pytest.raises(TypeError, match=r"^centers must (hold real numbers|be an array of real numbers)") as info:
        checks.real_array("centers", values, terse=True)
    if kinds:
        assert f"got {kinds} (first value {first})" in str(info.value)
    with pytest.raises(checks.NotReal):
        checks.as_float_array(values)


def test_real_array_finite_names_the_index():
    with pytest.raises(ValueError, match=r"^p must be finite, got inf at index \(1, 0\)$"):
        checks.real_array("p", [[0.0, 1.0], [math.inf, 2.0]], finite=True)
    np.testing.assert_array_equal(checks.real_array("p", [[0, 1]], finite=True), [[0.0, 1.0]])


def test_as_float_array_keeps_a_float64_array_and_reads_fractions():
    a = np.zeros(3)
    assert checks.as_float_array(a) is a
    np.testing.assert_array_equal(checks.as_float_array([Fraction(1, 2), 2]), [0.5, 2.0])


@pytest.mark.parametrize("bad, allow_zero, message", [
    ([1.0, 0.0], False, r"radius must be > 0 m, got 0\.0"),
    ([1.0, -2.0], True, r"radius must be >= 0 m, got -2\.0"),
    ([1.0, math.nan], True, r"radius must be finite, got nan")])
def test_positive_array_names_the_first_bad_value(bad, allow_zero, message):
    with pytest.raises(ValueError, match=message):
        checks.positive_array("radius", bad, "m", allow_zero=allow_zero)


@pytest.mark.parametrize("bad, error, message", [
    (1.9, TypeError, r"n_steps must be an integer, got 1\.9 \(not a whole number\)"),
    ("3", TypeError, r"n_steps must be an integer, got '3' \(a string"),
    (True, TypeError, r"n_steps must be an integer, got True \(a bool\)"),
    (0, ValueError, r"n_steps must be >= 1, got 0")])
def test_integer_refuses_fractions_strings_bools_and_range(bad, error, message):
    with pytest.raises(error, match=message):
        checks.integer("n_steps", bad, lo=1)
    assert checks.integer("n_steps", 1e6, lo=1) == 1_000_000


@pytest.mark.parametrize("bad, error, message", [
    ([1.7, 0.0], TypeError, r"edges must be integer indices, got dtype float64 \(first value 1\.7\)"),
    ([True], TypeError, r"edges must be integer indices, got dtype bool \(first value True\)")])
def test_integer_array_refuses_floats_and_bools(bad, error, message):
    with pytest.raises(error, match=message):
        checks.integer_array("edges", bad)
    assert checks.integer_array("edges", []).dtype == np.int64


def test_option_broadcast_and_flag():
    with pytest.raises(ValueError, match=r"scheme must be one of 'explicit', 'implicit', got 'euler'"):
        checks.option("scheme", "euler", ("explicit", "implicit"))
    with pytest.raises(ValueError, match=r"density must be a scalar or have shape \(3,\), got \(2,\)"):
        checks.broadcast("density", np.ones(2), 3)
    with pytest.raises(TypeError, match=r"progress must be True or False, got 'yes'"):
        checks.flag("progress", "yes")
    assert checks.broadcast("density", 2.0, 3).tolist() == [2.0, 2.0, 2.0]


def test_every_package_uses_the_shared_checks():
    """One implementation: the packages' check modules hand out the shared functions."""
    import dem_core._checks
    import flow._checks
    import thermal._checks

    for fn in ("real_scalar", "integer", "flag", "real_array", "index_array", "show"):
        assert getattr(dem_core._checks, fn) is getattr(checks, fn)
    assert thermal._checks.option is checks.option and thermal._checks.broadcast is checks.broadcast
    for bad in (-1.0, "1", math.nan):
        with pytest.raises((TypeError, ValueError)) as by_flow:
            flow._checks.real_number(bad, "x", "Pa", positive=True)
        with pytest.raises((TypeError, ValueError)) as shared:
            checks.real_scalar("x", bad, lo=0.0, lo_open=True, unit="Pa", terse=True)
        assert str(by_flow.value) == str(shared.value)
