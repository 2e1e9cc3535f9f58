"""Touching sphere pairs among the candidates, for the ``contacts`` exchange location."""
from __future__ import annotations

import numpy as np

from coupling._jit import JIT_VECTOR, njit


@njit(**JIT_VECTOR)
def _branch(position, radius, i, j):
    """Branch vector ``x_j - x_i`` [m], the sum of the radii [m] and the squared distance [m²]."""
    dx = position[j, 0] - position[i, 0]
    dy = position[j, 1] - position[i, 1]
    dz = position[j, 2] - position[i, 2]
    return dx, dy, dz, radius[i] + radius[j], dx * dx + dy * dy + dz * dz


@njit(**JIT_VECTOR)
def touching_pairs(position, radius, pair_i, pair_j, pairs_out, overlap_out):
    """Fill the first ``k`` rows of ``pairs_out`` (int64, (p, 2)) and ``overlap_out`` [m]
    with the candidates whose spheres overlap, :math:`\\delta = r_i + r_j - |x_j - x_i| > 0`,
    in candidate order; returns ``k``.

    Branch-free compaction: every candidate is written at row ``k`` and ``k`` advances
    only for a touching one (rows past the returned ``k`` are scratch)."""
    k = 0
    flat = pairs_out.reshape(-1)
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        dx, dy, dz, s, d2 = _branch(position, radius, i, j)
        flat[2 * k] = i
        flat[2 * k + 1] = j
        overlap_out[k] = s - np.sqrt(d2)
        k += d2 < s * s
    return k


@njit(**JIT_VECTOR)
def touching_normal_forces(position, radius, pair_i, pair_j, pair_force, out):
    """Fill the first ``k`` entries of ``out`` with the normal force magnitude [N],
    :math:`|F \\cdot n|`, of the candidates that :func:`touching_pairs` keeps (same
    test, same order): ``pair_force[c]`` the contact force on ``i`` of the last step
    [N], :math:`n = (x_j - x_i)/|x_j - x_i|` at the current positions; returns ``k``
    (branch-free compaction as there)."""
    k = 0
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        dx, dy, dz, s, d2 = _branch(position, radius, i, j)
        fn = pair_force[c, 0] * dx + pair_force[c, 1] * dy + pair_force[c, 2] * dz
        out[k] = abs(fn) / np.sqrt(d2) if d2 > 0.0 else 0.0
        k += d2 < s * s
    return k


@njit(**JIT_VECTOR)
def touching_branches(branch, radius, pair_i, pair_j, pair_force, pairs_out, overlap_out,
                      force_out):
    """:func:`touching_pairs` and :func:`touching_normal_forces` in one pass from the
    branch vectors ``branch[c]`` = :math:`x_j - x_i` of each candidate [m] (those of a
    periodic cell, with the image shift); returns ``k``."""
    k = 0
    flat = pairs_out.reshape(-1)
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        dx = branch[c, 0]
        dy = branch[c, 1]
        dz = branch[c, 2]
        s = radius[i] + radius[j]
        d2 = dx * dx + dy * dy + dz * dz
        d = np.sqrt(d2)
        flat[2 * k] = i
        flat[2 * k + 1] = j
        overlap_out[k] = s - d
        fn = pair_force[c, 0] * dx + pair_force[c, 1] * dy + pair_force[c, 2] * dz
        force_out[k] = abs(fn) / d if d2 > 0.0 else 0.0
        k += d2 < s * s
    return k
