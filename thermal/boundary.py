"""Boundary conditions of the heat network as node arrays (pure functions).

Contract
--------
Each box face ``"x_lo"`` ... ``"z_hi"`` (or index 0..5, read by
:func:`coupling.box.face_index`) holds at most one of an
imposed temperature [K] (on the particles touching it and its boundary pores) or an
imposed heat flux density [W/m²] into the box; independently, the temperature [K] of
the fluid entering through it and a temperature [K] held on its boundary pores only.
Fixed particles [K] override the faces. A face condition needs something to act on:
spheres touching the face (or, when asked, its nearest layer of spheres,
:func:`face_layers`) or boundary pores; otherwise :func:`impose` raises, naming the
face. :func:`impose` turns the conditions into the node arrays of the operator.
"""

from __future__ import annotations

import numpy as np

from coupling.box import face_index

from coupling.box import FACES

__all__ = ["face_gaps", "face_index", "face_layers", "impose"]


def face_gaps(position, r, lo, hi):
    """Gap [m] between each sphere (centres (n, 3) [m], radii [m]) and each box face,
    shape (n, 6) in the order ``x_lo, x_hi, ..., z_hi`` (<= 0: the sphere touches it)."""
    out = np.empty((position.shape[0], 6))
    out[:, 0::2] = position - r[:, None] - lo
    out[:, 1::2] = hi - position - r[:, None]
    return out


def face_layers(position, r, lo, hi, touch, nearest):
    """``touch`` (n, 6), with each face ``f`` of ``nearest[f]`` that no sphere touches
    given its nearest layer of spheres: those whose gap to the face is at most the
    smallest gap plus the smallest radius (a copy; ``touch`` is not modified)."""
    out = touch.copy()
    if not any(nearest) or position.shape[0] == 0:
        return out
    gaps = face_gaps(position, r, lo, hi)
    for f in range(6):
        if nearest[f] and not out[:, f].any():
            g = gaps[:, f]
            out[:, f] = g <= g.min() + r.min()
    return out


def impose(n_particles, r, touch, lo, hi, face_temperature, face_flux, inlet_temperature,
           fixed_particles, network, porosity, fixed, value, source, t_in,
           fluid_face_temperature=(None,) * 6, gaps=None):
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
    face_temperature, face_flux, inlet_temperature, fluid_face_temperature : list of 6
        Per face (float or None) [K], [W/m²], [K], [K] (the last on the boundary pores only).
    fixed_particles : dict
        Particle index -> temperature [K].
    fixed, value, source, t_in : ndarray, shape (n_nodes,)
        Filled in place: imposed mask, imposed values [K], sources [W] (added to),
        inflow temperatures [K].
    gaps : callable, optional
        Returns the gaps of the spheres to the faces [m], (n_particles, 6)
        (:func:`face_gaps`), for the message of a face condition with nothing to act on.

    Raises
    ------
    ValueError
        A face temperature or a non-zero face flux on a face that no sphere of
        ``touch`` reaches and no boundary pore lies on; a fluid face temperature
        without pores on that face.
    """
    n = n_particles
    n_pores = 0 if network is None else network.n_pores
    for f in range(6):
        tf, qf = face_temperature[f], face_flux[f]
        if (tf is not None or (qf is not None and qf != 0.0)) and not touch[:, f].any() \
                and not (n_pores and network.boundary[:, f].any()):
            what = "temperature" if tf is not None else "heat flux"
            g = None if gaps is None else gaps()[:, f]
            near = "" if g is None or not g.size else \
                f" (the nearest sphere, {int(np.argmin(g))}, is {float(g.min()):.6g} m from it)"
            raise ValueError(f"a {what} on face {FACES[f]}, but no sphere touches {FACES[f]}"
                             f"{near} and no boundary pore lies on it: pass nearest=True to "
                             f"apply it to the nearest layer of spheres, or hold chosen "
                             f"particles with fix_particles")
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
    for f in range(6):
        tff = fluid_face_temperature[f]
        if tff is None:
            continue
        if not n_pores or not network.boundary[:, f].any():
            raise ValueError(f"a fluid temperature on face {FACES[f]}, but "
                             + ("no pore network is held" if not n_pores else
                                f"the pore network has no boundary pore on {FACES[f]}"))
        on = network.boundary[:, f]
        fixed[n:] |= on
        value[n:][on] = tff
    for i, v in fixed_particles.items():
        fixed[i] = True
        value[i] = v
