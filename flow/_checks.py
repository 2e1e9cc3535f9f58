"""Validation of scalars and arrays at the public boundary of ``flow``.

Contract
--------
Every function takes a user value and the name of the parameter and returns the
value converted (``float`` or a C-contiguous float64/int64 ndarray), or raises
an error whose message names the parameter and the offending value (its
``repr``: the terse style of :mod:`coupling.checks`, which implements them):

* ``TypeError`` for a value of the wrong kind: ``bool`` (``True`` is not 1 Pa),
  complex numbers (their imaginary part would be dropped), strings (``"0.01"``
  is not parsed), objects without a real numeric value;
* ``ValueError`` for a value of the right kind out of range (NaN, inf,
  non-positive where a positive value is needed).

Python and NumPy integers and floats (any precision) are accepted, and 0-d
arrays of them. Axis and face names are read by :mod:`coupling.box`.
"""

from __future__ import annotations

import numpy as np

from coupling import checks


def real_number(value, name, unit="", *, positive=False, nonnegative=False,
                finite=True) -> float:
    """``value`` as a float, refusing bools, complex numbers, strings and NaN.

    Parameters
    ----------
    value : object
        A real number (int, float, NumPy integer or floating scalar, 0-d array).
    name : str
        Parameter name for the message.
    unit : str
        Unit shown in the message, e.g. ``"Pa s"``.
    positive, nonnegative : bool
        Require ``> 0`` or ``>= 0``.
    finite : bool
        Require a finite value (NaN is always refused).

    Raises
    ------
    TypeError
        Not a real number.
    ValueError
        NaN, infinite (if `finite`) or out of range.
    """
    bounded = positive or nonnegative
    return checks.real_scalar(name, value, lo=0.0 if bounded else None, lo_open=positive, unit=unit,
                              finite=finite, terse=True)


def real_array(values, name, *, finite=True) -> np.ndarray:
    """``values`` as a C-contiguous float64 array, refusing bools, complex, strings.

    A list of Python numbers, integer and float arrays of any precision are
    accepted; NaN or inf (if `finite`) raise ``ValueError`` naming the first
    bad entry and its index.
    """
    return checks.real_array(name, values, finite=finite, terse=True)


def index_array(values, name) -> np.ndarray:
    """``values`` as an int64 array of indices; floats (``1.7``) and bools are refused."""
    return checks.integer_array(name, values)
