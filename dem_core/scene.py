"""The :class:`Scene`: a thin Python object over the SoA state and the kernels.

Lifecycle
---------
1. ``Scene(gravity, damping)``; add bodies with :meth:`Scene.add_spheres`,
   :meth:`Scene.add_wall`, :meth:`Scene.add_box` (each takes a
   :class:`~dem_core.materials.Material`), and :meth:`Scene.add_clump`,
   :meth:`Scene.add_mesh` / :meth:`Scene.add_facets`, :meth:`Scene.add_bonds`
   (:mod:`dem_core.scene_extensions`).
2. Advance with :meth:`Scene.step` (one step) or :meth:`Scene.run` (many, with a
   progress bar and callbacks). A time step above :meth:`Scene.critical_dt` is
   refused.
3. Couple through :attr:`Scene.exchange` (writing ``radius`` keeps each sphere's
   mass, as thermal expansion does, and updates its inertia; writing ``position``
   or ``radius`` rebuilds the candidate lists). A write is refused when it
   changes a radius by more than :data:`MAX_RADIUS_FACTOR` or out of its box,
   puts a centre on another or behind a wall; the next step is refused when the
   writes since the last one deepened an overlap by more than
   :data:`MAX_NEW_OVERLAP` of the radius. Measure with :meth:`Scene.energy`,
   :meth:`Scene.stress`, :meth:`Scene.coordination_number`, :meth:`Scene.porosity`;
   write with :meth:`Scene.write_vtk` and checkpoint with :meth:`Scene.save` /
   :meth:`Scene.load` (a restart continues bit for bit, with the same thread count).

One step
--------
::

    if some sphere moved > verlet_distance/2 (or a wall/sphere moved + ... > margin):
        (automatic verlet_distance: choose it for the next list, neighbors.adapt_margin)
        rebuild candidate lists (hierarchical grid), carry tangential history over
    sphere-sphere and sphere-wall contact forces -> per-thread buffers
    leapfrog: sum buffers + external + gravity, local damping, blocked DOFs
    walls move with their prescribed velocity; time += dt; callbacks
"""
from __future__ import annotations

import json
import math
import os
import weakref
from functools import partial
from typing import Callable

import numpy as np

from coupling._jit import get_num_threads, set_num_threads
from coupling.box import AXES as _AXES, FACES as _FACES, FaceList
from coupling.exchange import Exchange
from coupling.field import Field
from coupling.progress import bar as _progress_bar

from . import _checks as chk
from . import materials as mat
from .capillary_bridges import CAPILLARY_STATE, CapillaryMixin
from .kernels import containers as ct
from .kernels import facets as facet_kernels
from .kernels import forces, neighbors, stepper
from .kernels.entry import ResolvedKernel
from .materials import Material
from .scene_extensions import EXTENSION_STATE, ExtensionsMixin
from .state import (DOF_NAMES, ContactState, ParticleState, StateEntry, WallState, check_finite,
                    check_positive, decode_state, encode_state)

#: ``scene_format_version`` of the state trees of :meth:`Scene.save_state` (and so of
#: :meth:`Scene.save`)
FORMAT_VERSION = 2
#: ``scene_format_version`` values :meth:`Scene.load` reads (1: the layout of root attributes
#: and groups of multigrain before state trees)
SUPPORTED_FORMAT_VERSIONS = (1, 2)

_PARTICLE_FIELDS = [
    Field("position", "particles", (3,), "m", False, "rw"),
    Field("velocity", "particles", (3,), "m/s", False, "rw"),
    Field("angular_velocity", "particles", (3,), "rad/s", False, "rw"),
    Field("radius", "particles", (), "m", False, "rw"),  # mass kept, inertia 2/5 m r^2 updated
    Field("mass", "particles", (), "kg", True, "r"),
    Field("external_force", "particles", (3,), "N", True, "rw"),
    Field("external_torque", "particles", (3,), "N m", True, "rw"),
    Field("force", "particles", (3,), "N", True, "r"),
    Field("torque", "particles", (3,), "N m", True, "r"),
    Field("temperature", "particles", (), "K", False, "rw"),
    Field("wall_force", "walls", (3,), "N", True, "r"),
    Field("wall_position", "walls", (3,), "m", False, "r"),   # a point of each wall plane
    Field("wall_velocity", "walls", (3,), "m/s", False, "rw"),
    # touching sphere pairs (i < j) and their overlap r_i + r_j - |x_j - x_i|, for heat conduction
    Field("contact_pairs", "contacts", (2,), "", False, "r", np.int64),
    Field("contact_overlap", "contacts", (), "m", False, "r"),
    # normal force magnitude |F . n| of the contact force of the last step, same pairs
    Field("contact_normal_force", "contacts", (), "N", False, "r"),
]


_new = tuple.__new__
#: per scene: the :class:`ResolvedKernel` of each kernel it calls
_RESOLVED: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _check_radius(radius: np.ndarray) -> None:
    """Exchange rule of ``radius``: every radius > 0 m."""
    if radius.size and radius.min() <= 0:
        raise ValueError(f"radius must be > 0 m, got {float(radius.min())!r}")


def _check_temperature(temperature: np.ndarray) -> None:
    """Exchange rule of ``temperature``: every temperature > 0 K."""
    if temperature.size and temperature.min() <= 0:
        raise ValueError(f"temperature must be > 0 K, got {float(temperature.min())!r}")


_ENERGY_KEYS = ("kinetic", "gravitational", "elastic_normal", "elastic_shear",
                "dissipated_damping", "dissipated_friction", "dissipated_viscous",
                "work_external", "work_walls", "work_constraints")


#: a write through the exchange may scale a radius by at most this factor, up or down: a
#: larger jump is a unit mistake or a different sphere (the mass is kept, so the density
#: changes by the inverse cube of the factor); overlaps that growth makes are bounded by
#: MAX_NEW_OVERLAP. Thermal expansion changes radii by ~1e-4 per write
MAX_RADIUS_FACTOR = 4.0
#: writes through the exchange between two steps may deepen an overlap by at most this
#: fraction of the smaller radius (sphere–sphere) or of the radius (sphere–wall)
MAX_NEW_OVERLAP = 0.25


def _vector3(name, value):
    return chk.vector3(name, value)


def _positive_dt(dt):
    return chk.real_scalar("dt", dt, lo=0.0, lo_open=True, unit="s")


def _group_mask(value) -> int:
    return chk.integer("group_mask", value, lo=1, hi=2 ** 32 - 1, expected="a positive 32-bit mask")


def _fmt3(x) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in x) + "]"


class NonFiniteStateError(FloatingPointError):
    """The state of a run became non-finite (a NaN or infinite position, velocity or
    angular velocity, or periodic cell).

    Raised by :meth:`Scene.step`, :meth:`Scene.run` (and so by
    :meth:`Scene.advance` and a coupling manager) and by every candidate-list
    rebuild; the message names the array, the first bad particle and its value,
    and the step at which it was detected. The scene is left as it is, for
    inspection. A ``FloatingPointError`` (an ``ArithmeticError``), not a
    ``ValueError``: the input was accepted, the run diverged.
    """


#: units of the per-particle arrays a state must hold > 0
_POSITIVE_PARTICLE_ARRAYS = {"radius": "m", "mass": "kg", "inertia": "kg m^2", "temperature": "K"}


def _from_version_1(tree: dict, where: str) -> dict:
    """The state tree of a ``scene_format_version`` 1 checkpoint (root attributes and the
    groups ``particles``, ``walls``, ``contacts``, ``scene``, ``cell``, ...) in today's layout."""
    from coupling.io.checkpoint import CheckpointError

    old = dict(tree)
    out = {key: old.pop(key) for key in ("particles", "walls", "contacts", "bonds", "clumps", "facets")
           if key in old}
    scene = old.pop("scene", {})
    if not isinstance(scene, dict):
        raise CheckpointError(f"{where}: scene must be a group, got {scene!r}")
    out.update(scene)
    for key in ("materials", "boxes", "energy"):
        if key not in old:
            raise CheckpointError(f"{where}: attribute {key!r} is missing")
        try:
            out[key] = json.loads(old.pop(key))
        except (TypeError, ValueError) as error:
            raise CheckpointError(f"{where}: attribute materials, boxes or energy is not valid JSON: "
                                  f"{error}") from error
    if isinstance(out["boxes"], list) and all(isinstance(b, list) and len(b) == 6 for b in out["boxes"]):
        out["boxes"] = np.array(out["boxes"], dtype=np.int64).reshape(-1, 6)
    for key in ("time", "step_count", "damping", "rebuild_count", "parallel_threshold"):
        if key in old:
            out[key] = old.pop(key)
    for key in ("verlet_distance", "dt"):           # -1: not set
        if key in old:
            value = old.pop(key)
            out[key] = None if value == -1 else value
    for key in ("track_energy", "need_rebuild"):    # stored as 0 / 1
        if key in old:
            value = old.pop(key)
            out[key] = bool(value) if isinstance(value, int) else value
    out.setdefault("parallel_threshold", 2000)
    cell = old.pop("cell", None)
    if cell is not None:
        if not isinstance(cell, dict):
            raise CheckpointError(f"{where}: cell must be a group, got {cell!r}")
        cell = dict(cell)
        for key in ("pair_shift", "h_ref_inv"):
            if key in cell:
                out[key] = cell.pop(key)
        control = {"gain": old.pop("control_gain", 0.3), "max_rate": old.pop("control_max_rate", 0.0)}
        for key in ("mask", "target"):
            if f"control_{key}" in cell:
                control[key] = cell.pop(f"control_{key}")
        out["control"] = control
        out["cell"] = cell
    for key in ("threads", "periodic", "scene_format_version"):
        old.pop(key, None)
    if old:
        raise CheckpointError(f"{where}: unknown item {sorted(old)[0]!r} in a scene_format_version 1 "
                              f"checkpoint")
    out["scene_format_version"] = FORMAT_VERSION
    return out


def _no_pair_overrides() -> dict:
    """The values set per material pair of a scene without any (:meth:`Scene.set_pair_properties`):
    ``material`` (k, 2) int64 the two material indices ``i <= j`` of each pair, ``friction`` and
    ``restitution`` (k,) float64 [-] its values (NaN: the mixing rule)."""
    return {"material": np.zeros((0, 2), np.int64), "friction": np.zeros(0), "restitution": np.zeros(0)}


class Scene(ExtensionsMixin, CapillaryMixin):
    """A DEM scene of spheres and planar walls.

    Parameters
    ----------
    gravity : (3,) array_like
        Gravitational acceleration [m/s^2].
    damping : float
        Cundall's local (non-viscous) damping coefficient in [0, 1).
    verlet_distance : float, optional
        Verlet margin [m] of the candidate lists, kept fixed. Default (None):
        chosen at every rebuild by :func:`dem_core.kernels.neighbors.adapt_margin`,
        0.3 × the smallest radius at the first one, then the balance of the
        rebuild cost against the cost of the candidates for the displacement rate
        of the last interval, within [0.05, 0.5] × the smallest radius. The
        attribute reads the value in use (a float after the first rebuild);
        assigning a float fixes it, None makes it automatic again.
    track_energy : bool
        Accumulate the energy terms reported by :meth:`energy` (costs a few %).
    """

    def __init__(self, gravity=(0.0, 0.0, -9.81), damping=0.0, verlet_distance=None,
                 track_energy=False):
        self.gravity = _vector3("gravity", gravity)
        self.damping = chk.real_scalar("damping", damping, lo=0.0, hi=1.0, hi_open=True)
        #: the automatic Verlet distance: ``auto`` (1: adapted at rebuilds, 0: fixed) and
        #: ``rebuild_step`` (step count at the last rebuild of an automatic one, -1: none)
        self._verlet_rule: dict[str, float] = {}
        self.verlet_distance = verlet_distance
        self.track_energy = chk.flag("track_energy", track_energy)
        self.materials: list[Material] = []
        self.particles = ParticleState()
        self.walls = WallState()
        self.contacts = ContactState()
        self.boxes: list[list[int]] = []
        self._init_extensions()  # bonds, clumps, facets (scene_extensions.py)
        self._init_capillary()   # capillary bridges (capillary_bridges.py)
        self.time = 0.0
        self.step_count = 0
        self.dt: float | None = None
        #: time-step rule: None, the contact laws' estimate (P-wave, Rayleigh); or a
        #: :class:`~dem_core.timestep.StiffnessTimeStep` (from the contact stiffnesses)
        self.time_stepper = None
        self.rebuild_count = 0
        self._table = np.zeros((0, 0, mat.N_COLUMNS))
        #: values set per material pair (:meth:`set_pair_properties`), see :func:`_no_pair_overrides`
        self._pair_overrides = _no_pair_overrides()
        self._pair_start = np.zeros(1, np.int64)
        self._wall_start = np.zeros(1, np.int64)
        self._reference = np.zeros((0, 3))
        self._wall_reference = np.zeros((0, 3))
        self._need_rebuild = True
        self._critical_dt: float | None = None
        self._callbacks: list[tuple[int, Callable]] = []
        self._energy = dict.fromkeys(_ENERGY_KEYS, 0.0)
        self._bufs = None
        #: scenes with fewer spheres run on one thread
        self.parallel_threshold = 2000
        self._external_dirty = True
        self._external_nonzero = False
        self.exchange = self._new_exchange()

    # ------------------------------------------------------------------ bodies
    def _material_id(self, material: Material) -> int:
        if not isinstance(material, Material):
            raise TypeError(f"material must be a dem_core.Material, got {type(material).__name__}")
        for k, m in enumerate(self.materials):
            if m is material or m == material:
                return k
        self.materials.append(material)
        self._table = self._pair_table(self.materials, self._pair_overrides)
        self._critical_dt = None
        return len(self.materials) - 1

    @staticmethod
    def _pair_table(materials: list[Material], overrides: dict) -> np.ndarray:
        """:func:`~dem_core.materials.pair_table` of ``materials`` with the pair values
        ``overrides`` (as :attr:`_pair_overrides`)."""
        values = {}
        for (i, j), friction, restitution in zip(overrides["material"].tolist(), overrides["friction"].tolist(),
                                                 overrides["restitution"].tolist()):
            values[(i, j)] = (None if math.isnan(friction) else friction,
                              None if math.isnan(restitution) else restitution)
        return mat.pair_table(materials, values)

    def set_pair_properties(self, a: Material, b: Material, *, friction=None, restitution=None) -> None:
        """Set the friction and/or restitution of the material pair ``(a, b)``, in place of the
        values mixed from the two materials (YADE's ``MatchMaker(matches=...)`` for ``frictAngle``
        and ``en``).

        Spheres, walls and facets of materials ``a`` and ``b`` that touch use them, from the
        next step on; contacts keep their history. ``a`` and ``b`` are registered with the
        scene if they are not yet (as :meth:`add_spheres` would), so the call may come before
        or after the bodies are added.

        Parameters
        ----------
        a, b : Material
            The two materials, in either order (``a`` may be ``b``: the pair of a material with
            itself); they must use the same contact law.
        friction : float, optional
            Coulomb friction coefficient [-] of the pair, >= 0, instead of ``min(mu_a, mu_b)``;
            for every law.
        restitution : float, optional
            Normal coefficient of restitution [-] of the pair, in (0, 1], instead of the law's
            mixed one (``min(e_a, e_b)`` for Hertz–Mindlin, the mean for the viscoelastic law);
            the law's damping follows from it (:attr:`dem_core.laws.ContactLaw.mix_restitution`).

        None leaves that property to the mixing rule, or to the value an earlier call set:
        calling again for the same pair replaces only the properties given.

        Raises
        ------
        TypeError
            ``a`` or ``b`` is not a :class:`Material`, or a value is not a real number.
        ValueError
            A value out of its range or not finite; materials of different laws; a
            ``restitution`` for a law that takes none (the linear law: its damping is the
            scene's local damping) or for viscoelastic materials with ``kn, cn, ks, cs`` given
            directly.

        Examples
        --------
        The DEM8 benchmark's table (Dosta et al. 2024) for glass beads ``m1``, ``m2`` and ``steel``::

            scene.set_pair_properties(m1, m2, friction=0.2, restitution=0.45)
            scene.set_pair_properties(m1, steel, friction=0.2, restitution=0.4)
        """
        for name, m in (("a", a), ("b", b)):
            if not isinstance(m, Material):
                raise TypeError(f"{name} must be a dem_core.Material, got {type(m).__name__} {m!r}")
        if friction is not None:
            friction = chk.real_scalar("friction", friction, lo=0.0)
        if restitution is not None:
            restitution = chk.real_scalar("restitution", restitution, lo=0.0, hi=1.0, lo_open=True)
        if a.law != b.law:
            raise ValueError(f"materials {a.name or a!r} ({a.law}) and {b.name or b!r} ({b.law}) use "
                             "different contact laws: they never touch, so they have no pair properties")
        materials = list(self.materials)
        ids = []
        for m in (a, b):
            k = next((k for k, old in enumerate(materials) if old is m or old == m), None)
            if k is None:
                materials.append(m)
                k = len(materials) - 1
            ids.append(k)
        pair = [min(ids), max(ids)]
        rows = {key: value.copy() for key, value in self._pair_overrides.items()}
        hit = np.flatnonzero(np.all(rows["material"] == pair, axis=1))
        if hit.size == 0:
            if friction is None and restitution is None:
                return
            rows = {"material": np.vstack([rows["material"], [pair]]),
                    "friction": np.append(rows["friction"], np.nan),
                    "restitution": np.append(rows["restitution"], np.nan)}
            hit = np.array([rows["friction"].size - 1])
        if friction is not None:
            rows["friction"][hit[0]] = friction
        if restitution is not None:
            rows["restitution"][hit[0]] = restitution
        table = self._pair_table(materials, rows)  # refuses a restitution the law does not take
        self.materials[:] = materials
        self._pair_overrides = rows
        self._table = table
        self._critical_dt = None

    def pair_properties(self) -> dict:
        """The values set by :meth:`set_pair_properties`.

        Returns
        -------
        dict
            ``{(name_a, name_b): {"friction": f, "restitution": e}}`` per material pair with a
            value set (``None``: the mixing rule), ``a`` before ``b`` in the scene's material
            order; a material is named by its :attr:`Material.name`, or by its index in
            :attr:`materials` when it has no name or shares it with another material.
        """
        names = [m.name for m in self.materials]
        label = [n if n and names.count(n) == 1 else k for k, n in enumerate(names)]
        out = {}
        rows = self._pair_overrides
        for (i, j), friction, restitution in zip(rows["material"].tolist(), rows["friction"].tolist(),
                                                 rows["restitution"].tolist()):
            out[(label[i], label[j])] = {"friction": None if math.isnan(friction) else friction,
                                         "restitution": None if math.isnan(restitution) else restitution}
        return out

    def set_material(self, index: int, material: Material) -> None:
        """Replace material ``index`` by ``material`` (same contact law), e.g. to switch
        friction on after a frictionless compaction. Contacts keep their history.

        Raises
        ------
        ValueError
            No such material, or a different contact law.
        TypeError
            ``material`` is not a :class:`Material`.
        """
        if not isinstance(material, Material):
            raise TypeError(f"material must be a dem_core.Material, got {type(material).__name__}")
        index = chk.index("index", index, len(self.materials), "material")
        if material.law != self.materials[index].law:
            raise ValueError(f"material {index} uses the {self.materials[index].law} law; "
                             f"its replacement must too, got {material.law!r}")
        materials = list(self.materials)
        materials[index] = material
        table = self._pair_table(materials, self._pair_overrides)  # the pair values must still apply
        self.materials[index] = material
        self._table = table
        self._critical_dt = None

    def _check_law(self, mid: int, mask: int) -> None:
        law = self.materials[mid].law
        used = np.concatenate([self.particles.material, self.walls.material,
                               self.facets.material]).astype(np.int64)
        masks = np.concatenate([self.particles.group_mask, self.walls.group_mask,
                                self.facets.group_mask]).astype(np.int64)
        for k, m in enumerate(self.materials):
            if m.law != law:
                sel = used == k
                if sel.any() and (np.bitwise_or.reduce(masks[sel]) & mask):
                    raise ValueError(
                        f"material {self.materials[mid].name or mid!r} ({law}) would touch material "
                        f"{m.name or k!r} ({m.law}); bodies that can touch must share a contact law "
                        "(separate them with group masks)")

    def add_spheres(self, centers, radii, material: Material, velocity=None, group_mask=1,
                    temperature=293.15) -> np.ndarray:
        """Add spheres; returns their indices.

        Parameters
        ----------
        centers : (n, 3) array_like
            Centres [m], finite.
        radii : float or (n,) array_like
            Radii [m], > 0.
        material : Material
        velocity : (3,) or (n, 3) array_like, optional
            Initial velocity [m/s].
        group_mask : int
            Interaction mask (bodies interact when masks share a bit), in [1, 2^32).
        temperature : float or (n,) array_like
            Initial temperature [K], > 0.

        Raises
        ------
        TypeError
            Non-numeric values (strings, complex numbers, bools), a non-integral
            ``group_mask``, ``material`` not a :class:`Material`.
        ValueError
            Wrong shapes, non-finite or non-positive values; two spheres with
            identical centres (they would feel no force from each other: the
            contact normal is undefined); a centre behind a wall the sphere
            interacts with (outside a box), or a sphere wider than its box.
            Nothing is added then. Overlapping spheres are accepted.
        """
        c = chk.real_array("centers", centers)
        if c.ndim == 1 and c.shape == (3,):
            c = c[None, :]
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"centers must have shape (n, 3), got {c.shape}")
        n = c.shape[0]
        if not np.all(np.isfinite(c)):
            raise ValueError(f"centers must be finite; first bad row {np.argwhere(~np.isfinite(c))[0, 0]}")
        r = chk.real_array("radii", radii)
        if r.ndim == 0:
            r = np.full(n, float(r))
        if r.shape != (n,):
            raise ValueError(f"radii must be a number or have shape ({n},), got {r.shape}")
        if n and (not np.all(np.isfinite(r)) or r.min() <= 0):
            bad = r[~(np.isfinite(r) & (r > 0))][0]
            raise ValueError(f"radius must be finite and > 0 m, got {float(bad)!r}")
        v = np.zeros((n, 3)) if velocity is None else chk.real_array("velocity", velocity)
        v = np.broadcast_to(v, (n, 3)) if v.shape in ((3,), (n, 3)) else None
        if v is None:
            raise ValueError(f"velocity must have shape (3,) or ({n}, 3)")
        if not np.all(np.isfinite(v)):
            raise ValueError("velocity must be finite")
        temp = chk.real_array("temperature", temperature)
        if temp.shape not in ((), (n,)):
            raise ValueError(f"temperature must be a number or have shape ({n},), got {temp.shape}")
        temp = np.broadcast_to(temp, (n,))
        if n and (not np.all(np.isfinite(temp)) or temp.min() <= 0):
            raise ValueError(f"temperature must be > 0 K, got {float(temp.min())!r}")
        mask = _group_mask(group_mask)
        if not isinstance(material, Material):
            raise TypeError(f"material must be a dem_core.Material, got {type(material).__name__}")
        first = self.particles.n
        self._check_new_spheres(c, r, mask, first)
        mid = self._material_id(material)
        self._check_law(mid, mask)
        mass = material.density * 4.0 / 3.0 * np.pi * r ** 3
        q = np.zeros((n, 4))
        q[:, 0] = 1.0
        z3 = np.zeros((n, 3))
        self.particles.append(
            position=c, velocity=v, angular_velocity=z3, orientation=q, force=z3, torque=z3,
            external_force=z3, external_torque=z3, prescribed_velocity=z3, radius=r, mass=mass,
            inertia=0.4 * mass * r ** 2, temperature=temp, material=np.full(n, mid),
            blocked=np.zeros(n), group_mask=np.full(n, mask))
        self._structure_changed()
        return np.arange(first, first + n)

    def _check_new_spheres(self, c, r, mask, first) -> None:
        """Refuse coincident centres and spheres behind a wall or wider than a box (before adding)."""
        n = c.shape[0]
        if n == 0:
            return
        ps = self.particles
        pair = chk.coincident_pair(np.concatenate([ps.position, c]), np.arange(first, first + n))
        if pair is not None:
            i, j = pair
            where = c[j - first]
            raise ValueError(
                f"spheres {i} and {j} have the same centre {_fmt3(where)} m: coincident spheres feel "
                f"no force from each other (the contact normal is undefined); move one of them")
        masks = np.full(n, mask, np.uint32)
        ws = self.walls
        hit = chk.behind_walls(c, masks, ws.point, ws.normal, ws.group_mask)
        if hit is not None:
            k, w, dist = hit
            raise ValueError(self._behind_message(first + k, c[k], w, ws.point[w], ws.normal[w], dist))
        for b, ids in enumerate(self.boxes):
            if not mask & int(ws.group_mask[ids[0]]):
                continue
            lo, hi = self.box_bounds(b)
            self._check_fit(first + np.arange(n), r, lo, hi, f"box {b}")

    @staticmethod
    def _check_fit(index, r, lo, hi, box) -> None:
        span = hi - lo
        wide = 2.0 * r[:, None] > span[None, :]
        if wide.any():
            k, a = np.argwhere(wide)[0]
            raise ValueError(
                f"sphere {int(index[k])} (radius {r[k]:.6g} m) does not fit in {box}: its diameter "
                f"{2 * r[k]:.6g} m exceeds the box size {span[a]:.6g} m along {_AXES[a]}")

    def _behind_message(self, sphere, centre, wall, point, normal, dist, new_wall=False) -> str:
        box = next((b for b, ids in enumerate(self.boxes) if wall in ids), None)
        if box is not None:
            face = _FACES[self.boxes[box].index(wall)]
            where = f"outside box {box}: behind its {face} wall {wall}"
        else:
            where = f"behind the new wall {wall}" if new_wall else f"behind wall {wall}"
        return (f"sphere {sphere} (centre {_fmt3(centre)} m) is {where} (point {_fmt3(point)} m, "
                f"normal {_fmt3(normal)}): its centre is {-dist:.6g} m on the wrong side; spheres touch "
                f"a wall from the side its normal points to (a sphere behind it would be pushed "
                f"through or ignored)")

    def add_wall(self, point, normal, material: Material, velocity=(0.0, 0.0, 0.0), group_mask=1) -> int:
        """Add an infinite plane through ``point``; spheres touch it from the ``normal`` side.

        Raises
        ------
        ValueError
            Zero or non-finite vectors, a bad ``group_mask``, or a sphere it
            would interact with whose centre lies behind the plane.
        """
        p = _vector3("point", point)
        nrm = _vector3("normal", normal)
        length = np.linalg.norm(nrm)
        if length == 0:
            raise ValueError("normal must be a non-zero vector")
        nrm = nrm / length
        vel = _vector3("velocity", velocity)
        mask = _group_mask(group_mask)
        if not isinstance(material, Material):
            raise TypeError(f"material must be a dem_core.Material, got {type(material).__name__}")
        ps = self.particles
        hit = chk.behind_walls(ps.position, ps.group_mask, p[None], nrm[None], [mask])
        if hit is not None:
            k, _, dist = hit
            raise ValueError(self._behind_message(k, ps.position[k], self.walls.n, p, nrm, dist, new_wall=True))
        mid = self._material_id(material)
        self._check_law(mid, mask)
        self.walls.append(point=p[None], normal=nrm[None], velocity=vel[None], force=np.zeros((1, 3)),
                          material=[mid], group_mask=[mask])
        self._structure_changed()
        return self.walls.n - 1

    def add_box(self, lo, hi, material: Material, group_mask=1) -> FaceList:
        """Six inward-facing walls bounding ``[lo, hi]``.

        Returns
        -------
        FaceList
            The six wall ids in face order ``x_lo, x_hi, y_lo, y_hi, z_lo, z_hi``
            (:data:`coupling.box.FACES`), indexed by face name or position:
            ``walls["z_hi"]`` is ``walls[5]``, the top wall.

        Raises
        ------
        ValueError
            ``lo >= hi`` on an axis, or a sphere the box would interact with
            lying outside it or wider than it (nothing is added then).
        """
        lo = _vector3("lo", lo)
        hi = _vector3("hi", hi)
        if np.any(hi <= lo):
            raise ValueError(f"box needs lo < hi in every axis, got lo={lo}, hi={hi}")
        mask = _group_mask(group_mask)
        if not isinstance(material, Material):
            raise TypeError(f"material must be a dem_core.Material, got {type(material).__name__}")
        ps = self.particles
        sel = np.flatnonzero((ps.group_mask.astype(np.int64) & mask) != 0)
        if sel.size:
            x = ps.position[sel]
            below, above = x < lo, x > hi
            out = np.flatnonzero(np.any(below | above, axis=1))
            if out.size:
                k = int(sel[out[0]])
                a = int(np.argmax(below[out[0]] | above[out[0]]))
                face = _FACES[2 * a] if below[out[0], a] else _FACES[2 * a + 1]
                raise ValueError(f"sphere {k} (centre {_fmt3(ps.position[k])} m) is outside the box "
                                 f"[{_fmt3(lo)}, {_fmt3(hi)}] m, behind its {face} wall; spheres touch the "
                                 f"walls of a box from the inside only")
            self._check_fit(sel, ps.radius[sel], lo, hi, f"the box [{_fmt3(lo)}, {_fmt3(hi)}] m")
        ids = []
        for axis in range(3):
            n = np.zeros(3)
            n[axis] = 1.0
            ids.append(self.add_wall(lo, n, material, group_mask=mask))
            ids.append(self.add_wall(hi, -n, material, group_mask=mask))
        self.boxes.append(ids)
        return FaceList(ids)

    def box_bounds(self, box: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Current ``(lo, hi)`` of box ``box`` (its walls may have moved)."""
        if not self.boxes:
            raise ValueError("the scene has no box; pass lo and hi explicitly")
        ids = self.boxes[chk.index("box", box, len(self.boxes), "box", "boxes")]
        lo = np.array([self.walls.point[ids[2 * a], a] for a in range(3)])
        hi = np.array([self.walls.point[ids[2 * a + 1], a] for a in range(3)])
        return lo, hi

    def set_wall_velocity(self, wall: int, velocity) -> None:
        """Prescribe the translation velocity [m/s] of a wall."""
        wall = chk.index("wall", wall, self.walls.n, "wall")
        self.walls.velocity[wall] = _vector3("velocity", velocity)

    def block(self, ids, dofs: str = "xyz", velocity=None) -> None:
        """Block DOFs (``"xyz"``, ``"rxryrz"``, e.g. ``"xyzrxryrz"``) of spheres ``ids``.

        ``ids`` is a sphere index, a sequence of indices or a boolean mask of
        shape ``(n_particles,)``. Blocked translational DOFs move with
        ``velocity`` (default 0 m/s); blocked rotational DOFs keep their
        current angular velocity.
        """
        ids = chk.index_array("ids", ids, self.particles.n, "particle")
        if not isinstance(dofs, str):
            raise TypeError(f"dofs must be a str of DOF names (x, y, z, rx, ry, rz), got {dofs!r}")
        bits = 0
        s = dofs
        for name in ("rx", "ry", "rz", "x", "y", "z"):
            if name in s:
                bits |= DOF_NAMES[name]
                s = s.replace(name, "", 1)
        if s.strip():
            raise ValueError(f"unknown DOF names in {dofs!r}; use x, y, z, rx, ry, rz")
        if bits == 0:
            raise ValueError(f"dofs names no DOF, got {dofs!r}; use x, y, z, rx, ry, rz")
        vel = None if velocity is None else _vector3("velocity", velocity)
        self.particles.blocked[ids] |= np.uint8(bits)
        if vel is not None:
            self.particles.prescribed_velocity[ids] = np.broadcast_to(vel, (ids.size, 3))

    def add_callback(self, func: Callable[["Scene"], None], every: int = 1) -> None:
        """Call ``func(scene)`` after every ``every``-th step (recorders, plots, servos)."""
        if not callable(func):
            raise TypeError(f"callback must be callable, got {func!r}")
        self._callbacks.append((chk.integer("every", every, lo=1), func))

    def _structure_changed(self) -> None:
        self._need_rebuild = True
        self._critical_dt = None
        self._bufs = None

    # ---------------------------------------------------------------- exchange
    def _new_exchange(self) -> Exchange:
        """The coupling exchange over this scene's state: every field behind a getter
        (:meth:`_field_get`), writes through :meth:`_field_set`, the value rules of
        :func:`_check_radius` and :func:`_check_temperature`."""
        get = {f.name: partial(self._field_get, f.name) for f in _PARTICLE_FIELDS}
        put = {f.name: partial(self._field_set, f.name) for f in _PARTICLE_FIELDS if "w" in f.access}
        counts = {loc: partial(self._count, loc) for loc in ("particles", "walls", "contacts")}
        return Exchange(_PARTICLE_FIELDS, counts, get=get, set=put,
                        check={"radius": _check_radius, "temperature": _check_temperature})

    def _count(self, location: str) -> int:
        if location == "contacts":
            return self._touching()[1].shape[0]
        return self.walls.n if location == "walls" else self.particles.n

    def _field_get(self, name: str) -> np.ndarray:
        if name in ("contact_pairs", "contact_overlap"):
            return self._touching()[0 if name == "contact_pairs" else 1]
        if name == "contact_normal_force":
            return self._touching_normal_force()
        if name == "wall_force":
            return self.walls.force
        if name == "wall_velocity":
            return self.walls.velocity
        if name == "wall_position":
            return self.walls.point
        return getattr(self.particles, name)

    def _touching(self) -> tuple[np.ndarray, np.ndarray]:
        """Touching sphere pairs (int64, (k, 2)) and overlaps [m], computed once per state."""
        if not self.particles.n:
            return np.zeros((0, 2), np.int64), np.zeros(0)
        if self._need_rebuild:
            self.rebuild()
        key = self._touching_key()
        cached = self.__dict__.get("_touching_cache")
        if cached is None or cached[0] != key:
            cached = self._touching_cache = (key, *self._find_touching(key))
        return cached[1], cached[2]

    def _find_touching(self, key) -> tuple[np.ndarray, np.ndarray]:
        """The computation behind :meth:`_touching` (its cache ``key``): the touching
        candidate pairs and their overlaps now."""
        from .kernels.touching import touching_pairs
        ps, cs = self.particles, self.contacts
        pairs = np.empty((cs.pair_i.shape[0], 2), np.int64)
        overlap = np.empty(cs.pair_i.shape[0])
        k = touching_pairs(ps.position, ps.radius, cs.pair_i, cs.pair_j, pairs, overlap)
        return pairs[:k], overlap[:k]

    def _touching_key(self) -> tuple:
        """Cache key of :meth:`_touching`: the state it was computed for."""
        return (id(self.particles), self.step_count, self.rebuild_count, self._writes)

    def _touching_normal_force(self) -> np.ndarray:
        """Normal force magnitude [N] of the pairs of :meth:`_touching` (same order):
        :math:`|F \\cdot n|` of the contact force ``contacts.pair_force`` of the last step
        (0 before the first step) on the current unit branch vector; computed when read,
        once per state."""
        if not self.particles.n:
            return np.zeros(0)
        self._touching()
        key = self._touching_cache[0]
        cached = self.__dict__.get("_normal_force_cache")
        if cached is None or cached[0] != key:
            from .kernels.touching import touching_normal_forces
            ps, cs = self.particles, self.contacts
            out = np.empty(cs.pair_i.shape[0])
            k = touching_normal_forces(ps.position, ps.radius, cs.pair_i, cs.pair_j, cs.pair_force, out)
            cached = self._normal_force_cache = (key, out[:k])
        return cached[1]

    _writes = 0

    def _field_set(self, name: str, values: np.ndarray) -> None:
        """Store validated values (shape, finiteness and the check adapters done by the
        exchange) with their side effects."""
        self._writes += 1
        if name == "wall_velocity":
            self.walls.velocity[:] = values
            return
        if name == "radius":
            self._check_radius_write(values)
            self._remember_before_write()
            self.particles.radius[:] = values
            self.particles.inertia[:] = 0.4 * self.particles.mass * values ** 2
            self._need_rebuild = True
            self._critical_dt = None
            return
        if name == "position":
            self._check_position_write(values)
            self._remember_before_write()
        getattr(self.particles, name)[:] = values
        if name in ("external_force", "external_torque"):
            self._external_dirty = True
        if name == "position":
            self._need_rebuild = True

    # checks of the geometric writes (radius, position) through the exchange
    #: (key, position, radius) before the first such write since the last step, see _check_written_overlaps
    _write_snapshot = None

    def _check_radius_write(self, values: np.ndarray) -> None:
        """Refuse a radius that leaves its box or changes by more than MAX_RADIUS_FACTOR."""
        ps = self.particles
        old = ps.radius
        for b, ids in enumerate(self.boxes):
            lo, hi = self.box_bounds(b)
            inside = (ps.group_mask.astype(np.int64) & int(self.walls.group_mask[ids[0]])) != 0
            wide = inside[:, None] & (2.0 * values[:, None] > (hi - lo)[None, :])
            if wide.any():
                k, a = np.argwhere(wide)[0]
                raise ValueError(
                    f"radius of particle {k} would change from {old[k]:.6g} m to {values[k]:.6g} m: the "
                    f"sphere would not fit in box {b} (diameter {2 * values[k]:.6g} m > box size "
                    f"{(hi - lo)[a]:.6g} m along {_AXES[a]})")
        factor = values / old
        bad = np.flatnonzero((factor > MAX_RADIUS_FACTOR) | (factor < 1.0 / MAX_RADIUS_FACTOR))
        if bad.size:
            k = int(bad[np.argmax(np.abs(np.log(factor[bad])))])
            raise ValueError(
                f"radius of particle {k} would change from {old[k]:.6g} m to {values[k]:.6g} m, by a "
                f"factor {factor[k]:.3g}; one write may change a radius by a factor of at most "
                f"{MAX_RADIUS_FACTOR:g} up or down (dem_core.scene.MAX_RADIUS_FACTOR): the mass is kept, "
                f"as in thermal expansion, so the density would change by a factor {factor[k] ** -3:.3g}. "
                f"Check the unit (radius, not diameter, in m), or add spheres of the new size instead")

    def _check_position_write(self, values: np.ndarray) -> None:
        """Refuse moved centres that coincide with another centre or lie behind a wall."""
        ps = self.particles
        moved = np.flatnonzero(np.any(values != ps.position, axis=1))
        if moved.size == 0:
            return
        pair = chk.coincident_pair(values, moved)
        if pair is not None:
            i, j = pair
            k = j if j in set(moved.tolist()) else i
            raise ValueError(
                f"position of particle {k} would move from {_fmt3(ps.position[k])} m to "
                f"{_fmt3(values[k])} m, the centre of particle {i if k == j else j}: coincident spheres "
                f"feel no force from each other (the contact normal is undefined)")
        ws = self.walls
        hit = chk.behind_walls(values[moved], ps.group_mask[moved], ws.point, ws.normal, ws.group_mask)
        if hit is not None:
            k, w, dist = hit
            k = int(moved[k])
            raise ValueError(f"position of particle {k} would move from {_fmt3(ps.position[k])} m: "
                             + self._behind_message(k, values[k], w, ws.point[w], ws.normal[w], dist))

    def _remember_before_write(self) -> None:
        key = (id(self.particles), self.step_count)
        snap = self._write_snapshot
        if snap is None or snap[0] != key:
            self._write_snapshot = (key, self.particles.position.copy(), self.particles.radius.copy())

    def _check_written_overlaps(self) -> None:
        """Before a step: refuse overlaps that writes of radius/position since the last step deepened
        by more than MAX_NEW_OVERLAP of the (smaller) radius.

        The elastic energy of a sudden overlap turns into kinetic energy within
        one contact time (90 % of the radius launches steel spheres at km/s).
        Writes before the first step of a scene are checked too; overlaps made
        by :meth:`add_spheres` are not (they are the initial state). Periodic
        images and facets are not looked at.
        """
        snap = self._write_snapshot
        if snap is None:
            return
        key, x0, r0 = snap
        ps, ws = self.particles, self.walls
        if key != (id(ps), self.step_count) or x0.shape[0] > ps.n:
            self._write_snapshot = None         # a restored state, not the one written
            return
        x, r = ps.position, ps.radius
        if x0.shape[0] < ps.n:                  # spheres added after the writes start as they are
            x0 = np.concatenate([x0, x[x0.shape[0]:]])
            r0 = np.concatenate([r0, r[r0.shape[0]:]])
        if ps.n == 0:
            self._write_snapshot = None
            return
        # no overlap can deepen by more than the sum of two spheres' displacement and growth
        reach = np.linalg.norm(x - x0, axis=1) + np.maximum(r - r0, 0.0)
        if 2.0 * float(reach.max()) <= MAX_NEW_OVERLAP * float(r.min()):
            self._write_snapshot = None
            return
        worst = None                            # (fraction, what happens, particles involved)
        start, pi, pj = neighbors.build_pairs(x, r, ps.group_mask, 0.0)
        start, pi, pj = self._filter_pairs(start, pi, pj)
        if pi.size:
            new = r[pi] + r[pj] - np.linalg.norm(x[pj] - x[pi], axis=1)
            old = np.maximum(r0[pi] + r0[pj] - np.linalg.norm(x0[pj] - x0[pi], axis=1), 0.0)
            small = np.minimum(r[pi], r[pj])
            frac = (new - old) / small
            k = int(np.argmax(frac))
            if frac[k] > MAX_NEW_OVERLAP:
                i, j = int(pi[k]), int(pj[k])
                worst = (frac[k], f"push particles {i} and {j} into an overlap of {new[k]:.3g} m, "
                                  f"{100 * new[k] / small[k]:.0f} % of the smaller radius {small[k]:.3g} m "
                                  f"(it was {old[k]:.3g} m)", (i, j))
        for w in range(ws.n):
            sel = np.flatnonzero((ps.group_mask.astype(np.int64) & int(ws.group_mask[w])) != 0)
            if sel.size == 0:
                continue
            new = r[sel] - (x[sel] - ws.point[w]) @ ws.normal[w]
            old = np.maximum(r0[sel] - (x0[sel] - ws.point[w]) @ ws.normal[w], 0.0)
            frac = (new - old) / r[sel]
            k = int(np.argmax(frac))
            if frac[k] > MAX_NEW_OVERLAP and (worst is None or frac[k] > worst[0]):
                i = int(sel[k])
                worst = (frac[k], f"push particle {i} {new[k]:.3g} m, {100 * new[k] / r[i]:.0f} % of its "
                                  f"radius, into wall {w} (it was {old[k]:.3g} m)", (i,))
        if worst is None:
            self._write_snapshot = None
            return
        changes = "; ".join(f"particle {i}: position {_fmt3(x0[i])} -> {_fmt3(x[i])} m, radius "
                            f"{r0[i]:.6g} -> {r[i]:.6g} m" for i in worst[2])
        raise ValueError(
            f"the exchange writes of radius/position since the last step would {worst[1]} ({changes}); "
            f"writes may deepen an overlap by at most {MAX_NEW_OVERLAP:.0%} of the radius between two "
            f"steps (dem_core.scene.MAX_NEW_OVERLAP): the elastic energy of a sudden overlap launches "
            f"the spheres. Write positions/radii that do not overlap, or move them in smaller steps "
            f"with steps in between")

    # -------------------------------------------------------------- time step
    def critical_dt(self) -> float:
        """Critical time step [s]: P-wave (linear), Rayleigh (Hertz), ``sqrt(m/k)/2`` (viscoelastic);
        with a :attr:`time_stepper`, its estimate from the current contact stiffnesses."""
        if self.time_stepper is not None:
            return self.time_stepper.critical_dt(self)
        return self._law_critical_dt()

    def _law_critical_dt(self) -> float:
        """The contact laws' critical step [s] (and bonds' and clumps'), cached."""
        if self._critical_dt is None:
            dt = math.inf
            for k, m in enumerate(self.materials):
                sel = self.particles.material == k
                if sel.any():
                    dt = min(dt, mat.critical_dt_material(m, self.particles.radius[sel], self.particles.mass[sel]))
            self._critical_dt = min(dt, self._extensions_critical_dt())
        return self._critical_dt

    def _check_dt(self, dt: float) -> float:
        dt = _positive_dt(dt)
        crit = self.critical_dt()
        if dt > crit:
            raise ValueError(f"dt = {dt:.4g} s is above the critical time step {crit:.4g} s")
        return dt

    def threads(self) -> int:
        """Threads the kernels use: Numba's current count, or 1 for scenes smaller than
        :attr:`parallel_threshold` spheres (where a parallel launch costs more than it saves)."""
        if self.particles.n < self.parallel_threshold:
            return 1
        return get_num_threads()

    def _buffers(self):
        nt = get_num_threads()  # set by _advance from threads()
        n = self.particles.n
        b = self._bufs
        if b is None or b["f"].shape[0] != nt or b["f"].shape[1] != n or b["w"].shape[1] != self.walls.n:
            self._fold_energy()
            b = dict(f=np.zeros((nt, n, 3)), t=np.zeros((nt, n, 3)), w=np.zeros((nt, self.walls.n, 3)),
                     ec=np.zeros((nt, 4)), ei=np.zeros((nt, 5)), disp=np.zeros(nt), ww=np.zeros(1),
                     scratch=np.zeros((nt, forces.N_SCRATCH * forces.BLOCK)),
                     selected=np.zeros((nt, forces.BLOCK), np.int64))
            self._bufs = b
        return b

    @property
    def verlet_distance(self) -> float | None:
        """Verlet distance [m] in use (None before the first rebuild of an automatic one)."""
        return self._verlet_distance

    @verlet_distance.setter
    def verlet_distance(self, value) -> None:
        if value is not None:
            value = chk.real_scalar("verlet_distance", value, lo=0.0, lo_open=True, unit="m")
        self._verlet_distance = value
        self._verlet_rule = {"auto": 1.0 if value is None else 0.0, "rebuild_step": -1.0}

    def _margin(self) -> float:
        """The Verlet distance [m]; set to ``VERLET_INITIAL`` × the smallest radius if unset."""
        if self._verlet_distance is None:
            self._verlet_distance = (neighbors.VERLET_INITIAL * float(self.particles.radius.min())
                                     if self.particles.n else 1.0)
        return self._verlet_distance

    def _adapt_verlet_distance(self) -> None:
        """Set an automatic Verlet distance for the list about to be built
        (:func:`~dem_core.kernels.neighbors.adapt_margin`), from the last interval: its
        steps, the largest sphere displacement and wall/facet displacement since the last
        rebuild, and the old list's pairs that do not touch and of gap in [m/2, m)
        (deterministic: no timers)."""
        ps, ws, fs = self.particles, self.walls, self.facets
        last = int(self._verlet_rule["rebuild_step"])
        steps = self.step_count - last
        if last < 0 or steps <= 0 or self._verlet_distance is None or ps.n == 0:
            return
        k = min(ps.n, self._reference.shape[0])
        moved = float(np.sqrt(np.max(np.sum((ps.position[:k] - self._reference[:k]) ** 2, axis=1)))) if k else 0.0
        walls = 0.0
        if ws.n and self._wall_reference.shape == ws.point.shape:
            walls = float(np.max(np.abs(np.einsum("ij,ij->i", ws.point - self._wall_reference, ws.normal))))
        if fs.n and fs.vertex_reference.shape == fs.vertices.shape:
            walls = max(walls, float(np.sqrt(np.max(np.sum((fs.vertices - fs.vertex_reference) ** 2, axis=1)))))
        closing = max(2.0 * moved, moved + walls) / steps
        cs = self.contacts
        touching, outer = neighbors.count_gaps(ps.position, ps.radius, cs.pair_i, cs.pair_j,
                                               self._verlet_distance)
        self._verlet_distance = neighbors.adapt_margin(self._verlet_distance, ps.n, cs.pair_i.size - touching,
                                                       outer, closing, float(ps.radius.min()))

    def rebuild(self) -> None:
        """Rebuild the candidate lists now, keeping the history of persisting pairs.

        Raises
        ------
        NonFiniteStateError
            If a sphere position is not finite (checked first).
        """
        self._check_finite_state(("position",))
        ps, ws, cs = self.particles, self.walls, self.contacts
        n = ps.n
        if self._verlet_rule["auto"]:
            self._adapt_verlet_distance()
        margin = self._margin()
        use_rolling = bool(np.any(self._table[..., mat.C_ROLL_K] > 0))
        grid = neighbors.pair_grid(ps.position, ps.radius, margin) if n else None
        start, pi, pj = neighbors.build_pairs(ps.position, ps.radius, ps.group_mask, margin,
                                              self._pair_start, grid)
        start, pi, pj = self._filter_pairs(start, pi, pj)  # clump members, bonded pairs
        shear = np.zeros((pi.size, 3))
        force = np.zeros((pi.size, 3))
        rolling = np.zeros((pi.size if use_rolling else 0, 3))
        old_start = self._pair_start if self._pair_start.size == n + 1 else neighbors.row_starts(cs.pair_i, n)
        if cs.pair_i.size and pi.size:
            neighbors.transfer_history(old_start, cs.pair_j, cs.shear, cs.rolling, cs.pair_force,
                                       start, pj, shear, rolling, force)
        wstart, wi, ww = neighbors.build_wall_pairs(ps.position, ps.radius, ps.group_mask, margin,
                                                    ws.point, ws.normal, ws.group_mask)
        wshear = np.zeros((wi.size, 3))
        wforce = np.zeros((wi.size, 3))
        wrolling = np.zeros((wi.size if use_rolling else 0, 3))
        old_wstart = self._wall_start if self._wall_start.size == n + 1 else neighbors.row_starts(cs.wall_particle, n)
        if cs.wall_particle.size and wi.size:
            neighbors.transfer_history(old_wstart, cs.wall_index, cs.wall_shear, cs.wall_rolling, cs.wall_force,
                                       wstart, ww, wshear, wrolling, wforce)
        self.contacts = ContactState(pi, pj, shear, rolling, force, wi, ww, wshear, wrolling, wforce)
        self._pair_start, self._wall_start = start, wstart
        self._rebuild_extensions(margin, use_rolling, grid)  # sphere-facet candidates
        self._reference = ps.position.copy()
        self._wall_reference = ws.point.copy()
        self._need_rebuild = False
        self.rebuild_count += 1
        if self._verlet_rule["auto"]:
            self._verlet_rule["rebuild_step"] = float(self.step_count)

    def step(self, dt: float | None = None) -> None:
        """Advance the scene by one time step ``dt`` [s] (default: see :meth:`_default_dt`).

        Raises
        ------
        ValueError
            ``dt`` not finite and positive, or above :meth:`critical_dt`; no
            ``dt`` and no particles to derive one from; writes through the
            exchange that deepened an overlap by more than
            :data:`MAX_NEW_OVERLAP` of the radius (nothing is advanced then).
        NonFiniteStateError
            If the state is not finite after the step (see :meth:`run`).
        """
        dt = self._step_dt(dt)
        self._check_written_overlaps()
        self._external_dirty = True
        self._advance(1, dt)
        if self._need_rebuild:        # a non-finite state always asks for one (kernels/integrate.py)
            self._check_finite_state()
        self._after_step()

    def _step_dt(self, dt) -> float:
        """``dt`` checked by :meth:`_check_dt`; ``None``: :meth:`_default_dt`, which needs particles."""
        if dt is None:
            dt = self._default_dt()
            if not math.isfinite(dt):
                if self.particles.n == 0:
                    raise ValueError("the scene has no particles, so there is no default time step: add "
                                     "spheres with Scene.add_spheres first (or pass dt to move walls only)")
                raise ValueError(f"no default time step (critical_dt() is {dt!r}); pass dt")
        return self._check_dt(dt)

    #: per-particle arrays checked by :meth:`_check_finite_state` after steps
    _FINITE_ARRAYS = ("position", "velocity", "angular_velocity")

    def _check_finite_state(self, names: tuple[str, ...] | None = None) -> None:
        """Raise :class:`NonFiniteStateError` if a sphere array `names` holds NaN or inf.

        One sum per array (NaN and inf propagate into it); only when the sum is
        not finite is the first bad entry looked for, so a finite state costs
        ``O(n)`` additions and no allocation.
        """
        ps = self.particles
        if names is None:
            names = self._FINITE_ARRAYS
            if math.isfinite(float(sum(getattr(ps, name).sum() for name in names))):
                return            # one scalar test of the three sums: the common case
        for name in names:
            values = getattr(ps, name)
            if not values.size or math.isfinite(float(values.sum())):
                continue
            bad = ~np.isfinite(values)
            if not bad.any():
                continue          # finite values whose sum overflowed
            k = int(np.argwhere(bad)[0, 0])
            raise NonFiniteStateError(
                f"{name} of particle {k} is not finite ({values[k].tolist()!r}) at step "
                f"{self.step_count} (t = {self.time:.6g} s): the run diverged (time step too large, "
                f"a non-finite external force or exchanged value, or far too large overlaps); "
                f"the scene is left as it is for inspection")

    def _default_dt(self) -> float:
        """The :attr:`time_stepper`'s step if there is one; else :attr:`dt` if set, else the
        smallest ``dt_fraction`` of the scene's laws times the critical step (a half; a quarter
        with Hertz–Mindlin, whose Rayleigh estimate ignores the stiffening of fast impacts)."""
        if self.time_stepper is not None:
            return self.time_stepper.time_step(self)
        if self.dt is not None:
            return self.dt
        used, _ = mat.scene_laws(self.materials)
        return min((law.dt_fraction for law in used), default=0.5) * self.critical_dt()

    def _advance(self, n_steps: int, dt: float) -> None:
        """Run ``n_steps`` steps, rebuilding the candidate lists whenever needed.

        The one driver of every scene: the compiled call itself is
        :meth:`_advance_kernel` (a :class:`~dem_core.cell.PeriodicScene` has its
        own), a scene without spheres steps in :meth:`_advance_without_spheres`,
        and :meth:`_after_advance` ends the call.

        Raises
        ------
        ValueError
            Energy tracking with blocked clump members or with a law that reports
            no energy terms.
        """
        if self.particles.n == 0:
            self._advance_without_spheres(n_steps, dt)
            return
        if self.track_energy and self.clumps.n and np.any(self.particles.blocked[self.clumps.members]):
            raise ValueError("energy tracking needs clump members without blocked DOFs "
                             "(blocking a member has no effect on the clump)")
        if self.track_energy and self._capillary_parameters:
            raise ValueError("energy tracking does not include the work of capillary bridges; set "
                             "track_energy=False in a scene with capillary bridges")
        use_rolling = bool(np.any(self._table[..., mat.C_ROLL_K] > 0))
        predict = self._has_dashpots()
        fast = self._fast_path(use_rolling, predict)
        laws = self._law_kernels()
        global_threads = get_num_threads()
        threads = self.threads()
        if threads != global_threads:
            set_num_threads(threads)
        try:
            done = 0
            while done < n_steps:
                if self._need_rebuild or (use_rolling and (
                        self.contacts.rolling.shape[0] != self.contacts.pair_i.shape[0]
                        or self.facets.rolling.shape[0] != self.facets.particle.shape[0])):
                    if done:                  # the kernel asked: the whole state, not only positions
                        self._check_finite_state()
                    self.rebuild()
                clock = np.array([self.time, float(self.step_count)])
                k, again, broken = self._advance_kernel(laws, n_steps - done, dt, clock, use_rolling,
                                                        predict, fast)
                self.time = float(clock[0])
                self.step_count = int(clock[1])
                done += k
                if again:
                    self._need_rebuild = True
                if broken:
                    self._critical_dt = None
        finally:
            if threads != global_threads:
                set_num_threads(global_threads)
        self._after_advance()

    def _advance_without_spheres(self, n_steps: int, dt: float) -> None:
        """Steps of a scene without spheres: the walls move."""
        ws = self.walls
        for _ in range(n_steps):
            ws.point += ws.velocity * dt
            self.time += dt
            self.step_count += 1

    def _advance_kernel(self, laws, n_steps: int, dt: float, clock, use_rolling: bool, predict: bool,
                        fast: bool) -> tuple[int, bool, int]:
        """One call of :func:`~dem_core.kernels.stepper.advance`; returns
        ``(steps_done, needs_rebuild, bonds_broken)``."""
        ws, cs = self.walls, self.contacts
        bs, fs, cl = self.bonds, self.facets, self.clumps
        b = self._buffers()
        # tuple.__new__: the named tuples' own __new__ (keyword handling) costs more than the call;
        # no bonds, facets or clumps: None (the stepper's specialisation without their terms)
        bonds = facets = clumps = None
        if bs.n:
            bonds = _new(ct.Bonds, (bs.bond_i, bs.bond_j, bs.rest, bs.kn, bs.ks, bs.kr, bs.kt, bs.fn_max,
                                    bs.fs_max, bs.mb_max, bs.mt_max, bs.friction, bs.fragile, bs.shear,
                                    bs.bending, bs.twisting, bs.normal_force, bs.state, bs.break_time,
                                    bs.break_position))
        if fs.n:
            facets = _new(ct.Facets, (fs.vertices, fs.vertex_local, fs.vertex_mesh, fs.vertex_reference,
                                      fs.triangles, fs.facet_mesh, fs.material, fs.force, fs.mesh_center,
                                      fs.mesh_orientation, fs.mesh_velocity, fs.mesh_angular_velocity,
                                      fs.mesh_force, fs.mesh_torque, fs.particle, fs.index, fs.shear,
                                      fs.rolling, fs.contact_force, fs.point, fs.dist, fs.region,
                                      self._facet_partial(b)))
        if cl.n:
            clumps = _new(ct.Clumps, (cl.position, cl.velocity, cl.angular_momentum, cl.angular_velocity,
                                      cl.orientation, cl.mass, cl.inertia, cl.force, cl.torque,
                                      cl.member_start, cl.members, cl.member_offset, cl.member_orientation,
                                      self._member_buffer(b)))
        return self._resolved(stepper.advance, ("n_steps", "settings"))(
            laws, int(n_steps), self._bodies(), self._pairs(),
            _new(ct.Walls, (ws.point, ws.normal, ws.velocity, ws.material, ws.force, cs.wall_particle,
                            cs.wall_index, cs.wall_shear, cs.wall_rolling, cs.wall_force, self._wall_reference)),
            bonds, facets, clumps, self._settings(dt, clock, use_rolling, predict, fast),
            self._work(b, predict and fast),
            self._bridges_container())

    def _bodies(self) -> ct.Bodies:
        ps = self.particles
        return _new(ct.Bodies, (ps.position, ps.velocity, ps.angular_velocity, ps.orientation, ps.force,
                                ps.torque, ps.external_force, ps.external_torque, ps.prescribed_velocity,
                                ps.radius, ps.mass, ps.inertia, ps.material, ps.blocked))

    def _pairs(self, table=None) -> ct.Pairs:
        cs = self.contacts
        return _new(ct.Pairs, (self._table if table is None else table, cs.pair_i, cs.pair_j, cs.shear,
                               cs.rolling, cs.pair_force))

    def _settings(self, dt, clock, use_rolling, predict, fast) -> ct.Settings:
        """The call's scalars, each of one fixed type (the entry point does not check them)."""
        return _new(ct.Settings, (float(dt), self.gravity, float(self.damping), float(self.verlet_distance),
                                  bool(use_rolling), bool(self._has_external()), bool(self.track_energy),
                                  bool(predict), bool(fast), clock))

    def _work(self, b, predicted: bool = False) -> ct.Work:
        """The stepper's work arrays in the buffers ``b``; ``predicted``: with the per-sphere
        predicted velocities of the fast path with dashpots (allocated on first use)."""
        pred = forces.NO_PREDICTED
        if predicted:
            n = self.particles.n
            pred = b.get("predicted")
            if pred is None or pred.shape[0] != n:
                pred = b["predicted"] = np.zeros((n, 6))
        return _new(ct.Work, (b["f"], b["t"], b["w"], b["ec"], b["ei"], b["disp"], b["ww"], b["scratch"],
                              b["selected"], self._reference, pred))

    def _resolved(self, dispatcher, volatile=()) -> ResolvedKernel:
        """This scene's :class:`~dem_core.kernels.entry.ResolvedKernel` of ``dispatcher``
        (kept outside the instance, which stays picklable and copyable)."""
        per_scene = _RESOLVED.get(self)
        if per_scene is None:
            per_scene = _RESOLVED[self] = {}
        r = per_scene.get(dispatcher)
        if r is None:
            r = per_scene[dispatcher] = ResolvedKernel(dispatcher, volatile)
        return r

    def _member_buffer(self, b) -> np.ndarray:
        """``(m, 9)`` scratch of the clump members' state before a step (energy tracking only),
        kept in the buffers ``b``."""
        m = self.clumps.members.size if self.track_energy else 0
        if b.get("members") is None or b["members"].shape[0] != m:
            b["members"] = np.zeros((m, 9))
        return b["members"]

    def _facet_partial(self, b) -> np.ndarray:
        """``(n_threads, width)`` per-thread partial sums of the facet and mesh forces
        (:func:`~dem_core.kernels.facets.partial_width`), kept in the buffers ``b``."""
        fs = self.facets
        shape = (b["f"].shape[0], facet_kernels.partial_width(fs.n, fs.mesh_center.shape[0]))
        p = b.get("facet_partial")
        if p is None or p.shape != shape:
            p = b["facet_partial"] = np.zeros(shape)
        return p

    def _after_advance(self) -> None:
        """End of :meth:`_advance`: fold the energy terms of the call."""
        if self.track_energy:
            self._fold_energy()

    def _law_kernels(self) -> tuple:
        """The law tuple the kernels take (:func:`dem_core.laws.slots`), after checking that
        every law of the scene has the features it asks for.

        Raises
        ------
        ValueError
            Energy tracking with a law that reports no energy terms.
        """
        used, kernels = mat.scene_laws(self.materials)
        if self.track_energy:
            for law in used:
                if not law.energy:
                    raise ValueError(f"track_energy=True, but the {law.name} contact law reports no energy "
                                     "terms; use another law or Scene(track_energy=False)")
        return kernels

    def _fast_path(self, use_rolling: bool, predict: bool) -> bool:
        """Whether the sphere–sphere forces may take the block fast path
        (:func:`~dem_core.kernels.forces.block_sphere_sphere_forces`): one law in the scene
        and it allows the block path (``ContactLaw.block``), no rolling resistance, no
        energy tracking; dashpots (``predict``) or not."""
        used, _ = mat.scene_laws(self.materials)
        block = len(used) <= 1 and all(law.block for law in used)
        return block and not use_rolling and not self.track_energy

    def _has_dashpots(self) -> bool:
        """Whether a material pair of the scene has dashpots (``ContactLaw.has_dashpots``)."""
        used, _ = mat.scene_laws(self.materials)
        t = self._table
        for a in range(t.shape[0]):
            for b in range(t.shape[1]):
                slot = int(t[a, b, mat.C_SLOT])
                if slot >= 0 and used[slot].has_dashpots(t[a, b]):
                    return True
        return False

    def _has_external(self) -> bool:
        if self._external_dirty:
            ps = self.particles
            self._external_nonzero = bool(ps.external_force.any() or ps.external_torque.any())
            self._external_dirty = False
        return self._external_nonzero

    def _after_step(self) -> None:
        for every, func in self._callbacks:
            if self.step_count % every == 0:
                func(self)
                self._external_dirty = True  # a callback may have set external forces

    def run(self, n_steps: int | None = None, dt: float | None = None, *, t_end: float | None = None,
            progress: bool = True, callback: Callable[["Scene"], object] | None = None) -> None:
        """Run ``n_steps`` steps of ``dt`` [s], or steps until the first step end >= ``t_end`` [s].

        ``dt`` defaults to :attr:`dt`, else a safe fraction of the critical step; with a
        :attr:`time_stepper` and no ``dt``, the stepper's step, re-evaluated every
        ``interval`` steps (with ``t_end``: steps until the first step end at or after it).
        A diverged run stops at the step it diverged, with the step and the
        particle named: the integrator asks for a candidate-list rebuild as soon
        as a position or angular velocity is not finite (a velocity's NaN reaches
        the position in the same step), and positions, velocities and angular
        velocities are checked at every rebuild, so a finite run pays no extra
        pass over the state.

        Parameters
        ----------
        n_steps : int, optional
            Number of steps; give exactly one of ``n_steps`` and ``t_end``.
        dt : float, optional
            Time step [s].
        t_end : float, optional
            End time [s]: ``ceil((t_end - time) / dt)`` steps (none if the scene
            is already there); steps are never shortened, so the end time is
            reached or passed by less than one step.
        progress : bool
            Show a progress bar over steps (tqdm, on stderr) for 100 steps or more,
            where :mod:`coupling.progress` allows it (stderr a terminal,
            ``MULTIGRAIN_PROGRESS`` not 0).
        callback : callable(scene), optional
            Called after every step (the steps then run one at a time); for
            callbacks every N steps use :meth:`add_callback`.

        Raises
        ------
        ValueError
            As :meth:`step`, ``n_steps`` negative, both or neither of
            ``n_steps`` and ``t_end``, a non-finite ``t_end``.
        TypeError
            ``n_steps`` not an integer (an integral float such as ``1e5`` is
            accepted), ``t_end`` not a real number, ``callback`` not callable.
        NonFiniteStateError
            If the state became non-finite (a ``FloatingPointError``).
        """
        if (n_steps is None) == (t_end is None):
            raise ValueError(f"give exactly one of n_steps and t_end, got n_steps={n_steps!r}, "
                             f"t_end={t_end!r}")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable(scene), got {callback!r}")
        if n_steps is not None:
            n_steps = chk.integer("n_steps", n_steps, lo=0)
        else:
            t_end = chk.real_scalar("t_end", t_end, unit="s")
        progress = chk.flag("progress", progress)
        adaptive = dt is None and self.time_stepper is not None
        dt = self._step_dt(dt)
        if n_steps is None:
            n_steps = max(0, math.ceil((t_end - self.time) / dt - 1e-9))
        # an adaptive run to t_end does not know its step count: it runs until the end time
        until_time = adaptive and t_end is not None
        interval = self.time_stepper.interval if adaptive else None
        self._external_dirty = True
        bar = None
        if n_steps >= 100 and not until_time:
            bar = _progress_bar(n_steps, progress=progress)
        done = 0
        try:
            while True:
                if adaptive:
                    dt = self._step_dt(None)      # the time stepper's step, every `interval` steps
                if until_time:
                    if self.time >= t_end - 1e-9 * dt:
                        break
                    k = max(1, math.ceil((t_end - self.time) / dt - 1e-9))
                else:
                    k = n_steps - done
                    if k <= 0:
                        break
                if adaptive:
                    k = min(k, interval - self.step_count % interval)
                for every, _ in self._callbacks:
                    k = min(k, every - self.step_count % every)
                if bar is not None:
                    k = min(k, max(1, n_steps // 100))
                if callback is not None:
                    k = 1
                self._check_written_overlaps()        # a callback may have written through the exchange
                self._advance(k, dt)
                if self._need_rebuild:    # a non-finite state always asks for one
                    self._check_finite_state()
                done += k
                if self._callbacks:
                    self._after_step()
                if callback is not None:
                    callback(self)
                    self._external_dirty = True
                if bar is not None:
                    bar.update(k)
        finally:
            if bar is not None:
                bar.close()

    # ---------------------------------------------------------------- measures
    def _fold_energy(self) -> None:
        b = self._bufs
        if b is None:
            return
        e = self._energy
        ec, ei = b["ec"], b["ei"]
        e["elastic_normal"] = float(ec[:, 0].sum())
        e["elastic_shear"] = float(ec[:, 1].sum())
        e["dissipated_friction"] += float(ec[:, 2].sum())
        e["dissipated_viscous"] += float(ec[:, 3].sum())
        ec[:, 2:] = 0.0
        if self.track_energy:
            e["kinetic"] = float(ei[:, 0].sum())
            e["gravitational"] = float(ei[:, 1].sum())
        e["dissipated_damping"] += float(ei[:, 2].sum())
        e["work_external"] += float(ei[:, 3].sum())
        e["work_constraints"] += float(ei[:, 4].sum())
        ei[:, 2:] = 0.0
        e["work_walls"] += float(b["ww"][0])
        b["ww"][0] = 0.0

    def energy(self) -> dict[str, float]:
        """Energy terms [J] at the last force evaluation and their balance.

        ``total = kinetic + gravitational + elastic + dissipated - work`` is
        constant when the energy is conserved. Needs ``track_energy=True``.

        Accuracy (tests/test_energy.py): kinetic energy uses mid-step velocities,
        local damping and external work are exact for the leapfrog update, slip
        is integrated with the trapezoid rule and the springs of opening contacts
        count as dissipated, dashpot work uses the velocities the dashpots see, and
        ``dissipated_friction`` includes the change of a Hertz–Mindlin tangential
        spring's energy with its stiffness (the spring is incremental). The
        balance closes to < 0.1 % for an elastic gas and < 1 % with friction and
        damping at half the critical step; with Hertz–Mindlin dashpots use
        ``dt <= 0.1`` of the Rayleigh step for 1 %.
        """
        if not self.track_energy:
            raise ValueError("energy tracking is off; create the Scene with track_energy=True")
        e = dict(self._energy)
        e["elastic"] = e["elastic_normal"] + e["elastic_shear"]
        e["dissipated"] = e["dissipated_damping"] + e["dissipated_friction"] + e["dissipated_viscous"]
        e["work"] = e["work_external"] + e["work_walls"] + e["work_constraints"]
        e["total"] = e["kinetic"] + e["gravitational"] + e["elastic"] + e["dissipated"] - e["work"]
        return e

    def contact_mask(self) -> np.ndarray:
        """Boolean mask of the candidate sphere pairs that touch (``contacts.pair_i/j``)."""
        if self._need_rebuild and self.particles.n:
            self.rebuild()  # what the next step would do anyway; keeps restarts identical
        ps, cs = self.particles, self.contacts
        d = ps.position[cs.pair_j] - ps.position[cs.pair_i]
        return np.einsum("ij,ij->i", d, d) < (ps.radius[cs.pair_i] + ps.radius[cs.pair_j]) ** 2

    def stress(self, volume: float | None = None, kinetic: bool = True) -> np.ndarray:
        r"""Love–Weber stress tensor [Pa] of the sphere assembly (tension positive).

        .. math:: \sigma = \frac1V\Big(\sum_c f^c \otimes l^c - \sum_p m_p v_p\otimes v_p\Big)

        with :math:`f^c` the force on ``i`` and :math:`l^c = x_j - x_i` the branch
        vector of each sphere–sphere contact and of each capillary bridge between
        two spheres (its attractive force, along the branch: the capillary stress
        of Scholtès et al. 2009, tension positive); ``V`` defaults to the volume of
        the first box. Compression gives negative normal stresses (YADE's sign).

        References
        ----------
        .. [1] Love (1927), A Treatise on the Mathematical Theory of Elasticity.
        .. [2] Weber (1966), Bull. Liaison P. et Ch. 20:1.
        .. [3] Scholtès, Chareyre, Nicot, Darve (2009), Int. J. Eng. Sci. 47:64.
        """
        if volume is None:
            lo, hi = self.box_bounds()
            volume = float(np.prod(hi - lo))
        if not volume > 0:
            raise ValueError(f"volume must be > 0 m^3, got {volume!r}")
        ps, cs = self.particles, self.contacts
        l = ps.position[cs.pair_j] - ps.position[cs.pair_i]
        s = np.einsum("ka,kb->ab", cs.pair_force, l)
        if self._capillary_parameters:
            b = self.capillary_bridges()
            keep = ~b["wall"]
            lb = ps.position[b["j"][keep]] - ps.position[b["i"][keep]]
            f = b["force"][keep] / np.linalg.norm(lb, axis=1)
            s += np.einsum("k,ka,kb->ab", f, lb, lb)
        if kinetic:
            s -= np.einsum("k,ka,kb->ab", ps.mass, ps.velocity, ps.velocity)
        return s / volume

    def coordination_number(self, mechanical: bool = False) -> float:
        """Mean number of sphere–sphere contacts per sphere (``2 N_c / N_p``).

        ``mechanical=True`` excludes rattlers (spheres with fewer than 2 contacts,
        counting walls) and their contacts (Thornton 2000).
        """
        ps = self.particles
        if ps.n == 0:
            return 0.0
        touch = self.contact_mask()
        cs = self.contacts
        i, j = cs.pair_i[touch], cs.pair_j[touch]
        if not mechanical:
            return 2.0 * i.size / ps.n
        wall_touch = np.zeros(ps.n, np.int64)
        if cs.wall_particle.size:
            wd = np.einsum("ij,ij->i", ps.position[cs.wall_particle] - self.walls.point[cs.wall_index],
                           self.walls.normal[cs.wall_index])
            np.add.at(wall_touch, cs.wall_particle[wd < ps.radius[cs.wall_particle]], 1)
        from .measures_geometry import mechanical_coordination

        return mechanical_coordination(i, j, wall_touch, ps.n)

    def porosity(self, lo=None, hi=None) -> float:
        """Porosity of the box ``[lo, hi]`` (default: the first box), spheres cut at its faces."""
        from .measures_geometry import porosity_in_box

        if lo is None or hi is None:
            lo, hi = self.box_bounds()
        return float(porosity_in_box(self.particles.position, self.particles.radius,
                                     np.asarray(lo, float), np.asarray(hi, float)))

    def gather(self, name: str, root: int | None = None) -> np.ndarray:
        """A copy of the particle array `name` (a :class:`~dem_core.state.ParticleState` field).

        The serial form of :meth:`dem_core.parallel.DistributedScene.gather`, so one script
        reads the whole scene's arrays serially or under ``mpiexec``.

        Parameters
        ----------
        name : str
            ``"position"``, ``"velocity"``, ``"radius"``, ... (the field names).
        root : int, optional
            Accepted for the distributed form's signature: 0 or None on one rank.

        Returns
        -------
        ndarray
            A copy, in particle order (units of the field: [m], [m/s], ...).
        """
        names = tuple(ParticleState().arrays())
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, the name of a particle array, got {name!r}")
        if name not in names:
            raise ValueError(f"no particle array {name!r}; valid: {', '.join(names)}")
        if root is not None:
            chk.integer("root", root, lo=0, hi=0)
        return getattr(self.particles, name).copy()

    def unbalanced_force(self) -> float:
        """Mean resultant force on spheres over mean contact force (YADE's ``unbalancedForce``)."""
        ps = self.particles
        touch = self.contact_mask()
        cs = self.contacts
        fc = np.linalg.norm(cs.pair_force[touch], axis=1)
        if fc.size == 0 or not fc.mean() > 0.0:     # no contact carries force yet
            return math.inf
        res = ps.force + ps.external_force + ps.mass[:, None] * self.gravity
        free = ps.blocked == 0
        return float(np.linalg.norm(res[free], axis=1).mean() / fc.mean())

    # ------------------------------------------------------------------ output
    def write_vtk(self, folder: str) -> str:
        """Write spheres, walls and contacts as ``.vtu`` and append them to ``.pvd`` series.

        Returns the path of the particle file. Files are numbered by output
        (``particles_000000.vtu`` ...); ``particles.pvd``, ``walls.pvd`` and
        ``contacts.pvd`` open as time series in ParaView, and so do
        ``facets.pvd`` (triangles with the force on each) and ``bonds.pvd``
        (lines with state and normal force) when the scene has facets or bonds.
        """
        from .io import vtk

        os.makedirs(folder, exist_ok=True)
        series = self.__dict__.setdefault("_vtk_series", {})
        key = os.path.abspath(folder)
        if key not in series:
            series[key] = {k: vtk.PVDSeries(os.path.join(folder, f"{k}.pvd"))
                           for k in ("particles", "walls", "contacts")}
            for ser in series[key].values():  # a new run (or a restart) replaces later frames
                ser.truncate(np.nextafter(self.time, -np.inf))
        pvd = series[key]
        k = len(pvd["particles"].entries) if hasattr(pvd["particles"], "entries") else self.step_count
        ps, ws, cs = self.particles, self.walls, self.contacts
        name = f"particles_{k:06d}.vtu"
        vtk.write_particles_vtu(os.path.join(folder, name), ps.position, ps.radius, {
            "velocity": ps.velocity, "angular_velocity": ps.angular_velocity, "force": ps.force,
            "mass": ps.mass, "material": ps.material.astype(np.float64),
            "temperature": ps.temperature, "id": np.arange(ps.n, dtype=np.float64)})
        pvd["particles"].add(self.time, name)
        if ws.n:
            if self.boxes:
                lo, hi = self.box_bounds()
            elif ps.n:
                lo = ps.position.min(0) - ps.radius.max()
                hi = ps.position.max(0) + ps.radius.max()
            else:
                lo, hi = -np.ones(3), np.ones(3)
            wname = f"walls_{k:06d}.vtu"
            vtk.write_walls_vtu(os.path.join(folder, wname), ws.point, ws.normal, lo, hi,
                                {"force": ws.force, "velocity": ws.velocity})
            pvd["walls"].add(self.time, wname)
        touch = self.contact_mask()
        cs = self.contacts
        i, j = cs.pair_i[touch], cs.pair_j[touch]
        f = cs.pair_force[touch]
        nrm = ps.position[j] - ps.position[i]
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
        fn = -np.einsum("ij,ij->i", f, nrm)
        cname = f"contacts_{k:06d}.vtu"
        vtk.write_contacts_vtu(os.path.join(folder, cname), ps.position[i], ps.position[j],
                               {"normal_force": fn, "force": f})
        pvd["contacts"].add(self.time, cname)
        self._write_extensions_vtk(folder, pvd, k)  # facets, bonds
        self._write_capillary_vtk(folder, pvd, k)   # capillary bridges
        return os.path.join(folder, name)

    # ------------------------------------------------------------------ state
    #: the state of a scene, declared once: every attribute a step reads or a run accumulates
    #: (see :class:`~dem_core.state.StateEntry`); it drives :meth:`save_state`,
    #: :meth:`load_state`, :meth:`save` and :meth:`load`
    _STATE = (
        StateEntry("particles", "arrays", ParticleState),
        StateEntry("walls", "arrays", WallState),
        StateEntry("contacts", "arrays", ContactState),
        *EXTENSION_STATE,
        *CAPILLARY_STATE,
        StateEntry("materials", "materials"),
        StateEntry("_pair_overrides", "record", dict, optional=True),   # {} in older files
        StateEntry("boxes", "rows", shape=(None, 6)),
        StateEntry("gravity", "array", dtype=np.float64, shape=(3,)),
        StateEntry("damping", "float"),
        StateEntry("_verlet_distance", "float?"),     # key "verlet_distance": the property's value
        StateEntry("_verlet_rule", "numbers"),
        StateEntry("track_energy", "bool"),
        StateEntry("time", "float"),
        StateEntry("step_count", "int"),
        StateEntry("dt", "float?"),
        StateEntry("rebuild_count", "int"),
        StateEntry("parallel_threshold", "int"),
        StateEntry("_energy", "numbers"),
        StateEntry("_need_rebuild", "bool"),
        StateEntry("_reference", "array", dtype=np.float64, shape=(None, 3)),
        StateEntry("_wall_reference", "array", dtype=np.float64, shape=(None, 3)),
        StateEntry("_pair_start", "array", dtype=np.int64, shape=(None,)),
        StateEntry("_wall_start", "array", dtype=np.int64, shape=(None,)),
    )
    #: attributes that are not state, and why (tests/test_scene_state.py checks that every
    #: attribute of a scene is in :attr:`_STATE` or here)
    _NOT_STATE = {
        "exchange": "the coupling interface over this scene, made by __init__",
        "name": "the participant name, not state",
        "_callbacks": "functions; load_state keeps the scene's own",
        "time_stepper": "a setting (an object); load_state keeps the scene's own (the step it chose is dt)",
        "_table": "derived: materials.pair_table(materials, pair_overrides)",
        "_critical_dt": "derived, cached: critical_dt()",
        "_bufs": "scratch and per-thread accumulators (energy folded first), restart from zero",
        "_external_dirty": "derived, cached: whether external forces are non-zero",
        "_external_nonzero": "derived, cached: whether external forces are non-zero",
        "_vtk_series": "output files; write_vtk resumes its .pvd after a load",
        "_touching_cache": "derived, cached: touching pairs of the current state",
        "_normal_force_cache": "derived, cached: their normal forces",
        "_write_snapshot": "exchange writes since the last step; a restored state has none",
        "_writes": "count of exchange writes, a cache key",
        "_capillary_object": "derived, cached: the CapillaryParameters of _capillary_parameters",
        "_capillary_work": "scratch of the capillary stepper (candidate marks, migration sums, model values "
                           "at contact)",
    }
    #: ``kind`` of the checkpoint files :meth:`save` writes
    CHECKPOINT_KIND = "dem.scene"

    def save_state(self) -> dict:
        """The state of the scene as a state tree (:mod:`coupling.io.checkpoint`).

        Returns
        -------
        dict
            ``{key: value}`` for every entry of ``_STATE`` (the particle, wall,
            contact, bond, clump and facet arrays, the materials as their
            parameter dicts, boxes, clock, dt, energy accumulators, folded from
            the per-thread buffers first, and the candidate-list references and
            row starts), plus ``scene_format_version``
            (:data:`FORMAT_VERSION`): arrays, scalars, None, dicts and lists
            only, sharing no array with the scene. Callbacks, VTK series and
            scratch buffers are not included (``_NOT_STATE``).

        Notes
        -----
        :meth:`load_state` of this tree (or of what
        :func:`coupling.io.checkpoint.read_checkpoint` gives back after
        :meth:`save`), then the same steps, reproduce the run bit for bit (same
        thread count).
        """
        self._fold_energy()
        tree = encode_state(self._STATE, self)
        tree["scene_format_version"] = FORMAT_VERSION
        return tree

    def load_state(self, state: dict) -> None:
        """Restore a state tree of :meth:`save_state` (which may be loaded again later).

        The tree is checked as :meth:`load` checks a file; nothing is changed
        when it is refused. Per-thread buffers restart from zero (as after
        :meth:`load`) and the next :meth:`write_vtk` resumes its ``.pvd``
        series, dropping frames after the restored time. Callbacks are kept.

        Raises
        ------
        dem_core.io.CheckpointError
            A ``ValueError`` naming the item, as :meth:`load`.
        """
        self._restore(state, f"{type(self).__name__}.load_state")

    def save(self, path: str) -> None:
        """Write :meth:`save_state` to the HDF5 checkpoint `path` (atomically).

        The file is :func:`coupling.io.checkpoint.write_checkpoint` of the state
        tree, of kind :attr:`CHECKPOINT_KIND`, readable with h5py alone.
        """
        from coupling.io.checkpoint import write_checkpoint

        write_checkpoint(os.fspath(path), self.save_state(), kind=self.CHECKPOINT_KIND)

    @classmethod
    def load(cls, path: str) -> "Scene":
        """Restore a scene written by :meth:`save` (callbacks are not stored).

        Every state :meth:`save` writes is read back, before or after the first
        step, and the restored scene continues bit for bit (same thread count).
        Files of ``scene_format_version`` 1 are read too.

        Raises
        ------
        FileNotFoundError
            If `path` does not exist.
        dem_core.io.CheckpointError
            A ``ValueError`` naming the file: if it is corrupted or truncated
            (the HDF5 error is chained), not a multigrain DEM checkpoint (of
            this class: a periodic scene is loaded with
            :meth:`dem_core.cell.PeriodicScene.load`), of a
            ``scene_format_version`` other than :data:`SUPPORTED_FORMAT_VERSIONS`,
            or if an item is missing, has the wrong dtype or shape, or holds an
            invalid value: non-finite positions, velocities, forces or wall
            data, radii, masses, inertias or temperatures that are not > 0,
            indices out of range; for a periodic scene also a singular or
            inverted cell, a non-finite velocity gradient or servo target, a
            servo gain outside (0, 1]. The message names the item and, for
            per-particle arrays, the first bad particle and its value.
        """
        from coupling.io.checkpoint import checkpoint_kind, read_checkpoint

        path = os.fspath(path)
        tree = read_checkpoint(path)
        cls._check_kind(repr(path), checkpoint_kind(path), tree)
        scene = cls._empty()
        scene._restore(tree, repr(path))
        return scene

    @classmethod
    def _empty(cls) -> "Scene":
        """A scene whose state :meth:`_restore` replaces."""
        return cls()

    @classmethod
    def _check_kind(cls, where: str, kind: str | None, tree: dict) -> None:
        """Refuse a checkpoint of another kind (``kind`` None: a version-1 file)."""
        from coupling.io.checkpoint import CheckpointError

        if kind is None:
            if "particles" not in tree or "materials" not in tree:
                raise CheckpointError(f"{where} is a multigrain checkpoint but not of a DEM scene")
            kind = "dem.periodic_scene" if tree.get("periodic") else cls.CHECKPOINT_KIND
        if kind == "dem.periodic_scene" and kind != cls.CHECKPOINT_KIND:
            raise CheckpointError(f"{where} holds a periodic scene; load it with "
                                  "dem_core.cell.PeriodicScene.load")
        if kind != cls.CHECKPOINT_KIND:
            raise CheckpointError(f"{where} is a {kind!r} checkpoint, not of a DEM scene "
                                  f"({cls.CHECKPOINT_KIND!r})")

    def _restore(self, tree: dict, where: str) -> None:
        """Set the state of the state tree `tree` (named `where` in messages), checked first."""
        from coupling.io.checkpoint import CheckpointError

        if not isinstance(tree, dict):
            raise CheckpointError(f"{where}: a state must be a dict from save_state(), got "
                                  f"{type(tree).__name__}")
        supported = ", ".join(map(str, SUPPORTED_FORMAT_VERSIONS))
        if "scene_format_version" not in tree:
            raise CheckpointError(f"{where} has no scene_format_version item; this multigrain "
                                  f"reads scene_format_version {supported}")
        version = tree["scene_format_version"]
        if isinstance(version, bool) or not isinstance(version, int) or version not in SUPPORTED_FORMAT_VERSIONS:
            newer = isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION
            raise CheckpointError(
                f"{where} has scene_format_version {version!r}; this multigrain reads "
                f"scene_format_version {supported}"
                + ("; it was written by a newer multigrain: upgrade multigrain" if newer else ""))
        if version == 1:
            tree = _from_version_1(tree, where)
        tree = {key: value for key, value in tree.items() if key != "scene_format_version"}
        tree.setdefault("verlet_rule", {"auto": 0.0, "rebuild_step": -1.0})   # older files: fixed margin
        values = decode_state(self._STATE, tree, where)
        self._check_state(values, where)
        for attr, value in values.items():
            setattr(self, attr, value)
        self._pair_overrides = self._pair_overrides or _no_pair_overrides()   # {}: a file without them
        self._table = self._pair_table(self.materials, self._pair_overrides)
        self._critical_dt = None
        self._bufs = None  # scratch and per-thread accumulators restart from zero
        self._external_dirty = True
        for key in ("_vtk_series", "_touching_cache", "_normal_force_cache", "_write_snapshot",
                    "_capillary_object", "_capillary_work"):
            self.__dict__.pop(key, None)  # the next write_vtk resumes its .pvd, dropping later frames

    def _check_state(self, v: dict, where: str) -> None:
        """Refuse decoded state values `v` that no run could have produced (see :meth:`load`)."""
        from coupling.io.checkpoint import CheckpointError

        ps, ws, cs = v["particles"], v["walls"], v["contacts"]
        n, m = ps.position.shape[0], ws.point.shape[0]
        n_p, n_w = cs.pair_i.shape[0], cs.wall_particle.shape[0]
        rows = {"particles": (ps, {"*": n}), "walls": (ws, {"*": m}),
                "contacts": (cs, {"pair_i": n_p, "pair_j": n_p, "shear": n_p, "rolling": n_p,
                                  "pair_force": n_p, "wall_particle": n_w, "wall_index": n_w,
                                  "wall_shear": n_w, "wall_rolling": n_w, "wall_force": n_w})}
        for key, (state, counts) in rows.items():
            for name, arr in state.arrays().items():
                k = counts.get(name, counts.get("*"))
                if arr.shape[0] != k and not (name.endswith("rolling") and arr.shape[0] == 0):
                    raise CheckpointError(f"{where}: {key}/{name} has {arr.shape[0]} rows, expected {k}")
        if not np.all(np.isfinite(v["gravity"])):
            raise CheckpointError(f"{where}: gravity must be 3 finite numbers, got {v['gravity'].tolist()!r}")
        if not 0.0 <= v["damping"] < 1.0:
            raise CheckpointError(f"{where}: damping must lie in [0, 1), got {v['damping']!r}")
        boxes = v["boxes"]
        if not all(0 <= w < m for b in boxes for w in b):
            raise CheckpointError(f"{where}: boxes must list 6 wall ids in 0..{m - 1} per box, got {boxes!r}")
        if not set(v["_energy"]) <= set(_ENERGY_KEYS):
            raise CheckpointError(f"{where}: energy must map energy terms {_ENERGY_KEYS} to numbers, "
                                  f"got {v['_energy']!r}")
        n_materials = len(v["materials"])
        for key, ids in (("particles", ps.material), ("walls", ws.material)):
            if ids.size and (ids.max() >= n_materials or ids.min() < 0):
                raise CheckpointError(f"{where}: {key} material ids do not match the stored materials")
        self._check_pair_overrides(v["materials"], v["_pair_overrides"], where)
        if (n_p and (cs.pair_j.max() >= n or cs.pair_i.min() < 0)) or \
                (n_w and (cs.wall_index.max() >= m or cs.wall_particle.max() >= n
                          or cs.wall_index.min() < 0 or cs.wall_particle.min() < 0)):
            raise CheckpointError(f"{where}: contact indices out of range")
        for key, state, item in (("particles", ps, "particle"), ("walls", ws, "wall"),
                                 ("contacts", cs, "candidate")):
            for name, values in state.arrays().items():
                if key == "particles" and name in _POSITIVE_PARTICLE_ARRAYS:
                    check_positive(where, f"{key}/{name}", values, _POSITIVE_PARTICLE_ARRAYS[name], item)
                else:
                    check_finite(where, f"{key}/{name}", values, item)
        for key, state, item in (("particles", ps, "particle"), ("walls", ws, "wall")):
            if state.group_mask.size and state.group_mask.min() == 0:
                k = int(np.argmin(state.group_mask))
                raise CheckpointError(f"{where}: {key}/group_mask of {item} {k} must be a positive "
                                      f"32-bit mask, got 0")
        if n and int(ps.blocked.max()) > 63:
            k = int(np.argmax(ps.blocked))
            raise CheckpointError(f"{where}: particles/blocked of particle {k} must be a DOF mask "
                                  f"0..63, got {int(ps.blocked[k])}")
        if m:
            bad = np.abs(np.linalg.norm(ws.normal, axis=1) - 1.0) > 1e-9
            if bad.any():
                k = int(np.argmax(bad))
                raise CheckpointError(f"{where}: walls/normal of wall {k} must be a unit vector, "
                                      f"got {ws.normal[k].tolist()!r}")
        # the references of the last list rebuild; unused (and of any length) until the next
        # rebuild when one is due, e.g. in a scene saved before its first step
        for attr, k in (("_reference", n), ("_wall_reference", m)):
            check_finite(where, attr[1:], v[attr], "row")
            if not v["_need_rebuild"] and v[attr].shape[0] != k:
                raise CheckpointError(f"{where}: {attr[1:]} has shape {v[attr].shape}, expected ({k}, 3)")
        for attr in ("time", "dt", "verlet_distance"):
            value = v["_verlet_distance" if attr == "verlet_distance" else attr]
            if value is None and attr != "time":
                continue
            if not math.isfinite(value) or (attr == "time" and value < 0) or (attr != "time" and value <= 0):
                rule = ">= 0 s" if attr == "time" else f"> 0 {'s' if attr == 'dt' else 'm'} (or None: not set)"
                raise CheckpointError(f"{where}: {attr} must be finite and {rule}, got {value!r}")
        rule = v["_verlet_rule"]
        if set(rule) != {"auto", "rebuild_step"} or not all(map(math.isfinite, rule.values())):
            raise CheckpointError(f"{where}: verlet_rule must map 'auto' (0: fixed) and 'rebuild_step' "
                                  f"(-1: none yet) to finite numbers, got {rule!r}")
        for attr in ("step_count", "rebuild_count", "parallel_threshold"):
            if v[attr] < 0:
                raise CheckpointError(f"{where}: {attr} must be an int >= 0, got {v[attr]!r}")
        self._check_extension_state(v, where)
        self._check_capillary_state(v, where)

    def _check_pair_overrides(self, materials: list[Material], rows: dict, where: str) -> None:
        """Refuse stored pair values (:attr:`_pair_overrides`, ``{}``: none) that
        :meth:`set_pair_properties` could not have set."""
        from coupling.io.checkpoint import CheckpointError

        if rows == {}:
            return
        template = _no_pair_overrides()
        if set(rows) != set(template):
            raise CheckpointError(f"{where}: pair_overrides must hold {sorted(template)}, got {sorted(rows)}")
        k = rows["material"].shape[0] if isinstance(rows["material"], np.ndarray) else -1
        for key, empty in template.items():
            value = rows[key]
            if not isinstance(value, np.ndarray) or value.dtype.kind != empty.dtype.kind \
                    or value.shape[1:] != empty.shape[1:] or value.shape[0] != k:
                got = f"dtype {value.dtype} shape {value.shape}" if isinstance(value, np.ndarray) else repr(value)
                raise CheckpointError(f"{where}: pair_overrides/{key} has {got}, expected {empty.dtype} "
                                      f"({'k, 2' if key == 'material' else 'k,'}), k pairs")
        n = len(materials)
        pairs = rows["material"]
        for k, (i, j) in enumerate(pairs.tolist()):
            if not 0 <= i <= j < n or [i, j] in pairs[:k].tolist():
                raise CheckpointError(f"{where}: pair_overrides/material row {k} must name material ids "
                                      f"0 <= i <= j < {n} (each pair once), got {[i, j]!r}")
        friction, restitution = rows["friction"], rows["restitution"]
        bad = ~(np.isnan(friction) | ((friction >= 0.0) & np.isfinite(friction)))
        bad_e = ~(np.isnan(restitution) | ((restitution > 0.0) & (restitution <= 1.0)))
        for key, flags, rule in (("friction", bad, ">= 0"), ("restitution", bad_e, "in (0, 1]")):
            if flags.any():
                k = int(np.argmax(flags))
                raise CheckpointError(f"{where}: pair_overrides/{key} of pair {k} must be {rule} "
                                      f"(NaN: not set), got {float(rows[key][k])!r}")
        try:
            self._pair_table(materials, rows)
        except ValueError as error:
            raise CheckpointError(f"{where}: pair_overrides do not fit the stored materials: {error}") from error

    def __repr__(self) -> str:
        return (f"Scene(n_particles={self.particles.n}, n_walls={self.walls.n}, "
                f"time={self.time:.6g} s, step={self.step_count})")

    # ------------------------------------------------------- coupling participant
    #: participant name seen by :class:`coupling.manager.CouplingManager` (set per scene to couple several)
    name = "dem"

    def max_dt(self) -> float:
        """Largest step [s] a coupling manager may take: :meth:`_default_dt`
        (:attr:`dt` if set, else a safe fraction of :meth:`critical_dt`)."""
        return self._default_dt()

    def advance(self, n_steps: int, dt: float) -> None:
        """``n_steps`` steps of ``dt`` [s] in one call, as many :meth:`step` calls
        (callbacks included) would do; for a coupling manager's fixed sub-steps."""
        self.run(n_steps, dt, progress=False)
