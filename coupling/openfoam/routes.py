"""Coupling routes of the OpenFOAM participant, as plain data for the coupling manager.

Contract
--------
:func:`routes_with_dem` returns a list of tuples ``(source, source_field, target,
target_field)``, the form :class:`coupling.manager.CouplingManager` accepts as
``couplings``; participant names are arguments (the defaults are the participants'
default names). Imports neither the manager nor a physics package (nor foamlib):
the field names are those of :class:`~coupling.openfoam.participant.OpenFOAMParticipant`
and of the DEM participant's exchange (``position``, ``velocity``, ``radius``,
``external_force`` of :class:`dem_core.Scene`).
"""

from __future__ import annotations

__all__ = ["FORCES", "INPUT_FIELDS", "routes_with_dem"]

#: what the OpenFOAM participant needs of the particles each window (written by the DEM)
INPUT_FIELDS = ("position", "velocity", "radius")

#: per-particle forces the participant offers: the total, and its drag and pressure-gradient parts
FORCES = ("fluid_force", "drag_force", "pressure_gradient_force")


def _name(what, value):
    if not isinstance(value, str) or not value:
        raise TypeError(f"{what} must be a non-empty str (a participant name), got {value!r}")
    return value


def routes_with_dem(dem="dem", openfoam="openfoam", *, force="fluid_force"):
    """Routes between a DEM participant (:class:`dem_core.Scene`) and an
    :class:`~coupling.openfoam.participant.OpenFOAMParticipant` (CFD–DEM, unresolved).

    DEM to OpenFOAM: ``position``, ``velocity``, ``radius``; OpenFOAM to DEM: ``force``
    added to ``external_force``.

    Parameters
    ----------
    dem, openfoam : str
        Participant names.
    force : {"fluid_force", "drag_force", "pressure_gradient_force"}
        The per-particle force passed to the DEM: the total fluid force (default), or
        only its drag or pressure-gradient (buoyancy) part.

    Returns
    -------
    list of tuple
        ``(source, source_field, target, target_field)``.

    Raises
    ------
    TypeError
        A name that is not a non-empty str.
    ValueError
        An unknown ``force`` (the message lists the valid ones).
    """
    dem, openfoam = _name("dem", dem), _name("openfoam", openfoam)
    if not isinstance(force, str) or force not in FORCES:
        raise ValueError(f"force must be one of {', '.join(FORCES)}, got {force!r}")
    return ([(dem, name, openfoam, name) for name in INPUT_FIELDS]
            + [(openfoam, force, dem, "external_force")])
