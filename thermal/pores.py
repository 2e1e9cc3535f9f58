r"""The pore side of the heat network: the pore network as arrays, particle--pore
links, per-network link data, throat fluxes, external inflow and the particle Reynolds
number of each pore (pure functions over arrays).

Contract
--------
The thermal participant never holds a :class:`~flow.network.PoreNetwork`: it holds a
:class:`PoreFields`, the arrays the flow participant publishes as exchange fields
(``network_version``, ``network_porosity``, ``pore_centre``, ``pore_void_volume``,
``pore_volume``, ``pore_boundary``, ``pore_wall_area``, ``throat_pores``,
``throat_fluid_area``, ``throat_length``, ``pore_link_pairs``, ``pore_link_area``, see
:mod:`flow.engine`). :func:`pore_fields` builds the same arrays from a ``PoreNetwork``
for stand-alone use (:meth:`thermal.ThermalParticipant.set_flow`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from flow.geometry import pore_particle_links   # thermal reuses flow's geometry

from .conductance import pore_conductance

__all__ = ["GEOMETRY_FIELDS", "PoreFields", "network_links", "pore_fields", "pore_inflow",
           "pore_particle_links", "pore_reynolds", "throat_flux"]

#: exchange field of each :class:`PoreFields` attribute (``version``: ``network_version``)
GEOMETRY_FIELDS = {
    "version": "network_version", "porosity": "network_porosity", "centre": "pore_centre",
    "void_volume": "pore_void_volume", "volume": "pore_volume", "boundary": "pore_boundary",
    "wall_area": "pore_wall_area", "throats": "throat_pores",
    "fluid_area": "throat_fluid_area", "length": "throat_length",
    "link_pairs": "pore_link_pairs", "link_area": "pore_link_area",
}

#: per-item shape of each array of :class:`PoreFields` and the count it follows
_LAYOUT = {"centre": ("pores", (3,)), "void_volume": ("pores", ()), "volume": ("pores", ()),
           "boundary": ("pores", (6,)), "wall_area": ("pores", (6,)),
           "throats": ("throats", (2,)), "fluid_area": ("throats", ()),
           "length": ("throats", ()), "link_pairs": ("pore_links", (2,)),
           "link_area": ("pore_links", ())}


@dataclass(frozen=True)
class PoreFields:
    """One pore network as arrays (pores numbered as the flow participant's).

    Attributes
    ----------
    version : int
        ``network_version`` of the network, >= 1.
    porosity : float
        Void volume over box volume.
    centre : ndarray, shape (n_pores, 3)
        Power centres [m].
    void_volume, volume : ndarray, shape (n_pores,)
        Void and cell volume [m³].
    boundary : ndarray of bool, shape (n_pores, 6)
        The pore touches face ``FACES[f]``.
    wall_area : ndarray, shape (n_pores, 6)
        Its area on each face [m²].
    throats : ndarray of int64, shape (n_throats, 2)
        The pores a, b of each throat.
    fluid_area, length : ndarray, shape (n_throats,)
        Fluid cross-section [m²] and length [m] of each throat.
    link_pairs : ndarray of int64, shape (n_links, 2)
        (sphere, pore) of each particle--pore link.
    link_area : ndarray, shape (n_links,)
        Sphere surface inside the pore [m²].
    """

    version: int
    porosity: float
    centre: np.ndarray
    void_volume: np.ndarray
    volume: np.ndarray
    boundary: np.ndarray
    wall_area: np.ndarray
    throats: np.ndarray
    fluid_area: np.ndarray
    length: np.ndarray
    link_pairs: np.ndarray
    link_area: np.ndarray

    @property
    def n_pores(self) -> int:
        """Number of pores."""
        return self.void_volume.shape[0]

    @property
    def n_throats(self) -> int:
        """Number of throats."""
        return self.throats.shape[0]

    @classmethod
    def from_arrays(cls, version, porosity, **arrays):
        """Validated copies (``ValueError`` naming the exchange field whose length or
        values disagree with the others: the pore fields must all hold ``n_pores`` items,
        the throat fields ``n_throats``, the link fields ``n_links``; indices in range)."""
        counts = {}
        out = {}
        for key, (location, shape) in _LAYOUT.items():
            a = np.asarray(arrays[key])
            name = GEOMETRY_FIELDS[key]
            if a.shape[1:] != shape or a.ndim != 1 + len(shape):
                raise ValueError(f"field {name!r} must have shape (n, *{shape}), got {a.shape}")
            n = counts.setdefault(location, (a.shape[0], name))
            if a.shape[0] != n[0]:
                raise ValueError(f"field {name!r} has {a.shape[0]} items but {n[1]!r} has "
                                 f"{n[0]}: the {location} fields of network version {version} "
                                 "must agree (write them all before the step)")
            dtype = np.int64 if key in ("throats", "link_pairs") else np.float64
            out[key] = np.array(a, dtype=bool if key == "boundary" else dtype)
        n_pores = counts["pores"][0]
        for key in ("throats", "link_pairs"):
            idx = out[key][:, 1] if key == "link_pairs" else out[key]
            if idx.size and (idx.min() < 0 or idx.max() >= n_pores):
                raise ValueError(f"field {GEOMETRY_FIELDS[key]!r} names pore "
                                 f"{int(idx.min() if idx.min() < 0 else idx.max())}, outside "
                                 f"0..{n_pores - 1}")
        if out["link_pairs"].size and out["link_pairs"][:, 0].min() < 0:
            raise ValueError("field 'pore_link_pairs' names a negative sphere index")
        if np.any(out["void_volume"] <= 0.0):
            bad = int(np.flatnonzero(out["void_volume"] <= 0.0)[0])
            raise ValueError(f"pore {bad} has void volume {out['void_volume'][bad]:.3g} m^3 "
                             "<= 0 (spheres overlap too much): its heat capacity would be <= 0")
        return cls(version=int(version), porosity=float(porosity), **out)

    def as_tree(self) -> dict:
        """The arrays and scalars as a dict (a state tree; :meth:`from_arrays` inverts it)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def pore_fields(network, version):
    """:class:`PoreFields` of a :class:`~flow.network.PoreNetwork` (the arrays its
    flow participant publishes), numbered ``version``."""
    g = network.geometry
    part, pore, area = pore_particle_links(network)
    return PoreFields.from_arrays(
        version, network.porosity(), centre=g["centre"][network.cells],
        void_volume=network.void_volume, volume=g["volume"][network.cells],
        boundary=network.boundary, wall_area=network.wall_area, throats=network.throats,
        fluid_area=g["fluid_area"], length=g["length"],
        link_pairs=np.column_stack([part, pore]), link_area=area)


def network_links(pores, fluid, n_particles, pore_conduction):
    """The per-network data of the heat network (a dict) of :class:`PoreFields`
    ``pores``: pore ``capacity`` [J/K], the particle--pore links (``link_particle``,
    ``link_pore``, ``link_area`` [m²]) of the first ``n_particles`` spheres, throat
    conductances ``pore_g`` [W/K] (0 without ``pore_conduction``), cell ``volume``
    [m³], ``porosity``, the pores ``on_face`` and the node indices of the links
    (particles first, then pores)."""
    cap_new = fluid.density * fluid.heat_capacity * pores.void_volume
    part, pore, area = pores.link_pairs[:, 0], pores.link_pairs[:, 1], pores.link_area
    inside = part < n_particles
    nd = dict(capacity=cap_new, link_particle=part[inside], link_pore=pore[inside],
              link_area=area[inside],
              pore_g=pore_conductance(pores.fluid_area, pores.length, fluid.conductivity)
              * float(pore_conduction),
              volume=pores.volume,
              porosity=pores.porosity)
    n = n_particles
    nd.update(on_face=pores.boundary.any(axis=1),
              node_particle=nd["link_particle"],
              node_pore=n + nd["link_pore"],
              node_throat_a=n + pores.throats[:, 0],
              node_throat_b=n + pores.throats[:, 1])
    return nd


def throat_flux(network, pressure):
    """Flux through each throat of a :class:`~flow.network.PoreNetwork` from
    ``throats[:, 0]`` to ``throats[:, 1]`` [m³/s] for the pore ``pressure`` [Pa] (zeros
    without network or pressure), as its flow participant publishes it."""
    if network is None or pressure is None:
        return np.zeros(0 if network is None else network.n_throats)
    t = network.throats
    return network.conductance * (pressure[t[:, 0]] - pressure[t[:, 1]])


def pore_inflow(network, pressure, on_face=None):
    r"""Net fluid inflow from outside a :class:`~flow.network.PoreNetwork` into each
    pore [m³/s].

    :math:`(\mathsf L p)_f` on the pores touching a box face (``on_face``, default
    from the network), 0 inside (where, for a steady solve, it vanishes to solver
    precision; a transient solve's storage term is not an exchange with the outside)."""
    if network is None or pressure is None:
        return np.zeros(0 if network is None else network.n_pores)
    if on_face is None or on_face.shape != (network.n_pores,):
        on_face = network.boundary.any(axis=1)
    return np.where(on_face, network.laplacian() @ pressure, 0.0)


def pore_reynolds(network, nd, fluid, flux, inflow, radius, cache_diameter):
    r"""Particle Reynolds number of each pore.

    :math:`\mathrm{Re} = \rho_f u_s d / \mu` with the mean diameter :math:`d` of the
    pore's spheres (``radius`` [m]) and the superficial velocity estimate
    :math:`u_s = Q_f / V_f^{2/3}`, :math:`Q_f = \tfrac12(\sum_t |q_t| + |e_f|)` the
    throughput of the pore (throat ``flux``, external ``inflow`` [m³/s]) and
    :math:`V_f` its total (cell) volume. ``network`` is a :class:`PoreFields` (or
    anything with ``n_pores`` and ``throats``), ``nd`` the data of
    :func:`network_links`; it keeps :math:`V_f^{2/3}` and, with ``cache_diameter``
    (radii that do not change), :math:`d`.
    """
    if flux.size == 0 and inflow.size == 0:
        return np.zeros(network.n_pores)
    q = np.abs(flux)
    through = np.abs(inflow) + np.bincount(network.throats[:, 0], q, network.n_pores) \
        + np.bincount(network.throats[:, 1], q, network.n_pores)
    if "area_scale" not in nd:                         # per network: V_f^(2/3)
        nd["area_scale"] = np.maximum(nd["volume"], 1e-300) ** (2.0 / 3.0)
    u = 0.5 * through / nd["area_scale"]
    d = nd.get("mean_diameter") if cache_diameter else None
    if d is None:
        r = radius() if callable(radius) else radius
        dsum = np.bincount(nd["link_pore"], 2.0 * r[nd["link_particle"]],
                           minlength=network.n_pores)
        cnt = np.bincount(nd["link_pore"], minlength=network.n_pores)
        d = np.where(cnt > 0, dsum / np.maximum(cnt, 1), 2.0 * float(r.mean()))
        if cache_diameter:
            nd["mean_diameter"] = d
    return fluid.density * u * d / fluid.viscosity
