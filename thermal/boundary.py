"""Boundary conditions of the heat network as node arrays (pure functions).

Contract
--------
Each box face ``"x_lo"`` ... ``"z_hi"`` (or index 0..5, read by
:func:`coupling.box.face_index`) holds at most one of an
imposed temperature [K] (on the particles touching it and its boundary pores) or an
imposed heat flux density [W/m²] into the box; independently, the temperature [K] of
the fluid entering through it. Fixed particles [K] override the faces.
:func:`impose` turns these into the node arrays of the operator.
"""

from __future__ import annotations

import numpy as np

from coupling.box import face_index

__all__ = ["face_index", "impose"]


def impose(n_particles, r, touch, lo, hi, face_temperature, face_flux, inlet_temperature,
           fixed_particles, network, porosity, fixed, value, source, t_in):
    """Mark the imposed-temperature nodes and add the face heat fluxes, in place.

    Parameters
    ----------
    n_particles : int
        The nodes are the particles, then the pores of ``network`` (a
        :class:`thermal.pores.PoreFields`, or anything with ``n_pores``, ``boundary``
        (bool, (n_pores, 6)) and ``wall_area`` [m²]; None: no pores).
    r : ndarray, shape (n_particles,)
        Radii [m]; a face flux goes to the particles touching the face (mask
        ``touch``, shape (n_particles, 6)) split by :math:`r^2` (share
        :math:`1 - n`, ``porosity`` of the network) and to its boundary pores split by
        wall area (share :math:`n`).
    lo, hi : ndarray, shape (3,)
        Box [m] (face areas).
    face_temperature, face_flux, inlet_temperature : list of 6 (float or None)
        Per face [K], [W/m²], [K].
    fixed_particles : dict
        Particle index -> temperature [K].
    fixed, value, source, t_in : ndarray, shape (n_nodes,)
        Filled in place: imposed mask, imposed values [K], sources [W] (added to),
        inflow temperatures [K].
    """
    n = n_particles
    n_pores = 0 if network is None else network.n_pores
    for f in range(6):
        tf, qf = face_temperature[f], face_flux[f]
        if tf is not None:
            fixed[:n] |= touch[:, f]
            value[:n][touch[:, f]] = tf
            if n_pores:
                on = network.boundary[:, f]
                fixed[n:] |= on
                value[n:][on] = tf
        elif qf is not None and qf != 0.0:
            axis = f // 2
            area = float(np.prod(np.delete(hi - lo, axis)))
            share_f = porosity if n_pores else 0.0
            w = np.where(touch[:, f], r ** 2, 0.0)
            if w.sum() > 0:
                source[:n] += qf * area * (1.0 - share_f) * w / w.sum()
            else:
                share_f = 1.0 if n_pores else 0.0
            if n_pores:
                wa = network.wall_area[:, f]
                if wa.sum() > 0:
                    source[n:] += qf * area * share_f * wa / wa.sum()
        if inlet_temperature[f] is not None and n_pores:
            on = network.boundary[:, f]
            t_in[n:][on] = inlet_temperature[f]
    for i, v in fixed_particles.items():
        fixed[i] = True
        value[i] = v
