"""Input checks of the thermal package's constructors and setters.

The number checks are :mod:`coupling.checks` (shared by every package), in
its terse style: a refused value is shown by its ``repr`` and type name and
the unit in brackets (``temperature must be a real number [K], got '300'
(str)``). What is thermal's own: one value per particle, the positive and
fractional parameters of the participant.
"""

from __future__ import annotations

from coupling import checks
from coupling.checks import broadcast, option  # noqa: F401  (used by the participant)


def as_real(name, value, unit=""):
    """``value`` as a float64 array of real numbers (:func:`coupling.checks.as_float_array`).

    Raises
    ------
    TypeError
        ``value`` holds something else than real numbers (strings, bytes,
        booleans, complex numbers, ``None``); the message names ``name`` and
        the first offending element.
    """
    try:
        return checks.as_float_array(value)
    except checks.NotReal as bad:
        if bad.kind == "ragged":
            raise TypeError(f"{name} must be real numbers, got {value!r}") from None
        where = f" [{unit}]" if unit else ""
        raise TypeError(f"{name} must be a real number{where}, got "
                        f"{checks.describe(bad.element, terse=True)}") from None


def real_scalar(name, value, unit=""):
    """One finite real number (:func:`as_real`, a single value) as a float.

    Raises
    ------
    TypeError
        Not a real number (see :func:`as_real`).
    ValueError
        Not a single value, or not finite; the message names ``name``.
    """
    arr = as_real(name, value, unit)
    if arr.shape != ():
        raise ValueError(f"{name} must be a single number, got shape {arr.shape}")
    return checks.real_scalar(name, float(arr), terse=True)


def check_positive(name, value, unit, *, allow_zero=False):
    """``value`` as a float64 array, all finite and > 0 (>= 0 with ``allow_zero``).

    Raises
    ------
    TypeError
        ``value`` is not real numbers (see :func:`as_real`).
    ValueError
        A value is not finite or not positive; the message names ``name``.
    """
    return checks.positive_array(name, as_real(name, value, unit), unit, allow_zero=allow_zero)


def per_particle(name, value, n, unit, allow_zero=False):
    """A positive (or non-negative) value per particle, shape (n,)."""
    return broadcast(name, check_positive(name, value, unit, allow_zero=allow_zero), n)


def positive_scalar(name, value, unit, allow_zero=False):
    """One finite real number > 0 (>= 0 with ``allow_zero``) as a float."""
    x = real_scalar(name, value, unit)
    if x < 0.0 or (x == 0.0 and not allow_zero):
        where = f" {unit}" if unit else ""
        raise ValueError(f"{name} must be {'>=' if allow_zero else '>'} 0{where}, got {x!r}")
    return x


def fraction(name, value, lo_open, hi_closed):
    """A real number in ``(lo, hi]`` or ``[lo, hi)`` (``lo_open``/``hi_closed`` say which)."""
    x = real_scalar(name, value)
    lo, hi = 0.0, 1.0
    if (x <= lo if lo_open else x < lo) or (x > hi if hi_closed else x >= hi):
        bounds = ("(" if lo_open else "[") + "0, 1" + ("]" if hi_closed else ")")
        raise ValueError(f"{name} must be in {bounds}, got {x!r}")
    return x
