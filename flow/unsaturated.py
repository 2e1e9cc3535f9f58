r"""Forces of a two-phase pore state on the spheres, and the unsaturated coupling participant.

Contract
--------
:func:`capillary_forces` is a pure function of a :class:`~flow.network.PoreNetwork`, the
phase of each pore (:data:`flow.two_phase.WETTING` = 0, :data:`flow.two_phase.NON_WETTING`
= 1) and the capillary pressure; it returns plain arrays in N. The
:class:`UnsaturatedFlowParticipant` above it holds a :class:`~flow.two_phase.TwoPhaseState`
on the current network and is seen by :class:`coupling.manager.CouplingManager` through the
same exchange fields as :class:`flow.engine.FlowParticipant` (``position``, ``velocity``,
``radius``, ``fluid_force``, ``box_corner``, ``box_velocity``), so the routes of
:func:`flow.routes.routes_with_dem` couple it to a :class:`dem_core.Scene` unchanged.

Static two-phase forces (Yuan & Chareyre 2017 [1]_)
---------------------------------------------------
The fluids are at rest (quasi-static drainage or imbibition): each pore has the pressure of
its phase, :math:`p_n` (non-wetting, ``nonwetting_pressure``) or :math:`p_w = p_n - P_c`
(wetting; every wetting pore, trapped or not, as in the quasi-static network model). A
facet :math:`f` between pores :math:`i` (``throats[f, 0]``) and :math:`j` of the same phase
carries no pressure jump and no force. At an *interface* facet (one pore of each phase),
with :math:`\Delta p_f = p_i - p_j = \pm P_c` and the facet normal :math:`n_f` from
:math:`i` to :math:`j` (:func:`flow.forces.facet_normals`):

* **pressure term** (:mod:`flow.forces`, the viscous term off: the fluids are static): the
  solid sector :math:`A^s_{k,f}` of each sphere :math:`k` of the facet takes
  :math:`\Delta p_f A^s_{k,f} n_f`;
* **meniscus term**: the meniscus spans the fluid area :math:`A^{fl}_f` of the facet and is
  in equilibrium, so the resultant of the surface tension along its contact line balances
  the pressure jump on it: the spheres that hold the contact line take
  :math:`\Delta p_f A^{fl}_f n_f`, shared in proportion to the length of the contact line
  on each sphere, :math:`L_{k,f} = \theta_k r_k` (the arc of the sphere's circle in the
  facet plane, :math:`\theta_k` its facet angle; walls hold no contact line; a facet of
  zero total length shares equally between its real spheres).

Hence an interface facet gives its spheres :math:`\Delta p_f A_f n_f` in all
(:math:`A^s + A^{fl} = A_f`). The surface tension and contact angle need not appear: they
set where the interfaces are (entry pressures, :mod:`flow.two_phase`), and the meniscus
equilibrium fixes the resultant of the line tension. Its direction per sphere (tangent to
the meniscus at the contact line) is taken along :math:`n_f`, the facet-level
approximation of the PFV forces.

Reservoir faces: the non-wetting reservoir is behind the ``inlet`` face and the wetting one
behind the ``outlet`` face (as :class:`~flow.two_phase.TwoPhaseState`). A pore touching its
own phase's reservoir face is open to it (the reservoir boundary takes its pressure). A pore
of the other phase on a reservoir face (a wetting pore on the inlet, a non-wetting one on
the outlet) is closed there by a meniscus over its wall area :math:`A_{w,i}` (the whole face
of the cell is fluid): its spheres take :math:`(p_i - p_{res}) A_{w,i} n_w` (outward face
normal :math:`n_w`), shared equally between the real spheres of the pore. This is what
turns the suction of a saturated sample into an effective stress: the wetting pores under
the inlet face pull the top grains inwards with :math:`P_c` on the face area.

The other faces are walls: the fluid pushes them with :math:`\sum_i p_i A_{w,i} n_w`
(:func:`flow.forces.wall_pressure_forces`).

Momentum balance: every cell is closed, :math:`\sum_{\partial i} A n = 0`, so

.. math::
    \sum_k F_k + \sum_w F_w = 0

to round-off for any phase field, with :math:`F_w` the force of the fluids on box face
:math:`w` (walls and reservoir boundaries; ``full_output``).

Effective stress: a saturated sample (:math:`S_w = 1`) at suction :math:`P_c` is pulled
together by the inlet menisci: the skeleton carries :math:`\sigma' = \sigma + P_c`
(Terzaghi; compression positive). Once the non-wetting phase invades, only the menisci at
the interfaces around the wetting region pull, and the drained region carries no suction
(see Pendular bridges): on average :math:`\sigma' \approx \sigma + S_w P_c`, Bishop's
effective stress with :math:`\chi \approx S_w`. In an oedometer (lateral walls fixed, top
wall at constant load) the vertical strain is then about :math:`S_w P_c / M`, with :math:`M`
the dry oedometric modulus: 0.91-0.97 times it while :math:`S_w > 0.9`, 0.91-1.3 times it
over the whole drainage (the drained part unloads along a stiffer path) for the
1000-sphere packing of ``examples/unsaturated_oedometer.py``.

For a coupled run the forces are sparse products (:func:`capillary_force_operators`, built
once per network): a new phase field costs three products, whatever its number of
interfaces.

Pendular bridges
----------------
The wetting liquid left in drained pores as pendular rings at the grain contacts is not
part of this network model: :func:`capillary_forces` gives no force inside a drained
region. Their cohesion is the DEM's capillary law (:class:`dem_core.CapillaryParameters`,
``scene.add_capillary``, ``scene.set_suction``). To combine the two, follow the suction of
the participant in the DEM and wet only the drained spheres, after each level::

    participant.set_capillary_pressure(pc)
    scene.set_suction(pc)
    dry = participant.drained_spheres()
    if dry.any():                         # the same parameters at every call
        scene.add_capillary(parameters, ids=dry)

(:meth:`UnsaturatedFlowParticipant.drained_spheres`: the spheres all of whose pores are
non-wetting, so their contacts are inside the drained region; ``parameters`` a
``CapillaryParameters(gamma, theta, mode="suction", ...)``). The set grows as the drainage
proceeds; a sphere once wet stays wet in the DEM, so an imbibition keeps its bridges. A
bridge between two spheres of the saturated region would count the suction twice (the
menisci of the network already carry it there).

References
----------
.. [1] Yuan, C. & Chareyre, B. (2017). A pore-scale method for hydromechanical coupling
   in deformable granular media. Comput. Methods Appl. Mech. Engrg. 318, 1066-1079.
.. [2] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012). Pore-scale
   modeling of viscous flow and induced forces in dense sphere packings. Transp. Porous
   Media 94, 595-615.
"""

from __future__ import annotations

import math
import numbers
import os
import warnings
from functools import partial

import numpy as np

from coupling.exchange import Exchange
from coupling.field import Field

from ._checks import real_number
from .engine import _FIELDS as _PARTICLE_FIELDS, RetriangulationSchedule, _check_box_corner, \
    _check_radius, _float_copy, _require, _same_triangulation, _triangulation_of, \
    _triangulation_tree
from .forces import _force_areas, facet_solid_areas
from .network import PoreNetwork
from .triangulation import (FACE_NORMALS, FACES, face_index, regular_triangulation,
                            validate_packing)
from .two_phase import NON_WETTING, WETTING, TwoPhaseState
from .validity import PackingWarning, porosity_message

__all__ = ["UnsaturatedFlowParticipant", "capillary_force_operators", "capillary_forces",
           "drained_spheres"]

_WETTING, _NON_WETTING = WETTING, NON_WETTING


def _check_phase(network, phase):
    arr = np.asarray(phase)
    if arr.shape != (network.n_pores,):
        raise ValueError(f"phase must have shape ({network.n_pores},) (one per pore), "
                         f"got {arr.shape}")
    if arr.dtype.kind not in "iub":
        raise TypeError(f"phase must be an integer array of 0 (wetting) and 1 (non-wetting), "
                        f"got dtype {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() > 1):
        bad = arr[(arr < 0) | (arr > 1)][0]
        raise ValueError(f"phase must hold 0 (wetting) or 1 (non-wetting), got {int(bad)!r}")
    return arr.astype(np.int8)


def _face(what, value):
    try:
        return face_index(value)
    except (TypeError, ValueError) as error:
        raise type(error)(f"{what}: {error}") from None


def _reservoir_faces(inlet, outlet):
    f_in, f_out = _face("inlet", inlet), _face("outlet", outlet)
    if f_in == f_out:
        raise ValueError(f"inlet and outlet must be different faces, got {FACES[f_in]!r} twice")
    return f_in, f_out


def _contact_line_shares(network):
    """Share of the meniscus force of each facet vertex, (n_facets, 3), cached on network."""
    cached = getattr(network, "_meniscus_shares", None)
    if cached is not None:
        return cached
    tri = network.triangulation
    real = tri.facets < tri.n_spheres
    radius = np.where(real, tri.radii[np.where(real, tri.facets, 0)], 0.0)
    sector = facet_solid_areas(tri)                 # theta r² / 2, unscaled
    length = np.where(real, 2.0 * sector / np.where(real, radius, 1.0), 0.0)   # theta r
    total = length.sum(axis=1)
    equal = real / np.maximum(real.sum(axis=1), 1)[:, None]
    share = np.where(total[:, None] > 0.0, length / np.where(total > 0.0, total, 1.0)[:, None],
                     equal)
    network._meniscus_shares = share
    return share


def _pore_vertices(network):
    """Real sphere vertices of every pore (n_pores, 4) and their equal shares, cached."""
    cached = getattr(network, "_pore_vertex_shares", None)
    if cached is not None:
        return cached
    tri = network.triangulation
    vert = tri.tetra[network.cells]
    real = vert < tri.n_spheres
    share = real / np.maximum(real.sum(axis=1), 1)[:, None]
    network._pore_vertex_shares = (vert, real, share)
    return network._pore_vertex_shares


def capillary_forces(network, phase, capillary_pressure, *, inlet="z_hi", outlet="z_lo",
                     nonwetting_pressure=0.0, full_output=False):
    r"""Forces of static wetting and non-wetting fluids on every sphere [N] (module Notes).

    Parameters
    ----------
    network : PoreNetwork
        The (frozen) network the phases live on.
    phase : array_like of int, shape (n_pores,)
        0 (wetting) or 1 (non-wetting) per pore (:attr:`flow.two_phase.TwoPhaseState.phase`).
    capillary_pressure : float
        :math:`P_c = p_n - p_w` [Pa], >= 0.
    inlet, outlet : str or int
        Faces of the non-wetting and wetting reservoirs ("x_lo" .. "z_hi" or 0..5).
    nonwetting_pressure : float
        :math:`p_n` [Pa] (the datum; the sphere forces do not depend on it).
    full_output : bool
        Also return a dict with ``pressure`` (solid sectors) and ``meniscus`` (line
        tension) parts (n_spheres, 3) [N], ``wall`` (6, 3) [N] (force of the fluids on each
        box face, order :data:`flow.triangulation.FACES`) and ``pore_pressure``
        (n_pores,) [Pa].

    Returns
    -------
    ndarray, shape (n_spheres, 3)
        Zero for hidden spheres and for spheres away from the interfaces.

    Raises
    ------
    ValueError, TypeError
        A phase array of the wrong shape or values, a negative or non-finite capillary
        pressure, a face name that does not exist, inlet = outlet.
    """
    phase = _check_phase(network, phase)
    pc = real_number(capillary_pressure, "capillary_pressure", "Pa")
    if pc < 0.0:
        raise ValueError(f"capillary_pressure must be >= 0 Pa (p_n - p_w), got {pc!r}")
    pn = real_number(nonwetting_pressure, "nonwetting_pressure", "Pa")
    f_in, f_out = _reservoir_faces(inlet, outlet)
    pw = pn - pc
    p = np.where(phase == _NON_WETTING, pn, pw)
    tri = network.triangulation
    n = tri.n_spheres
    normal, solid, _ = _force_areas(network)
    share = _contact_line_shares(network)
    fluid_area = network.geometry["fluid_area"]
    t = network.throats
    inter = np.flatnonzero(phase[t[:, 0]] != phase[t[:, 1]])
    dp = p[t[inter, 0]] - p[t[inter, 1]]
    idx = tri.facets[inter].reshape(-1)
    keep = idx < n

    def gather(index, coef, direction, keep):
        vec = (coef[..., None] * direction).reshape(-1, 3)
        out = np.zeros((n, 3))
        for c in range(3):
            out[:, c] = np.bincount(index[keep], vec[keep, c], minlength=n)
        return out
    nrm = normal[inter][:, None, :]
    f_pressure = gather(idx, dp[:, None] * solid[inter], nrm, keep)
    f_meniscus = gather(idx, (dp * fluid_area[inter])[:, None] * share[inter], nrm, keep)
    # reservoir faces closed by a meniscus: the pores of the other phase on them
    wall = _wall_forces(network, p, phase, f_in, f_out, pn, pw)   # p_res on the menisci
    vert, real, vshare = _pore_vertices(network)
    for face, p_res, other in ((f_in, pn, _WETTING), (f_out, pw, _NON_WETTING)):
        pores = np.flatnonzero((phase == other) & (network.wall_area[:, face] > 0.0))
        if pores.size == 0:
            continue
        jump = (p[pores] - p_res) * network.wall_area[pores, face]      # [N] along n_w
        coef = jump[:, None] * vshare[pores]
        f_meniscus += gather(vert[pores].reshape(-1), coef, FACE_NORMALS[face][None, None, :],
                             real[pores].reshape(-1))
    force = f_pressure + f_meniscus
    if full_output:
        return force, dict(pressure=f_pressure, meniscus=f_meniscus, wall=wall, pore_pressure=p)
    return force


def _wall_forces(network, p, phase, f_in, f_out, pn, pw):
    """Force of the fluids on each box face [N], (6, 3) (:func:`capillary_forces`)."""
    wall_area = network.wall_area
    wall = (p @ wall_area)[:, None] * FACE_NORMALS
    for face, p_res, other in ((f_in, pn, _WETTING), (f_out, pw, _NON_WETTING)):
        excess = np.where(phase == other, p - p_res, 0.0)
        wall[face] -= float(excess @ wall_area[:, face]) * FACE_NORMALS[face]
    return wall


def capillary_force_operators(network, inlet="z_hi", outlet="z_lo"):
    r"""Sparse matrices giving :func:`capillary_forces` as products, cached on ``network``.

    Returns
    -------
    throat, inlet_pores, outlet_pores : scipy.sparse.csr_matrix
        ``throat`` (3 n_spheres, n_throats) [m²]: column :math:`f` holds
        :math:`(A^s_{k,f} + A^{fl}_f L_{k,f}/\sum_l L_{l,f})\, n_f` in the rows of the
        facet's spheres; ``inlet_pores`` and ``outlet_pores`` (3 n_spheres, n_pores) [m²]:
        column :math:`i` holds :math:`A_{w,i} n_w / m_i` in the rows of the :math:`m_i`
        real spheres of pore :math:`i`, for the inlet, resp. outlet face :math:`w`. Then

        .. math:: F = \mathsf T\,(p_a - p_b) + \mathsf R_{in}\,[(p - p_n)\,w]
                      + \mathsf R_{out}\,[(p - p_w)\,(1 - w)],

        :math:`p_a - p_b` the pressure difference of every throat (zero but at the
        interfaces) and :math:`w` 1 for a wetting pore (module Notes): one product per
        change of the phases, whatever the number of interfaces.
    """
    import scipy.sparse as sp

    f_in, f_out = _reservoir_faces(inlet, outlet)
    cache = network.__dict__.setdefault("_capillary_operators", {})
    key = (f_in, f_out)
    if key in cache:
        return cache[key]
    tri = network.triangulation
    n = tri.n_spheres
    normal, solid, _ = _force_areas(network)
    area = solid + network.geometry["fluid_area"][:, None] * _contact_line_shares(network)
    keep = tri.facets < n
    rows = 3 * np.where(keep, tri.facets, 0)[:, :, None] + np.arange(3)
    cols = np.broadcast_to(np.arange(tri.facets.shape[0])[:, None, None], rows.shape)
    vals = area[:, :, None] * normal[:, None, :]
    mask = np.broadcast_to(keep[:, :, None], rows.shape)
    throat = sp.csr_matrix((vals[mask], (rows[mask], cols[mask])),
                           shape=(3 * n, network.n_throats))
    vert, real, share = _pore_vertices(network)
    out = [throat]
    for face in (f_in, f_out):
        rows = 3 * np.where(real, vert, 0)[:, :, None] + np.arange(3)
        cols = np.broadcast_to(np.arange(network.n_pores)[:, None, None], rows.shape)
        vals = (share * network.wall_area[:, face][:, None])[:, :, None] \
            * FACE_NORMALS[face][None, None, :]
        mask = np.broadcast_to((real & (network.wall_area[:, face] > 0.0)[:, None])[:, :, None],
                               rows.shape)
        out.append(sp.csr_matrix((vals[mask], (rows[mask], cols[mask])),
                                 shape=(3 * n, network.n_pores)))
    for m in out:
        m.sum_duplicates()
    cache[key] = tuple(out)
    return cache[key]


def drained_spheres(network, phase):
    """Spheres all of whose pores are non-wetting, shape (n_spheres,) bool.

    Their contacts lie inside the drained region, where the wetting liquid is left as
    pendular bridges (module Notes: the DEM's capillary law); hidden spheres (in no pore)
    are False.
    """
    phase = _check_phase(network, phase)
    tri = network.triangulation
    n = tri.n_spheres
    vert, real, _ = _pore_vertices(network)
    wet = np.zeros(n, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    flat, ok = vert.reshape(-1), real.reshape(-1)
    seen[flat[ok]] = True
    wet_pore = np.repeat(phase == _WETTING, 4)
    wet[flat[ok & wet_pore]] = True
    return seen & ~wet


# -- the coupling participant -----------------------------------------------------------------

#: the pore network and its two-phase state, behind getters (read only)
_STATE_FIELDS = (
    Field("network_version", "network", (), "", False, "r", np.int64),
    Field("capillary_pressure", "network", (), "Pa", False, "r"),
    Field("saturation", "network", (), "", False, "r"),
    Field("pore_phase", "pores", (), "", False, "r", np.int64),
    Field("pore_centre", "pores", (3,), "m", False, "r"),
    Field("wall_fluid_force", "faces", (3,), "N", True, "r"),
)

#: what UnsaturatedFlowParticipant.save_state holds
_STATE_KEYS = ("exchange", "triangulation", "two_phase", "capillary_pressure", "branch",
               "network_version", "reference_position", "reference_radius", "reference_box",
               "counters", "box")

#: directions of the last capillary pressure change
BRANCHES = ("drainage", "imbibition")


def _check_contact_angle(value):
    theta = real_number(value, "contact_angle", "rad")
    if not 0.0 <= theta < 0.5 * math.pi:
        raise ValueError(f"contact_angle must be in [0, pi/2) rad for the wetting phase, got "
                         f"{theta!r} rad ({math.degrees(theta):.4g} deg)")
    return theta


def _check_flag(what, value):
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{what} must be True or False, got {value!r}")
    return bool(value)


class UnsaturatedFlowParticipant(RetriangulationSchedule):
    r"""Quasi-static two-phase pore state and its forces on the spheres of a coupled DEM.

    The DEM writes the sphere centres and radii (and the box, when its walls move); the
    participant holds a :class:`~flow.two_phase.TwoPhaseState` on the pore network of the
    current packing, at the capillary pressure set by :meth:`set_capillary_pressure`, and
    publishes :func:`capillary_forces` as ``fluid_force`` [N].

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Initial sphere centres [m] (also the exchange's ``position``).
    radii : array_like, shape (n,)
        Sphere radii [m].
    lo, hi : array_like, shape (3,)
        Box of the flow domain [m] (usually the DEM box).
    surface_tension : float
        :math:`\gamma` [N/m], > 0.
    contact_angle : float
        :math:`\theta` [rad] of the wetting phase, in [0, π/2).
    inlet, outlet : str or int
        Faces of the non-wetting and wetting reservoirs (:class:`~flow.two_phase.TwoPhaseState`).
    trapping : bool
        Trapping of the defending phase (:class:`~flow.two_phase.TwoPhaseState`).
    retriangulate_every : int or None
        Re-triangulate at least every this many steps (windows); None: only on displacement.
    nonwetting_pressure : float
        :math:`p_n` [Pa], the datum of the pore pressures (the sphere forces do not depend
        on it).
    displacement_tolerance : float or None
        Re-triangulate when a sphere (or the box) moved more than this [m] since the last
        triangulation; default 0.1 × the smallest radius; ``math.inf``: never.
    name : str
        Participant name (default ``"unsaturated"``).

    Attributes
    ----------
    network : PoreNetwork or None
        The current (frozen) network; None before the first step.
    state : TwoPhaseState or None
        The phases on ``network``.
    capillary_pressure : float
        The imposed :math:`P_c` [Pa] (reached by the state at the next step if no network yet).
    branch : str
        ``"drainage"`` or ``"imbibition"``: the direction of the last change of :math:`P_c`.
    network_version, n_triangulations, step_count : int
    time : float
        [s], the sum of the steps.

    Notes
    -----
    Exchanged fields: those of :class:`flow.engine.FlowParticipant` (``position``,
    ``velocity``, ``radius``, ``fluid_force``, ``box_corner``, ``box_velocity``; the
    velocities are accepted and unused: the fluids are static), and, read only,
    ``network_version``, ``capillary_pressure`` [Pa], ``saturation`` (location
    ``"network"``), ``pore_phase`` (0 wetting, 1 non-wetting) and ``pore_centre`` [m]
    (``"pores"``, the current network) and ``wall_fluid_force`` [N] (``"faces"``, 6 items
    in the order of :data:`flow.triangulation.FACES`: the force of the fluids on each box
    face, which no route of :mod:`flow.routes` hands to the DEM walls).

    One step::

        read position, radius (and box)
        if no network, or steps since the last triangulation >= retriangulate_every,
           or max |x - x_ref| > displacement_tolerance, or a radius changed,
           or the box moved by more than displacement_tolerance:
            triangulate, new PoreNetwork;
            first network: TwoPhaseState (all wetting), drained to capillary_pressure;
            later: TwoPhaseState.carry_over(new network), then re-equilibrated at the same
            capillary_pressure along the current branch (drain, resp. imbibe, to it: a
            throat whose new geometry lets the invading phase pass does so)
            fluid_force = capillary_forces(network, phase, Pc)
        (between triangulations the forces are those of the frozen network, as for the
        PFV participant; set_capillary_pressure updates them at once)

    :meth:`max_dt` is ``inf``: the state is quasi-static (each change of :math:`P_c` is
    an equilibrium); the DEM decides how fast the packing follows.
    """

    def __init__(self, centers, radii, lo, hi, surface_tension, contact_angle=0.0, *,
                 inlet="z_hi", outlet="z_lo", trapping=True, retriangulate_every=None,
                 nonwetting_pressure=0.0, displacement_tolerance=None, name="unsaturated"):
        centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
        self.surface_tension = real_number(surface_tension, "surface_tension", "N/m",
                                           positive=True)
        self.contact_angle = _check_contact_angle(contact_angle)
        self.inlet, self.outlet = _reservoir_faces(inlet, outlet)
        self.trapping = _check_flag("trapping", trapping)
        if retriangulate_every is not None:
            if isinstance(retriangulate_every, (bool, np.bool_)) \
                    or not isinstance(retriangulate_every, numbers.Integral) \
                    or retriangulate_every < 1:
                raise ValueError("retriangulate_every must be an int >= 1 or None, "
                                 f"got {retriangulate_every!r}")
            retriangulate_every = int(retriangulate_every)
        self.retriangulate_every = retriangulate_every
        self.nonwetting_pressure = real_number(nonwetting_pressure, "nonwetting_pressure", "Pa")
        if displacement_tolerance is None:
            displacement_tolerance = 0.1 * float(radii.min())
        self.displacement_tolerance = real_number(displacement_tolerance,
                                                  "displacement_tolerance", "m", positive=True,
                                                  finite=False)
        if not isinstance(name, str) or not name:
            raise TypeError(f"name must be a non-empty str, got {name!r}")
        self.name = name
        self.network = None
        self.state = None
        self.capillary_pressure = 0.0
        self.branch = "drainage"
        self.network_version = 0
        self.n_triangulations = 0
        self.step_count = 0
        self.time = 0.0
        self._init_schedule()
        self._revision = 0
        self._field_cache = {}
        self._wall_force = np.zeros((6, 3))
        self._porosity_warned = False
        self._vtk_series = None
        counts = {"particles": centers.shape[0], "box": 2, "faces": 6, "network": 1,
                  "pores": self._n_pores}
        get = {f.name: partial(self._state_field, f.name) for f in _STATE_FIELDS}
        versions = {f.name: self._revision_of for f in _STATE_FIELDS}
        self.exchange = Exchange(_PARTICLE_FIELDS + _STATE_FIELDS, counts, get=get,
                                 versions=versions,
                                 check={"radius": _check_radius, "box_corner": _check_box_corner})
        self.exchange.set("position", centers)
        self.exchange.set("radius", radii)
        self.exchange.set("box_corner", np.stack([lo, hi]))

    # -- the capillary pressure ------------------------------------------------------------
    def set_capillary_pressure(self, pc):
        """Drain (``pc`` above the current level) or imbibe (below) the network to ``pc``
        [Pa] (>= 0) and update ``fluid_force``; before the first step, the first network is
        drained to it."""
        pc = real_number(pc, "capillary_pressure", "Pa")
        if pc < 0.0:
            raise ValueError(f"capillary_pressure must be >= 0 Pa (p_n - p_w), got {pc!r}")
        if pc != self.capillary_pressure:
            self.branch = "drainage" if pc > self.capillary_pressure else "imbibition"
        self.capillary_pressure = pc
        if self.state is not None:
            self._equilibrate()
            self._update_forces()

    def _equilibrate(self):
        """Bring the state to ``capillary_pressure`` along the current branch (one call of
        :meth:`~flow.two_phase.TwoPhaseState.drain` or ``imbibe`` reaches the equilibrium
        of a level, so re-equilibrating an unchanged network changes nothing)."""
        pc = self.capillary_pressure
        if self.branch == "drainage" and pc >= self.state.capillary_pressure:
            self.state.drain(pc)
        elif pc <= self.state.capillary_pressure:
            self.state.imbibe(pc)
        else:
            self.state.drain(pc)
        self._revision += 1

    def _forces(self):
        """:func:`capillary_forces` (n_spheres, 3) and the face forces (6, 3) [N] of the
        current state, by the cached operators (:func:`capillary_force_operators`)."""
        throat, inlet, outlet = capillary_force_operators(self.network, self.inlet, self.outlet)
        phase = self.state.phase
        pn = self.nonwetting_pressure
        pw = pn - self.state.capillary_pressure
        p = np.where(phase == _NON_WETTING, pn, pw)
        t = self.network.throats
        wet = phase == _WETTING
        force = throat @ (p[t[:, 0]] - p[t[:, 1]]) + inlet @ np.where(wet, p - pn, 0.0) \
            + outlet @ np.where(wet, 0.0, p - pw)
        return force.reshape(-1, 3), _wall_forces(self.network, p, phase, self.inlet,
                                                  self.outlet, pn, pw)

    def _update_forces(self):
        force, self._wall_force = self._forces()
        self.exchange.set("fluid_force", force)
        self._revision += 1

    def saturation(self) -> float:
        """Wetting void volume / void volume of the current network (1 before the first step)."""
        return 1.0 if self.state is None else float(self.state.saturation())

    def drained_spheres(self) -> np.ndarray:
        """Spheres all of whose pores are non-wetting, (n_spheres,) bool (:func:`drained_spheres`;
        where pendular bridges of the DEM's capillary law belong); all False before the
        first step."""
        if self.state is None:
            return np.zeros(self.exchange.count("particles"), dtype=bool)
        return drained_spheres(self.network, self.state.phase)

    def wall_forces(self) -> np.ndarray:
        """Force of the fluids on each box face [N], shape (6, 3) (:func:`capillary_forces`)."""
        return self._wall_force.copy()

    # -- protocol --------------------------------------------------------------------------
    def max_dt(self) -> float:
        """No stability limit (``math.inf``): the state is quasi-static."""
        return math.inf

    def triangulate(self):
        """Triangulate the current packing, carry the phases over and re-equilibrate them
        (class Notes); updates ``fluid_force``."""
        x = self.exchange.read("position")
        r = self.exchange.read("radius")
        network = PoreNetwork(regular_triangulation(x, r, self.lo, self.hi))
        if not self._porosity_warned:
            message = porosity_message(network.porosity())[0]
            if message is not None:
                self._porosity_warned = True
                warnings.warn(f"{self.name}: at step {self.step_count}, {message}",
                              PackingWarning, stacklevel=3)
        if self.state is None:
            self.state = TwoPhaseState(network, self.surface_tension, self.contact_angle,
                                       inlet=self.inlet, outlet=self.outlet,
                                       trapping=self.trapping)
        else:
            self.state = self.state.carry_over(network)
        self.network = network
        self.network_version += 1
        self._equilibrate()
        self._update_forces()
        self._remember_packing(x, r)

    def step(self, dt):
        """Re-triangulate if due (class Notes); ``fluid_force`` holds the forces of the
        current state. Precondition: ``dt > 0`` [s]."""
        dt = real_number(dt, "dt", "s", positive=True)
        if self.needs_triangulation():
            self.triangulate()
        self._steps_since += 1
        self.step_count += 1
        self.time += dt

    # -- exchange getters ------------------------------------------------------------------
    def _n_pores(self):
        return 0 if self.network is None else self.network.n_pores

    def _revision_of(self):
        return self._revision

    def _state_field(self, name):
        hit = self._field_cache.get(name)
        if hit is not None and hit[0] == self._revision:
            return hit[1]
        value = np.ascontiguousarray(self._compute_field(name),
                                     dtype=self.exchange.fields[name].dtype)
        value.setflags(write=False)
        self._field_cache[name] = (self._revision, value)
        return value

    def _compute_field(self, name):
        if name == "network_version":
            return np.array([self.network_version])
        if name == "capillary_pressure":
            return np.array([self.capillary_pressure])
        if name == "saturation":
            return np.array([self.saturation()])
        if name == "wall_fluid_force":
            return self._wall_force.copy()
        if self.network is None:
            return np.zeros((0, *self.exchange.fields[name].shape))
        if name == "pore_phase":
            return self.state.phase
        return self.network.geometry["centre"][self.network.cells]

    # -- restart ---------------------------------------------------------------------------
    def save_state(self) -> dict:
        """The state to continue from, as a state tree (:mod:`coupling.io.checkpoint`).

        Returns
        -------
        dict
            ``exchange`` (copies of the stored fields, ``fluid_force`` included),
            ``triangulation`` (the arrays of the current network's triangulation, shared:
            never modified; None before the first step), ``two_phase``
            (:meth:`flow.two_phase.TwoPhaseState.save_state`, or None),
            ``capillary_pressure`` [Pa], ``branch``, ``network_version``, the reference
            positions of the re-triangulation test (``reference_position``,
            ``reference_radius``, ``reference_box`` [m]), ``counters`` (time [s], step
            count, triangulations, steps since the last triangulation) and ``box``
            (a :meth:`set_box` pending).
        """
        return dict(exchange=self.exchange.snapshot(),
                    triangulation=None if self.network is None
                    else _triangulation_tree(self.network.triangulation),
                    two_phase=None if self.state is None else self.state.save_state(),
                    capillary_pressure=float(self.capillary_pressure),
                    branch=self.branch,
                    network_version=int(self.network_version),
                    reference_position=_float_copy(self._reference_position),
                    reference_radius=_float_copy(self._reference_radius),
                    reference_box=_float_copy(self._reference_box),
                    counters=(float(self.time), int(self.step_count), int(self.n_triangulations),
                              int(self._steps_since)),
                    box=bool(self._box_changed))

    def load_state(self, s: dict) -> None:
        """Restore :meth:`save_state` (or the tree :func:`coupling.io.read_checkpoint`
        gives back). The current network is kept if its triangulation is the saved one,
        else rebuilt from the saved triangulation; the phases are the saved ones.

        Raises
        ------
        ValueError
            If `s` is not a state of an :class:`UnsaturatedFlowParticipant` (names the
            missing or malformed item), or its triangulation is not one of this
            participant's spheres.
        """
        if not isinstance(s, dict):
            raise ValueError(f"state must be a dict from UnsaturatedFlowParticipant.save_state(), "
                             f"got {type(s).__name__}")
        _require(s, _STATE_KEYS, "state from UnsaturatedFlowParticipant.save_state()")
        tri = s["triangulation"]
        n = self.exchange.count("particles")
        if tri is not None:
            if not isinstance(tri, dict):
                raise ValueError(f"state item 'triangulation' must be a dict of arrays or None, "
                                 f"got {type(tri).__name__}")
            centers = np.asarray(tri.get("centers", np.zeros((0, 3))))
            if centers.shape != (n, 3):
                raise ValueError(f"state item 'triangulation/centers' has shape {centers.shape}, "
                                 f"expected ({n}, 3) for this participant's spheres")
            if not isinstance(s["two_phase"], dict):
                raise ValueError("state item 'two_phase' must be the dict of "
                                 f"TwoPhaseState.save_state(), got {type(s['two_phase']).__name__}")
        if s["branch"] not in BRANCHES:
            raise ValueError(f"state item 'branch' must be one of {BRANCHES}, got {s['branch']!r}")
        if len(s["counters"]) != 4:
            raise ValueError(f"state item 'counters' must hold 4 numbers, got {s['counters']!r}")
        self.exchange.restore(s["exchange"])
        if tri is None:
            self.network = self.state = None
        else:
            if self.network is None or not _same_triangulation(self.network.triangulation, tri):
                self.network = PoreNetwork(_triangulation_of(tri))
                self.state = TwoPhaseState(self.network, self.surface_tension, self.contact_angle,
                                           inlet=self.inlet, outlet=self.outlet,
                                           trapping=self.trapping)
            self.state.load_state(s["two_phase"])
        self.capillary_pressure = float(s["capillary_pressure"])
        self.branch = str(s["branch"])
        self.network_version = int(s["network_version"])
        self._reference_position = _float_copy(s["reference_position"])
        self._reference_radius = _float_copy(s["reference_radius"])
        self._reference_box = _float_copy(s["reference_box"])
        time, step_count, n_triangulations, steps_since = s["counters"]
        self.time = float(time)
        self.step_count, self.n_triangulations = int(step_count), int(n_triangulations)
        self._steps_since = int(steps_since)
        self._box_changed = bool(s["box"])
        self._wall_force = np.zeros((6, 3)) if self.state is None else self._forces()[1]
        self._revision += 1

    def write_vtk(self, folder):
        """Append the pore network with its phases to the ``.pvd`` series in ``folder``
        (:class:`flow.vtk.NetworkSeries`, stem ``network``: pore fields ``pressure`` (the
        pressure of each pore's phase [Pa]), ``phase`` (0 wetting, 1 non-wetting) and
        ``trapped``; throat flux 0: static fluids). Returns the pore file, or None before
        the first step."""
        if self.network is None:
            return None
        from .vtk import NetworkSeries

        folder = os.fspath(folder)
        if self._vtk_series is None or self._vtk_series.folder != folder:
            self._vtk_series = NetworkSeries(folder, "network")
        phase = self.state.phase
        pn = self.nonwetting_pressure
        pressure = np.where(phase == NON_WETTING, pn, pn - self.state.capillary_pressure)
        return self._vtk_series.write(self.time, self.network, pressure,
                                      np.zeros(self.network.n_throats),
                                      pore_data={"phase": phase.astype(np.float64),
                                                 "trapped": np.asarray(self.state.trapped,
                                                                       dtype=np.float64)})
