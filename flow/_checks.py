"""Validation of scalars, arrays and axis names at the public boundary of ``flow``.

Contract
--------
Every function takes a user value and the name of the parameter and returns the
value converted (``float``, ``int`` or a float64/int64 ndarray), or raises an
error whose message names the parameter and the offending value:

* ``TypeError`` for a value of the wrong kind: ``bool`` (``True`` is not 1 Pa),
  complex numbers (their imaginary part would be dropped), strings (``"0.01"``
  is not parsed), objects without a real numeric value;
* ``ValueError`` for a value of the right kind out of range (NaN, inf,
  non-positive where a positive value is needed, an axis other than x, y, z).

Python and NumPy integers and floats (any precision) are accepted, and 0-d
arrays of them.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

def _describe(value) -> str:
    return f"{value!r} ({type(value).__name__})"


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
    scalar = value
    if isinstance(value, np.ndarray) and value.ndim == 0:
        scalar = value[()]
    if isinstance(scalar, (bool, np.bool_)) or not isinstance(scalar, numbers.Real):
        raise TypeError(f"{name} must be a real number{f' [{unit}]' if unit else ''}, "
                        f"got {_describe(value)}")
    x = float(scalar)
    if math.isnan(x) or (finite and math.isinf(x)) or (positive and not x > 0.0) \
            or (nonnegative and not x >= 0.0):
        need = [word for word, on in (("finite", finite), ("> 0", positive),
                                      (">= 0", nonnegative)) if on]
        need = " and ".join(need) if need else "a number, not NaN"
        raise ValueError(f"{name} must be {need}{f' {unit}' if unit else ''}, got {value!r}")
    return x


def _kind_error(name, arr, values):
    """TypeError for an array of bools, complex numbers, strings or objects."""
    kinds = {"b": "bools", "c": "complex numbers", "U": "strings", "S": "bytes",
             "O": "objects", "V": "records", "M": "dates", "m": "time deltas"}
    shown = repr(arr.reshape(-1)[0].item()) if arr.size else repr(values)
    return TypeError(f"{name} must hold real numbers, got {kinds.get(arr.dtype.kind, arr.dtype)} "
                     f"(first value {shown})")


def real_array(values, name, *, finite=True) -> np.ndarray:
    """``values`` as a C-contiguous float64 array, refusing bools, complex, strings.

    A list of Python numbers, integer and float arrays of any precision are
    accepted; NaN or inf (if `finite`) raise ``ValueError`` naming the first
    bad entry and its index.
    """
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError) as exc:          # ragged nested lists
        raise TypeError(f"{name} must be an array of real numbers, got {_describe(values)}: "
                        f"{exc}") from None
    if arr.dtype.kind == "O":                      # e.g. Fraction, Decimal, None in a list
        flat = arr.reshape(-1).tolist()
        for v in flat:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                raise TypeError(f"{name} must hold real numbers, got {_describe(v)}")
        arr = np.array([float(v) for v in flat], dtype=np.float64).reshape(arr.shape)
    if arr.dtype.kind not in "iuf":
        raise _kind_error(name, arr, values)
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if finite and arr.size and not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = f" at index {bad[0] if len(bad) == 1 else bad}" if bad else ""
        raise ValueError(f"{name} must be finite, got {float(arr[bad])!r}{where}")
    return arr


def index_array(values, name) -> np.ndarray:
    """``values`` as an int64 array of indices; floats (``1.7``) and bools are refused."""
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be integer indices, got {_describe(values)}: {exc}") from None
    if arr.size == 0 and arr.dtype.kind == "f":       # [] is float64 by default
        arr = arr.astype(np.int64)
    if arr.dtype.kind not in "iu":
        first = arr.reshape(-1)[0].item() if arr.size else values
        raise TypeError(f"{name} must be integer indices, got dtype {arr.dtype} "
                        f"(first value {first!r})")
    return np.ascontiguousarray(arr, dtype=np.int64)
