r"""Capillary bridges (pendular regime): forces, rupture, liquid migration, formation.

A bridge joins sphere ``i`` to a sphere ``j`` (``wall = 0``) or to a wall
``j`` (``wall = 1``). Symbols (kernels only): ``R1 <= R2`` the two radii
(a wall: ``R2 = inf``), ratio ``kappa = R1/R2``, gap between the surfaces
``s`` [m] (``s <= 0``: touching, evaluated at ``s = 0``), surface tension
``gamma`` [N/m], suction ``Pc`` [Pa], bridge volume ``V`` [m^3]. The bridge
model (:func:`dem_core.capillary.bridge_lookup`, dimensionless, scaled by
``R1`` and ``gamma``) gives for ``s* = s/R1`` and ``x`` (``Pc R1/gamma`` at
constant suction, ``V/R1^3`` at constant volume) the force ``F*``, the other
variable and the rupture separation ``s*_c``:

.. math::
    F = F^*(s^*, x, \kappa)\,\gamma R_1 \quad(\text{attractive, along the centre line}),\qquad
    \text{the bridge breaks when } s^* \ge s^*_c(x, \kappa).

The force acts on the centres (no torque): on ``i`` towards ``j`` (towards the
wall), the opposite on ``j`` (on the wall: the per-thread wall buffer).

One step (:func:`capillary_step`)::

    forces of every bridge (parallel chunks, one per thread, into the buffers' rows)
    serial: rupture (liquid migration in volume mode), compaction of the list (order kept)
    serial: formation at every touching candidate pair (and sphere-wall candidate) of
            two wet bodies without a bridge

Liquid migration (volume mode, module :mod:`dem_core.capillary_bridges`): the
volume of a broken bridge is split in halves between its two spheres (a wall
keeps none: its half goes to the sphere); each sphere's half is shared
equally by that sphere's bridges that are still intact after this step's
ruptures, or, if it has none, added to its film. A new bridge takes up to
``V0/2`` from the film of each of its spheres (up to ``V0`` from the sphere's
film for a wall bridge) and forms only if that gives ``V/R1^3`` inside the
model's range (the liquid stays as film otherwise). Liquid is conserved to
round-off.
"""
from __future__ import annotations

import math

from coupling._jit import JIT, JIT_PARALLEL, njit, prange
from ..capillary import bridge_lookup

#: indices of the ``setting`` array of :func:`capillary_step`
S_GAMMA, S_SUCTION, S_V0, S_XLO, S_XHI, S_VOLUME_MODE = range(6)


@njit(**JIT)
def bridge_geometry(b, position, radius, wall_point, wall_normal, bridge_i, bridge_j, bridge_wall):
    """``(s, r1, ratio, nx, ny, nz)`` of bridge ``b``: gap [m], smaller radius [m], ratio
    ``R1/R2`` and unit vector from ``i`` towards the other body."""
    i = bridge_i[b]
    j = bridge_j[b]
    ri = radius[i]
    if bridge_wall[b]:
        nx = -wall_normal[j, 0]
        ny = -wall_normal[j, 1]
        nz = -wall_normal[j, 2]
        dist = -((position[i, 0] - wall_point[j, 0]) * nx + (position[i, 1] - wall_point[j, 1]) * ny
                 + (position[i, 2] - wall_point[j, 2]) * nz)
        return dist - ri, ri, 0.0, nx, ny, nz
    dx = position[j, 0] - position[i, 0]
    dy = position[j, 1] - position[i, 1]
    dz = position[j, 2] - position[i, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    rj = radius[j]
    r1 = min(ri, rj)
    inv = 1.0 / d if d > 0.0 else 0.0
    return d - ri - rj, r1, r1 / max(ri, rj), dx * inv, dy * inv, dz * inv


@njit(**JIT)
def bridge_x(setting, volume, r1):
    """The model's variable of a bridge: ``Pc R1/gamma`` or ``V/R1^3`` (clamped to the range)."""
    if setting[S_VOLUME_MODE] != 0.0:
        x = volume / (r1 * r1 * r1)
        return min(max(x, setting[S_XLO]), setting[S_XHI])
    return setting[S_SUCTION] * r1 / setting[S_GAMMA]


@njit(**JIT)
def _force_chunk(b0, b1, t, packed, setting, position, radius, wall_point, wall_normal, bridge_i, bridge_j,
                 bridge_wall, volume, force, broken, cache, fbuf, wbuf):
    """Bridges ``b0 <= b < b1`` into row ``t`` of the buffers; marks ruptures in ``broken``."""
    gamma = setting[S_GAMMA]
    volume_mode = setting[S_VOLUME_MODE] != 0.0
    for b in range(b0, b1):
        s, r1, ratio, nx, ny, nz = bridge_geometry(b, position, radius, wall_point, wall_normal, bridge_i,
                                                   bridge_j, bridge_wall)
        x = bridge_x(setting, volume[b], r1)
        if s > 0.0:
            sstar = s / r1
            f, y, sc = bridge_lookup(packed, sstar, x, ratio)
        else:                               # touching: the model at s* = 0, kept per bridge
            sstar = 0.0
            if cache[b, 0] == x and cache[b, 1] == ratio:
                f = cache[b, 2]
                y = cache[b, 3]
                sc = cache[b, 4]
            else:
                f, y, sc = bridge_lookup(packed, 0.0, x, ratio)
                cache[b, 0] = x
                cache[b, 1] = ratio
                cache[b, 2] = f
                cache[b, 3] = y
                cache[b, 4] = sc
        if sstar >= sc:
            broken[b] = 1
            force[b] = 0.0
            continue
        broken[b] = 0
        fm = f * gamma * r1
        force[b] = fm
        if not volume_mode:
            volume[b] = y * r1 * r1 * r1
        i = bridge_i[b]
        j = bridge_j[b]
        fbuf[t, i, 0] += fm * nx
        fbuf[t, i, 1] += fm * ny
        fbuf[t, i, 2] += fm * nz
        if bridge_wall[b]:
            wbuf[t, j, 0] -= fm * nx
            wbuf[t, j, 1] -= fm * ny
            wbuf[t, j, 2] -= fm * nz
        else:
            fbuf[t, j, 0] -= fm * nx
            fbuf[t, j, 1] -= fm * ny
            fbuf[t, j, 2] -= fm * nz


@njit(**JIT_PARALLEL)
def bridge_forces(packed, setting, position, radius, wall_point, wall_normal, bridge_i, bridge_j, bridge_wall,
                  volume, force, broken, cache, n_bridges, fbuf, wbuf):
    """Forces of bridges ``0..n_bridges-1`` added to the buffers ``fbuf`` (spheres) and ``wbuf``
    (walls), one contiguous chunk per thread (row ``t``), as the contact kernels: 1- and
    2-thread results agree to round-off. ``force`` gets each bridge's force magnitude [N],
    ``volume`` (suction mode) its volume [m^3]; ``broken[b] = 1`` marks a rupture (no force).

    ``cache`` (rows of the bridges, 5 columns: x, ratio, F*, y, s*_c) keeps the model's
    values at contact (``s* = 0``) for each bridge: touching bridges, most of those of
    a dense packing, look the model up only when their x or ratio changed (a row with
    NaN is empty). The values are those of the lookup: results do not depend on it."""
    n_threads = fbuf.shape[0]
    chunk = (n_bridges + n_threads - 1) // n_threads
    for t in prange(n_threads):
        _force_chunk(t * chunk, min(n_bridges, (t + 1) * chunk), t, packed, setting, position, radius,
                     wall_point, wall_normal, bridge_i, bridge_j, bridge_wall, volume, force, broken, cache, fbuf,
                     wbuf)


@njit(**JIT)
def rupture_bridges(setting, bridge_i, bridge_j, bridge_wall, volume, force, broken, cache, n_bridges, film, count,
                    gift):
    """Remove the broken bridges (order of the others kept); returns the new number of bridges.

    In volume mode their liquid migrates (module docstring): ``count`` (n,) int32 and
    ``gift`` (n,) float64 are scratch.
    """
    n_broken = 0
    for b in range(n_bridges):
        n_broken += broken[b]
    if n_broken == 0:
        return n_bridges
    if setting[S_VOLUME_MODE] != 0.0:
        for k in range(count.shape[0]):
            count[k] = 0
            gift[k] = 0.0
        for b in range(n_bridges):
            if broken[b] == 0:
                count[bridge_i[b]] += 1
                if bridge_wall[b] == 0:
                    count[bridge_j[b]] += 1
        for b in range(n_bridges):
            if broken[b] == 0:
                continue
            i = bridge_i[b]
            if bridge_wall[b]:
                _give(i, volume[b], count, gift, film)
            else:
                half = 0.5 * volume[b]
                _give(i, half, count, gift, film)
                _give(bridge_j[b], volume[b] - half, count, gift, film)
        for b in range(n_bridges):
            if broken[b] == 0:
                volume[b] += gift[bridge_i[b]]
                if bridge_wall[b] == 0:
                    volume[b] += gift[bridge_j[b]]
    m = 0
    for b in range(n_bridges):
        if broken[b]:
            continue
        if m != b:
            bridge_i[m] = bridge_i[b]
            bridge_j[m] = bridge_j[b]
            bridge_wall[m] = bridge_wall[b]
            volume[m] = volume[b]
            force[m] = force[b]
            for q in range(5):
                cache[m, q] = cache[b, q]
        broken[m] = 0
        m += 1
    return m


@njit(**JIT)
def _give(i, v, count, gift, film):
    """Liquid ``v`` [m^3] to sphere ``i``: shared by its intact bridges, else its film."""
    if count[i] > 0:
        gift[i] += v / count[i]
    else:
        film[i] += v


@njit(**JIT)
def _take(setting, film, i, j, r1, is_wall):
    """Volume of a new bridge in volume mode, taken from the films (0: none forms)."""
    v0 = setting[S_V0]
    if is_wall:
        v = min(film[i], v0)
    else:
        v = min(film[i], 0.5 * v0) + min(film[j], 0.5 * v0)
    x = v / (r1 * r1 * r1)
    if not v > 0.0 or x < setting[S_XLO]:
        return 0.0
    if is_wall:
        film[i] -= v
    else:
        a = min(film[i], 0.5 * v0)
        film[i] -= a
        film[j] -= v - a
    return v


@njit(**JIT)
def _new_bridge(packed, setting, n, i, j, is_wall, r1, ratio, film, bridge_i, bridge_j, bridge_wall, volume, force,
                cache):
    """Append a bridge at contact; returns the new count (unchanged if none forms)."""
    if setting[S_VOLUME_MODE] != 0.0:
        v = _take(setting, film, i, j, r1, is_wall)
        if v == 0.0:
            return n
    else:
        f, y, sc = bridge_lookup(packed, 0.0, bridge_x(setting, 0.0, r1), ratio)
        if not sc > 0.0:
            return n
        v = y * r1 * r1 * r1
    bridge_i[n] = i
    bridge_j[n] = j
    bridge_wall[n] = 1 if is_wall else 0
    volume[n] = v
    force[n] = 0.0
    cache[n, 0] = math.nan
    return n + 1


@njit(**JIT)
def form_bridges(packed, setting, position, radius, wall_point, wall_normal, pair_i, pair_j, wall_particle,
                 wall_index, wet, film, bridge_i, bridge_j, bridge_wall, volume, force, cache, n_bridges,
                 pair_bridge, wall_bridge):
    """New bridges at the touching candidates of two wet bodies without one (walls are
    wet); ``pair_bridge``/``wall_bridge`` (per candidate: 1 if it has a bridge) are updated.
    Returns the new number of bridges (the arrays have room for one per candidate)."""
    n = n_bridges
    n_wet = wet.shape[0]
    for k in range(pair_i.shape[0]):
        if pair_bridge[k]:
            continue
        i = pair_i[k]
        j = pair_j[k]
        if i >= n_wet or j >= n_wet or wet[i] == 0 or wet[j] == 0:
            continue
        dx = position[j, 0] - position[i, 0]
        dy = position[j, 1] - position[i, 1]
        dz = position[j, 2] - position[i, 2]
        ri = radius[i]
        rj = radius[j]
        rs = ri + rj
        if dx * dx + dy * dy + dz * dz >= rs * rs:
            continue
        m = _new_bridge(packed, setting, n, i, j, False, min(ri, rj), min(ri, rj) / max(ri, rj), film,
                        bridge_i, bridge_j, bridge_wall, volume, force, cache)
        if m > n:
            pair_bridge[k] = 1
            n = m
    for k in range(wall_particle.shape[0]):
        if wall_bridge[k]:
            continue
        i = wall_particle[k]
        w = wall_index[k]
        if i >= n_wet or wet[i] == 0:
            continue
        dist = ((position[i, 0] - wall_point[w, 0]) * wall_normal[w, 0]
                + (position[i, 1] - wall_point[w, 1]) * wall_normal[w, 1]
                + (position[i, 2] - wall_point[w, 2]) * wall_normal[w, 2])
        if dist >= radius[i] or dist <= -radius[i]:
            continue
        m = _new_bridge(packed, setting, n, i, w, True, radius[i], 0.0, film, bridge_i, bridge_j, bridge_wall,
                        volume, force, cache)
        if m > n:
            wall_bridge[k] = 1
            n = m
    return n


@njit(**JIT)
def mark_bridged(pair_start, pair_j, wall_start, wall_index, bridge_i, bridge_j, bridge_wall, n_bridges,
                 pair_bridge, wall_bridge):
    """``pair_bridge[k] = 1`` for the sphere–sphere candidates (rows ``pair_start``, sorted
    by ``j``) that have a bridge, likewise ``wall_bridge`` for the sphere–wall candidates."""
    for k in range(pair_bridge.shape[0]):
        pair_bridge[k] = 0
    for k in range(wall_bridge.shape[0]):
        wall_bridge[k] = 0
    n_rows = pair_start.shape[0] - 1
    for b in range(n_bridges):
        i = bridge_i[b]
        j = bridge_j[b]
        if i >= n_rows:
            continue
        if bridge_wall[b]:
            for k in range(wall_start[i], wall_start[i + 1]):
                if wall_index[k] == j:
                    wall_bridge[k] = 1
            continue
        lo = pair_start[i]
        hi = pair_start[i + 1]
        while lo < hi:                      # binary search of j in row i
            mid = (lo + hi) // 2
            if pair_j[mid] < j:
                lo = mid + 1
            else:
                hi = mid
        if lo < pair_start[i + 1] and pair_j[lo] == j:
            pair_bridge[lo] = 1


@njit(**JIT)
def capillary_step(packed, setting, position, radius, wall_point, wall_normal, pair_start, pair_i, pair_j,
                   wall_start, wall_particle, wall_index, wet, film, bridge_i, bridge_j, bridge_wall, volume,
                   force, broken, cache, n_bridges, events, pair_bridge, wall_bridge, count, gift, fbuf, wbuf):
    """One step of the bridges (module docstring): forces, ruptures, formation.

    ``n_bridges`` is a (1,) int64 array, updated, ``events`` (2,) int64 the counts of
    bridges formed and broken, incremented; the bridge arrays have room for
    ``n_bridges[0]`` plus one bridge per candidate. ``pair_bridge``, ``wall_bridge``
    (uint8, per candidate) mark the candidates with a bridge (:func:`mark_bridged`).
    Returns the number of bridges that broke in this step.
    """
    nb = n_bridges[0]
    bridge_forces(packed, setting, position, radius, wall_point, wall_normal, bridge_i, bridge_j, bridge_wall,
                  volume, force, broken, cache, nb, fbuf, wbuf)
    m = rupture_bridges(setting, bridge_i, bridge_j, bridge_wall, volume, force, broken, cache, nb, film, count,
                        gift)
    if m < nb:
        mark_bridged(pair_start, pair_j, wall_start, wall_index, bridge_i, bridge_j, bridge_wall, m,
                     pair_bridge, wall_bridge)
    n = form_bridges(packed, setting, position, radius, wall_point, wall_normal, pair_i, pair_j, wall_particle,
                     wall_index, wet, film, bridge_i, bridge_j, bridge_wall, volume, force, cache, m, pair_bridge,
                     wall_bridge)
    n_bridges[0] = n
    events[0] += n - m
    events[1] += nb - m
    return nb - m
