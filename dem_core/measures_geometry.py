r"""Geometric measures of sphere packings in a box: volume inside, porosity.

Contract
--------
Pure NumPy functions: centres ``(n, 3)`` [m], radii ``(n,)`` or a scalar [m],
the box as its corners ``lo, hi`` ``(3,)`` [m]. Spheres may overlap each other
(nothing here subtracts sphere-sphere lenses) and may stick out of, or lie
outside, the box; only the part inside the box counts.

Accuracy: exact (closed form, round-off only) for a sphere that at most one
of the six face planes cuts; for a sphere that two or more planes cut (edges,
corners, slabs thinner than the sphere) a quadrature of the exact disc-rectangle
area, accurate to about 1e-12 relative to the sphere volume (see
:func:`sphere_volume_in_box`).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["sphere_volume_in_box", "porosity_in_box"]

#: a cap thinner than this fraction of the radius counts as no cut; its volume is
#: below 0.75 * (1e-12)^2 of the sphere's, far below round-off
CUT_TOLERANCE = 1e-12
#: Gauss-Legendre points per smooth piece of the multi-face quadrature
QUADRATURE_POINTS = 24
_CHUNK = 2048   # spheres per vectorised quadrature block (bounds temporary memory)


def _inputs(center, radius, lo, hi):
    center = np.asarray(center, dtype=np.float64)
    if center.ndim != 2 or center.shape[1] != 3:
        raise ValueError(f"center must have shape (n, 3), got {center.shape}")
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), center.shape[:1])
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError(f"lo and hi must have shape (3,), got {lo.shape} and {hi.shape}")
    for name, value in (("center", center), ("radius", radius), ("lo", lo), ("hi", hi)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be finite")
    if np.any(lo >= hi):
        raise ValueError(f"lo must be < hi on every axis, got lo={lo}, hi={hi} m")
    if radius.size and radius.min() <= 0.0:
        raise ValueError(f"radius must be > 0 m, got {radius.min():.3g}")
    return center, radius, lo, hi


def _cap_volume(h, r):
    r"""Volume of a spherical cap of height ``h`` of a sphere of radius ``r``."""
    return math.pi * h * h * (3.0 * r - h) / 3.0


def _segment_integral(rho, v):
    r""":math:`F(v) = \int_0^v \sqrt{\rho^2 - s^2}\,ds` for ``0 <= v <= rho``."""
    root = np.sqrt(np.maximum(rho * rho - v * v, 0.0))
    return 0.5 * (v * root + rho * rho * np.arctan2(v, root))


def _clipped_chord_integral(c, u, rho):
    r""":math:`H(c, u) = \int_0^u \min(c, \sqrt{\rho^2 - s^2})\,ds`, ``c >= 0``, ``|u| <= rho``."""
    w = np.abs(u)
    knee = np.sqrt(np.maximum(rho * rho - c * c, 0.0))   # where the half chord equals c
    m = np.minimum(w, knee)
    return np.sign(u) * (c * m + _segment_integral(rho, w) - _segment_integral(rho, m))


def _disc_rectangle_area(rho, a0, a1, b0, b1):
    r"""Area of the disc of radius ``rho`` at the origin inside ``[a0, a1] x [b0, b1]``.

    With the half chord :math:`s(u) = \sqrt{\rho^2 - u^2}`, the chord at height
    :math:`u` inside :math:`[a_0, a_1]` has length
    :math:`\mathrm{clip}(a_1, -s, s) - \mathrm{clip}(a_0, -s, s)`, and
    :math:`\mathrm{clip}(a, -s, s) = \mathrm{sign}(a) \min(|a|, s)` integrates
    in closed form (:func:`_clipped_chord_integral`).
    """
    u0 = np.clip(b0, -rho, rho)
    u1 = np.clip(b1, -rho, rho)
    area = 0.0
    for a, sign in ((a1, 1.0), (a0, -1.0)):
        c = np.abs(a)
        area = area + sign * np.sign(a) * (_clipped_chord_integral(c, u1, rho)
                                           - _clipped_chord_integral(c, u0, rho))
    return area


def _gauss_nodes(q):
    """Nodes and weights on theta in [0, pi] for z = z_a + (z_b - z_a) sin^2(theta / 2)."""
    xi, w = np.polynomial.legendre.leggauss(q)
    theta = 0.5 * math.pi * (xi + 1.0)
    fraction = np.sin(0.5 * theta) ** 2          # (z - z_a) / (z_b - z_a)
    jacobian = 0.5 * np.sin(theta) * (0.5 * math.pi * w)   # d fraction, times weight
    return fraction, jacobian


def _volume_by_quadrature(offset_lo, offset_hi, radius):
    r"""Sphere-box volume by :math:`\int A(z)\,dz` for spheres centred at the origin.

    ``offset_lo, offset_hi`` (m, 3): box corners minus the centre; ``radius`` (m,).
    """
    r = radius[:, None]
    a0, b0, c0 = (offset_lo[:, k:k + 1] for k in range(3))
    a1, b1, c1 = (offset_hi[:, k:k + 1] for k in range(3))
    z_lo = np.maximum(c0, -r)
    z_hi = np.minimum(c1, r)
    # heights where A(z) stops being analytic: rho(z)^2 = q for the squared
    # distances q from the axis to the four side planes and the four side edges
    q = np.concatenate([a0 ** 2, a1 ** 2, b0 ** 2, b1 ** 2,
                        a0 ** 2 + b0 ** 2, a0 ** 2 + b1 ** 2,
                        a1 ** 2 + b0 ** 2, a1 ** 2 + b1 ** 2], axis=1)
    root = np.sqrt(np.maximum(r * r - q, 0.0))
    breaks = np.concatenate([z_lo, z_hi, root, -root], axis=1)
    breaks = np.sort(np.clip(breaks, z_lo, np.maximum(z_lo, z_hi)), axis=1)
    z_a = breaks[:, :-1, None]
    length = (breaks[:, 1:] - breaks[:, :-1])[:, :, None]
    fraction, jacobian = _gauss_nodes(QUADRATURE_POINTS)
    z = z_a + length * fraction
    rho = np.sqrt(np.maximum(r[:, :, None] ** 2 - z * z, 0.0))
    area = _disc_rectangle_area(rho, a0[:, :, None], a1[:, :, None], b0[:, :, None], b1[:, :, None])
    return np.sum(area * length * jacobian, axis=(1, 2))


def sphere_volume_in_box(center, radius, lo, hi):
    r"""Volume of each sphere inside an axis-aligned box.

    Parameters
    ----------
    center : array_like, shape (n, 3)
        Sphere centres [m]; may lie outside the box.
    radius : float or array_like, shape (n,)
        Sphere radii [m], > 0.
    lo, hi : array_like, shape (3,)
        Lower and upper box corners [m], ``lo < hi``.

    Returns
    -------
    ndarray, shape (n,)
        Volume of sphere :math:`\cap` box [m^3], between 0 and
        :math:`\tfrac{4}{3}\pi r^3`.

    Notes
    -----
    The box is the intersection of six half-spaces. With the signed distance
    :math:`d_k` from the centre to face plane k (positive inside), half-space k
    contains the sphere when :math:`d_k \ge r`, excludes it when
    :math:`d_k \le -r` (volume 0) and cuts off a cap of height
    :math:`h_k = r - d_k` otherwise. When at most one plane cuts,

    .. math:: V = \tfrac{4}{3}\pi r^3 - \tfrac{\pi}{3} h^2 (3 r - h)

    exactly (a cap with :math:`h \le 10^{-12} r` is no cut).

    Inclusion-exclusion of single caps is exact only while the caps are
    disjoint, which fails at edges and corners. So when two or more planes cut,
    the volume is computed as :math:`V = \int A(z)\,dz` over the slab of the
    sphere inside :math:`[lo_z, hi_z]`, where :math:`A(z)` is the area of the
    section disc, radius :math:`\rho = \sqrt{r^2 - (z - z_c)^2}`, inside the
    x-y rectangle, in closed form (:func:`_disc_rectangle_area`). :math:`A` is
    analytic except where :math:`\rho` equals a centre-to-side or
    centre-to-edge distance and at the poles, where it behaves like a power of
    :math:`\sqrt{z - z^*}`. The integral is split at these heights and each
    piece is mapped by :math:`z = z_a + (z_b - z_a)\sin^2(\theta/2)`, which
    makes these square roots analytic in :math:`\theta`, then integrated with
    a 24-point Gauss-Legendre rule. The error is about 1e-12 relative to the
    sphere volume (tested against the exact octant, quarter, disjoint-cap and
    slab volumes); no Monte Carlo is involved and the result is deterministic.

    References
    ----------
    .. [1] Harris, J. W., Stöcker, H. (1998). Handbook of Mathematics and
       Computational Science (spherical cap). Springer.
    .. [2] Davis, P. J., Rabinowitz, P. (1984). Methods of Numerical
       Integration, 2nd ed. (variable transformations for endpoint
       singularities). Academic Press.
    """
    center, radius, lo, hi = _inputs(center, radius, lo, hi)
    full = 4.0 / 3.0 * math.pi * radius ** 3
    # cap heights cut by the six half-spaces x >= lo_x, ..., x <= hi_x, ...
    height = np.concatenate([radius[:, None] - (center - lo), radius[:, None] - (hi - center)], axis=1)
    outside = np.any(height >= 2.0 * radius[:, None], axis=1)
    cut = height > CUT_TOLERANCE * radius[:, None]
    n_cut = np.where(outside, 0, np.sum(cut, axis=1))

    volume = np.where(outside, 0.0, full)
    one = n_cut == 1
    if np.any(one):
        h = np.max(np.where(cut[one], height[one], 0.0), axis=1)
        volume[one] = full[one] - _cap_volume(h, radius[one])
    several = np.flatnonzero(n_cut >= 2)
    for start in range(0, several.size, _CHUNK):
        idx = several[start:start + _CHUNK]
        volume[idx] = _volume_by_quadrature(lo - center[idx], hi - center[idx], radius[idx])
    return np.clip(volume, 0.0, full)


def porosity_in_box(center, radius, lo, hi):
    r"""Porosity of a sphere packing within a box.

    Parameters
    ----------
    center : array_like, shape (n, 3)
        Sphere centres [m].
    radius : float or array_like, shape (n,)
        Sphere radii [m], > 0.
    lo, hi : array_like, shape (3,)
        Lower and upper box corners [m], ``lo < hi``.

    Returns
    -------
    float
        :math:`\phi = 1 - \sum_i V_i^{box} / V_{box}` [-], with
        :math:`V_i^{box}` from :func:`sphere_volume_in_box`. Overlapping
        spheres are counted twice in their lens (valid for DEM overlaps that
        are small against the radius).
    """
    center, radius, lo, hi = _inputs(center, radius, lo, hi)
    box_volume = float(np.prod(hi - lo))
    return 1.0 - float(np.sum(sphere_volume_in_box(center, radius, lo, hi))) / box_volume


def mechanical_coordination(i, j, wall_touch, n: int) -> float:
    """Mechanical coordination number of `n` spheres (Thornton 2000): rattlers removed.

    Spheres with fewer than 2 contacts (walls counted) are removed with their contacts,
    repeatedly, until none is left; the result is ``2 N_c / N_p`` of the rest.

    Parameters
    ----------
    i, j : (c,) int arrays
        The spheres of each touching sphere–sphere contact.
    wall_touch : (n,) int array
        Number of walls each sphere touches.
    n : int
        Number of spheres.

    Returns
    -------
    float
        Contacts per remaining sphere [-] (0 if none remains).
    """
    keep = np.ones(n, bool)
    while True:
        both = keep[i] & keep[j]
        z = np.bincount(i[both], minlength=n) + np.bincount(j[both], minlength=n)
        new = keep & (z + wall_touch >= 2)
        if np.array_equal(new, keep):
            break
        keep = new
    return 2.0 * (keep[i] & keep[j]).sum() / max(int(keep.sum()), 1)
