r"""One-call Darcy permeability of a frozen sphere packing in a box."""

from __future__ import annotations

import warnings

import numpy as np

from coupling.box import FACES, axis_index

from ._checks import real_number
from .conductance import _check_viscosity
from .network import PoreNetwork
from .solver import StokesSolver
from .triangulation import box_gap_message, flow_box, regular_triangulation, validate_packing
from .validity import (PackingWarning, check_percolation, porosity_message, wide_flow_share,
                       wide_share_message)


#: options of :func:`permeability`, :class:`~flow.network.PoreNetwork` and
#: :class:`~flow.engine.FlowParticipant` that reproduce YADE 2023's ``FlowEngine``
#: defaults (``boundaryUseMaxMin=[True]*6``, ``slipBoundary=True``,
#: ``clampKValues=True`` with ``minKdivKmean=1e-4``, ``maxKdivKmean=100``
#: relative to ``globalK``, YADE's throat region): ``permeability(...,
#: **YADE_FLOWENGINE)`` gives YADE's permeability within 3e-5 on the packings of
#: ``tests/data/yade/permeability_walls``. ``box_at_spheres`` is not a
#: :class:`~flow.network.PoreNetwork` option (drop it there).
YADE_FLOWENGINE = dict(box_at_spheres=True, hydraulic_radius="voronoi_edge",
                       wall_throats="yade_slip", min_ratio=1e-4, max_ratio=100.0,
                       clamp_reference="yade_global")


def permeability(centers, radii, lo, hi, axis="y", viscosity=1e-3, pressure_drop=1.0, *,
                 full_output=False, check=True, box_at_spheres=False, **network_options):
    r"""Darcy permeability of a packing along one axis [m²].

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Sphere centres [m], strictly inside the box.
    radii : array_like, shape (n,)
        Sphere radii [m], > 0.
    lo, hi : array_like, shape (3,)
        Box corners [m] (the walls).
    axis : {"x", "y", "z"} or int
        Flow direction; an integer 0, 1, 2 (Python or NumPy) also works, a
        float or a bool does not.
    viscosity : float
        Dynamic viscosity :math:`\mu` [Pa s], > 0. The permeability does not
        depend on it (the conductances scale as :math:`1/\mu`).
    pressure_drop : float
        :math:`\Delta p` [Pa], > 0: pressure ``pressure_drop`` on the ``lo``
        face of `axis`, 0 on its ``hi`` face, the four other faces no-flow.
    full_output : bool
        Also return a dict with ``flux`` [m³/s], ``face_fluxes``, ``network``,
        ``solver``, ``porosity`` and ``wide_flow_share`` (the share of the flow
        crossing throats wider than their spheres, :mod:`flow.validity`).
        The ``solver`` is a :class:`~flow.solver.StokesSolver` with
        ``single_solve=True``: a direct factorisation, or preconditioned CG from
        :data:`~flow.solver.SINGLE_SOLVE_CG_MIN` unknowns, where CG is faster.
    check : bool
        Check that the spheres form a packing the model applies to
        (:mod:`flow.validity`): refuse porosities above 0.8, a network that
        does not percolate between the two faces, and a flow that mostly
        crosses throats wider than their spheres; warn
        (:class:`~flow.validity.PackingWarning`) from porosity 0.5 or a
        quarter of the flow in such throats. ``False`` skips these checks
        (not the validation of the arguments).
    box_at_spheres : bool or iterable of faces
        Faces of the flow box placed at the sphere extents instead of the walls
        (:func:`~flow.triangulation.flow_box`; YADE ``boundaryUseMaxMin``,
        whose default is all faces). Default False: the flow box is the wall
        box ``[lo, hi]``.
    **network_options
        Passed to :class:`~flow.network.PoreNetwork`: ``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``,
        ``clamp_reference``, ``cap_at_mean``, ``hydraulic_radius``,
        ``wall_throats`` (default ``"symmetry"``), ``conductance_model``,
        ``conductivity``; ``open_faces`` defaults to the inlet and outlet
        faces here.

    Returns
    -------
    float
        :math:`k = Q \mu L / (A \Delta p)` [m²], with :math:`Q` the flux
        through the ``lo`` face, :math:`L` the length of the flow box along
        `axis` and :math:`A` its cross-section.

    Raises
    ------
    ValueError
        Bad arguments (:func:`~flow.triangulation.validate_packing`: also
        collinear, coplanar or duplicate centres), or, with `check`, a packing
        outside the model's range (:mod:`flow.validity`).
    TypeError
        Arguments of the wrong kind: bools, complex numbers, strings.

    Warns
    -----
    PackingWarning
        With `check`: porosity above 0.5, or a quarter of the flow crossing
        throats wider than their spheres; a face along the flow (not the inlet
        or outlet) of the flow box farther from the sphere extents than
        :data:`~flow.triangulation.WIDE_GAP_RATIO` mean radii
        (:func:`~flow.triangulation.box_gap_message`, which names the faces
        and gaps).

    References
    ----------
    .. [1] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
       Pore-scale modeling of viscous flow and induced forces in dense sphere
       packings. Transp. Porous Media 94, 595-615.
    """
    viscosity = _check_viscosity(viscosity)
    a = axis_index(axis)
    pressure_drop = real_number(pressure_drop, "pressure_drop", "Pa", positive=True)
    if not isinstance(check, (bool, np.bool_)):
        raise TypeError(f"check must be True or False, got {check!r}")
    centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
    lo, hi = flow_box(centers, radii, lo, hi, box_at_spheres)
    inlet, outlet = FACES[2 * a], FACES[2 * a + 1]
    network_options.setdefault("open_faces", (inlet, outlet))
    network = PoreNetwork(regular_triangulation(centers, radii, lo, hi), viscosity,
                          **network_options)
    porosity = network.porosity()
    notes = []
    if check:
        message, refuse = porosity_message(porosity)
        if refuse:
            raise ValueError(message)
        if message:
            notes.append(message)
        check_percolation(network, a)
    solver = StokesSolver(network, single_solve=True)
    solver.set_face_pressure(inlet, pressure_drop)
    solver.set_face_pressure(outlet, 0.0)
    solver.solve()
    fluxes = solver.face_fluxes()
    q = fluxes[inlet]
    span = hi - lo
    area = float(np.prod(np.delete(span, a)))
    k = q * viscosity * span[a] / (area * pressure_drop)
    share = wide_flow_share(network, solver.throat_flux(), a)
    if check:
        message, refuse = wide_share_message(share, a)
        gap_note = box_gap_message(centers, radii, lo, hi,
                                   faces=[f for f in range(6) if f // 2 != a])
        if refuse:
            raise ValueError(f"{message} (k = {k:.3g} m^2, porosity {porosity:.3g})"
                             + (f"; {gap_note}" if gap_note else ""))
        if message:
            notes.append(message)
        if gap_note:
            notes.append(gap_note)
        if notes:
            warnings.warn("; ".join(notes), PackingWarning, stacklevel=2)
    if full_output:
        return k, dict(flux=q, face_fluxes=fluxes, network=network, solver=solver,
                       porosity=porosity, wide_flow_share=share)
    return k
