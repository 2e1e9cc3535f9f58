r"""One-call Darcy permeability of a frozen sphere packing in a box."""

from __future__ import annotations

import numpy as np

from .conductance import _check_viscosity
from .network import PoreNetwork
from .solver import StokesSolver
from .triangulation import regular_triangulation, validate_packing

_AXES = {"x": 0, "y": 1, "z": 2}


def permeability(centers, radii, lo, hi, axis="y", viscosity=1e-3, pressure_drop=1.0, *,
                 full_output=False, **network_options):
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
        Flow direction.
    viscosity : float
        Dynamic viscosity :math:`\mu` [Pa s], > 0. The permeability does not
        depend on it (the conductances scale as :math:`1/\mu`).
    pressure_drop : float
        :math:`\Delta p` [Pa], > 0: pressure ``pressure_drop`` on the ``lo``
        face of `axis`, 0 on its ``hi`` face, the four other faces no-flow.
    full_output : bool
        Also return a dict with ``flux`` [m³/s], ``face_fluxes``, ``network``
        and ``solver``.
    **network_options
        Passed to :class:`~flow.network.PoreNetwork` (``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``).

    Returns
    -------
    float
        :math:`k = Q \mu L / (A \Delta p)` [m²], with :math:`Q` the flux
        through the ``lo`` face, :math:`L` the box length along `axis` and
        :math:`A` its cross-section.

    References
    ----------
    .. [1] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
       Pore-scale modeling of viscous flow and induced forces in dense sphere
       packings. Transp. Porous Media 94, 595-615.
    """
    viscosity = _check_viscosity(viscosity)
    if isinstance(axis, str):
        if axis not in _AXES:
            raise ValueError(f"axis must be 'x', 'y', 'z' or 0..2, got {axis!r}")
        a = _AXES[axis]
    else:
        a = int(axis)
        if a not in (0, 1, 2):
            raise ValueError(f"axis must be 'x', 'y', 'z' or 0..2, got {axis!r}")
    pressure_drop = float(pressure_drop)
    if not (np.isfinite(pressure_drop) and pressure_drop > 0.0):
        raise ValueError(f"pressure_drop must be finite and > 0 Pa, got {pressure_drop!r}")
    centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
    network = PoreNetwork(regular_triangulation(centers, radii, lo, hi), viscosity,
                          **network_options)
    solver = StokesSolver(network)
    solver.set_face_pressure(2 * a, pressure_drop)
    solver.set_face_pressure(2 * a + 1, 0.0)
    solver.solve()
    fluxes = solver.face_fluxes()
    q = fluxes[("x_lo", "y_lo", "z_lo")[a]]
    span = hi - lo
    area = float(np.prod(np.delete(span, a)))
    k = q * viscosity * span[a] / (area * pressure_drop)
    if full_output:
        return k, dict(flux=q, face_fluxes=fluxes, network=network, solver=solver)
    return k
