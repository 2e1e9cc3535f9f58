"""Contact force loops over the Verlet candidate lists.

Thread safety: the candidate list is split into one contiguous chunk per
thread; each thread adds its forces and torques to its own row of the buffers
``fbuf, tbuf`` of shape ``(n_threads, n_particles, 3)`` (the integrator sums the
rows). With one thread the sums are in pair order; with several they are
summed per thread first, so 1- and 2-thread results agree to round-off.

Energy buffer ``ebuf`` (``n_threads, 4``): elastic normal and elastic shear +
rolling energy of the current configuration [J] (overwritten every call),
friction and viscous dissipation [J] (accumulated).
"""
from __future__ import annotations

import math

from .._jit import JIT_PARALLEL, njit, prange
from .._jit import JIT
from .contact_laws import contact_law, rolling_moment, rotate_spring


@njit(**JIT)
def relative_velocity(vix, viy, viz, wix, wiy, wiz, vjx, vjy, vjz, wjx, wjy, wjz, nx, ny, nz, ai, aj):
    """Velocity of ``j`` relative to ``i`` at the contact point ``x_i + ai n = x_j - aj n``."""
    vx = vjx - vix - aj * (wjy * nz - wjz * ny) - ai * (wiy * nz - wiz * ny)
    vy = vjy - viy - aj * (wjz * nx - wjx * nz) - ai * (wiz * nx - wix * nz)
    vz = vjz - viz - aj * (wjx * ny - wjy * nx) - ai * (wix * ny - wiy * nx)
    return vx, vy, vz


@njit(**JIT)
def predicted_velocity(k, velocity, angular_velocity, force, torque, mass, inertia, blocked, gravity, dt):
    """``v(t) ~ v(t - dt/2) + dt/2 a(t - dt)`` of sphere ``k`` (blocked DOFs unchanged).

    External forces are left out. The dashpots use it, which makes damped collisions second-order accurate in
    ``dt`` (the spring increments use ``v(t - dt/2)``, which is exact for them).
    """
    h = 0.5 * dt / mass[k]
    g = 0.5 * dt / inertia[k]
    b = blocked[k]
    vx = velocity[k, 0] + (0.0 if b & 1 else h * force[k, 0] + 0.5 * dt * gravity[0])
    vy = velocity[k, 1] + (0.0 if b & 2 else h * force[k, 1] + 0.5 * dt * gravity[1])
    vz = velocity[k, 2] + (0.0 if b & 4 else h * force[k, 2] + 0.5 * dt * gravity[2])
    wx = angular_velocity[k, 0] + (0.0 if b & 8 else g * torque[k, 0])
    wy = angular_velocity[k, 1] + (0.0 if b & 16 else g * torque[k, 1])
    wz = angular_velocity[k, 2] + (0.0 if b & 32 else g * torque[k, 2])
    return vx, vy, vz, wx, wy, wz


@njit(**JIT_PARALLEL)
def sphere_sphere_forces(position, velocity, angular_velocity, radius, mass, material, table,
                         pair_i, pair_j, shear, rolling, pair_force, use_rolling, dt,
                         fbuf, tbuf, ebuf, predict, force, torque, inertia, blocked, gravity):
    """Add sphere–sphere contact forces of all candidate pairs to the buffers.

    ``predict`` (any law with dashpots): the dashpots see the predicted
    velocities of :func:`predicted_velocity`, computed from ``force, torque``
    (the contact force and torque of the previous step).
    """
    n_threads = fbuf.shape[0]
    n_pairs = pair_i.shape[0]
    chunk = (n_pairs + n_threads - 1) // n_threads
    for t in prange(n_threads):
        e_n = 0.0
        e_s = 0.0
        d_f = 0.0
        d_v = 0.0
        k0 = t * chunk
        k1 = min(n_pairs, k0 + chunk)
        for k in range(k0, k1):
            i = pair_i[k]
            j = pair_j[k]
            dx = position[j, 0] - position[i, 0]
            dy = position[j, 1] - position[i, 1]
            dz = position[j, 2] - position[i, 2]
            d2 = dx * dx + dy * dy + dz * dz
            ri = radius[i]
            rj = radius[j]
            rs = ri + rj
            if d2 >= rs * rs or d2 == 0.0:
                shear[k, 0] = 0.0
                shear[k, 1] = 0.0
                shear[k, 2] = 0.0
                pair_force[k, 0] = 0.0
                pair_force[k, 1] = 0.0
                pair_force[k, 2] = 0.0
                if use_rolling:
                    rolling[k, 0] = 0.0
                    rolling[k, 1] = 0.0
                    rolling[k, 2] = 0.0
                continue
            d = math.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            delta = rs - d
            ai = ri - 0.5 * delta
            aj = rj - 0.5 * delta
            wix = angular_velocity[i, 0]
            wiy = angular_velocity[i, 1]
            wiz = angular_velocity[i, 2]
            wjx = angular_velocity[j, 0]
            wjy = angular_velocity[j, 1]
            wjz = angular_velocity[j, 2]
            vx, vy, vz = relative_velocity(velocity[i, 0], velocity[i, 1], velocity[i, 2], wix, wiy, wiz,
                                           velocity[j, 0], velocity[j, 1], velocity[j, 2], wjx, wjy, wjz,
                                           nx, ny, nz, ai, aj)
            vn = vx * nx + vy * ny + vz * nz
            vtx = vx - vn * nx
            vty = vy - vn * ny
            vtz = vz - vn * nz
            if predict:
                a0, a1, a2, a3, a4, a5 = predicted_velocity(i, velocity, angular_velocity, force, torque,
                                                            mass, inertia, blocked, gravity, dt)
                b0, b1, b2, b3, b4, b5 = predicted_velocity(j, velocity, angular_velocity, force, torque,
                                                            mass, inertia, blocked, gravity, dt)
                ux, uy, uz = relative_velocity(a0, a1, a2, a3, a4, a5, b0, b1, b2, b3, b4, b5, nx, ny, nz, ai, aj)
                un = ux * nx + uy * ny + uz * nz
                utx = ux - un * nx
                uty = uy - un * ny
                utz = uz - un * nz
            else:
                un = vn
                utx = vtx
                uty = vty
                utz = vtz
            twist = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
            sx, sy, sz = rotate_spring(shear[k, 0], shear[k, 1], shear[k, 2], nx, ny, nz, twist)
            mi = mass[i]
            mj = mass[j]
            p = table[material[i], material[j]]
            fn, ftx, fty, ftz, sx, sy, sz, ks, en, es, df, dv = contact_law(
                p, delta, nx, ny, nz, vtx, vty, vtz, un, utx, uty, utz, ri, rj, ri * rj / rs,
                mi * mj / (mi + mj), sx, sy, sz, dt)
            shear[k, 0] = sx
            shear[k, 1] = sy
            shear[k, 2] = sz
            fx = -fn * nx + ftx
            fy = -fn * ny + fty
            fz = -fn * nz + ftz
            pair_force[k, 0] = fx
            pair_force[k, 1] = fy
            pair_force[k, 2] = fz
            # n x F, torque on i is ai (n x F), on j aj (n x F)
            cx = ny * fz - nz * fy
            cy = nz * fx - nx * fz
            cz = nx * fy - ny * fx
            fbuf[t, i, 0] += fx
            fbuf[t, i, 1] += fy
            fbuf[t, i, 2] += fz
            fbuf[t, j, 0] -= fx
            fbuf[t, j, 1] -= fy
            fbuf[t, j, 2] -= fz
            mx = 0.0
            my = 0.0
            mz = 0.0
            if use_rolling:
                r_eff = ri * rj / rs
                ox = wjx - wix
                oy = wjy - wiy
                oz = wjz - wiz
                on = ox * nx + oy * ny + oz * nz
                mx, my, mz = rotate_spring(rolling[k, 0], rolling[k, 1], rolling[k, 2], nx, ny, nz, twist)
                mx, my, mz, er, dr = rolling_moment(p, ks, fn, r_eff, ox - on * nx, oy - on * ny,
                                                    oz - on * nz, mx, my, mz, dt)
                rolling[k, 0] = mx
                rolling[k, 1] = my
                rolling[k, 2] = mz
                es += er
                df += dr
            tbuf[t, i, 0] += ai * cx + mx
            tbuf[t, i, 1] += ai * cy + my
            tbuf[t, i, 2] += ai * cz + mz
            tbuf[t, j, 0] += aj * cx - mx
            tbuf[t, j, 1] += aj * cy - my
            tbuf[t, j, 2] += aj * cz - mz
            e_n += en
            e_s += es
            d_f += df
            d_v += dv
        ebuf[t, 0] = e_n
        ebuf[t, 1] = e_s
        ebuf[t, 2] += d_f
        ebuf[t, 3] += d_v


@njit(**JIT_PARALLEL)
def sphere_wall_forces(position, velocity, angular_velocity, radius, mass, material,
                       wall_point, wall_normal, wall_velocity, wall_material, table,
                       wall_particle, wall_index, shear, rolling, wall_force, use_rolling, dt,
                       fbuf, tbuf, wbuf, ebuf, predict, force, torque, inertia, blocked, gravity):
    """Add sphere–wall contact forces; ``wbuf[t, w]`` collects the force on wall ``w``.

    The wall is the body ``j`` of the contact, with infinite radius and mass:
    ``R* = r``, ``m* = m``, and the linear stiffness uses ``r`` for the wall.
    Energies are added to ``ebuf`` (call after :func:`sphere_sphere_forces`).
    """
    n_threads = fbuf.shape[0]
    n_pairs = wall_particle.shape[0]
    chunk = (n_pairs + n_threads - 1) // n_threads
    for t in prange(n_threads):
        e_n = 0.0
        e_s = 0.0
        d_f = 0.0
        d_v = 0.0
        k0 = t * chunk
        k1 = min(n_pairs, k0 + chunk)
        for k in range(k0, k1):
            i = wall_particle[k]
            w = wall_index[k]
            # n points from the sphere towards the wall (opposite to the wall normal)
            nx = -wall_normal[w, 0]
            ny = -wall_normal[w, 1]
            nz = -wall_normal[w, 2]
            dist = -((position[i, 0] - wall_point[w, 0]) * nx + (position[i, 1] - wall_point[w, 1]) * ny
                     + (position[i, 2] - wall_point[w, 2]) * nz)
            ri = radius[i]
            delta = ri - dist
            if delta <= 0.0 or dist <= -ri:
                shear[k, 0] = 0.0
                shear[k, 1] = 0.0
                shear[k, 2] = 0.0
                wall_force[k, 0] = 0.0
                wall_force[k, 1] = 0.0
                wall_force[k, 2] = 0.0
                if use_rolling:
                    rolling[k, 0] = 0.0
                    rolling[k, 1] = 0.0
                    rolling[k, 2] = 0.0
                continue
            ai = ri - 0.5 * delta
            wix = angular_velocity[i, 0]
            wiy = angular_velocity[i, 1]
            wiz = angular_velocity[i, 2]
            vx, vy, vz = relative_velocity(velocity[i, 0], velocity[i, 1], velocity[i, 2], wix, wiy, wiz,
                                           wall_velocity[w, 0], wall_velocity[w, 1], wall_velocity[w, 2],
                                           0.0, 0.0, 0.0, nx, ny, nz, ai, 0.0)
            vn = vx * nx + vy * ny + vz * nz
            vtx = vx - vn * nx
            vty = vy - vn * ny
            vtz = vz - vn * nz
            if predict:
                a0, a1, a2, a3, a4, a5 = predicted_velocity(i, velocity, angular_velocity, force, torque,
                                                            mass, inertia, blocked, gravity, dt)
                ux, uy, uz = relative_velocity(a0, a1, a2, a3, a4, a5, wall_velocity[w, 0], wall_velocity[w, 1],
                                               wall_velocity[w, 2], 0.0, 0.0, 0.0, nx, ny, nz, ai, 0.0)
                un = ux * nx + uy * ny + uz * nz
                utx = ux - un * nx
                uty = uy - un * ny
                utz = uz - un * nz
            else:
                un = vn
                utx = vtx
                uty = vty
                utz = vtz
            twist = 0.5 * dt * (wix * nx + wiy * ny + wiz * nz)
            sx, sy, sz = rotate_spring(shear[k, 0], shear[k, 1], shear[k, 2], nx, ny, nz, twist)
            p = table[material[i], wall_material[w]]
            fn, ftx, fty, ftz, sx, sy, sz, ks, en, es, df, dv = contact_law(
                p, delta, nx, ny, nz, vtx, vty, vtz, un, utx, uty, utz, ri, ri, ri, mass[i], sx, sy, sz, dt)
            shear[k, 0] = sx
            shear[k, 1] = sy
            shear[k, 2] = sz
            fx = -fn * nx + ftx
            fy = -fn * ny + fty
            fz = -fn * nz + ftz
            wall_force[k, 0] = fx
            wall_force[k, 1] = fy
            wall_force[k, 2] = fz
            fbuf[t, i, 0] += fx
            fbuf[t, i, 1] += fy
            fbuf[t, i, 2] += fz
            wbuf[t, w, 0] -= fx
            wbuf[t, w, 1] -= fy
            wbuf[t, w, 2] -= fz
            mx = 0.0
            my = 0.0
            mz = 0.0
            if use_rolling:
                on = -(wix * nx + wiy * ny + wiz * nz)
                mx, my, mz = rotate_spring(rolling[k, 0], rolling[k, 1], rolling[k, 2], nx, ny, nz, twist)
                mx, my, mz, er, dr = rolling_moment(p, ks, fn, ri, -wix - on * nx, -wiy - on * ny,
                                                    -wiz - on * nz, mx, my, mz, dt)
                rolling[k, 0] = mx
                rolling[k, 1] = my
                rolling[k, 2] = mz
                es += er
                df += dr
            tbuf[t, i, 0] += ai * (ny * fz - nz * fy) + mx
            tbuf[t, i, 1] += ai * (nz * fx - nx * fz) + my
            tbuf[t, i, 2] += ai * (nx * fy - ny * fx) + mz
            e_n += en
            e_s += es
            d_f += df
            d_v += dv
        ebuf[t, 0] += e_n
        ebuf[t, 1] += e_s
        ebuf[t, 2] += d_f
        ebuf[t, 3] += d_v
