"""Solid contacts of the heat network: touching pairs, their conductances, and the
particles touching the box faces (pure functions, arrays in and out).

Contract
--------
A contact link is a pair of particle indices with an overlap [m] (negative: a gap);
its conductance [W/K] is :func:`thermal.kernels.contact_conductances` of the contact
conductance and contact radius models named (:mod:`thermal.models`), plus gap
conduction through the fluid for near pairs when asked.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import kernels, models
from .conductance import gap_conductance


def detect_contacts(x, r, gap_reach, candidates):
    """Touching (and near) pairs and overlaps from positions, with a candidate list.

    Parameters
    ----------
    x : ndarray, shape (n, 3)
        Sphere centres [m].
    r : ndarray, shape (n,)
        Radii [m].
    gap_reach : float or None
        Pairs whose gap is below ``gap_reach`` [-] times the largest radius are kept too
        (None: touching pairs only, within the skin).
    candidates : tuple or None
        ``(pairs, x, r)`` of the previous call, reused while no sphere moved or grew
        by more than half the skin (``0.2 min(r)``).

    Returns
    -------
    pairs : ndarray of int64, shape (k, 2)
    overlap : ndarray, shape (k,)
        :math:`r_i + r_j - d_{ij}` [m].
    candidates : tuple
        To pass to the next call.
    """
    skin = 0.2 * float(r.min())
    reach = 0.0 if gap_reach is None else gap_reach * float(r.max())
    c = candidates
    if c is not None:
        moved = np.sqrt(((x - c[1]) ** 2).sum(axis=1)).max(initial=0.0)
        grown = np.abs(r - c[2]).max(initial=0.0)
        if 2.0 * moved + 2.0 * grown > skin:
            c = None
    if c is None:
        tree = cKDTree(x)
        pairs = tree.query_pairs(2.0 * float(r.max()) + reach + skin, output_type="ndarray")
        pairs = pairs.astype(np.int64)
        d = np.sqrt(((x[pairs[:, 1]] - x[pairs[:, 0]]) ** 2).sum(axis=1))
        keep = d < r[pairs[:, 0]] + r[pairs[:, 1]] + reach + skin
        c = (np.sort(pairs[keep], axis=1), x.copy(), r.copy())
    pairs = c[0]
    d = np.sqrt(((x[pairs[:, 1]] - x[pairs[:, 0]]) ** 2).sum(axis=1))
    return pairs, r[pairs[:, 0]] + r[pairs[:, 1]] - d, c


def contact_conductances(pi, pj, overlap, r, conductivity, contact_model, radius_model,
                         gap_reach=None, fluid_conductivity=0.0, normal_force=None, young=None,
                         poisson=None):
    """Conductance [W/K] of each contact link ``(pi, pj)`` with ``overlap`` [m].

    ``contact_model`` and ``radius_model`` name a contact conductance model and a
    contact radius model of :mod:`thermal.models` (ValueError listing the registered
    names if unknown); a radius model that takes the radius from the normal force
    (``RadiusModel.normal_force``) uses ``normal_force`` [N] per contact and ``young``
    [Pa], ``poisson`` per particle (checked values, the caller's job), and conducts
    only where the overlap is > 0; with
    ``gap_reach``, the pairs whose gap is below ``gap_reach`` times the smaller radius
    conduct through the fluid (:func:`thermal.conductance.gap_conductance`).
    """
    g = np.empty(pi.shape[0])
    rm = models.get_radius(radius_model)
    if rm.normal_force is None:
        kernels.call(kernels.contact_conductances, pi, pj, overlap, r, conductivity,
                     models.get(contact_model).conductance, rm.radius_squared, g)
    else:
        ri, rj = r[pi], r[pj]
        a2 = rm.normal_force(normal_force, ri, rj, young[pi], young[pj], poisson[pi], poisson[pj])
        a2 = np.ascontiguousarray(np.where(overlap > 0.0, a2, 0.0), dtype=np.float64)
        kernels.call(kernels.model_conductances, models.get(contact_model).conductance, a2,
                     ri + rj - overlap, conductivity[pi], conductivity[pj], ri, rj, g)
    if gap_reach is not None and pi.shape[0]:
        ri, rj = r[pi], r[pj]
        gap = -overlap
        near = (gap > 0.0) & (gap < gap_reach * np.minimum(ri, rj))
        g[near] = gap_conductance(gap[near], ri[near], rj[near], fluid_conductivity)
    return g


def touching_faces(position, r, lo, hi):
    """Mask (n, 6) of the spheres (centres [m], radii [m]) that reach each face of the
    box ``[lo, hi]``, in the order ``x_lo, x_hi, ..., z_hi``."""
    out = np.empty((position.shape[0], 6), dtype=np.bool_)
    kernels.touching_faces(position, r, lo, hi, out)
    return out
