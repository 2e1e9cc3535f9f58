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
effective stress with :math:`\chi \approx S_w`.

Pendular bridges
----------------
The wetting liquid left in drained pores as pendular rings at the grain contacts is not
part of this network model: :func:`capillary_forces` gives no force inside a drained
region. Their cohesion is the DEM's capillary law (:class:`dem_core.CapillaryParameters`,
``scene.add_capillary``, ``scene.set_suction``). To combine the two, follow the suction of
the participant in the DEM and restrict the bridges to the drained spheres::

    scene.add_capillary(CapillaryParameters(gamma, theta, mode="suction", suction=pc),
                        ids=np.flatnonzero(participant.drained_spheres()))
    participant.set_capillary_pressure(pc); scene.set_suction(pc)

(:meth:`UnsaturatedFlowParticipant.drained_spheres`: the spheres all of whose pores are
non-wetting, so their contacts are inside the drained region). A bridge between two
spheres of the saturated region would count the suction twice (the menisci of the network
already carry it there).

References
----------
.. [1] Yuan, C. & Chareyre, B. (2017). A pore-scale method for hydromechanical coupling
   in deformable granular media. Comput. Methods Appl. Mech. Engrg. 318, 1066-1079.
.. [2] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012). Pore-scale
   modeling of viscous flow and induced forces in dense sphere packings. Transp. Porous
   Media 94, 595-615.
"""

from __future__ import annotations

import numpy as np

from ._checks import real_number
from .forces import _force_areas, facet_solid_areas
from .triangulation import FACE_NORMALS, FACES, face_index

__all__ = ["capillary_forces", "drained_spheres"]

#: phase codes (equal to flow.two_phase.WETTING, NON_WETTING)
_WETTING, _NON_WETTING = 0, 1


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


def _reservoir_faces(inlet, outlet):
    f_in, f_out = face_index(inlet), face_index(outlet)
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
    wall = (network.wall_area * p[:, None]).sum(axis=0)[:, None] * FACE_NORMALS
    vert, real, vshare = _pore_vertices(network)
    for face, p_res, other in ((f_in, pn, _WETTING), (f_out, pw, _NON_WETTING)):
        pores = np.flatnonzero((phase == other) & (network.wall_area[:, face] > 0.0))
        if pores.size == 0:
            continue
        area = network.wall_area[pores, face]
        jump = (p[pores] - p_res) * area                        # [N] along n_w
        wall[face] -= jump.sum() * FACE_NORMALS[face]           # the face takes p_res there
        coef = jump[:, None] * vshare[pores]
        f_meniscus += gather(vert[pores].reshape(-1), coef, FACE_NORMALS[face][None, None, :],
                             real[pores].reshape(-1))
    force = f_pressure + f_meniscus
    if full_output:
        return force, dict(pressure=f_pressure, meniscus=f_meniscus, wall=wall, pore_pressure=p)
    return force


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
