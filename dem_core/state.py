"""Structure-of-arrays state of a DEM scene.

Contract
--------
Every attribute is one C-contiguous NumPy array; kernels receive these arrays,
never the dataclass. Row ``k`` of every particle array describes particle ``k``;
the order is the order in which particles were added and never changes, so a
particle index is a stable id for the exchange interface and for checkpoints.

Units are SI (m, kg, s, N, rad, K).

A scene declares its state once, as a table of :class:`StateEntry` (attribute,
kind); :func:`encode_state` turns the declared attributes into a state tree of
:mod:`coupling.io.checkpoint` (arrays copied, materials as their parameters)
and :func:`decode_state` checks the structure of a tree and gives the values
back. :func:`check_finite` and :func:`check_positive` are the value checks the
scenes apply to a restored state.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field, fields

import numpy as np

#: bit masks of the blocked degrees of freedom, ``ParticleState.blocked``
DOF_X, DOF_Y, DOF_Z, DOF_RX, DOF_RY, DOF_RZ = 1, 2, 4, 8, 16, 32
DOF_ALL = 63
DOF_NAMES = {"x": DOF_X, "y": DOF_Y, "z": DOF_Z, "rx": DOF_RX, "ry": DOF_RY, "rz": DOF_RZ}


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


@dataclass
class ParticleState:
    """Per-sphere arrays.

    Attributes
    ----------
    position, velocity, angular_velocity : (n, 3) float64
        Centre [m], velocity [m/s] and angular velocity [rad/s]. With the
        leapfrog integrator velocities live at half steps, ``t - dt/2``.
    orientation : (n, 4) float64
        Unit quaternion ``(w, x, y, z)``.
    force, torque : (n, 3) float64
        Sum of contact forces [N] and torques [N m] of the last step (no gravity,
        no external terms).
    external_force, external_torque : (n, 3) float64
        Extra terms [N], [N m] added every step (written by coupled solvers).
    prescribed_velocity : (n, 3) float64
        Velocity [m/s] imposed on the blocked translational DOFs.
    radius, mass, inertia : (n,) float64
        Radius [m], mass [kg], moment of inertia [kg m^2] (``2/5 m r^2``).
    temperature : (n,) float64
        Temperature [K], carried for coupled heat solvers.
    material : (n,) int32
        Index into the scene's material table.
    blocked : (n,) uint8
        Bit mask of blocked DOFs (``DOF_X | DOF_Y ...``).
    group_mask : (n,) uint32
        Two bodies interact only when ``mask_a & mask_b != 0``.
    """

    position: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    angular_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    orientation: np.ndarray = field(default_factory=lambda: _empty((0, 4)))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    external_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    external_torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    prescribed_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    radius: np.ndarray = field(default_factory=lambda: _empty((0,)))
    mass: np.ndarray = field(default_factory=lambda: _empty((0,)))
    inertia: np.ndarray = field(default_factory=lambda: _empty((0,)))
    temperature: np.ndarray = field(default_factory=lambda: _empty((0,)))
    material: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    blocked: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    group_mask: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint32))

    @property
    def n(self) -> int:
        """Number of particles."""
        return self.radius.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def append(self, **values: np.ndarray) -> None:
        """Append rows; ``values`` must hold every attribute with matching length."""
        for f in fields(self):
            old = getattr(self, f.name)
            new = np.ascontiguousarray(values[f.name], dtype=old.dtype)
            setattr(self, f.name, np.ascontiguousarray(np.concatenate([old, new])))


@dataclass
class WallState:
    """Infinite planar walls; a sphere touches a wall from the side its normal points to.

    Attributes
    ----------
    point, normal, velocity : (m, 3) float64
        A point on the plane [m], the unit normal pointing into the domain, and
        the prescribed translation velocity [m/s].
    force : (m, 3) float64
        Force exerted by the particles on the wall during the last step [N].
    material : (m,) int32
    group_mask : (m,) uint32
    """

    point: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    normal: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    material: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    group_mask: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint32))

    @property
    def n(self) -> int:
        """Number of walls."""
        return self.point.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def append(self, **values: np.ndarray) -> None:
        """Append rows; ``values`` must hold every attribute with matching length."""
        for f in fields(self):
            old = getattr(self, f.name)
            new = np.ascontiguousarray(values[f.name], dtype=old.dtype)
            setattr(self, f.name, np.ascontiguousarray(np.concatenate([old, new])))


@dataclass
class ContactState:
    """Candidate pairs of the Verlet list and their history.

    Sphere–sphere pairs are sorted by ``(i, j)`` with ``i < j``; sphere–wall pairs
    by ``(particle, wall)``. A candidate whose bodies do not touch has zero
    history and zero force.

    Attributes
    ----------
    pair_i, pair_j : (p,) int32
    shear : (p, 3) float64
        Elastic tangential spring force on ``i`` [N], kept across steps.
    rolling : (p, 3) float64
        Elastic rolling moment on ``i`` [N m] (zeros when no material rolls).
    pair_force : (p, 3) float64
        Total contact force on ``i`` [N] of the last step (``j`` gets the opposite).
    wall_particle, wall_index : (q,) int32
    wall_shear, wall_rolling, wall_force : (q, 3) float64
        Same for sphere–wall candidates (force on the particle).
    """

    pair_i: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    pair_j: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    rolling: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    pair_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_particle: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    wall_index: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    wall_shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_rolling: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


# ----------------------------------------------------------------------------- declared state
#: how a :class:`StateEntry` stores its attribute in a state tree
STATE_KINDS = {
    "arrays": "an object of arrays (a SoA dataclass above, or a class listing STATE_ARRAYS): "
              "a dict of its arrays, dtype and trailing shape as in the class",
    "array": "an ndarray of the entry's dtype and shape (None: any length)",
    "float": "a float", "int": "an int", "bool": "a bool",
    "float?": "a float, or None for 'not set'",
    "materials": "a list of dem_core.Material: the list of their parameter dicts",
    "rows": "a list of lists of ints of the entry's width: an int64 array (k, width)",
    "numbers": "a dict of str to float",
    "record": "a dict of arrays and scalars (arrays copied)",
}


@dataclass(frozen=True)
class StateEntry:
    """One item of a scene's state: the attribute `attr` and how it is stored.

    A scene lists its entries once (``Scene._STATE``); that table drives
    ``save_state()`` (:func:`encode_state`), ``load_state()``
    (:func:`decode_state`) and the checkpoint files written from them.

    Attributes
    ----------
    attr : str
        Attribute of the scene; its key in the state tree is `attr` without
        leading underscores.
    kind : str
        One of :data:`STATE_KINDS`.
    cls : type, optional
        Class of an ``"arrays"`` entry.
    dtype, shape : optional
        Of an ``"array"`` entry (``None`` in `shape`: any length), or the
        shape ``(None, width)`` of a ``"rows"`` entry.
    optional : bool
        An ``"arrays"`` entry missing from a tree is the empty object
        (``cls()``): items that files written before them lack.
    key : str
        Key in the state tree: `attr` without leading underscores.
    """

    attr: str
    kind: str
    cls: type | None = None
    dtype: object = None
    shape: tuple | None = None
    optional: bool = False

    key: str = field(init=False)

    def __post_init__(self):
        if self.kind not in STATE_KINDS:
            raise ValueError(f"state entry {self.attr!r}: unknown kind {self.kind!r}; "
                             f"choose one of {sorted(STATE_KINDS)}")
        object.__setattr__(self, "key", self.attr.lstrip("_"))


@functools.lru_cache(maxsize=None)
def _array_specs(cls) -> dict[str, tuple[np.dtype, tuple]]:
    """``{name: (dtype, trailing shape)}`` of the arrays of an ``"arrays"`` class."""
    if hasattr(cls, "STATE_ARRAYS"):
        return {name: (np.dtype(dtype), tuple(shape)) for name, (dtype, shape) in cls.STATE_ARRAYS.items()}
    template = cls()
    return {f.name: (getattr(template, f.name).dtype, getattr(template, f.name).shape[1:])
            for f in fields(cls)}


def _array_names(obj) -> tuple[str, ...]:
    return tuple(_array_specs(type(obj)))


def encode_state(entries, owner) -> dict:
    """The state tree of `owner` declared by `entries` (every array a copy).

    Returns
    -------
    dict
        ``{entry.key: value}``, a state tree in the sense of
        :mod:`coupling.io.checkpoint`: arrays, scalars, None, dicts and
        lists, sharing no array with `owner`.
    """
    tree = {}
    for e in entries:
        value = getattr(owner, e.attr)
        if e.kind == "arrays":
            tree[e.key] = {name: np.array(getattr(value, name), copy=True) for name in _array_names(value)}
        elif e.kind == "array":
            tree[e.key] = np.array(value, copy=True)
        elif e.kind == "float":
            tree[e.key] = float(value)
        elif e.kind == "float?":
            tree[e.key] = None if value is None else float(value)
        elif e.kind == "int":
            tree[e.key] = int(value)
        elif e.kind == "bool":
            tree[e.key] = bool(value)
        elif e.kind == "materials":
            tree[e.key] = [m.to_dict() for m in value]
        elif e.kind == "rows":
            tree[e.key] = np.array(value, dtype=np.int64).reshape(-1, e.shape[1])
        elif e.kind == "numbers":
            tree[e.key] = {str(k): float(v) for k, v in value.items()}
        else:  # record
            tree[e.key] = {k: np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                           for k, v in value.items()}
    return tree


def _error(message: str) -> Exception:
    from coupling.io.checkpoint import CheckpointError

    return CheckpointError(message)


def _number(where: str, key: str, value, integer: bool = False):
    ok = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, ok):
        what = "an int" if integer else "a number"
        raise _error(f"{where}: {key} must be {what}, got {value!r}")
    return int(value) if integer else float(value)


def decode_state(entries, tree, where: str) -> dict:
    """The attribute values a state tree of :func:`encode_state` describes (arrays copied).

    Checks the structure only (every entry present, arrays of the declared
    dtype and shape, scalars of the declared type, no unknown item); the
    values are the owner's to check.

    Parameters
    ----------
    entries : sequence of StateEntry
    tree : dict
        From ``save_state()`` or :func:`coupling.io.checkpoint.read_checkpoint`.
    where : str
        What `tree` came from (a file name in quotes, ``"Scene.load_state"``),
        the start of every message.

    Returns
    -------
    dict
        ``{entry.attr: value}``.

    Raises
    ------
    coupling.io.checkpoint.CheckpointError
        A ``ValueError`` naming `where` and the item that is missing, unknown
        or of the wrong type, dtype or shape.
    """
    from .materials import Material

    if not isinstance(tree, dict):
        raise _error(f"{where}: a state must be a dict (a state tree), got {type(tree).__name__}")
    keys = {e.key for e in entries}
    unknown = sorted(set(tree) - keys)
    if unknown:
        raise _error(f"{where}: unknown state item {unknown[0]!r} (not declared by this scene)")
    values = {}
    for e in entries:
        if e.key not in tree:
            if e.optional:
                values[e.attr] = e.cls()
                continue
            raise _error(f"{where}: {e.key} is missing")
        value = tree[e.key]
        if e.kind == "arrays":
            if not isinstance(value, dict):
                raise _error(f"{where}: {e.key} must be a group of arrays, got {type(value).__name__}")
            specs = _array_specs(e.cls)
            extra = sorted(set(value) - set(specs))
            if extra:
                raise _error(f"{where}: unknown state item {e.key}/{extra[0]}")
            obj = e.cls.__new__(e.cls)
            for name, (dtype, trailing) in specs.items():
                if name not in value:
                    raise _error(f"{where}: {e.key}/{name} is missing")
                arr = value[name]
                if not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.ndim != 1 + len(trailing) \
                        or arr.shape[1:] != trailing:
                    got = (f"dtype {arr.dtype} shape {arr.shape}" if isinstance(arr, np.ndarray)
                           else repr(arr))
                    raise _error(f"{where}: {e.key}/{name} has {got}, expected {dtype} "
                                 f"(n{''.join(f', {d}' for d in trailing)})")
                setattr(obj, name, np.array(arr, copy=True, order="C"))
            values[e.attr] = obj
        elif e.kind == "array":
            dtype = np.dtype(e.dtype)
            if not isinstance(value, np.ndarray) or value.dtype != dtype or value.ndim != len(e.shape) \
                    or any(d is not None and d != s for d, s in zip(e.shape, value.shape)):
                got = (f"dtype {value.dtype} shape {value.shape}" if isinstance(value, np.ndarray)
                       else repr(value))
                want = "(" + ", ".join("n" if d is None else str(d) for d in e.shape) + \
                       ("," if len(e.shape) == 1 else "") + ")"
                raise _error(f"{where}: {e.key} has {got}, expected {dtype} {want}")
            values[e.attr] = np.array(value, copy=True, order="C")
        elif e.kind in ("float", "int"):
            values[e.attr] = _number(where, e.key, value, integer=e.kind == "int")
        elif e.kind == "float?":
            values[e.attr] = None if value is None else _number(where, e.key, value)
        elif e.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise _error(f"{where}: {e.key} must be a bool, got {value!r}")
            values[e.attr] = bool(value)
        elif e.kind == "materials":
            if not isinstance(value, (list, tuple)) or not all(isinstance(d, dict) for d in value):
                raise _error(f"{where}: {e.key} must be a list of parameter dicts, got {value!r}")
            try:
                values[e.attr] = [Material(**d) for d in value]
            except (TypeError, ValueError) as error:
                raise _error(f"{where}: stored {e.key} are invalid: {error}") from error
        elif e.kind == "rows":
            width = e.shape[1]
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "iu" or value.ndim != 2 \
                    or value.shape[1] != width:
                got = (f"dtype {value.dtype} shape {value.shape}" if isinstance(value, np.ndarray)
                       else repr(value))
                raise _error(f"{where}: {e.key} has {got}, expected int64 (n, {width})")
            values[e.attr] = [[int(v) for v in row] for row in value]
        elif e.kind == "numbers":
            if not isinstance(value, dict) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value.values()):
                raise _error(f"{where}: {e.key} must map names to numbers, got {value!r}")
            values[e.attr] = {k: float(v) for k, v in value.items()}
        else:  # record
            if not isinstance(value, dict):
                raise _error(f"{where}: {e.key} must be a group, got {value!r}")
            values[e.attr] = {k: np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                              for k, v in value.items()}
    return values


def _first_bad_row(bad: np.ndarray) -> int:
    return int(np.argwhere(bad)[0, 0])


def _show(value) -> str:
    """A row of values as the messages show it: ``-0.001`` or ``[nan, 0.0, 0.01]``."""
    value = np.asarray(value)
    return repr(value.item()) if value.ndim == 0 else repr(value.tolist())


def check_finite(where: str, name: str, values: np.ndarray, item: str = "row") -> None:
    """Raise a ``CheckpointError`` if `values` holds a NaN or an infinity.

    Parameters
    ----------
    where : str
        What the values came from (a file name in quotes), the start of the message.
    name : str
        Item, e.g. ``"particles/position"``.
    values : ndarray, shape (n, ...)
        Float array whose rows are items (particles, walls, ...), in any unit [any].
    item : str, optional
        What a row is, e.g. ``"particle"``; the message names the first bad one
        and its value.
    """
    values = np.asarray(values)
    if values.dtype.kind not in "fc" or values.size == 0:
        return
    bad = ~np.isfinite(values)
    if not bad.any():
        return
    if values.ndim == 0:
        raise _error(f"{where}: {name} must be finite, got {values.item()!r}")
    row = _first_bad_row(bad.reshape(bad.shape[0], -1).any(axis=1))
    raise _error(f"{where}: {name} of {item} {row} must be finite, got {_show(values[row])}")


def check_positive(where: str, name: str, values: np.ndarray, unit: str, item: str = "row") -> None:
    """Raise a ``CheckpointError`` unless every entry of `values` is finite and > 0.

    Parameters are those of :func:`check_finite`, plus the `unit` shown in the
    message (e.g. ``"m"``: ``radius of particle 3 must be finite and > 0 m, got -0.001``).
    """
    values = np.asarray(values)
    if values.size == 0:
        return
    good = np.isfinite(values) & (values > 0)
    if good.all():
        return
    row = _first_bad_row(~good.reshape(good.shape[0], -1).all(axis=1))
    raise _error(f"{where}: {name} of {item} {row} must be finite and > 0 {unit}, got "
                 f"{_show(values[row])}")
