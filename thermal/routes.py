"""Coupling routes of the thermal participant, as plain data for the coupling manager.

Contract
--------
Each function returns a list of tuples ``(source, source_field, target,
target_field)``, the form :class:`coupling.manager.CouplingManager` accepts as
``couplings``; participant names are arguments (the defaults are the participants'
default names). Nothing here imports the manager or another physics package: the
field names are those of :mod:`thermal.participant` and of the flow and DEM
participants' exchanges.
"""

from __future__ import annotations

from .participant import FLOW_FIELDS, VOLUME_FIELDS

__all__ = ["routes_with_dem", "routes_with_flow"]


def _name(what, value):
    if not isinstance(value, str) or not value:
        raise TypeError(f"{what} must be a non-empty str (a participant name), got {value!r}")
    return value


def routes_with_flow(flow="flow", thermal="thermal"):
    """Routes between a :class:`flow.engine.FlowParticipant` and a
    :class:`~thermal.participant.ThermalParticipant`.

    Flow to thermal: the pore network, its pressure, inflow and throat fluxes
    (:data:`thermal.participant.FLOW_FIELDS`); thermal to flow: the cumulative thermal
    volume source ``fluid_volume_added`` and its ``fluid_volume_version`` (read by a
    transient flow participant: thermal pressurisation).

    Parameters
    ----------
    flow, thermal : str
        Participant names.

    Returns
    -------
    list of tuple
        ``(source, source_field, target, target_field)``.

    Notes
    -----
    Put the flow participant before the thermal one in the manager's order: the
    network then reaches the thermal participant in the window it is built, and in an
    implicit window only the volume fields (with any other backward route) are
    iterated. The network must stay the same within an implicit window (the iterated
    volume has one value per pore): build it before the first implicit window (e.g.
    one explicit window) and re-triangulate on displacement only (do not route the
    expanded radii to a transient flow; the volume source already holds the void lost
    to the grains).
    """
    flow, thermal = _name("flow", flow), _name("thermal", thermal)
    return ([(flow, name, thermal, name) for name in FLOW_FIELDS]
            + [(thermal, name, flow, name) for name in VOLUME_FIELDS])


def routes_with_dem(dem="dem", thermal="thermal", *, contacts=True, temperature=True,
                    normal_force=False):
    """Routes between a DEM participant (:class:`dem_core.Scene`) and a
    :class:`~thermal.participant.ThermalParticipant`.

    DEM to thermal: ``position`` and, with ``contacts`` (a thermal participant built
    with ``contacts="exchange"``), ``contact_pairs`` and ``contact_overlap``, and with
    ``normal_force`` also ``contact_normal_force`` (for a contact radius from the normal
    force, ``contact_radius="yade_hertz_force"``); thermal to DEM: the expanded
    ``radius`` and, with ``temperature``, the particle ``temperature``.

    Parameters
    ----------
    dem, thermal : str
        Participant names.
    contacts, temperature : bool
        Include the contact routes, resp. the temperature route.
    normal_force : bool
        Include the route of the contact normal forces (needs ``contacts``; default
        False: the thermal participant reads them only for a force-based radius model).

    Returns
    -------
    list of tuple
        ``(source, source_field, target, target_field)``.
    """
    dem, thermal = _name("dem", dem), _name("thermal", thermal)
    for what, value in (("contacts", contacts), ("temperature", temperature), ("normal_force", normal_force)):
        if not isinstance(value, bool):
            raise TypeError(f"{what} must be True or False, got {value!r}")
    if normal_force and not contacts:
        raise ValueError("normal_force=True needs contacts=True (the normal forces belong to "
                         "the contact pairs)")
    out = [(dem, "position", thermal, "position")]
    if contacts:
        out += [(dem, "contact_pairs", thermal, "contact_pairs"),
                (dem, "contact_overlap", thermal, "contact_overlap")]
    if normal_force:
        out.append((dem, "contact_normal_force", thermal, "contact_normal_force"))
    out.append((thermal, "radius", dem, "radius"))
    if temperature:
        out.append((thermal, "temperature", dem, "temperature"))
    return out
