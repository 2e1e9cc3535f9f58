r"""Range of packings the PFV conductance model applies to.

Contract
--------
The throat conductance of Chareyre et al. (2012) [1]_ (:mod:`flow.conductance`)
is derived for *dense* sphere packings: the fluid in a throat is bounded by the
spheres of its facet, so the hydraulic radius is a fraction of the sphere radii
and a pore is a small void between touching grains. In a sparse cloud the
tetrahedra grow to the size of the box and the model returns permeabilities
that are arbitrarily large, even above that of the empty box (a straight duct,
which bounds the permeability of anything put in it). :func:`flow.permeability`
(and the ``multigrain permeability`` command) therefore checks three things,
cheaply, and refuses (``ValueError``) or warns (:class:`PackingWarning`);
:class:`flow.FlowParticipant` warns on the porosity, once (a coupled run is not
stopped). :class:`flow.PoreNetwork` and the solvers are the model's algebra and
check nothing of this: call :func:`porosity_message`, :func:`check_percolation`
and :func:`wide_flow_share` on a network built by hand.

Porosity
    :math:`\phi` of :meth:`flow.PoreNetwork.porosity` (pore void volume over the
    box volume).

    * :math:`\phi \le` :data:`POROSITY_DENSE` = 0.5: the model's range, dense
      packings from random close (0.36) to random loose packing (0.45) and the
      simple cubic lattice (0.48); there it agrees with Kozeny--Carman within a
      factor of 2 (``tests/test_flow_permeability.py``) and with the simple
      cubic array of Zick & Homsy (1982) within 3 % (``tests/test_bad_input_flow.py``).
    * :data:`POROSITY_DENSE` < :math:`\phi \le` :data:`POROSITY_MAX` = 0.8:
      a warning. The spheres no longer touch; on random clouds of equal spheres
      the model gives 3.4 times the permeability of Happel's cell model [2]_ at
      :math:`\phi = 0.7` and 4.5 times at 0.8.
    * :math:`\phi >` :data:`POROSITY_MAX`: refused. The overestimate grows
      without bound (7 times Happel at 0.85, 12 to 17 at 0.9, 30 to 60 at 0.95;
      at 0.9 in a box of 6 sphere diameters, 2.5 times the empty box).

Percolation
    The pores touching the ``lo`` face of the flow axis must be joined to those
    touching its ``hi`` face by open throats (conductance > 0); otherwise (throats
    closed by overlapping spheres) no flow crosses the box and the request is
    refused, naming the axis and the faces.

Wide throats
    A throat is *wide* when its hydraulic radius (the one the conductance uses)
    exceeds the radius of the smallest sphere of its facet: the fluid there is
    not bounded by the grains. The share of the flow crossing wide throats is

    .. math:: s = \frac{\sum_{t\ \mathrm{wide}} q_t\, \Delta x_t}{\sum_t q_t\, \Delta x_t},

    with :math:`q_t` the throat flux and :math:`\Delta x_t` the advance of the
    throat along the axis (power centre to power centre); by mass balance the
    denominator is :math:`Q L`. In dense packings the median ratio is 0.29 and
    1 % of the throats are wide, carrying 1 to 2 % of the flow. A gap the
    porosity does not reveal shows here: a dense packing with an empty slab of
    a tenth of the box along the flow (:math:`\phi = 0.49`, a permeability 70
    times that of the packing) has :math:`s = 0.99`. Above
    :data:`WIDE_SHARE_WARN` = 0.25 a warning, above :data:`WIDE_SHARE_MAX` = 0.9
    refused: the result would be the permeability of the gaps, not of the
    packing.

References
----------
.. [1] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
   Pore-scale modeling of viscous flow and induced forces in dense sphere
   packings. Transp. Porous Media 94, 595-615.
.. [2] Happel, J. (1958). Viscous flow in multiparticle systems: slow motion of
   fluids relative to beds of spherical particles. AIChE J. 4, 197-201.
"""

from __future__ import annotations

import numpy as np

from coupling.box import AXES

from .network import open_components
from .triangulation import FACES

#: porosity up to which the packing is dense (no remark)
POROSITY_DENSE = 0.5
#: porosity above which :func:`flow.permeability` refuses the packing
POROSITY_MAX = 0.8
#: share of the flow through wide throats above which a warning is given
WIDE_SHARE_WARN = 0.25
#: share of the flow through wide throats above which the packing is refused
WIDE_SHARE_MAX = 0.9


class PackingWarning(UserWarning):
    """A packing outside the range of dense packings the PFV model is meant for."""


def porosity_message(porosity):
    """Why ``porosity`` is outside the model's range, or None inside it.

    Returns
    -------
    (str or None, bool)
        The message and whether :func:`flow.permeability` refuses it
        (porosity above :data:`POROSITY_MAX`).
    """
    if porosity > POROSITY_MAX:
        return (f"porosity {porosity:.3g} is above {POROSITY_MAX}: the spheres do not form a "
                f"packing the PFV conductance model applies to (it is derived for dense "
                f"packings, porosity <= {POROSITY_DENSE}, and overestimates the permeability "
                f"without bound as the porosity approaches 1)"), True
    if porosity > POROSITY_DENSE:
        return (f"porosity {porosity:.3g} is above {POROSITY_DENSE}, the dense packings the PFV "
                f"conductance model is derived for: expect a permeability several times too "
                f"high (3-5 times Happel's cell model at porosity 0.7-0.8)"), False
    return None, False


def check_percolation(network, axis):
    """``ValueError`` unless open throats join the two faces of ``axis`` (0, 1, 2)."""
    lo_face, hi_face = 2 * axis, 2 * axis + 1
    low, high = network.boundary[:, lo_face], network.boundary[:, hi_face]
    name = AXES[axis]
    if not low.any() or not high.any():
        missing = FACES[lo_face] if not low.any() else FACES[hi_face]
        raise ValueError(f"no pore touches face {missing}: no flow along {name}")
    label = open_components(network)
    if not np.intersect1d(label[low], label[high]).size:
        raise ValueError(f"the pore network does not percolate along {name}: no path of open "
                         f"throats (conductance > 0) joins the pores on {FACES[lo_face]} to "
                         f"those on {FACES[hi_face]} (throats closed by overlapping spheres?)")


def wide_throats(network):
    """Throats whose hydraulic radius exceeds the smallest radius of their spheres, bool."""
    tri = network.triangulation
    radius = np.append(tri.radii, np.full(6, np.inf))       # wall vertices n .. n+5: no sphere
    f = tri.facets
    smallest = np.minimum(np.minimum(radius[f[:, 0]], radius[f[:, 1]]), radius[f[:, 2]])
    return network.hydraulic_radius > smallest


def wide_flow_share(network, throat_flux, axis):
    """Share :math:`s` of the flow along ``axis`` crossing wide throats (module Notes)."""
    centre = network.geometry["centre"][network.cells][:, axis]
    transport = throat_flux * (centre[network.throats[:, 1]] - centre[network.throats[:, 0]])
    total = float(transport.sum())
    if not total > 0.0:
        return 0.0
    return float(transport[wide_throats(network)].sum() / total)


def wide_share_message(share, axis):
    """Message for a share :math:`s` of wide-throat flow, or None; and whether to refuse."""
    if share <= WIDE_SHARE_WARN:
        return None, False
    text = (f"{100 * share:.3g} % of the flow along {AXES[axis]} crosses throats wider than "
            f"their spheres (hydraulic radius above the smallest sphere radius)")
    if share > WIDE_SHARE_MAX:
        return (text + f", more than {100 * WIDE_SHARE_MAX:.3g} %: the result would be the "
                "permeability of gaps in or around the packing, not of the packing"), True
    return text + ": gaps in or around the packing dominate the permeability", False
