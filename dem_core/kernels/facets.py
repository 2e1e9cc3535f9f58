r"""Sphere–triangle (facet) contacts and the rigid motion of facet meshes.

A facet is a triangle ``(a, b, c)`` of a mesh; it is two-sided and has no
thickness (a sphere touches it from either side, like YADE's ``Facet``). The
contact point is the point of the triangle closest to the sphere centre
(Ericson 2005, *Real-Time Collision Detection*, §5.1.5: Voronoi regions of
the vertices, edges and face), so a sphere gets the right normal on a face,
along an edge (normal perpendicular to the edge) and at a vertex (normal
along the vertex–centre line).

Symbols (kernels only): ``x`` sphere centre, ``p`` contact point, ``dist``
``|p - x|``, ``delta = r - dist`` overlap, ``n = (p - x)/dist`` the unit normal
from the sphere to the facet (the facet is body ``j`` of the contact, as a
wall: ``R* = r``, ``m* = m``, the linear stiffness uses ``r`` for the facet).

Shared edges and vertices: a sphere that touches an edge or vertex shared by
several facets of a mesh would otherwise get one contact per facet (a force
several times too large). Of the touching candidates of one sphere whose
contact points coincide (to ``1e-8 r``), only one acts: the one of the lowest
region (face < edge < vertex), then the first in candidate order.

Region codes: ``0`` face, ``1`` edge, ``2`` vertex.
"""
from __future__ import annotations

import math

import numpy as np

from coupling._jit import JIT, JIT_PARALLEL, kernel, njit, prange
from .contact_laws import released_energy
from .forces import sphere_body_contact, sphere_prediction
from .neighbors import axis_cells

REGION_FACE, REGION_EDGE, REGION_VERTEX = 0, 1, 2


@njit(**JIT)
def closest_point_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle ``abc`` to ``p``: returns ``(qx, qy, qz, region)``.

    Region 0: inside the face, 1: on an edge, 2: at a vertex (Ericson 2005,
    §5.1.5). A degenerate (zero-area) triangle falls back to its edges.
    """
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    apx = px - ax
    apy = py - ay
    apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, REGION_VERTEX
    bpx = px - bx
    bpy = py - by
    bpz = pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, REGION_VERTEX
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, REGION_EDGE
    cpx = px - cx
    cpy = py - cy
    cpz = pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, REGION_VERTEX
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, REGION_EDGE
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), REGION_EDGE
    s = va + vb + vc
    if s <= 0.0:  # degenerate triangle: nearest of the three edges' end points
        return ax, ay, az, REGION_VERTEX
    denom = 1.0 / s
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, REGION_FACE


@njit(**JIT)
def scan_facets(position, radius, group_mask, margin, vertices, triangles, facet_mask, r_max,
                lo, inv_cell, dims, cell_start, cell_items, out_i, out_f):
    """Sphere–facet candidates (distance from the centre to the triangle < ``r + margin``).

    Spheres are binned in the cell grid of
    :func:`~dem_core.kernels.neighbors.bin_spheres`; each facet scans the cells
    its bounding box (grown by ``r_max + margin``) covers. With empty
    ``out_i`` it only counts; returns the number of candidates (unsorted).
    """
    fill = out_i.shape[0] > 0
    count = 0
    grow = r_max + margin
    for f in range(triangles.shape[0]):
        a = triangles[f, 0]
        b = triangles[f, 1]
        c = triangles[f, 2]
        i0 = [0, 0, 0]
        i1 = [0, 0, 0]
        outside = False
        for d in range(3):
            mn = min(vertices[a, d], vertices[b, d], vertices[c, d]) - grow
            mx = max(vertices[a, d], vertices[b, d], vertices[c, d]) + grow
            c0 = int(math.floor((mn - lo[d]) * inv_cell))
            c1 = int(math.floor((mx - lo[d]) * inv_cell))
            if c1 < 0 or c0 > dims[d] - 1:
                outside = True
            i0[d] = max(c0, 0)
            i1[d] = min(c1, dims[d] - 1)
        if outside:
            continue
        for z in range(i0[2], i1[2] + 1):
            for y in range(i0[1], i1[1] + 1):
                for x in range(i0[0], i1[0] + 1):
                    cell = (z * dims[1] + y) * dims[0] + x
                    for q in range(cell_start[cell], cell_start[cell + 1]):
                        i = cell_items[q]
                        if (group_mask[i] & facet_mask[f]) == 0:
                            continue
                        px = position[i, 0]
                        py = position[i, 1]
                        pz = position[i, 2]
                        qx, qy, qz, reg = closest_point_triangle(
                            px, py, pz, vertices[a, 0], vertices[a, 1], vertices[a, 2],
                            vertices[b, 0], vertices[b, 1], vertices[b, 2],
                            vertices[c, 0], vertices[c, 1], vertices[c, 2])
                        dx = qx - px
                        dy = qy - py
                        dz = qz - pz
                        rr = radius[i] + margin
                        if dx * dx + dy * dy + dz * dz < rr * rr:
                            if fill:
                                out_i[count] = i
                                out_f[count] = f
                            count += 1
    return count


@njit(**JIT)
def scan_facets_levels(position, radius, group_mask, margin, vertices, triangles, facet_mask,
                       level_lo, inv_cell, dims, wrap, level_radius, cell_offset, cell_start, cell_items,
                       out_i, out_f):
    """:func:`scan_facets` over the hierarchical grid of
    :func:`~dem_core.kernels.neighbors.grid_levels`: in every level, each facet scans the
    cells its bounding box grown by ``r_max(level) + margin`` covers. With empty ``out_i``
    it only counts; returns the number of candidates (unsorted)."""
    fill = out_i.shape[0] > 0
    count = 0
    lo_box = np.empty(3)
    hi_box = np.empty(3)
    first = np.empty(3, np.int64)
    span = np.empty(3, np.int64)
    for f in range(triangles.shape[0]):
        a = triangles[f, 0]
        b = triangles[f, 1]
        c = triangles[f, 2]
        for d in range(3):
            lo_box[d] = min(vertices[a, d], vertices[b, d], vertices[c, d])
            hi_box[d] = max(vertices[a, d], vertices[b, d], vertices[c, d])
        for lv in range(inv_cell.shape[0]):
            grow = (level_radius[lv] + margin) * (1.0 + 1e-9)
            empty = False
            for d in range(3):
                first[d], span[d] = axis_cells(lo_box[d] - grow, hi_box[d] + grow, level_lo[lv, d],
                                               inv_cell[lv], dims[lv, d], wrap[lv, d])
                if span[d] == 0:
                    empty = True
            if empty:
                continue
            nx = dims[lv, 0]
            ny = dims[lv, 1]
            nz = dims[lv, 2]
            for tz in range(span[2]):
                z = first[2] + tz
                if z >= nz:
                    z -= nz
                for ty in range(span[1]):
                    y = first[1] + ty
                    if y >= ny:
                        y -= ny
                    row = cell_offset[lv] + (z * ny + y) * nx
                    for tx in range(span[0]):
                        x = first[0] + tx
                        if x >= nx:
                            x -= nx
                        cell = row + x
                        for q in range(cell_start[cell], cell_start[cell + 1]):
                            i = cell_items[q]
                            if (group_mask[i] & facet_mask[f]) == 0:
                                continue
                            px = position[i, 0]
                            py = position[i, 1]
                            pz = position[i, 2]
                            qx, qy, qz, reg = closest_point_triangle(
                                px, py, pz, vertices[a, 0], vertices[a, 1], vertices[a, 2],
                                vertices[b, 0], vertices[b, 1], vertices[b, 2],
                                vertices[c, 0], vertices[c, 1], vertices[c, 2])
                            dx = qx - px
                            dy = qy - py
                            dz = qz - pz
                            rr = radius[i] + margin
                            if dx * dx + dy * dy + dz * dz < rr * rr:
                                if fill:
                                    out_i[count] = i
                                    out_f[count] = f
                                count += 1
    return count


#: fewer sphere-facet candidates than this run on one thread (below it the parallel launch
#: costs more than it saves)
FACET_PARALLEL_MIN = 256


def partial_width(n_facets: int, n_meshes: int) -> int:
    """Length of one thread's row of the per-thread partial sums of
    :func:`sphere_facet_forces`: ``3 n_facets`` facet forces, ``3 n_meshes`` mesh forces,
    ``3 n_meshes`` mesh torques and the work of the moving facets."""
    return 3 * n_facets + 6 * n_meshes + 1


@njit(**JIT)
def chunk_start(facet_particle, chunk, t):
    """First candidate of thread ``t``'s chunk: ``t * chunk`` moved forward to the next
    change of particle, so that all candidates of a sphere fall in one chunk."""
    n_c = facet_particle.shape[0]
    k = min(n_c, t * chunk)
    while 0 < k < n_c and facet_particle[k] == facet_particle[k - 1]:
        k += 1
    return k


@kernel(**JIT_PARALLEL)
def sphere_facet_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                        vertices, triangles, facet_mesh, facet_material, mesh_center, mesh_velocity,
                        mesh_angular_velocity, facet_particle, facet_index, shear, rolling, contact_force,
                        contact_point, contact_dist, contact_region, use_rolling, dt,
                        fbuf, tbuf, facet_force, mesh_force, mesh_torque, ebuf, work, predict,
                        force, torque, inertia, blocked, gravity, track_energy, partial, predicted):
    """Add sphere–facet contact forces to the per-thread rows of ``fbuf, tbuf``.

    The candidates (sorted by particle) are split into one contiguous chunk per
    thread at particle boundaries (:func:`chunk_start`), so the choice among the
    candidates of a sphere at a shared edge or vertex stays within a chunk;
    thread ``t`` adds to row ``t`` of ``fbuf, tbuf, ebuf`` and to row ``t`` of
    ``partial`` (``(n_threads, partial_width(...))`` float64), whose rows are
    summed in thread order after the loop: ``facet_force`` (per facet),
    ``mesh_force`` and ``mesh_torque`` (per mesh, about its centre) receive the
    forces the spheres exert, overwritten. Fewer than :data:`FACET_PARALLEL_MIN`
    candidates, or one thread: one chunk on row 0. With one thread every sum is
    in candidate order.

    ``contact_point/dist/region`` are filled for every candidate (``dist`` < 0:
    inactive: not touching, or a duplicate at a shared edge/vertex). With
    ``track_energy`` the energies are added to ``ebuf`` like
    :func:`~dem_core.kernels.forces.sphere_wall_forces` and ``work[0]``
    accumulates the work of the moving facets on the spheres [J]; without it
    neither is touched (the forces do not depend on it). ``predicted``: see
    :func:`~dem_core.kernels.forces.sphere_prediction`.
    """
    n_c = facet_particle.shape[0]
    n_f = facet_force.shape[0]
    n_m = mesh_force.shape[0]
    n_threads = min(fbuf.shape[0], partial.shape[0])
    if n_threads <= 1 or n_c < FACET_PARALLEL_MIN:
        n_used = 1
        _facet_chunk(laws, 0, 0, n_c, position, velocity, angular_velocity, radius, mass, material, table,
                     vertices, triangles, facet_mesh, facet_material, mesh_center, mesh_velocity,
                     mesh_angular_velocity, facet_particle, facet_index, shear, rolling, contact_force,
                     contact_point, contact_dist, contact_region, use_rolling, dt, fbuf, tbuf, ebuf, predict,
                     force, torque, inertia, blocked, gravity, track_energy, partial[0], n_f, n_m, predicted)
    else:
        n_used = n_threads
        chunk = (n_c + n_threads - 1) // n_threads
        for t in prange(n_threads):
            k0 = chunk_start(facet_particle, chunk, t)
            k1 = chunk_start(facet_particle, chunk, t + 1)
            _facet_chunk(laws, t, k0, k1, position, velocity, angular_velocity, radius, mass, material, table,
                         vertices, triangles, facet_mesh, facet_material, mesh_center, mesh_velocity,
                         mesh_angular_velocity, facet_particle, facet_index, shear, rolling, contact_force,
                         contact_point, contact_dist, contact_region, use_rolling, dt, fbuf, tbuf, ebuf,
                         predict, force, torque, inertia, blocked, gravity, track_energy, partial[t], n_f, n_m,
                         predicted)
    # partial sums in thread order (one thread: the row itself)
    for f in range(n_f):
        for d in range(3):
            s = partial[0, 3 * f + d]
            for t in range(1, n_used):
                s += partial[t, 3 * f + d]
            facet_force[f, d] = s
    b = 3 * n_f
    for m in range(n_m):
        for d in range(3):
            s = partial[0, b + 3 * m + d]
            q = partial[0, b + 3 * n_m + 3 * m + d]
            for t in range(1, n_used):
                s += partial[t, b + 3 * m + d]
                q += partial[t, b + 3 * n_m + 3 * m + d]
            mesh_force[m, d] = s
            mesh_torque[m, d] = q
    if track_energy:
        w = b + 6 * n_m
        s = partial[0, w]
        for t in range(1, n_used):
            s += partial[t, w]
        work[0] += s


@njit(**JIT)
def _facet_chunk(laws, t, k0, k1, position, velocity, angular_velocity, radius, mass, material, table,
                 vertices, triangles, facet_mesh, facet_material, mesh_center, mesh_velocity,
                 mesh_angular_velocity, facet_particle, facet_index, shear, rolling, contact_force,
                 contact_point, contact_dist, contact_region, use_rolling, dt, fbuf, tbuf, ebuf, predict,
                 force, torque, inertia, blocked, gravity, track_energy, part, n_f, n_m, predicted):
    """Candidates ``k0 <= k < k1`` of :func:`sphere_facet_forces` (whole spheres) on thread
    row ``t``; ``part``: that thread's row of the partial sums (zeroed here)."""
    part[:] = 0.0
    fb = 3 * n_f
    tb = fb + 3 * n_m
    wb = tb + 3 * n_m
    # geometry of every candidate
    for k in range(k0, k1):
        i = facet_particle[k]
        f = facet_index[k]
        a = triangles[f, 0]
        b = triangles[f, 1]
        c = triangles[f, 2]
        qx, qy, qz, reg = closest_point_triangle(
            position[i, 0], position[i, 1], position[i, 2], vertices[a, 0], vertices[a, 1], vertices[a, 2],
            vertices[b, 0], vertices[b, 1], vertices[b, 2], vertices[c, 0], vertices[c, 1], vertices[c, 2])
        contact_point[k, 0] = qx
        contact_point[k, 1] = qy
        contact_point[k, 2] = qz
        dx = qx - position[i, 0]
        dy = qy - position[i, 1]
        dz = qz - position[i, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        contact_dist[k] = d if (d < radius[i] and d > 0.0) else -1.0
        contact_region[k] = reg
    # one contact per contact point of a sphere (shared edges and vertices)
    s0 = k0
    while s0 < k1:
        i = facet_particle[s0]
        s1 = s0
        while s1 < k1 and facet_particle[s1] == i:
            s1 += 1
        tol2 = (1e-8 * radius[i]) ** 2
        for k in range(s0, s1):
            if contact_dist[k] < 0.0:
                continue
            for q in range(s0, s1):
                if q == k or contact_dist[q] < 0.0:
                    continue
                if contact_region[q] > contact_region[k] or (contact_region[q] == contact_region[k] and q > k):
                    continue
                ex = contact_point[q, 0] - contact_point[k, 0]
                ey = contact_point[q, 1] - contact_point[k, 1]
                ez = contact_point[q, 2] - contact_point[k, 2]
                if ex * ex + ey * ey + ez * ez <= tol2:
                    contact_dist[k] = -2.0
                    break
        s0 = s1
    e_n = 0.0
    e_s = 0.0
    d_f = 0.0
    d_v = 0.0
    w_f = 0.0
    for k in range(k0, k1):
        i = facet_particle[k]
        f = facet_index[k]
        m = facet_mesh[f]
        ri = radius[i]
        dist = contact_dist[k]
        if dist < 0.0:
            if track_energy and (shear[k, 0] != 0.0 or shear[k, 1] != 0.0 or shear[k, 2] != 0.0):
                mx = rolling[k, 0] if use_rolling else 0.0
                my = rolling[k, 1] if use_rolling else 0.0
                mz = rolling[k, 2] if use_rolling else 0.0
                d_f += released_energy(laws, table[material[i], facet_material[f]], ri, ri, ri, mass[i],
                                       shear[k, 0], shear[k, 1], shear[k, 2], mx, my, mz)
            for d in range(3):
                shear[k, d] = 0.0
                contact_force[k, d] = 0.0
                if use_rolling:
                    rolling[k, d] = 0.0
            continue
        px = contact_point[k, 0]
        py = contact_point[k, 1]
        pz = contact_point[k, 2]
        inv = 1.0 / dist
        nx = (px - position[i, 0]) * inv
        ny = (py - position[i, 1]) * inv
        nz = (pz - position[i, 2]) * inv
        delta = ri - dist
        # facet velocity at the contact point (rigid motion of its mesh)
        rx = px - mesh_center[m, 0]
        ry = py - mesh_center[m, 1]
        rz = pz - mesh_center[m, 2]
        omx = mesh_angular_velocity[m, 0]
        omy = mesh_angular_velocity[m, 1]
        omz = mesh_angular_velocity[m, 2]
        ufx = mesh_velocity[m, 0] + omy * rz - omz * ry
        ufy = mesh_velocity[m, 1] + omz * rx - omx * rz
        ufz = mesh_velocity[m, 2] + omx * ry - omy * rx
        p = table[material[i], facet_material[f]]
        u0, u1, u2, u3, u4, u5 = sphere_prediction(i, predict, predicted, velocity, angular_velocity, force,
                                                   torque, mass, inertia, blocked, gravity, dt)
        mx = rolling[k, 0] if use_rolling else 0.0
        my = rolling[k, 1] if use_rolling else 0.0
        mz = rolling[k, 2] if use_rolling else 0.0
        fx, fy, fz, mx, my, mz, sx, sy, sz, en, es, df, dv = sphere_body_contact(
            laws, p, nx, ny, nz, delta, dist, ufx, ufy, ufz, omx, omy, omz, ri, mass[i], velocity[i, 0],
            velocity[i, 1], velocity[i, 2], angular_velocity[i, 0], angular_velocity[i, 1],
            angular_velocity[i, 2], predict, u0, u1, u2, u3, u4, u5, shear[k, 0], shear[k, 1], shear[k, 2],
            mx, my, mz, use_rolling, dt, track_energy)
        shear[k, 0] = sx
        shear[k, 1] = sy
        shear[k, 2] = sz
        if use_rolling:
            rolling[k, 0] = mx
            rolling[k, 1] = my
            rolling[k, 2] = mz
        contact_force[k, 0] = fx
        contact_force[k, 1] = fy
        contact_force[k, 2] = fz
        fbuf[t, i, 0] += fx
        fbuf[t, i, 1] += fy
        fbuf[t, i, 2] += fz
        part[3 * f + 0] -= fx
        part[3 * f + 1] -= fy
        part[3 * f + 2] -= fz
        part[fb + 3 * m + 0] -= fx
        part[fb + 3 * m + 1] -= fy
        part[fb + 3 * m + 2] -= fz
        part[tb + 3 * m + 0] -= ry * fz - rz * fy
        part[tb + 3 * m + 1] -= rz * fx - rx * fz
        part[tb + 3 * m + 2] -= rx * fy - ry * fx
        if use_rolling:
            part[tb + 3 * m + 0] -= mx
            part[tb + 3 * m + 1] -= my
            part[tb + 3 * m + 2] -= mz
        tbuf[t, i, 0] += dist * (ny * fz - nz * fy) + mx
        tbuf[t, i, 1] += dist * (nz * fx - nx * fz) + my
        tbuf[t, i, 2] += dist * (nx * fy - ny * fx) + mz
        if track_energy:
            e_n += en
            e_s += es
            d_f += df
            d_v += dv
            w_f += (fx * ufx + fy * ufy + fz * ufz + mx * omx + my * omy + mz * omz) * dt
    if track_energy:
        ebuf[t, 0] += e_n
        ebuf[t, 1] += e_s
        ebuf[t, 2] += d_f
        ebuf[t, 3] += d_v
        part[wb] = w_f


@njit(**JIT)
def quaternion_rotate(qw, qx, qy, qz, vx, vy, vz):
    """``R(q) v`` for a unit quaternion ``q = (w, x, y, z)``."""
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (vx + qw * tx + qy * tz - qz * ty,
            vy + qw * ty + qz * tx - qx * tz,
            vz + qw * tz + qx * ty - qy * tx)


@njit(**JIT)
def move_meshes(mesh_center, mesh_orientation, mesh_velocity, mesh_angular_velocity, vertex_mesh,
                vertex_local, vertices, vertex_reference, dt):
    """Rigid motion of every mesh over ``dt``; returns the largest vertex displacement since
    ``vertex_reference`` [m].

    The centre moves with the mesh velocity, the orientation turns by the
    world-frame angular velocity (``q <- exp(omega dt/2) q``, exact), and every
    vertex is placed at ``c + R(q) x_local`` (the mesh stays rigid to round-off).
    """
    for m in range(mesh_center.shape[0]):
        for d in range(3):
            mesh_center[m, d] += mesh_velocity[m, d] * dt
        wx = mesh_angular_velocity[m, 0]
        wy = mesh_angular_velocity[m, 1]
        wz = mesh_angular_velocity[m, 2]
        w2 = wx * wx + wy * wy + wz * wz
        if w2 > 0.0:
            wn = math.sqrt(w2)
            h = 0.5 * wn * dt
            c = math.cos(h)
            s = math.sin(h) / wn
            ax = wx * s
            ay = wy * s
            az = wz * s
            qw = mesh_orientation[m, 0]
            qx = mesh_orientation[m, 1]
            qy = mesh_orientation[m, 2]
            qz = mesh_orientation[m, 3]
            rw = c * qw - ax * qx - ay * qy - az * qz
            rx = c * qx + ax * qw + ay * qz - az * qy
            ry = c * qy - ax * qz + ay * qw + az * qx
            rz = c * qz + ax * qy - ay * qx + az * qw
            qn = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
            mesh_orientation[m, 0] = rw * qn
            mesh_orientation[m, 1] = rx * qn
            mesh_orientation[m, 2] = ry * qn
            mesh_orientation[m, 3] = rz * qn
    dmax = 0.0
    for v in range(vertices.shape[0]):
        m = vertex_mesh[v]
        if (mesh_velocity[m, 0] != 0.0 or mesh_velocity[m, 1] != 0.0 or mesh_velocity[m, 2] != 0.0
                or mesh_angular_velocity[m, 0] != 0.0 or mesh_angular_velocity[m, 1] != 0.0
                or mesh_angular_velocity[m, 2] != 0.0):  # a fixed mesh keeps its vertices bit for bit
            x, y, z = quaternion_rotate(mesh_orientation[m, 0], mesh_orientation[m, 1], mesh_orientation[m, 2],
                                        mesh_orientation[m, 3], vertex_local[v, 0], vertex_local[v, 1],
                                        vertex_local[v, 2])
            vertices[v, 0] = x + mesh_center[m, 0]
            vertices[v, 1] = y + mesh_center[m, 1]
            vertices[v, 2] = z + mesh_center[m, 2]
        dx = vertices[v, 0] - vertex_reference[v, 0]
        dy = vertices[v, 1] - vertex_reference[v, 1]
        dz = vertices[v, 2] - vertex_reference[v, 2]
        dmax = max(dmax, dx * dx + dy * dy + dz * dz)
    return math.sqrt(dmax)
