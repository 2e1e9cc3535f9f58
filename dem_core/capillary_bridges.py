r"""Capillary bridges between wet spheres (and walls) of a :class:`~dem_core.scene.Scene`.

Contract
--------
:meth:`CapillaryMixin.add_capillary` makes spheres wet; from then on a liquid
bridge forms when two wet spheres (or a wet sphere and a wall) touch, persists
while the gap between their surfaces is below the bridge's rupture distance and
breaks beyond it (hysteresis: approaching spheres feel nothing until they
touch). The bridge force is attractive, central, and acts *in addition* to the
contact law of the pair (any registered law). Forces, ruptures and formation
are computed in the fused stepper (:mod:`dem_core.kernels.capillary`), on a
list of bridges of their own: a bridge survives candidate-list rebuilds and
needs no larger Verlet margin (a stretched bridge may leave the candidates).

The bridge physics (force, volume or suction, rupture distance, as functions
of the dimensionless separation ``s/R1``, of ``Pc R1/gamma`` or ``V/R1^3``
and of the radius ratio ``R1/R2``) is the model of
:func:`dem_core.capillary.bridge_model` named by
:attr:`CapillaryParameters.model`.

Modes
-----
``"suction"``
    Constant capillary pressure ``Pc`` (:attr:`CapillaryParameters.suction`,
    changed with :meth:`CapillaryMixin.set_suction`): each bridge's volume
    follows from ``Pc`` and its separation (liquid exchanged with a reservoir);
    :meth:`CapillaryMixin.liquid_volume` is the sum of the current volumes.
``"volume"``
    Constant liquid volume per bridge, with liquid migration: the bridges
    present at :meth:`CapillaryMixin.add_capillary` (the wet pairs touching then)
    get :attr:`CapillaryParameters.liquid_volume` ``V0`` each and every wet
    sphere a film of :attr:`CapillaryParameters.film_volume`. Then, exactly:

    * a bridge that breaks gives half its volume to each of its two spheres
      (a sphere–wall bridge: all of it to the sphere); a sphere's share is
      divided equally among its bridges still intact after the ruptures of
      that step, or, if it has none, added to its film;
    * a new bridge takes ``min(film_i, V0/2) + min(film_j, V0/2)`` from the
      films of its spheres (``min(film_i, V0)`` for a sphere–wall bridge); it
      forms only if that volume is positive and at least the model's smallest
      volume at ``R1``, otherwise the films are left as they are and the pair
      stays dry;
    * the force and rupture distance of a bridge whose volume grew beyond the
      model's range are those of the largest volume of the range (its liquid is
      kept).

    The total liquid (bridges + films) is conserved to round-off.

A new bridge acts from the step after the one it formed in.

Limitations (checked): not in a :class:`~dem_core.cell.PeriodicScene`; energy
tracking (``track_energy=True``) is refused (the capillary work is not one of
the energy terms); bridges form with spheres and walls only (not facets);
spheres added after :meth:`~CapillaryMixin.add_capillary` are dry.
:meth:`Scene.stress` counts the bridges between spheres with the contacts (the
bridges to walls are in the wall forces).

References
----------
.. [1] Lian, G., Thornton, C., Adams, M. J. (1993). J. Colloid Interface Sci. 161:138
   (rupture distance).
.. [2] Willett, C. D. et al. (2000). Langmuir 16:9396 (bridge force).
.. [3] Mani, R., Kadau, D., Herrmann, H. J. (2013). Granular Matter 15:447; Mani, R. et al.
   (2015). Phys. Rev. E 91:042204 (liquid migration between bridges).
.. [4] Scholtès, L., Chareyre, B., Nicot, F., Darve, F. (2009). Int. J. Eng. Sci. 47:64.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields

import numpy as np

from coupling import checks as chk

from .kernels import capillary as kcap
from .kernels import containers as ct
from .kernels import neighbors
from .state import StateEntry, check_finite

#: bridge models and modes (those of :mod:`dem_core.capillary`)
from .capillary import MODELS, MODES  # noqa: E402


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


@dataclass(frozen=True)
class CapillaryParameters:
    """Liquid and bridge model of the capillary bridges of a scene.

    Parameters
    ----------
    surface_tension : float
        Surface tension gamma of the liquid [N/m], > 0.
    contact_angle : float
        Contact angle theta of the liquid on the solid [rad], in [0, pi/2).
    model : str
        Bridge model, one of :data:`dem_core.capillary.MODELS`.
    mode : str
        ``"suction"`` (constant capillary pressure) or ``"volume"`` (constant
        volume per bridge, liquid migration); see the module docstring.
    suction : float, optional
        Capillary pressure ``Pc = p_nonwetting - p_wetting`` [Pa], > 0; required
        in mode ``"suction"``.
    liquid_volume : float, optional
        Volume ``V0`` [m^3] of each initial bridge and the largest volume a
        new bridge takes from the films, > 0; required in mode ``"volume"``.
    film_volume : float
        Initial film on each wet sphere [m^3], >= 0 (mode ``"volume"``).

    Raises
    ------
    ValueError
        A surface tension <= 0, a contact angle outside [0, pi/2), an unknown
        model or mode (the valid ones are listed), a missing or non-positive
        suction (suction mode) or liquid volume (volume mode).
    TypeError
        Non-numeric values, a model or mode that is not a str.
    """

    surface_tension: float
    contact_angle: float = 0.0
    model: str = "laplace_young"
    mode: str = "suction"
    suction: float | None = None
    liquid_volume: float | None = None
    film_volume: float = 0.0
    bridge: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        gamma = chk.real_scalar("surface_tension", self.surface_tension, lo=0.0, lo_open=True, unit="N/m")
        theta = chk.real_scalar("contact_angle", self.contact_angle, unit="rad")
        if not 0.0 <= theta < 0.5 * math.pi:
            raise ValueError(f"contact_angle must lie in [0, pi/2) rad for a wetting liquid, got {theta!r} rad "
                             f"({math.degrees(theta):.4g} degrees)")
        for name, value, valid in (("model", self.model, MODELS), ("mode", self.mode, MODES)):
            if not isinstance(value, str):
                raise TypeError(f"{name} must be a str, one of {', '.join(valid)}; got {value!r}")
            if value not in valid:
                raise ValueError(f"unknown capillary {name} {value!r}; choose one of {', '.join(valid)}")
        suction = self.suction
        if self.mode == "suction":
            if suction is None:
                raise ValueError("suction is required in mode 'suction' (the capillary pressure [Pa], > 0); "
                                 "got suction=None")
            suction = chk.real_scalar("suction", suction, lo=0.0, lo_open=True, unit="Pa")
        elif suction is not None:
            suction = chk.real_scalar("suction", suction, lo=0.0, lo_open=True, unit="Pa")
        volume = self.liquid_volume
        if self.mode == "volume":
            if volume is None:
                raise ValueError("liquid_volume is required in mode 'volume' (the volume of a bridge [m^3], "
                                 "> 0); got liquid_volume=None")
            volume = chk.real_scalar("liquid_volume", volume, lo=0.0, lo_open=True, unit="m^3")
        elif volume is not None:
            volume = chk.real_scalar("liquid_volume", volume, lo=0.0, lo_open=True, unit="m^3")
        film = chk.real_scalar("film_volume", self.film_volume, lo=0.0, unit="m^3")
        for name, value in (("surface_tension", gamma), ("contact_angle", theta), ("suction", suction),
                            ("liquid_volume", volume), ("film_volume", film)):
            object.__setattr__(self, name, value)
        if self.bridge is None:
            from .capillary import bridge_model
            object.__setattr__(self, "bridge", bridge_model(self.model, contact_angle=theta, mode=self.mode))

    def to_dict(self) -> dict:
        """The parameters as a dict of str/float/None (without the bridge model)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "bridge"}

    def x_bounds(self, r_lo: float, r_hi: float) -> tuple[float, float]:
        """Range of the model variable over smaller radii ``R1`` in ``[r_lo, r_hi]`` [m]."""
        if self.mode == "suction":
            g = self.surface_tension
            return self.suction * r_lo / g, self.suction * r_hi / g
        return self.liquid_volume / r_hi ** 3, self.liquid_volume / r_lo ** 3


@dataclass
class CapillaryState:
    """Bridges and wet spheres (rows ``0 .. n_bridges[0] - 1`` of the bridge arrays are the
    bridges, in order of formation; the arrays may have more rows, unused).

    Attributes
    ----------
    bridge_i : (c,) int32
        The sphere of each bridge.
    bridge_j : (c,) int32
        The other sphere (``i < j``), or the wall.
    bridge_wall : (c,) uint8
        1 for a sphere–wall bridge.
    volume : (c,) float64
        Liquid volume [m^3].
    force : (c,) float64
        Attractive force of the last step [N] (0 for a bridge formed in it).
    n_bridges : (1,) int64
        Number of bridges.
    events : (2,) int64
        Bridges formed in the stepper and bridges broken, since the first step.
    wet : (n,) uint8
        1 for a wet sphere.
    film : (n,) float64
        Liquid on a sphere outside bridges [m^3] (volume mode).
    """

    bridge_i: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    bridge_j: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    bridge_wall: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    volume: np.ndarray = field(default_factory=lambda: _empty((0,)))
    force: np.ndarray = field(default_factory=lambda: _empty((0,)))
    n_bridges: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    events: np.ndarray = field(default_factory=lambda: np.zeros(2, np.int64))
    wet: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    film: np.ndarray = field(default_factory=lambda: _empty((0,)))

    @property
    def n(self) -> int:
        """Number of bridges."""
        return int(self.n_bridges[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def reserve(self, rows: int) -> None:
        """Make room for at least ``rows`` bridges (existing rows kept)."""
        cap = self.bridge_i.shape[0]
        if rows <= cap:
            return
        new = max(rows, 2 * cap, 16)
        for name in ("bridge_i", "bridge_j", "bridge_wall", "volume", "force"):
            old = getattr(self, name)
            arr = np.zeros(new, old.dtype)
            arr[:cap] = old
            setattr(self, name, arr)

    def wet_rows(self, n: int) -> None:
        """Extend ``wet``/``film`` to ``n`` spheres (new spheres dry)."""
        k = self.wet.shape[0]
        if k < n:
            self.wet = np.concatenate([self.wet, np.zeros(n - k, np.uint8)])
            self.film = np.concatenate([self.film, np.zeros(n - k)])


#: entries of ``Scene._STATE`` (optional: files written before capillary bridges have none)
CAPILLARY_STATE = (StateEntry("capillary", "arrays", CapillaryState, optional=True),
                   StateEntry("_capillary_parameters", "record", dict, optional=True))


class CapillaryMixin:
    """Capillary bridges of a scene (see the module docstring)."""

    capillary: CapillaryState
    #: the parameters as :meth:`CapillaryParameters.to_dict` plus the bridge model's ``packed``
    #: array and range (``{}``: no capillary bridges)
    _capillary_parameters: dict

    def _init_capillary(self) -> None:
        self.capillary = CapillaryState()
        self._capillary_parameters = {}

    def capillary_parameters(self) -> CapillaryParameters | None:
        """The :class:`CapillaryParameters` of the scene (None: no capillary bridges)."""
        p = self.__dict__.get("_capillary_object")
        rec = self._capillary_parameters
        if not rec:
            return None
        if p is None or p.to_dict() != {k: rec[k] for k in p.to_dict()}:
            from .capillary import BridgeModel
            model = BridgeModel(rec["model"], rec["mode"], rec["contact_angle"], np.array(rec["packed"]),
                                (rec["x_lo"], rec["x_hi"]))
            p = CapillaryParameters(**{k: rec[k] for k in ("surface_tension", "contact_angle", "model", "mode",
                                                          "suction", "liquid_volume", "film_volume")},
                                    bridge=model)
            self.__dict__["_capillary_object"] = p
        return p

    def add_capillary(self, parameters: CapillaryParameters, ids=None) -> None:
        """Wet the spheres ``ids`` (default: all); bridges form at contact from now on.

        The wet pairs (and wet sphere–wall pairs) that touch now get a bridge at
        once (in volume mode of ``parameters.liquid_volume`` each).

        Parameters
        ----------
        parameters : CapillaryParameters
        ids : array_like of int or bool mask, optional
            Spheres made wet (default: every sphere of the scene now).

        Raises
        ------
        TypeError
            ``parameters`` not a :class:`CapillaryParameters`.
        ValueError
            A :class:`~dem_core.cell.PeriodicScene`, a scene with energy
            tracking, parameters other than those of an earlier call, no
            spheres, or a suction or liquid volume that cannot form a bridge
            between the wet spheres (``Pc R1/gamma`` or ``V0/R1^3`` outside the
            model's range for their radii).
        """
        if not isinstance(parameters, CapillaryParameters):
            raise TypeError(f"parameters must be a dem_core.CapillaryParameters, got {type(parameters).__name__}")
        self._check_capillary_scene()
        old = self.capillary_parameters()
        if old is not None and old.to_dict() != parameters.to_dict():
            raise ValueError(f"the scene already has capillary bridges with {old!r}; one set of capillary "
                             f"parameters per scene (change the suction with set_suction)")
        ps = self.particles
        if ps.n == 0:
            raise ValueError("the scene has no spheres to wet; add spheres before add_capillary")
        ids = chk.index_array("ids", np.arange(ps.n) if ids is None else ids, ps.n, "particle")
        if ids.size == 0:
            raise ValueError("ids selects no sphere")
        r = ps.radius[ids]
        self._check_bridge_range(parameters, float(r.min()), float(r.max()))
        cap = self.capillary
        cap.wet_rows(ps.n)
        new = ids[cap.wet[ids] == 0]
        cap.wet[ids] = 1
        if parameters.mode == "volume":
            cap.film[new] += parameters.film_volume
        rec = parameters.to_dict()
        rec.update(packed=np.array(parameters.bridge.packed, dtype=np.float64),
                   x_lo=float(parameters.bridge.x_range[0]), x_hi=float(parameters.bridge.x_range[1]))
        self._capillary_parameters = rec
        self.__dict__["_capillary_object"] = parameters
        self._initial_bridges(parameters)

    def _check_capillary_scene(self) -> None:
        from .scene import Scene

        if type(self)._advance_kernel is not Scene._advance_kernel:
            raise ValueError(f"capillary bridges are not available in a {type(self).__name__} (its stepper has "
                             f"no capillary term); use a Scene with walls")
        if self.track_energy:
            raise ValueError("energy tracking does not include the work of capillary bridges; create the Scene "
                             "with track_energy=False to add capillary bridges")

    @staticmethod
    def _check_bridge_range(p: CapillaryParameters, r_lo: float, r_hi: float) -> None:
        lo, hi = p.bridge.x_range
        x_lo, x_hi = p.x_bounds(r_lo, r_hi)
        if x_lo >= lo and x_hi <= hi:
            return
        if p.mode == "suction":
            raise ValueError(
                f"suction {p.suction!r} Pa cannot form a {p.model} bridge between spheres of radius "
                f"{r_lo:.4g}..{r_hi:.4g} m: Pc R1/gamma = {x_lo:.4g}..{x_hi:.4g} must lie in the model's range "
                f"{lo:.4g}..{hi:.4g}, i.e. suction in {lo * p.surface_tension / r_lo:.4g}.."
                f"{hi * p.surface_tension / r_hi:.4g} Pa")
        raise ValueError(
            f"liquid_volume {p.liquid_volume!r} m^3 cannot form a {p.model} bridge between spheres of radius "
            f"{r_lo:.4g}..{r_hi:.4g} m: V/R1^3 = {x_lo:.4g}..{x_hi:.4g} must lie in the model's range "
            f"{lo:.4g}..{hi:.4g}, i.e. liquid_volume in {lo * r_hi ** 3:.4g}..{hi * r_lo ** 3:.4g} m^3")

    def _initial_bridges(self, p: CapillaryParameters) -> None:
        """Bridges at the wet pairs that touch now (not already bridged)."""
        if self._need_rebuild:
            self.rebuild()
        cap, ps, ws, cs = self.capillary, self.particles, self.walls, self.contacts
        n_b = cap.n
        cap.reserve(n_b + cs.pair_i.size + cs.wall_particle.size)
        pair_bridge = np.zeros(cs.pair_i.size, np.uint8)
        wall_bridge = np.zeros(cs.wall_particle.size, np.uint8)
        kcap.mark_bridged(self._pair_start, cs.pair_j, self._wall_start, cs.wall_index, cap.bridge_i, cap.bridge_j,
                          cap.bridge_wall, n_b, pair_bridge, wall_bridge)
        setting = self._capillary_setting()
        if p.mode == "volume":              # the initial bridges bring their liquid: films of V0 first
            film = np.full(ps.n, np.inf)
            setting[kcap.S_XLO] = 0.0
        else:
            film = cap.film
        self.__dict__.pop("_capillary_work", None)       # its candidate marks are set anew
        cap.n_bridges[0] = kcap.form_bridges(
            setting_packed(self), setting, ps.position, ps.radius, ws.point, ws.normal, cs.pair_i, cs.pair_j,
            cs.wall_particle, cs.wall_index, cap.wet, film, cap.bridge_i, cap.bridge_j, cap.bridge_wall,
            cap.volume, cap.force, np.full((cap.bridge_i.shape[0], 5), np.nan), n_b, pair_bridge, wall_bridge)

    def _capillary_setting(self) -> np.ndarray:
        rec = self._capillary_parameters
        return np.array([rec["surface_tension"], rec["suction"] or 0.0, rec["liquid_volume"] or 0.0,
                         rec["x_lo"], rec["x_hi"], 1.0 if rec["mode"] == "volume" else 0.0])

    def set_suction(self, suction) -> None:
        """Set the capillary pressure [Pa] of the bridges (mode ``"suction"``), from the next step.

        Bridges beyond their new rupture distance break in the next step.

        Raises
        ------
        ValueError
            No capillary bridges, mode ``"volume"``, a suction <= 0 or one that
            cannot form a bridge between the wet spheres.
        """
        p = self.capillary_parameters()
        if p is None:
            raise ValueError("the scene has no capillary bridges; call add_capillary first")
        if p.mode != "suction":
            raise ValueError(f"set_suction needs mode 'suction'; the capillary bridges are in mode {p.mode!r}")
        suction = chk.real_scalar("suction", suction, lo=0.0, lo_open=True, unit="Pa")
        new = dataclasses.replace(p, suction=suction, bridge=p.bridge)
        wet = np.flatnonzero(self.capillary.wet)
        r = self.particles.radius[wet]
        self._check_bridge_range(new, float(r.min()), float(r.max()))
        self._capillary_parameters = {**self._capillary_parameters, "suction": suction}
        self.__dict__["_capillary_object"] = new

    def capillary_bridges(self) -> dict[str, np.ndarray]:
        """The bridges now, in order of formation (copies).

        Returns
        -------
        dict
            ``i`` (k,) int64 sphere; ``j`` (k,) int64 the other sphere or the wall;
            ``wall`` (k,) bool, True for a sphere–wall bridge; ``volume`` (k,) [m^3];
            ``force`` (k,) attractive force of the last step [N].
        """
        c = self.capillary
        k = c.n
        return {"i": c.bridge_i[:k].astype(np.int64), "j": c.bridge_j[:k].astype(np.int64),
                "wall": c.bridge_wall[:k].astype(bool), "volume": c.volume[:k].copy(),
                "force": c.force[:k].copy()}

    def liquid_volume(self) -> float:
        """Total liquid [m^3]: the bridges' volumes plus the films on the spheres."""
        c = self.capillary
        return float(np.sum(c.volume[:c.n]) + np.sum(c.film))

    # ------------------------------------------------------------ stepper
    def _bridges_container(self):
        """The :class:`~dem_core.kernels.containers.Bridges` of the next compiled call (None: none)."""
        if not self._capillary_parameters:
            return None
        cap, cs, n = self.capillary, self.contacts, self.particles.n
        n_b = cap.n
        cap.reserve(n_b + cs.pair_i.size + cs.wall_particle.size)
        cap.wet_rows(n)
        work = self.__dict__.get("_capillary_work")
        cand = (cs.pair_i.size, cs.wall_particle.size, cap.bridge_i.shape[0], n)
        if work is None or work["shape"] != cand:
            work = self.__dict__["_capillary_work"] = dict(
                shape=cand, pair_bridge=np.zeros(cand[0], np.uint8), wall_bridge=np.zeros(cand[1], np.uint8),
                broken=np.zeros(cand[2], np.uint8), count=np.zeros(n, np.int32), gift=np.zeros(n),
                cache=np.full((cand[2], 5), np.nan))
        setting = work.get("setting")
        values = self._capillary_setting()
        if setting is None:
            setting = work["setting"] = values
        else:
            setting[:] = values
        packed = setting_packed(self)
        # the stepper keeps the candidates' marks up to date; they are set anew for new candidate
        # lists or bridge arrays (the objects are held, so that their ids stay theirs)
        marked = (cs.pair_j, cs.wall_index, cap.bridge_i, cap.bridge_j, cap.bridge_wall, work["pair_bridge"])
        if tuple(map(id, marked)) != tuple(map(id, work.get("marked", ()))):
            kcap.mark_bridged(self._pair_start, cs.pair_j, self._wall_start, cs.wall_index, cap.bridge_i,
                              cap.bridge_j, cap.bridge_wall, n_b, work["pair_bridge"], work["wall_bridge"])
            work["marked"] = marked
        return tuple.__new__(ct.Bridges, (
            packed, setting, cap.wet, cap.film, cap.bridge_i, cap.bridge_j, cap.bridge_wall, cap.volume,
            cap.force, work["broken"], work["cache"], cap.n_bridges, cap.events, self._pair_start,
            self._wall_start, work["pair_bridge"], work["wall_bridge"], work["count"], work["gift"]))

    def _check_capillary_state(self, v: dict, where: str) -> None:
        """Refuse decoded capillary state (in the values `v` of ``Scene._check_state``) that
        no run could have produced."""
        from coupling.io.checkpoint import CheckpointError

        c, rec = v["capillary"], v["_capillary_parameters"]
        n, m = v["particles"].n, v["walls"].n
        k = int(c.n_bridges[0]) if c.n_bridges.shape == (1,) else -1
        cap = c.bridge_i.shape[0]
        if k < 0 or k > cap or any(getattr(c, a).shape[0] != cap for a in ("bridge_j", "bridge_wall", "volume",
                                                                             "force")):
            raise CheckpointError(f"{where}: capillary arrays have inconsistent lengths")
        if c.events.shape != (2,) or c.events.min() < 0:
            raise CheckpointError(f"{where}: capillary/events must be 2 counts >= 0, got {c.events.tolist()!r}")
        if c.wet.shape[0] > n or c.film.shape[0] != c.wet.shape[0]:
            raise CheckpointError(f"{where}: capillary/wet and film must have one row per sphere")
        i, j, w = c.bridge_i[:k], c.bridge_j[:k], c.bridge_wall[:k].astype(bool)
        if k and (i.min() < 0 or i.max() >= n or j.min() < 0 or (j[~w] >= n).any() or (j[w] >= m).any()):
            raise CheckpointError(f"{where}: capillary bridge indices out of range")
        check_finite(where, "capillary/volume", c.volume, "bridge")
        check_finite(where, "capillary/film", c.film, "sphere")
        if rec:
            try:
                from .capillary import BridgeModel
                CapillaryParameters(**{key: rec[key] for key in (
                    "surface_tension", "contact_angle", "model", "mode", "suction", "liquid_volume",
                    "film_volume")}, bridge=BridgeModel(rec["model"], rec["mode"], rec["contact_angle"],
                                                        np.asarray(rec["packed"], np.float64),
                                                        (rec["x_lo"], rec["x_hi"])))
            except (KeyError, TypeError, ValueError) as error:
                raise CheckpointError(f"{where}: capillary_parameters are invalid: {error}") from error
        elif k:
            raise CheckpointError(f"{where}: capillary bridges without capillary_parameters")

    def _write_capillary_vtk(self, folder: str, pvd: dict, k: int) -> None:
        """``bridges.pvd``: one line per bridge (sphere centre to sphere centre, or to the foot
        of the perpendicular on the wall) with its volume and force."""
        import os

        from .io import vtk

        if not self._capillary_parameters:
            return
        if "bridges" not in pvd:
            pvd["bridges"] = vtk.PVDSeries(os.path.join(folder, "bridges.pvd"))
            pvd["bridges"].truncate(np.nextafter(self.time, -np.inf))
        b = self.capillary_bridges()
        ps, ws = self.particles, self.walls
        a = ps.position[b["i"]]
        end = np.empty_like(a)
        sph = ~b["wall"]
        end[sph] = ps.position[b["j"][sph]]
        if (~sph).any():
            jw = b["j"][~sph]
            dist = np.einsum("ij,ij->i", a[~sph] - ws.point[jw], ws.normal[jw])
            end[~sph] = a[~sph] - dist[:, None] * ws.normal[jw]
        name = f"bridges_{k:06d}.vtu"
        vtk.write_contacts_vtu(os.path.join(folder, name), a, end,
                               {"volume": b["volume"], "force": b["force"], "wall": b["wall"].astype(np.float64)})
        pvd["bridges"].add(self.time, name)


def setting_packed(scene) -> np.ndarray:
    """The bridge model's ``packed`` array of `scene` (kept, one object per parameter set)."""
    rec = scene._capillary_parameters
    packed = rec["packed"]
    if not isinstance(packed, np.ndarray) or packed.dtype != np.float64 or not packed.flags.c_contiguous:
        packed = rec["packed"] = np.ascontiguousarray(packed, dtype=np.float64)
    return packed
