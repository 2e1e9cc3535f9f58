"""The one exchange implementation: named fields a participant lets others read and write.

Contract
--------
An :class:`Exchange` holds the :class:`~coupling.field.Field` descriptions of a
participant and, for each field, either

- a *stored* array of shape ``(n_items, *field.shape)`` in the field's dtype,
  owned by the exchange (the default), or
- a *getter* ``get[name]() -> array`` over the owner's own state (computed
  fields, e.g. the DEM's touching contact pairs, or live views of the owner's
  arrays), with an optional *setter* ``set[name](array)`` for writes with side
  effects (e.g. the DEM's ``radius``, which updates the inertia and asks for a
  neighbour rebuild).

``counts`` maps each location to its number of items: an ``int``, a callable
``() -> int`` for a count that varies (contacts, pores, throats), or ``None``
for a location whose count the writes set (any number of items is accepted,
e.g. contact pairs written in by another solver).

Other solvers call :meth:`Exchange.read` (a copy in the field's dtype; needs
``"r"`` access) and :meth:`Exchange.write` (needs ``"w"`` access). Every write
is validated in this order, and nothing is changed when one step fails:

1. the name is a known field (``TypeError`` for a non-str, ``ValueError`` else);
2. the access mode allows it (``write`` only; the owner's :meth:`Exchange.set`
   skips this);
3. the values are real numbers: complex, bool, str, object and ragged values
   are refused with a ``TypeError``, never coerced; an integer field refuses a
   non-integral value (``1.5``) with a ``ValueError`` naming field and value;
4. the shape is ``(n_items, *field.shape)`` (one item, ``field.shape``, is
   broadcast to all items);
5. every value is finite;
6. the field's rule ``check[name](array)`` (raises ``ValueError``, e.g. radius
   > 0 m, a box with lo < hi);
7. the values are stored, or handed to the setter (a setter that raises must
   leave its owner unchanged).

Each successful :meth:`Exchange.set` / :meth:`Exchange.write` of a stored
field increments its :meth:`Exchange.version`, so a consumer can tell that the
field has not changed since it last looked; a field behind a getter reports the
owner's version callable, or None (unknown) without one.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from .field import Field

__all__ = ["ArrayExchange", "Exchange"]

_KINDS = {"b": "bools", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects",
          "V": "records", "M": "dates", "m": "time deltas"}


class Exchange:
    """Named fields of one participant, stored or behind getter/setter adapters.

    Parameters
    ----------
    fields : iterable of Field
        The fields; names must be unique.
    counts : mapping str -> int, callable or None
        Number of items at each location used by ``fields``: an ``int >= 0``,
        a callable returning the current count, or ``None`` (set by the writes).
    values : mapping str -> array_like, optional
        Initial values of stored fields (default zeros), checked like :meth:`set`.
    get : mapping str -> callable, optional
        ``get[name]()`` returns the field's current array (its owner's state);
        such a field is not stored by the exchange.
    set : mapping str -> callable, optional
        ``set[name](array)`` receives a validated, C-contiguous array of the
        field's dtype and full shape instead of storing it (side effects).
    check : mapping str -> callable, optional
        ``check[name](array)`` raises ``ValueError`` for a field-specific rule;
        called on the validated array before it is stored or handed over.
    versions : mapping str -> callable, optional
        ``versions[name]()`` gives the version of a computed field (one whose
        value changes without a write, e.g. the DEM's contacts after a step).

    Raises
    ------
    TypeError
        A field that is not a :class:`~coupling.field.Field`, an adapter that
        is not callable.
    ValueError
        Duplicate field names, a location without a count, a negative count, an
        adapter for an unknown field, initial values for a computed field.
    """

    def __init__(self, fields, counts: Mapping[str, Any], values: Mapping[str, Any] | None = None, *,
                 get: Mapping[str, Callable] | None = None, set: Mapping[str, Callable] | None = None,
                 check: Mapping[str, Callable] | None = None,
                 versions: Mapping[str, Callable] | None = None):
        self.fields: dict[str, Field] = {}
        for f in fields:
            if not isinstance(f, Field):
                raise TypeError(f"fields must be coupling.Field objects, got {type(f).__name__}")
            if f.name in self.fields:
                raise ValueError(f"duplicate field name {f.name!r}")
            self.fields[f.name] = f
        self._counts: dict[str, Any] = {}
        for loc, n in dict(counts).items():
            if n is not None and not callable(n) and (
                    isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 0):
                raise ValueError(f"count of location {loc!r} must be an int >= 0, a callable or None, "
                                 f"got {n!r}")
            self._counts[loc] = n if (n is None or callable(n)) else int(n)
        for f in self.fields.values():
            if f.location not in self._counts:
                raise ValueError(f"field {f.name!r}: no count given for location {f.location!r}")
        self._get = self._adapters(get, "get")
        self._set = self._adapters(set, "set")
        self._check = self._adapters(check, "check")
        self._versions = self._adapters(versions, "versions")
        self._version = dict.fromkeys(self.fields, 0)
        self._data: dict[str, np.ndarray] = {}
        for name, f in self.fields.items():
            if name not in self._get:
                n = self.count(f.location)
                self._data[name] = np.zeros((n or 0, *f.shape), dtype=f.dtype)
        for name, v in dict(values or {}).items():
            if name in self._get:
                raise ValueError(f"field {name!r} is computed by a getter: no initial value")
            self.set(name, v)
        self._version = dict.fromkeys(self.fields, 0)

    def _adapters(self, table, what):
        out = {}
        for name, fn in dict(table or {}).items():
            if name not in self.fields:
                raise ValueError(f"{what} adapter for unknown field {name!r}; "
                                 f"available: {sorted(self.fields)}")
            if not callable(fn):
                raise TypeError(f"{what} adapter of field {name!r} must be callable, got {fn!r}")
            out[name] = fn
        return out

    # ------------------------------------------------------------------ description
    def __contains__(self, name: str) -> bool:
        return name in self.fields

    def _field(self, name: str) -> Field:
        if not isinstance(name, str):
            raise TypeError(f"field name must be a str, got {name!r}")
        if name not in self.fields:
            raise ValueError(f"unknown field {name!r}; available: {sorted(self.fields)}")
        return self.fields[name]

    def count(self, location: str) -> int | None:
        """Current number of items at ``location`` (None: set by the writes)."""
        if location not in self._counts:
            raise ValueError(f"unknown location {location!r}; available: {sorted(self._counts)}")
        n = self._counts[location]
        return int(n()) if callable(n) else n

    @property
    def counts(self) -> dict:
        """Current count of every location (``{location: int or None}``)."""
        return {loc: self.count(loc) for loc in self._counts}

    def expected_shape(self, name: str) -> tuple:
        """Full shape ``(n_items, *field.shape)`` of field ``name`` (``n_items`` None: free)."""
        f = self._field(name)
        return (self.count(f.location), *f.shape)

    def version(self, name: str) -> int | None:
        """Version of field ``name``: equal versions mean equal values.

        For a stored field, how many times it was set, written or restored; for a
        field behind a getter, ``versions[name]()`` if the owner gave one, else
        None (unknown: the owner may change it without a write, e.g. the DEM's
        positions after a step)."""
        self._field(name)
        if name in self._versions:
            return int(self._versions[name]())
        if name in self._get:
            return None
        return self._version[name]

    # ------------------------------------------------------------------ other solvers
    def read(self, name: str) -> np.ndarray:
        """A copy of field ``name``, shape :meth:`expected_shape`, in the field's dtype.

        Raises
        ------
        ValueError
            Unknown or write-only field.
        """
        f = self._field(name)
        if "r" not in f.access:
            readable = sorted(k for k, g in self.fields.items() if "r" in g.access)
            raise ValueError(f"field {name!r} is write-only; readable fields: {readable}")
        return np.array(self.array(name), dtype=f.dtype, copy=True)

    def write(self, name: str, values) -> None:
        """Set field ``name`` from another solver (broadcast from one item allowed).

        Raises
        ------
        TypeError, ValueError
            See the module docstring (steps 1 to 7); read-only field.
        """
        if "w" not in self._field(name).access:
            writable = sorted(k for k, g in self.fields.items() if "w" in g.access)
            raise ValueError(f"field {name!r} is read-only; writable fields: {writable}")
        self.set(name, values)

    # ------------------------------------------------------------------ owner
    def validate(self, name: str, values) -> np.ndarray:
        """``values`` as a C-contiguous array of the field's dtype and full shape, after the
        checks 1 and 3 to 6 of the module docstring (no access check, nothing stored)."""
        f = self._field(name)
        try:
            raw = np.asarray(values)
        except (TypeError, ValueError):      # ragged nested sequences
            raise TypeError(f"values for field {name!r} must be a real numeric array, "
                            f"got {type(values).__name__}") from None
        if raw.dtype.kind not in "iuf":      # no complex (imaginary part), bool, str or object
            first = raw.reshape(-1)[0] if raw.size else values
            shown = repr(first.item() if isinstance(first, np.generic) else first)
            raise TypeError(f"values for field {name!r} must hold real numbers, got "
                            f"{_KINDS.get(raw.dtype.kind, str(raw.dtype))} (first value {shown})")
        if f.dtype.kind == "i" and raw.dtype.kind == "f":
            _check_finite(name, raw)
            whole = raw == np.round(raw)
            if not whole.all():
                bad = _first(~whole)
                raise ValueError(f"field {name!r} holds integers, got {float(raw[bad])!r} "
                                 f"at index {bad}")
            info = np.iinfo(f.dtype)
            if raw.size and (raw.min() < info.min or raw.max() > info.max):
                raise ValueError(f"field {name!r} holds {f.dtype} values, got "
                                 f"{float(raw.min())!r}..{float(raw.max())!r}")
        arr = raw.astype(f.dtype, copy=False)
        if raw.dtype.kind in "iu" and f.dtype.kind == "i" and raw.size \
                and not np.array_equal(arr, raw):
            raise ValueError(f"field {name!r} holds {f.dtype} values, got {raw.max().item()!r}")
        n = self.count(f.location)
        if n is None:
            if arr.ndim != 1 + len(f.shape) or arr.shape[1:] != f.shape:
                raise ValueError(f"field {name!r} expects shape (n_items, *{f.shape}), got {arr.shape}")
        else:
            expected = (n, *f.shape)
            if arr.shape == f.shape and arr.shape != expected:
                arr = np.broadcast_to(arr, expected)
            if arr.shape != expected:
                raise ValueError(f"field {name!r} expects shape {expected}, got {arr.shape}")
        if f.dtype.kind == "f":
            _check_finite(name, arr)
        arr = np.ascontiguousarray(arr)
        if name in self._check:
            self._check[name](arr)
        return arr

    def set(self, name: str, values) -> None:
        """Set field ``name`` (the owner's call: validated, no access check).

        Raises
        ------
        TypeError, ValueError
            See the module docstring (steps 1 and 3 to 7).
        """
        arr = self.validate(name, values)
        if name in self._set:
            self._set[name](arr)
        elif name in self._get:
            raise ValueError(f"field {name!r} is computed by its owner and cannot be set")
        else:
            self._store(name, arr)
        self._version[name] += 1

    def _store(self, name, arr):
        data = self._data[name]
        if data.shape == arr.shape:
            data[...] = arr                  # in place: the owner's views stay live
        else:                                # a variable count changed
            self._data[name] = np.array(arr, dtype=self.fields[name].dtype, copy=True)

    def array(self, name: str) -> np.ndarray:
        """The live array of field ``name`` (the owner's view; writes into it bypass
        validation and versions), or the getter's result for a computed field."""
        self._field(name)
        if name in self._get:
            return self._get[name]()
        return self._data[name]

    def snapshot(self) -> dict[str, np.ndarray]:
        """Copies of the stored arrays (fields without a getter), for ``save_state``;
        the state behind adapters is the owner's to save."""
        return {name: a.copy() for name, a in self._data.items()}

    def restore(self, snapshot: Mapping[str, np.ndarray]) -> None:
        """Copy the arrays of :meth:`snapshot` back, bit for bit (no validation: they
        came from this exchange); bumps the versions of the restored fields."""
        for name, a in snapshot.items():
            self._field(name)
            if name not in self._data:
                raise ValueError(f"field {name!r} is not stored by the exchange: cannot restore it")
            self._store(name, np.asarray(a, dtype=self.fields[name].dtype))
            self._version[name] += 1


#: the former name of :class:`Exchange` (stored arrays only), kept for existing users
ArrayExchange = Exchange


def _first(mask):
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _check_finite(name, arr):
    """Refuse NaN and inf in the floating array ``arr`` (ValueError naming the first).

    One sum, no temporary (NaN and inf propagate into it); the entries are
    looked at only when the sum is not finite, which also catches a sum of
    finite values that overflowed.
    """
    if not arr.size or math.isfinite(float(arr.sum())):
        return
    finite = np.isfinite(arr)
    if finite.all():
        return
    bad = _first(~finite)
    raise ValueError(f"field {name!r} has a non-finite value {float(arr[bad])!r} at index {bad}")
