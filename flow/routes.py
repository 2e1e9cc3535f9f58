"""Coupling routes of the flow participant, as plain data for the coupling manager.

Contract
--------
:func:`routes_with_dem` returns a list of tuples ``(source, source_field, target,
target_field)`` or ``(..., mapping)``, the form
:class:`coupling.manager.CouplingManager` accepts as ``couplings``; participant
names are arguments (the defaults are the participants' default names). Nothing
here imports the manager or another physics package: the field names are those
of :class:`flow.engine.FlowParticipant` and of the DEM participant's exchange
(:class:`dem_core.Scene`: ``position``, ``velocity``, ``radius``,
``external_force``, ``wall_position``, ``wall_velocity``).
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["box_corners", "routes_with_dem"]

#: faces of a box in the order of its six walls, the axis each one bounds
_FACE_AXES = (0, 0, 1, 1, 2, 2)


def _name(what, value):
    if not isinstance(value, str) or not value:
        raise TypeError(f"{what} must be a non-empty str (a participant name), got {value!r}")
    return value


def _flag(what, value):
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{what} must be True or False, got {value!r}")
    return bool(value)


def box_corners(walls):
    """Mapping of per-wall values (a DEM's ``wall_position`` or ``wall_velocity``,
    shape ``(n_walls, 3)``) to the flow box's two corners, shape ``(2, 3)``.

    Parameters
    ----------
    walls : sequence of 6 int
        Wall ids of the box faces in the order ``x_lo, x_hi, y_lo, y_hi, z_lo, z_hi``,
        as :meth:`dem_core.Scene.add_box` returns them (a ``FaceList``).

    Returns
    -------
    callable(values) -> ndarray, shape (2, 3)
        ``lo[a]`` is component ``a`` of the value of the wall ``a_lo``, ``hi[a]`` that
        of ``a_hi`` [m] (positions: a point of each wall plane) or [m/s] (velocities).

    Raises
    ------
    TypeError
        ``walls`` is not a sequence of integers.
    ValueError
        ``walls`` does not hold six distinct ids >= 0.
    """
    if isinstance(walls, (str, bytes)) or not hasattr(walls, "__len__"):
        raise TypeError(f"walls must be the six wall ids of a box (x_lo .. z_hi), got {walls!r}")
    ids = list(walls)
    if any(isinstance(w, (bool, np.bool_)) or not isinstance(w, numbers.Integral) for w in ids):
        raise TypeError(f"walls must be six integer wall ids (x_lo .. z_hi), got {walls!r}")
    ids = [int(w) for w in ids]
    if len(ids) != 6 or len(set(ids)) != 6 or min(ids) < 0:
        raise ValueError(f"walls must be six distinct wall ids >= 0 (x_lo .. z_hi), got {walls!r}")
    lo_rows, hi_rows = np.array(ids[0::2]), np.array(ids[1::2])
    axes = np.arange(3)

    def corners(values):
        v = np.asarray(values)
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] <= max(ids):
            raise ValueError(f"box_corners needs per-wall values of shape (n_walls > {max(ids)}, 3), "
                             f"got shape {v.shape}")
        return np.stack([v[lo_rows, axes], v[hi_rows, axes]])

    return corners


def routes_with_dem(dem="dem", flow="flow", *, velocity=True, radius=True, walls=None, fluid_force=True):
    """Routes between a DEM participant (:class:`dem_core.Scene`) and a
    :class:`~flow.engine.FlowParticipant`.

    DEM to flow: ``position``, with ``velocity`` the sphere velocities (the volume rates of
    a transient or quasi-static flow; unused by a steady one), with ``radius`` the radii
    (a flow re-triangulates when they change), with ``walls`` the box: ``wall_position``
    to ``box_corner`` and ``wall_velocity`` to ``box_velocity`` (mapped by
    :func:`box_corners`; for a box whose walls move, e.g. an oedometer piston); flow to
    DEM, with ``fluid_force``: ``fluid_force`` added to ``external_force``.

    Parameters
    ----------
    dem, flow : str
        Participant names.
    velocity, radius, fluid_force : bool
        Include these routes (default all).
    walls : sequence of 6 int, optional
        The DEM wall ids of the flow box (``x_lo .. z_hi``, as :meth:`Scene.add_box`
        returns them); default None: the flow box stays where it was built.

    Returns
    -------
    list of tuple
        ``(source, source_field, target, target_field)``, with the mapping as a fifth
        item for the box routes.

    Notes
    -----
    A transient flow coupled to a thermal participant should not receive the thermally
    expanded radii (see :func:`thermal.routes.routes_with_flow`): pass ``radius=False``.
    """
    dem, flow = _name("dem", dem), _name("flow", flow)
    velocity, radius = _flag("velocity", velocity), _flag("radius", radius)
    fluid_force = _flag("fluid_force", fluid_force)
    out = [(dem, "position", flow, "position")]
    if velocity:
        out.append((dem, "velocity", flow, "velocity"))
    if radius:
        out.append((dem, "radius", flow, "radius"))
    if walls is not None:
        corners = box_corners(walls)
        out += [(dem, "wall_position", flow, "box_corner", corners),
                (dem, "wall_velocity", flow, "box_velocity", corners)]
    if fluid_force:
        out.append((flow, "fluid_force", dem, "external_force"))
    return out
