"""Argument checks of the public API of :mod:`dem_core`.

The number, flag, array and index checks are :mod:`coupling.checks` (shared
by every package; its contract: ``TypeError`` for an unusable type,
``ValueError`` for a value out of range, the message naming the parameter and
the value), re-exported here so that ``chk.real_scalar`` and friends read as
before. What is the DEM's own is below: the geometric checks
(:func:`coincident_pair`, :func:`behind_walls`), plain array functions used by
:class:`~dem_core.scene.Scene` when bodies are added or positions written.
"""
from __future__ import annotations

import numpy as np

from coupling.checks import (bool_array, describe, flag, index, index_array, integer, is_real_number,
                             real_array, real_scalar, show, vector3)

__all__ = ["show", "describe", "is_real_number", "real_scalar", "integer", "flag", "real_array", "bool_array",
           "vector3", "index", "index_array", "coincident_pair", "behind_walls"]


# --------------------------------------------------------------------------- geometry
_HASH = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))
#: rows checked one by one against all others below this count (else one sort of all rows)
_FEW_ROWS = 64


def coincident_pair(position: np.ndarray, rows=None):
    """A pair ``(i, j)``, ``i < j``, of rows of ``position`` with identical centres, or None.

    Parameters
    ----------
    position : ndarray, shape (n, 3)
        Finite centres [m].
    rows : array_like of int, optional
        Only pairs with at least one of these rows are looked for (e.g. the
        spheres just added or moved); default all.

    Notes
    -----
    O(n) for a few rows, otherwise O(n log n) for 10^6 spheres in a fraction
    of a second: each centre is hashed from the bits of its coordinates
    (``-0.0`` folded onto ``0.0``), one sort of the hashes brings equal centres
    together, and every equal hash is confirmed by comparing the coordinates
    (a hash collision alone never reports a pair).
    """
    n = position.shape[0]
    if n < 2:
        return None
    bits = np.ascontiguousarray(position + 0.0).view(np.uint64)
    h = bits[:, 0] * _HASH[0] ^ bits[:, 1] * _HASH[1] ^ bits[:, 2] * _HASH[2]
    rows = np.arange(n) if rows is None else np.asarray(rows, dtype=np.int64)
    if rows.size == 0:
        return None
    if rows.size <= _FEW_ROWS:
        for i in rows:
            same = np.flatnonzero(h == h[i])
            same = same[same != i]
            if same.size:
                same = same[np.all(position[same] == position[i], axis=1)]
                if same.size:
                    j = int(same[0])
                    return (min(int(i), j), max(int(i), j))
        return None
    order = np.argsort(h)
    hs = h[order]
    dup = np.flatnonzero(hs[1:] == hs[:-1])
    if dup.size == 0:
        return None
    wanted = np.zeros(n, bool)
    wanted[rows] = True
    starts = dup[np.r_[True, dup[1:] != dup[:-1] + 1]]     # first index of each run of equal hashes
    for s in starts:
        e = s + 1
        while e < n and hs[e] == hs[s]:
            e += 1
        group = order[s:e]
        g = group[np.lexsort(position[group].T[::-1])]
        eq = np.flatnonzero(np.all(position[g[1:]] == position[g[:-1]], axis=1))
        for k in eq:
            a, b = int(g[k]), int(g[k + 1])
            if wanted[a] or wanted[b]:
                return (min(a, b), max(a, b))
    return None


def behind_walls(position, group_mask, wall_point, wall_normal, wall_mask):
    """First sphere whose centre lies behind a wall it interacts with, or None.

    A sphere touches a wall from the side its normal points to; a centre at
    signed distance ``(x - p) . n < 0`` is on the wrong side (sphere and wall
    interact when their group masks share a bit).

    Returns
    -------
    tuple (sphere, wall, distance) or None
        Distance [m] < 0 of the first offending sphere (lowest index, then wall).
    """
    best = None
    for w in range(wall_point.shape[0]):
        sel = np.flatnonzero((group_mask.astype(np.int64) & int(wall_mask[w])) != 0)
        if sel.size == 0:
            continue
        dist = (position[sel] - wall_point[w]) @ wall_normal[w]
        bad = np.flatnonzero(dist < 0.0)
        if bad.size and (best is None or sel[bad[0]] < best[0]):
            best = (int(sel[bad[0]]), w, float(dist[bad[0]]))
    return best
