"""The common coupling route lists, composed from the routes each package owns.

Contract
--------
Each preset returns a list of routes ``(source, source_field, target, target_field)``
(a fifth item: the mapping) for :class:`coupling.CouplingManager` ``(participants,
couplings=...)``::

    from multigrain import presets
    manager = CouplingManager([scene, flow], presets.dem_flow(scene, flow), window=w)

A participant is given by its name or as the participant itself (its ``name`` is
used); the defaults are the participants' default names (``"dem"``, ``"flow"``,
``"thermal"``, ``"openfoam"``). The routes come from the packages that own the fields:

=======================  =================================================================
preset                   composed of
=======================  =================================================================
:func:`dem_flow`         :func:`flow.routes.routes_with_dem`
:func:`dem_heat`         :func:`thermal.routes.routes_with_dem`
:func:`dem_flow_heat`    the two above and :func:`thermal.routes.routes_with_flow`
:func:`dem_openfoam`     :func:`coupling.openfoam.routes.routes_with_dem`
=======================  =================================================================

This module is the one place besides the command line that knows every package;
it imports each of them only when its preset is called.
"""

from __future__ import annotations

__all__ = ["dem_flow", "dem_flow_heat", "dem_heat", "dem_openfoam"]


def _participant_name(what, value):
    """``value`` if it is a str, else the ``name`` of a participant."""
    if isinstance(value, str):
        return value
    name = getattr(value, "name", None)
    if isinstance(name, str) and hasattr(value, "exchange"):
        return name
    raise TypeError(f"{what} must be a participant name (str) or a participant (with .name and "
                    f".exchange), got {value!r}")


def dem_flow(dem="dem", flow="flow", *, velocity=True, radius=True, walls=None, fluid_force=True):
    """DEM + pore-scale flow: the particles to the flow, its fluid forces back.

    Parameters
    ----------
    dem, flow : str or participant
        The :class:`dem_core.Scene` and the :class:`flow.FlowParticipant` (or their names).
    velocity, radius : bool
        Route the sphere velocities (volume rates of a transient or quasi-static flow)
        and radii (default both).
    walls : sequence of 6 int, optional
        The DEM wall ids of the flow box (``x_lo .. z_hi``, :meth:`Scene.add_box`): the
        flow box then follows the walls (``box_corner``, ``box_velocity``).
    fluid_force : bool
        Route the fluid forces to the DEM's ``external_force`` (default True).

    Returns
    -------
    list of tuple
        See :func:`flow.routes.routes_with_dem`.
    """
    from flow.routes import routes_with_dem

    return routes_with_dem(_participant_name("dem", dem), _participant_name("flow", flow),
                           velocity=velocity, radius=radius, walls=walls, fluid_force=fluid_force)


def dem_heat(dem="dem", thermal="thermal", *, contacts=True, temperature=True, normal_force=False):
    """DEM + heat: positions and contacts to the thermal participant, the expanded radii
    and the temperatures back.

    Parameters
    ----------
    dem, thermal : str or participant
        The :class:`dem_core.Scene` and the :class:`thermal.ThermalParticipant` (or names).
    contacts, temperature, normal_force : bool
        As :func:`thermal.routes.routes_with_dem` (contacts for a thermal participant
        built with ``contacts="exchange"``; normal forces for a force-based contact radius).

    Returns
    -------
    list of tuple
        See :func:`thermal.routes.routes_with_dem`.
    """
    from thermal.routes import routes_with_dem

    return routes_with_dem(_participant_name("dem", dem), _participant_name("thermal", thermal),
                           contacts=contacts, temperature=temperature, normal_force=normal_force)


def dem_flow_heat(dem="dem", flow="flow", thermal="thermal", *, velocity=True, radius=True, walls=None,
                  fluid_force=True, contacts=True, temperature=True, normal_force=False):
    """DEM + flow + heat (thermo-hydro-mechanical): :func:`dem_flow`, the flow's network,
    pressures and fluxes to the thermal participant and its fluid volume source back
    (:func:`thermal.routes.routes_with_flow`), and :func:`dem_heat`.

    Put the participants in the order DEM, flow, thermal (the network reaches the thermal
    participant in the window it is built). A transient flow should not receive the
    thermally expanded radii: pass ``radius=False`` (the volume source already holds the
    void the grains take).

    Parameters
    ----------
    dem, flow, thermal : str or participant
        The three participants (or their names).
    velocity, radius, walls, fluid_force
        As :func:`dem_flow`.
    contacts, temperature, normal_force
        As :func:`dem_heat`.

    Returns
    -------
    list of tuple
        The DEM–flow routes, then the flow–thermal, then the DEM–thermal ones.
    """
    from thermal.routes import routes_with_flow

    dem = _participant_name("dem", dem)
    flow = _participant_name("flow", flow)
    thermal = _participant_name("thermal", thermal)
    return (dem_flow(dem, flow, velocity=velocity, radius=radius, walls=walls, fluid_force=fluid_force)
            + routes_with_flow(flow, thermal)
            + dem_heat(dem, thermal, contacts=contacts, temperature=temperature, normal_force=normal_force))


def dem_openfoam(dem="dem", openfoam="openfoam", *, force="fluid_force"):
    """DEM + OpenFOAM (unresolved CFD–DEM): positions, velocities and radii to DPMFoam, the
    fluid force per particle back.

    Parameters
    ----------
    dem, openfoam : str or participant
        The :class:`dem_core.Scene` and the :class:`coupling.openfoam.OpenFOAMParticipant`
        (or their names).
    force : {"fluid_force", "drag_force", "pressure_gradient_force"}
        The force passed to the DEM (default the total).

    Returns
    -------
    list of tuple
        See :func:`coupling.openfoam.routes.routes_with_dem`.
    """
    from coupling.openfoam.routes import routes_with_dem

    return routes_with_dem(_participant_name("dem", dem), _participant_name("openfoam", openfoam), force=force)
