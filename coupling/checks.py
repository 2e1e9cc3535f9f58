"""Argument checks shared by the public API of every package (the one input-check module).

Contract
--------
Every function takes the parameter's name (as the user spells it) and the
value the user passed, and returns the value converted to a plain Python or
NumPy type, or raises:

* ``TypeError`` when the value is not of a usable type: complex numbers (their
  imaginary part would be dropped), strings (even numeric ones: ``"0.3"``),
  ``bool`` where a number is expected (``True`` is not 1 m), ``None``, a float
  with a fractional part where an integer is expected (``1.9`` is not mask 1);
* ``ValueError`` when the value has the right type but is out of range,
  not finite, or of the wrong shape.

The message names the parameter and the offending value. NumPy scalars are
accepted like the Python numbers they hold (``np.float32(0.3)`` is converted
with ``float()`` before any range check; the range is checked on that value),
and so are 0-d arrays where a scalar is expected.

Two ways of showing a refused value, one per message family: by default the
value as :func:`show` prints it (``0.3``, not ``np.float64(0.3)``) with why its
type is refused in words (``'0.3' (a string: pass the number itself, not its
text)``); with ``terse=True`` its ``repr`` and type name (``'0.3' (str)``),
and array messages name the first offending entry (``got strings (first
value '0.3')``) and, for a non-finite entry, its index.

Axis and face names are :mod:`coupling.box`. Checks that belong to one
package's model (a packing, a contact law, a geometry) stay in that package
and call these.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["show", "describe", "is_real_number", "real_scalar", "integer", "flag", "as_float_array",
           "NotReal", "real_array", "positive_array", "bool_array", "vector3", "index", "index_array",
           "integer_array", "broadcast", "option"]


def show(value) -> str:
    """``value`` as an error message shows it: NumPy scalars without ``np.float64(...)``."""
    if isinstance(value, (np.str_, np.bytes_)):
        return repr(value.item())
    if isinstance(value, np.bool_):
        return repr(bool(value))
    if isinstance(value, np.generic):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return repr(value)
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _bound(b) -> str:
    return f"{b:g}" if isinstance(b, float) else str(b)


def is_real_number(value) -> bool:
    """True for a real number that is not a bool (Python, NumPy, ``Fraction`` ...)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def describe(value, terse: bool = False) -> str:
    """``value`` and why its type is refused (``'0.3' (a string: pass the number itself)``).

    With ``terse``: its ``repr`` and type name (``'0.3' (str)``; a complex
    number says that its imaginary part would be dropped).
    """
    if terse:
        if isinstance(value, (complex, np.complexfloating)):
            return f"{value!r} (complex: its imaginary part would be dropped)"
        return f"{value!r} ({type(value).__name__})"
    if isinstance(value, (bool, np.bool_)):
        return f"{bool(value)!r} (a bool)"
    if isinstance(value, (complex, np.complexfloating)):
        return f"{show(value)} (a complex number: its imaginary part would be dropped)"
    if isinstance(value, (str, bytes, np.str_, np.bytes_)):
        return f"{show(value)} (a string: pass the number itself, not its text)"
    if value is None:
        return "None"
    return f"{show(value)} (a {type(value).__name__})"


def real_scalar(name: str, value, *, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False,
                unit: str = "", finite: bool = True, terse: bool = False) -> float:
    """``value`` as a ``float``, checked to lie in the interval ``lo .. hi``.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : int, float, NumPy real scalar or 0-d array of one
        Not a bool, complex number or string.
    lo, hi : float, optional
        Bounds, in the value's unit (``unit``) [unit]; ``lo_open`` / ``hi_open`` exclude them.
    unit : str
        SI unit shown after the bound (``"m"``; with ``terse`` also in
        brackets after "a real number").
    finite : bool
        Refuse ``nan`` and ``inf`` (always refused when a bound is given
        on that side, since they compare false or beyond).
    terse : bool
        Show the value by its ``repr`` (module docstring).

    Raises
    ------
    TypeError
        Not a real number.
    ValueError
        Not finite or out of range; the message shows the interval.
    """
    scalar = value[()] if isinstance(value, np.ndarray) and value.ndim == 0 else value
    if not is_real_number(scalar):
        where = f" [{unit}]" if unit and terse else ""
        raise TypeError(f"{name} must be a real number{where}, got {describe(value, terse)}")
    v = float(scalar)
    u = f" {unit}" if unit else ""
    ok = not (finite and not math.isfinite(v)) and not math.isnan(v)
    if lo is not None:
        ok = ok and (v > lo if lo_open else v >= lo)
    if hi is not None:
        ok = ok and (v < hi if hi_open else v <= hi)
    if ok:
        return v
    if lo is not None and hi is not None:
        interval = f"lie in {'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}{')' if hi_open else ']'}{u}"
    elif lo is not None:
        interval = f"be finite and {'>' if lo_open else '>='} {_bound(lo)}{u}"
    elif hi is not None:
        interval = f"be finite and {'<' if hi_open else '<='} {_bound(hi)}{u}"
    else:
        interval = "be finite"
    raise ValueError(f"{name} must {interval}, got {repr(value) if terse else show(value)}")


def integer(name: str, value, *, lo=None, hi=None, expected: str | None = None) -> int:
    """``value`` as an ``int``, checked to lie in ``[lo, hi]``.

    Python and NumPy integers are accepted, and floats with an integral value
    (``1e6`` steps); a bool, a string, a complex number or a float with a
    fractional part (``1.9``) is refused.

    Parameters
    ----------
    expected : str, optional
        What the value must be, for the range message (``"a positive 32-bit mask"``).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, numbers.Real)):
        raise TypeError(f"{name} must be an integer, got {describe(value)}")
    if not isinstance(value, numbers.Integral):
        v = float(value)
        if not (math.isfinite(v) and v == math.floor(v)):
            raise TypeError(f"{name} must be an integer, got {show(value)} (not a whole number)")
        value = v
    v = int(value)
    if (lo is None or v >= lo) and (hi is None or v <= hi):
        return v
    if expected is None:
        if lo is not None and hi is not None:
            expected = f"an integer in [{lo}, {hi}]"
        elif lo is not None:
            expected = f">= {lo}"
        else:
            expected = f"<= {hi}"
    raise ValueError(f"{name} must be {expected}, got {v}")


def flag(name: str, value) -> bool:
    """``value`` as a ``bool``: ``True``/``False`` (or NumPy's) and the integers 0 and 1."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral) and value in (0, 1):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {describe(value)}")


class NotReal(TypeError):
    """Raised by :func:`as_float_array`: ``element`` is the first entry that is not a real
    number (the whole value for a ragged nesting), ``kind`` the NumPy dtype kind of the
    array (``"O"`` for objects, ``"ragged"``)."""

    def __init__(self, element, kind):
        super().__init__(f"not a real number: {element!r}")
        self.element = element
        self.kind = kind


#: plural names of the dtype kinds refused as numbers
KIND_NAMES = {"b": "bools", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects",
              "V": "records", "M": "dates", "m": "time deltas"}


def as_float_array(value) -> np.ndarray:
    """``value`` as a float64 array of any shape (no copy of a float64 ndarray).

    What NumPy would convert silently is refused: strings (numeric or not),
    bytes, bools, complex numbers (NumPy drops the imaginary part), ``None``
    (NumPy makes it NaN), dates; Python numbers of any real type (``Fraction``)
    in a list are accepted.

    Raises
    ------
    NotReal
        A ``TypeError`` naming the first offending entry and the dtype kind.
    """
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        return np.asarray(value, dtype=np.float64)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):          # ragged nesting
        raise NotReal(value, "ragged") from None
    kind = arr.dtype.kind
    if kind in "iuf":
        return arr.astype(np.float64, copy=False)
    if kind == "O":
        for x in arr.ravel():
            if not is_real_number(x):
                raise NotReal(x, "O")
        if arr.size == 0:
            raise NotReal(value, "O")
        return np.array([float(x) for x in arr.ravel()], dtype=np.float64).reshape(arr.shape)
    first = arr.ravel()[0] if arr.size else value
    raise NotReal(first.item() if isinstance(first, np.generic) and kind in "bcUS" else first, kind)


def real_array(name: str, value, *, finite: bool = False, terse: bool = False) -> np.ndarray:
    """``value`` as a float64 array (any shape; the shape is the caller's).

    Integer and floating arrays (any precision) are accepted; complex, bool,
    string and other non-numeric arrays are refused with ``TypeError``
    (:func:`as_float_array`), as is a ragged nested list.

    Parameters
    ----------
    finite : bool
        Refuse NaN and inf (``ValueError`` naming the first such entry).
    terse : bool
        Message style of the module docstring; the result is C-contiguous.
    """
    try:
        arr = as_float_array(value)
    except NotReal as bad:
        x = bad.element
        if bad.kind == "ragged":
            if terse:
                raise TypeError(f"{name} must be an array of real numbers, got {describe(value, True)}: "
                                f"a ragged nesting") from None
            raise TypeError(f"{name} must be an array of real numbers of a regular shape, got "
                            f"{show(value)}") from None
        if terse:
            if bad.kind == "O":
                raise TypeError(f"{name} must hold real numbers, got {describe(x, True)}") from None
            raise TypeError(f"{name} must hold real numbers, got {KIND_NAMES.get(bad.kind, bad.kind)} "
                            f"(first value {x!r})") from None
        if bad.kind == "O":
            raise TypeError(f"{name} must be real numbers, got "
                            f"{show(value) if x is value else describe(x)}") from None
        what = {"c": "complex", "b": "bool", "U": "string", "S": "string"}.get(bad.kind, bad.kind)
        raise TypeError(f"{name} must be real numbers, got {what} values (e.g. {describe(x)})") from None
    if terse:
        arr = np.ascontiguousarray(arr)
    if finite and arr.size and not np.all(np.isfinite(arr)):
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        at = f" at index {where[0] if len(where) == 1 else where}" if where else ""
        raise ValueError(f"{name} must be finite, got {float(arr[where])!r}{at}")
    return arr


def positive_array(name: str, value, unit: str = "", *, allow_zero: bool = False,
                   terse: bool = False) -> np.ndarray:
    """``value`` as a float64 array (:func:`real_array`), all finite and > 0 (>= 0 with ``allow_zero``).

    Raises
    ------
    TypeError
        Not real numbers.
    ValueError
        An entry not finite or not positive; the message shows the first one.
    """
    arr = real_array(name, value, terse=terse)
    if arr.size and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {float(arr[~np.isfinite(arr)].ravel()[0])!r}")
    bad = arr < 0.0 if allow_zero else arr <= 0.0
    if arr.size and np.any(bad):
        where = f" {unit}" if unit else ""
        raise ValueError(f"{name} must be {'>=' if allow_zero else '>'} 0{where}, "
                         f"got {float(arr[bad].ravel()[0])!r}")
    return arr


def broadcast(name: str, arr, n: int) -> np.ndarray:
    """``arr`` broadcast to a new float64 array of shape ``(n,)``."""
    arr = np.asarray(arr)
    try:
        return np.ascontiguousarray(np.broadcast_to(arr, (n,)), dtype=np.float64).copy()
    except ValueError:
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}") from None


def option(name: str, value, choices):
    """``value`` if it is one of the strings ``choices``, else ``ValueError`` naming them."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def bool_array(name: str, value, shape: tuple) -> np.ndarray:
    """A bool array of ``shape`` from bools or the numbers 0 and 1 (``0.5`` or ``"False"`` refused)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of bools, got {show(value)}") from None
    if arr.dtype.kind != "b":
        if arr.dtype.kind not in "iuf":
            raise TypeError(f"{name} must be an array of bools (or 0/1), got {arr.dtype} values")
        bad = (arr != 0) & (arr != 1)
        if np.any(bad):
            raise ValueError(f"{name} must hold bools (or 0/1), got {show(arr[bad].flat[0])}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr.astype(bool)


def vector3(name: str, value) -> np.ndarray:
    """A finite 3-vector of real numbers, shape (3,)."""
    arr = real_array(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return np.ascontiguousarray(arr)


def index(name: str, value, n: int, what: str, plural: str | None = None) -> int:
    """An index into ``n`` items called ``what`` (``"wall"``), in ``0 .. n - 1``.

    Negative indices are refused (they count from the end in Python, which
    silently picks another body).
    """
    k = integer(name, value)
    if 0 <= k < n:
        return k
    plural = plural or what + "s"
    if n == 0:
        raise ValueError(f"no {what} {k}: the scene has no {plural}")
    raise ValueError(f"no {what} {k}: the scene has {n} {what if n == 1 else plural} "
                     f"(indices 0..{n - 1})")


def index_array(name: str, ids, n: int, what: str = "particle") -> np.ndarray:
    """1-D int64 array of indices into ``n`` items, each in ``0 .. n - 1``.

    ``ids`` is an integer, a sequence of integers (integral floats accepted)
    or a boolean mask of shape ``(n,)`` (selects where True). A float with a
    fractional part (``0.7``), a bool scalar, a string or a mask of another
    length is refused.
    """
    if isinstance(ids, (bool, np.bool_)):
        raise TypeError(f"{name} must be {what} indices or a boolean mask of shape ({n},), got {ids!r}")
    try:
        arr = np.asarray(ids)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {what} indices, got {show(ids)}") from None
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a 1-D sequence of {what} indices, got shape {arr.shape}")
    arr = np.atleast_1d(arr)
    kind = arr.dtype.kind
    if kind == "b":
        if arr.shape != (n,):
            raise ValueError(f"{name} is a boolean mask of shape {arr.shape}; a mask must have one entry "
                             f"per {what}, shape ({n},)")
        return np.flatnonzero(arr).astype(np.int64)
    if kind == "O" and all(isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_))
                           for x in arr):
        arr = arr.astype(np.int64)
        kind = "i"
    if kind == "f":
        bad = ~(np.isfinite(arr) & (arr == np.floor(arr)))
        if bad.any():
            raise TypeError(f"{name} must be integer {what} indices, got {show(arr[bad][0])} "
                            f"(not a whole number)")
        arr = arr.astype(np.int64)
    elif kind not in "iu":
        first = arr.flat[0] if arr.size else ids
        raise TypeError(f"{name} must be integer {what} indices, got {describe(first)}")
    arr = arr.astype(np.int64)
    out = (arr < 0) | (arr >= n)
    if out.any():
        if n == 0:
            raise ValueError(f"{what} index out of range: the scene has no {what}s, got {arr[out]}")
        raise ValueError(f"{what} index out of range 0..{n - 1}: {arr[out]}")
    return arr


def integer_array(name: str, values) -> np.ndarray:
    """``values`` as an int64 array of any shape; floats (``1.7``, even ``1.0``) and bools are refused.

    An empty list is accepted (NumPy makes it float64).
    """
    try:
        arr = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be integer indices, got {describe(values, True)}: {exc}") from None
    if arr.size == 0 and arr.dtype.kind == "f":
        arr = arr.astype(np.int64)
    if arr.dtype.kind not in "iu":
        first = arr.reshape(-1)[0].item() if arr.size else values
        raise TypeError(f"{name} must be integer indices, got dtype {arr.dtype} (first value {first!r})")
    return np.ascontiguousarray(arr, dtype=np.int64)
