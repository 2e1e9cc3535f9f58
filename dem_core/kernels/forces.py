"""Contact force loops over the Verlet candidate lists.

Thread safety: the candidate list is split into one contiguous chunk per
thread; each thread adds its forces and torques to its own row of the buffers
``fbuf, tbuf`` of shape ``(n_threads, n_particles, 3)`` (the integrator sums the
rows). With one thread the sums are in pair order; with several they are
summed per thread first, so 1- and 2-thread results agree to round-off.

Energy buffer ``ebuf`` (``n_threads, 4``): elastic normal and elastic shear +
rolling energy of the current configuration [J] (overwritten every call),
friction and viscous dissipation [J] (accumulated).

Contact laws: ``laws`` is the scene's
:class:`~dem_core.laws.SceneLaws` (the functions of each slot); the loops call the law of
each pair through :mod:`~dem_core.kernels.contact_laws`.

Fast path (:func:`block_sphere_sphere_forces`, chosen by ``fast``): a scene
whose one law allows it (``ContactLaw.block``: the linear, Hertz–Mindlin and
viscoelastic laws), without rolling resistance or energies, dashpots or not,
is computed per block of candidates as gather + compaction of the touching
pairs into a structure-of-arrays scratch, one branch-free loop over the
scratch calling ``laws.force0`` that LLVM vectorizes (``JIT_VECTOR``), and a
scatter into the buffers. With dashpots the predicted velocities of
:func:`predicted_velocity` are computed once per sphere and step
(:func:`predict_velocities`) and gathered per pair. It performs the generic
kernel's floating-point operations in the same order: identical results.
"""
from __future__ import annotations

import math

import numpy as np

from coupling._jit import JIT, JIT_PARALLEL, JIT_VECTOR, kernel, njit, prange
from .contact_laws import law_force, released_energy, rolling_moment, rotate_spring


@njit(**JIT)
def relative_velocity(vix, viy, viz, wix, wiy, wiz, vjx, vjy, vjz, wjx, wjy, wjz, nx, ny, nz, ai, aj):
    """Velocity of ``j`` relative to ``i`` at the contact point ``x_i + ai n = x_j - aj n``."""
    vx = vjx - vix - aj * (wjy * nz - wjz * ny) - ai * (wiy * nz - wiz * ny)
    vy = vjy - viy - aj * (wjz * nx - wjx * nz) - ai * (wiz * nx - wix * nz)
    vz = vjz - viz - aj * (wjx * ny - wjy * nx) - ai * (wix * ny - wiy * nx)
    return vx, vy, vz


@njit(**JIT)
def split_normal(vx, vy, vz, nx, ny, nz):
    """Normal component and tangential part of ``v`` for the unit normal ``n``."""
    vn = vx * nx + vy * ny + vz * nz
    return vn, vx - vn * nx, vy - vn * ny, vz - vn * nz


@njit(**JIT_VECTOR)
def predict_one(vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, m, inertia, b, gx, gy, gz, dt):
    """:func:`predicted_velocity` of one sphere from its values (mass ``m`` > 0, blocked bits ``b``,
    gravity ``g``). The loops call it with scalars: a call of a compiled helper with the seven
    arrays per contact cost ~100 ns, this one a few."""
    h = 0.5 * dt / m
    g = 0.5 * dt / inertia
    return (vx + (0.0 if b & 1 else h * fx + 0.5 * dt * gx),
            vy + (0.0 if b & 2 else h * fy + 0.5 * dt * gy),
            vz + (0.0 if b & 4 else h * fz + 0.5 * dt * gz),
            wx + (0.0 if b & 8 else g * tx),
            wy + (0.0 if b & 16 else g * ty),
            wz + (0.0 if b & 32 else g * tz))


@njit(**JIT)
def predicted_velocity(k, velocity, angular_velocity, force, torque, mass, inertia, blocked, gravity, dt):
    """``v(t) ~ v(t - dt/2) + dt/2 a(t - dt)`` of sphere ``k`` (blocked DOFs unchanged).

    External forces are left out. The normal dashpots use it, which makes damped collisions second-order
    accurate in ``dt`` (the spring increments use ``v(t - dt/2)``, which is exact for them). The tangential
    dashpots use ``v(t - dt/2)``: they also damp the spins, whose inertia is small (``r^2/I = 5/(2m)``), and
    an explicit dashpot on predicted velocities is stable only for ``dt * sum(c_t r^2 / I) < 1`` over the
    contacts of a sphere, on ``v(t - dt/2)`` for ``< 2`` (a soft Hertz bed at a quarter of the Rayleigh step
    reaches about 1.1: with predicted velocities it chatters with a period of two steps and gains energy).
    The loops call :func:`predict_one` with the values of the sphere instead.
    """
    return predict_one(velocity[k, 0], velocity[k, 1], velocity[k, 2], angular_velocity[k, 0],
                       angular_velocity[k, 1], angular_velocity[k, 2], force[k, 0], force[k, 1], force[k, 2],
                       torque[k, 0], torque[k, 1], torque[k, 2], mass[k], inertia[k], blocked[k],
                       gravity[0], gravity[1], gravity[2], dt)


@njit(**JIT_VECTOR)
def _predict_range(k0, k1, velocity, angular_velocity, force, torque, mass, inertia, blocked, gravity, dt, out):
    """:func:`predicted_velocity` of spheres ``k0 <= k < k1`` into ``out[k]``."""
    for k in range(k0, k1):
        a0, a1, a2, a3, a4, a5 = predict_one(
            velocity[k, 0], velocity[k, 1], velocity[k, 2], angular_velocity[k, 0], angular_velocity[k, 1],
            angular_velocity[k, 2], force[k, 0], force[k, 1], force[k, 2], torque[k, 0], torque[k, 1],
            torque[k, 2], mass[k], inertia[k], blocked[k], gravity[0], gravity[1], gravity[2], dt)
        out[k, 0] = a0
        out[k, 1] = a1
        out[k, 2] = a2
        out[k, 3] = a3
        out[k, 4] = a4
        out[k, 5] = a5


@njit(**JIT_PARALLEL)
def predict_velocities(velocity, angular_velocity, force, torque, mass, inertia, blocked, gravity, dt, out,
                       n_threads):
    """``out[k] = (v, w)`` of :func:`predicted_velocity` for every sphere ``k`` (``out``: ``(n, 6)``),
    in ``n_threads`` chunks."""
    n = velocity.shape[0]
    chunk = (n + n_threads - 1) // n_threads
    for t in prange(n_threads):
        _predict_range(t * chunk, min(n, (t + 1) * chunk), velocity, angular_velocity, force, torque, mass,
                       inertia, blocked, gravity, dt, out)


@njit(**JIT)
def sphere_prediction(i, predict, predicted, velocity, angular_velocity, force, torque, mass, inertia, blocked,
                      gravity, dt):
    """``(v, w)`` of :func:`predicted_velocity` of sphere ``i`` with ``predict`` (zeros without):
    read from ``predicted`` when it has rows (the fast path with dashpots fills it every
    step, :func:`predict_velocities`), else computed (the same values)."""
    if not predict:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if predicted.shape[0] > 0:
        return (predicted[i, 0], predicted[i, 1], predicted[i, 2], predicted[i, 3], predicted[i, 4],
                predicted[i, 5])
    return predict_one(velocity[i, 0], velocity[i, 1], velocity[i, 2], angular_velocity[i, 0],
                       angular_velocity[i, 1], angular_velocity[i, 2], force[i, 0], force[i, 1], force[i, 2],
                       torque[i, 0], torque[i, 1], torque[i, 2], mass[i], inertia[i], blocked[i], gravity[0],
                       gravity[1], gravity[2], dt)


@kernel(**JIT)
def touching_pair(laws, k, i, j, t, dx, dy, dz, d2, lvx, lvy, lvz, velocity, angular_velocity, radius, mass,
                  material, table, shear, rolling, pair_force, use_rolling, dt, fbuf, tbuf, predict,
                  force, torque, inertia, blocked, gravity):
    """One touching candidate ``k = (i, j)`` with branch vector ``d`` (``0 < d2 < (ri+rj)^2``).

    Contact law of the pair (:func:`~dem_core.kernels.contact_laws.law_force`) with the
    rotated shear spring, rolling resistance and dashpots (normal: predicted velocity, see
    :func:`predicted_velocity`);
    ``j`` moves with the extra velocity ``lv`` (the affine field ``L d`` of a
    periodic cell, 0 otherwise). Stores the spring and the pair force, adds force
    and torque to row ``t`` of the buffers and returns
    ``(fx, fy, fz, fn, ks, nx, ny, nz, delta, en, es, df, dv)``: the force on i, the
    normal force and shear stiffness, the normal, the overlap, the elastic
    energies and the friction and viscous dissipation of the step.
    """
    ri = radius[i]
    rj = radius[j]
    rs = ri + rj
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
                                   velocity[j, 0] + lvx, velocity[j, 1] + lvy, velocity[j, 2] + lvz,
                                   wjx, wjy, wjz, nx, ny, nz, ai, aj)
    vn, vtx, vty, vtz = split_normal(vx, vy, vz, nx, ny, nz)
    if predict:
        a0, a1, a2, a3, a4, a5 = predict_one(
            velocity[i, 0], velocity[i, 1], velocity[i, 2], wix, wiy, wiz, force[i, 0], force[i, 1], force[i, 2],
            torque[i, 0], torque[i, 1], torque[i, 2], mass[i], inertia[i], blocked[i], gravity[0], gravity[1],
            gravity[2], dt)
        b0, b1, b2, b3, b4, b5 = predict_one(
            velocity[j, 0], velocity[j, 1], velocity[j, 2], wjx, wjy, wjz, force[j, 0], force[j, 1], force[j, 2],
            torque[j, 0], torque[j, 1], torque[j, 2], mass[j], inertia[j], blocked[j], gravity[0], gravity[1],
            gravity[2], dt)
        ux, uy, uz = relative_velocity(a0, a1, a2, a3, a4, a5, b0 + lvx, b1 + lvy, b2 + lvz, b3, b4, b5,
                                       nx, ny, nz, ai, aj)
        un = ux * nx + uy * ny + uz * nz
    else:
        un = vn
    twist = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
    sx, sy, sz = rotate_spring(shear[k, 0], shear[k, 1], shear[k, 2], nx, ny, nz, twist)
    mi = mass[i]
    mj = mass[j]
    p = table[material[i], material[j]]
    fn, ftx, fty, ftz, sx, sy, sz, ks, en, es, df, dv = law_force(
        laws, p, delta, vtx, vty, vtz, un, vtx, vty, vtz, ri, rj, ri * rj / rs,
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
    return fx, fy, fz, fn, ks, nx, ny, nz, delta, en, es, df, dv

@kernel(**JIT_PARALLEL)
def sphere_sphere_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                         pair_i, pair_j, shear, rolling, pair_force, use_rolling, dt,
                         fbuf, tbuf, ebuf, predict, force, torque, inertia, blocked, gravity,
                         fast, scratch, selected, predicted):
    """Add sphere–sphere contact forces of all candidate pairs to the buffers.

    ``predict`` (any law with dashpots): the normal dashpots see the predicted
    velocities of :func:`predicted_velocity`, computed from ``force, torque``
    (the contact force and torque of the previous step); the tangential ones
    the mid-step velocities ``v(t - dt/2)`` (see there why).

    ``fast`` (one law that allows the block path, no rolling resistance,
    energies not tracked): run :func:`block_sphere_sphere_forces` instead,
    which gives the same forces, springs and buffers bit for bit but computes
    no energies (``ebuf[:, :2]`` is zeroed, the dissipation columns are left);
    ``scratch, selected, predicted`` are its work arrays (see there;
    ``predicted`` is read only with ``predict``).
    """
    if fast:
        block_sphere_sphere_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                                   pair_i, pair_j, shear, pair_force, dt, fbuf, tbuf, predict, force, torque,
                                   inertia, blocked, gravity, scratch, selected, predicted)
        for t in range(ebuf.shape[0]):
            ebuf[t, 0] = 0.0
            ebuf[t, 1] = 0.0
        return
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
                if shear[k, 0] != 0.0 or shear[k, 1] != 0.0 or shear[k, 2] != 0.0:
                    mx = rolling[k, 0] if use_rolling else 0.0
                    my = rolling[k, 1] if use_rolling else 0.0
                    mz = rolling[k, 2] if use_rolling else 0.0
                    d_f += released_energy(laws, table[material[i], material[j]], ri, rj, ri * rj / rs,
                                           mass[i] * mass[j] / (mass[i] + mass[j]),
                                           shear[k, 0], shear[k, 1], shear[k, 2], mx, my, mz)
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
            (fx, fy, fz, fn, ks, nx, ny, nz, delta, en, es, df, dv) = touching_pair(
                laws, k, i, j, t, dx, dy, dz, d2, 0.0, 0.0, 0.0, velocity, angular_velocity, radius, mass,
                material, table, shear, rolling, pair_force, use_rolling, dt, fbuf, tbuf, predict,
                force, torque, inertia, blocked, gravity)
            e_n += en
            e_s += es
            d_f += df
            d_v += dv
        ebuf[t, 0] = e_n
        ebuf[t, 1] = e_s
        ebuf[t, 2] += d_f
        ebuf[t, 3] += d_v


@kernel(**JIT)
def sphere_body_contact(laws, p, nx, ny, nz, delta, arm, ubx, uby, ubz, obx, oby, obz, ri, mi,
                        vix, viy, viz, wix, wiy, wiz, predict, uix, uiy, uiz, qix, qiy, qiz,
                        sx, sy, sz, mx, my, mz, use_rolling, dt, energy):
    """A contact of a sphere with the surface of a rigid body (a wall, a facet), from scalars.

    ``n`` points from the centre to the contact point at distance ``arm``,
    ``delta`` is the overlap, the body surface moves there with velocity ``ub``
    and spins with ``ob``; the body is contact body ``j`` with infinite radius
    and mass (``R* = r``, ``m* = m``, pair parameters ``p``). The sphere (radius
    ``ri``, mass ``mi``) has velocity ``vi`` and spin ``wi``, with ``predict``
    the predicted ones ``ui, qi`` (:func:`predicted_velocity`, seen by the normal
    dashpot); ``s`` and ``m`` are its shear spring and rolling moment of the last
    step. Contact law with the rotated shear spring and dashpots, and rolling
    resistance against the body's spin. Returns ``(fx, fy, fz, mx, my, mz, sx,
    sy, sz, en, es, df, dv)``: force and rolling moment on the sphere, the new
    springs, elastic energies, friction and viscous dissipation (0 without
    ``energy``; the forces are the same).

    It takes no arrays but the pair row: a compiled call with array arguments
    costs about as much as the contact itself when it is not inlined.
    """
    vx, vy, vz = relative_velocity(vix, viy, viz, wix, wiy, wiz, ubx, uby, ubz, 0.0, 0.0, 0.0,
                                   nx, ny, nz, arm, 0.0)
    vn, vtx, vty, vtz = split_normal(vx, vy, vz, nx, ny, nz)
    if predict:
        ux, uy, uz = relative_velocity(uix, uiy, uiz, qix, qiy, qiz, ubx, uby, ubz, 0.0, 0.0, 0.0,
                                       nx, ny, nz, arm, 0.0)
        un = ux * nx + uy * ny + uz * nz
    else:
        un = vn
    twist = 0.5 * dt * ((wix + obx) * nx + (wiy + oby) * ny + (wiz + obz) * nz)
    sx, sy, sz = rotate_spring(sx, sy, sz, nx, ny, nz, twist)
    fn, ftx, fty, ftz, sx, sy, sz, ks, en, es, df, dv = law_force(
        laws, p, delta, vtx, vty, vtz, un, vtx, vty, vtz, ri, ri, ri, mi, sx, sy, sz, dt, energy)
    fx = -fn * nx + ftx
    fy = -fn * ny + fty
    fz = -fn * nz + ftz
    if use_rolling:
        mx, my, mz = rotate_spring(mx, my, mz, nx, ny, nz, twist)
        wrx = obx - wix
        wry = oby - wiy
        wrz = obz - wiz
        on = wrx * nx + wry * ny + wrz * nz
        mx, my, mz, er, dr = rolling_moment(p, ks, fn, ri, wrx - on * nx, wry - on * ny,
                                            wrz - on * nz, mx, my, mz, dt)
        es += er
        df += dr
    else:
        mx = 0.0
        my = 0.0
        mz = 0.0
    return fx, fy, fz, mx, my, mz, sx, sy, sz, en, es, df, dv


@kernel(**JIT_PARALLEL)
def sphere_wall_forces(laws, position, velocity, angular_velocity, radius, mass, material,
                       wall_point, wall_normal, wall_velocity, wall_material, table,
                       wall_particle, wall_index, shear, rolling, wall_force, use_rolling, dt,
                       fbuf, tbuf, wbuf, ebuf, predict, force, torque, inertia, blocked, gravity,
                       predicted, track_energy):
    """Add sphere–wall contact forces; ``wbuf[t, w]`` collects the force on wall ``w``.

    The wall is the body ``j`` of the contact, with infinite radius and mass:
    ``R* = r``, ``m* = m``, and the linear stiffness uses ``r`` for the wall.
    With ``track_energy`` the energies are added to ``ebuf`` (call after
    :func:`sphere_sphere_forces`); without it ``ebuf`` is not touched (the forces
    do not depend on it). ``predicted``: see :func:`sphere_prediction`.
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
                if track_energy and (shear[k, 0] != 0.0 or shear[k, 1] != 0.0 or shear[k, 2] != 0.0):
                    mx = rolling[k, 0] if use_rolling else 0.0
                    my = rolling[k, 1] if use_rolling else 0.0
                    mz = rolling[k, 2] if use_rolling else 0.0
                    d_f += released_energy(laws, table[material[i], wall_material[w]], ri, ri, ri, mass[i],
                                           shear[k, 0], shear[k, 1], shear[k, 2], mx, my, mz)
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
            p = table[material[i], wall_material[w]]
            u0, u1, u2, u3, u4, u5 = sphere_prediction(i, predict, predicted, velocity, angular_velocity,
                                                       force, torque, mass, inertia, blocked, gravity, dt)
            mx = rolling[k, 0] if use_rolling else 0.0
            my = rolling[k, 1] if use_rolling else 0.0
            mz = rolling[k, 2] if use_rolling else 0.0
            fx, fy, fz, mx, my, mz, sx, sy, sz, en, es, df, dv = sphere_body_contact(
                laws, p, nx, ny, nz, delta, ai, wall_velocity[w, 0], wall_velocity[w, 1],
                wall_velocity[w, 2], 0.0, 0.0, 0.0, ri, mass[i], velocity[i, 0], velocity[i, 1],
                velocity[i, 2], angular_velocity[i, 0], angular_velocity[i, 1], angular_velocity[i, 2],
                predict, u0, u1, u2, u3, u4, u5, shear[k, 0], shear[k, 1], shear[k, 2], mx, my, mz,
                use_rolling, dt, track_energy)
            shear[k, 0] = sx
            shear[k, 1] = sy
            shear[k, 2] = sz
            if use_rolling:
                rolling[k, 0] = mx
                rolling[k, 1] = my
                rolling[k, 2] = mz
            wall_force[k, 0] = fx
            wall_force[k, 1] = fy
            wall_force[k, 2] = fz
            fbuf[t, i, 0] += fx
            fbuf[t, i, 1] += fy
            fbuf[t, i, 2] += fz
            wbuf[t, w, 0] -= fx
            wbuf[t, w, 1] -= fy
            wbuf[t, w, 2] -= fz
            tbuf[t, i, 0] += ai * (ny * fz - nz * fy) + mx
            tbuf[t, i, 1] += ai * (nz * fx - nx * fz) + my
            tbuf[t, i, 2] += ai * (nx * fy - ny * fx) + mz
            e_n += en
            e_s += es
            d_f += df
            d_v += dv
        if track_energy:
            ebuf[t, 0] += e_n
            ebuf[t, 1] += e_s
            ebuf[t, 2] += d_f
            ebuf[t, 3] += d_v


# ---------------------------------------------------------------------------
# Fast path: one block law, no rolling, no energy
# ---------------------------------------------------------------------------
#: candidate pairs per block of the fast path (the scratch of one block stays in L1)
BLOCK = 128
# rows of the per-thread scratch (each BLOCK long): gathered inputs (masses; with dashpots the
# predicted relative velocity u_j - u_i and the predicted spins), law outputs, then the
# pair-table columns (column c in row _P0 + c; the law reads them as P[base + c * BLOCK])
(_D2, _DX, _DY, _DZ, _RI, _RJ, _VX, _VY, _VZ, _WIX, _WIY, _WIZ, _WJX, _WJY, _WJZ,
 _SX, _SY, _SZ, _MI, _MJ, _UX, _UY, _UZ, _QIX, _QIY, _QIZ, _QJX, _QJY, _QJZ,
 _FX, _FY, _FZ, _TIX, _TIY, _TIZ, _TJX, _TJY, _TJZ, _OX, _OY, _OZ, _P0) = range(42)
#: length of one thread's scratch row: ``N_SCRATCH * BLOCK`` floats
N_SCRATCH = _P0 + 11
#: placeholders for the periodic arguments of :func:`_gather_block` in a plain scene
#: (compile-time constants: no allocation per call)
_NO_SHIFT = np.zeros((0, 3), np.int32)
_NO_MATRIX = np.zeros((3, 3))
#: placeholder of the per-sphere predicted velocities when the scene has no dashpots
NO_PREDICTED = np.zeros((0, 6))


@njit(**JIT)
def _gather_block(k0, k1, position, velocity, angular_velocity, radius, mass, material, table, n_columns,
                  pair_i, pair_j, periodic, pair_shift, h, vel_grad, shear, pair_force, uniform,
                  sparse, predict, predicted, s, sel):
    """Gather the inputs of the touching candidates ``k0 <= k < k1`` into the scratch ``s``;
    returns ``(m, q)``, the number of touching pairs and of listed others.

    Pass 1 finds the touching pairs (``0 < d^2 < (r_i + r_j)^2``), lists them
    in pair order in ``sel[:m]`` and writes their geometry to rows ``0..m-1``.
    Without ``sparse`` it is branch-free: every candidate is written to
    ``sel[m]`` and row ``m``, and ``m`` advances only for a touching pair; the
    others are listed in ``sel[BLOCK - q:]`` (reversed) for
    :func:`_scatter_block` to reset. With ``sparse`` (few touching pairs, as
    in the previous block: the branch is predictable) the others are reset
    here and ``q = 0``. Pass 2 adds velocities, spins, masses, springs, with
    ``predict`` the predicted velocities (``predicted``, see
    :func:`predict_velocities`: ``u_j + L d - u_i`` and both spins) and, unless
    ``uniform`` (one material for all spheres: rows filled once by the caller),
    the pair-table columns ``1 .. n_columns - 1`` of the touching pairs, gathered only
    into a row that holds another material pair (the row's column 0 holds the key
    ``a n_materials + b`` of its pair; :func:`forget_parameters` clears them).

    ``periodic``: candidate k joins i to the image ``x_j + H S_k`` of j
    (``pair_shift`` S, cell matrix ``h``), whose velocity is ``v_j + L d``
    (``vel_grad`` L); otherwise those three arrays are not read.
    """
    m = 0
    q = 0
    for k in range(k0, k1):
        i = pair_i[k]
        j = pair_j[k]
        dx = position[j, 0] - position[i, 0]
        dy = position[j, 1] - position[i, 1]
        dz = position[j, 2] - position[i, 2]
        if periodic:
            a = float(pair_shift[k, 0])
            b = float(pair_shift[k, 1])
            c = float(pair_shift[k, 2])
            dx = dx + h[0, 0] * a + h[0, 1] * b + h[0, 2] * c
            dy = dy + h[1, 0] * a + h[1, 1] * b + h[1, 2] * c
            dz = dz + h[2, 0] * a + h[2, 1] * b + h[2, 2] * c
        d2 = dx * dx + dy * dy + dz * dz
        rs = radius[i] + radius[j]
        if sparse:
            if d2 >= rs * rs or d2 == 0.0:
                _reset_pair(k, shear, pair_force)
                continue
            sel[m] = k
            _put_geometry(s, m, d2, dx, dy, dz, radius[i], radius[j])
            m += 1
        else:
            far = (d2 >= rs * rs) | (d2 == 0.0)
            sel[m] = k
            sel[BLOCK - 1 - q] = k
            _put_geometry(s, m, d2, dx, dy, dz, radius[i], radius[j])
            m += 1 - far
            q += far
    for r in range(m):
        k = sel[r]
        i = pair_i[k]
        j = pair_j[k]
        vx = velocity[j, 0] - velocity[i, 0]
        vy = velocity[j, 1] - velocity[i, 1]
        vz = velocity[j, 2] - velocity[i, 2]
        if periodic:
            dx = s[_DX * BLOCK + r]
            dy = s[_DY * BLOCK + r]
            dz = s[_DZ * BLOCK + r]
            vx = vx + vel_grad[0, 0] * dx + vel_grad[0, 1] * dy + vel_grad[0, 2] * dz
            vy = vy + vel_grad[1, 0] * dx + vel_grad[1, 1] * dy + vel_grad[1, 2] * dz
            vz = vz + vel_grad[2, 0] * dx + vel_grad[2, 1] * dy + vel_grad[2, 2] * dz
        s[_VX * BLOCK + r] = vx
        s[_VY * BLOCK + r] = vy
        s[_VZ * BLOCK + r] = vz
        s[_WIX * BLOCK + r] = angular_velocity[i, 0]
        s[_WIY * BLOCK + r] = angular_velocity[i, 1]
        s[_WIZ * BLOCK + r] = angular_velocity[i, 2]
        s[_WJX * BLOCK + r] = angular_velocity[j, 0]
        s[_WJY * BLOCK + r] = angular_velocity[j, 1]
        s[_WJZ * BLOCK + r] = angular_velocity[j, 2]
        s[_SX * BLOCK + r] = shear[k, 0]
        s[_SY * BLOCK + r] = shear[k, 1]
        s[_SZ * BLOCK + r] = shear[k, 2]
        s[_MI * BLOCK + r] = mass[i]
        s[_MJ * BLOCK + r] = mass[j]
        if predict:
            # as touching_pair: (u_j + L d) - u_i, the spin terms added in _law_block
            lx = 0.0
            ly = 0.0
            lz = 0.0
            if periodic:
                dx = s[_DX * BLOCK + r]
                dy = s[_DY * BLOCK + r]
                dz = s[_DZ * BLOCK + r]
                lx = vel_grad[0, 0] * dx + vel_grad[0, 1] * dy + vel_grad[0, 2] * dz
                ly = vel_grad[1, 0] * dx + vel_grad[1, 1] * dy + vel_grad[1, 2] * dz
                lz = vel_grad[2, 0] * dx + vel_grad[2, 1] * dy + vel_grad[2, 2] * dz
            s[_UX * BLOCK + r] = (predicted[j, 0] + lx) - predicted[i, 0]
            s[_UY * BLOCK + r] = (predicted[j, 1] + ly) - predicted[i, 1]
            s[_UZ * BLOCK + r] = (predicted[j, 2] + lz) - predicted[i, 2]
            s[_QIX * BLOCK + r] = predicted[i, 3]
            s[_QIY * BLOCK + r] = predicted[i, 4]
            s[_QIZ * BLOCK + r] = predicted[i, 5]
            s[_QJX * BLOCK + r] = predicted[j, 3]
            s[_QJY * BLOCK + r] = predicted[j, 4]
            s[_QJZ * BLOCK + r] = predicted[j, 5]
        if not uniform:
            # the row keeps the columns of the pair of materials it last held (key in its column 0,
            # which the laws do not read): in a scene of few materials most rows need no gather
            a = material[i]
            b = material[j]
            key = float(a * table.shape[1] + b)
            if s[_P0 * BLOCK + r] != key:
                s[_P0 * BLOCK + r] = key
                _put_parameters(s, r, table, a, b, n_columns)
    return m, q


@njit(**JIT)
def _reset_pair(k, shear, pair_force):
    """Zero the spring and the force of candidate k (not touching)."""
    for d in range(3):
        shear[k, d] = 0.0
        pair_force[k, d] = 0.0


@njit(**JIT)
def _put_geometry(s, m, d2, dx, dy, dz, ri, rj):
    s[_D2 * BLOCK + m] = d2
    s[_DX * BLOCK + m] = dx
    s[_DY * BLOCK + m] = dy
    s[_DZ * BLOCK + m] = dz
    s[_RI * BLOCK + m] = ri
    s[_RJ * BLOCK + m] = rj


@njit(**JIT)
def _put_parameters(s, r, table, a, b, n_columns):
    """Pair-table columns ``1 .. n_columns - 1`` of the material pair ``(a, b)`` into row r."""
    for c in range(1, n_columns):
        s[(_P0 + c) * BLOCK + r] = table[a, b, c]


@njit(**JIT)
def uniform_material(material):
    """``(uniform, m0)``: whether all spheres share the material ``m0`` of sphere 0."""
    n = material.shape[0]
    m0 = material[0] if n > 0 else 0
    n_same = 0
    for i in range(n):
        n_same += material[i] == m0
    return n_same == n and n > 0, m0


@njit(**JIT)
def forget_parameters(s):
    """Mark every row of a scratch as holding no material pair (key -1 in column 0), so that
    :func:`_gather_block` gathers the pair-table columns of each row it fills first."""
    for r in range(BLOCK):
        s[_P0 * BLOCK + r] = -1.0


@njit(**JIT)
def fill_uniform_parameters(s, table, m0, n_columns):
    """Write the pair-table columns of material pair ``(m0, m0)`` to every row of a scratch."""
    for r in range(BLOCK):
        _put_parameters(s, r, table, m0, m0, n_columns)


@kernel(**JIT_VECTOR)
def _law_block(laws, m, dt, predict, s):
    r"""Contacts of scratch rows ``0..m-1`` with the law of slot 0 (``laws.force0``;
    branch-free, vectorizable).

    The same operations, in the same order, as :func:`touching_pair` without
    rolling, so the results agree bit for bit:

    .. math::
        n = d/|d|,\quad \delta = r_i + r_j - |d|,\quad
        F_s \leftarrow R(F_s),\quad (F_n, F_t, F_s) = \text{law}(\delta, v_t, F_s),\quad
        F_i = -F_n\, n + F_t,

    with ``R`` the spring rotation (twist ``dt/2 (w_i + w_j).n`` about ``n``,
    projection on the tangent plane, length restored). Outputs: force on ``i``
    (rows ``_FX..``), torques ``a_i n x F``, ``a_j n x F`` (``_TIX.., _TJX..``),
    new spring (``_OX..``). The law reads its columns at ``base = _P0 BLOCK + r``,
    ``stride = BLOCK`` and gets ``m_eff = m_i m_j / (m_i + m_j)``; its normal
    dashpot sees the normal relative velocity of the predicted velocities
    (rows ``_UX.., _QIX.., _QJX..``) with ``predict``, of ``v(t - dt/2)`` without.
    """
    for r in range(m):
        d2 = s[_D2 * BLOCK + r]
        ri = s[_RI * BLOCK + r]
        rj = s[_RJ * BLOCK + r]
        rs = ri + rj
        d = math.sqrt(d2)
        inv = 1.0 / d
        nx = s[_DX * BLOCK + r] * inv
        ny = s[_DY * BLOCK + r] * inv
        nz = s[_DZ * BLOCK + r] * inv
        delta = rs - d
        ai = ri - 0.5 * delta
        aj = rj - 0.5 * delta
        wix = s[_WIX * BLOCK + r]
        wiy = s[_WIY * BLOCK + r]
        wiz = s[_WIZ * BLOCK + r]
        wjx = s[_WJX * BLOCK + r]
        wjy = s[_WJY * BLOCK + r]
        wjz = s[_WJZ * BLOCK + r]
        vx = s[_VX * BLOCK + r] - aj * (wjy * nz - wjz * ny) - ai * (wiy * nz - wiz * ny)
        vy = s[_VY * BLOCK + r] - aj * (wjz * nx - wjx * nz) - ai * (wiz * nx - wix * nz)
        vz = s[_VZ * BLOCK + r] - aj * (wjx * ny - wjy * nx) - ai * (wix * ny - wiy * nx)
        vn = vx * nx + vy * ny + vz * nz
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        un = vn
        if predict:
            qix = s[_QIX * BLOCK + r]
            qiy = s[_QIY * BLOCK + r]
            qiz = s[_QIZ * BLOCK + r]
            qjx = s[_QJX * BLOCK + r]
            qjy = s[_QJY * BLOCK + r]
            qjz = s[_QJZ * BLOCK + r]
            ux = s[_UX * BLOCK + r] - aj * (qjy * nz - qjz * ny) - ai * (qiy * nz - qiz * ny)
            uy = s[_UY * BLOCK + r] - aj * (qjz * nx - qjx * nz) - ai * (qiz * nx - qix * nz)
            uz = s[_UZ * BLOCK + r] - aj * (qjx * ny - qjy * nx) - ai * (qix * ny - qiy * nx)
            un = ux * nx + uy * ny + uz * nz
        mi = s[_MI * BLOCK + r]
        mj = s[_MJ * BLOCK + r]
        twist = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
        sx, sy, sz = rotate_spring(s[_SX * BLOCK + r], s[_SY * BLOCK + r], s[_SZ * BLOCK + r],
                                   nx, ny, nz, twist)
        fn, ftx, fty, ftz, sx, sy, sz, _, _, _, _, _ = laws.force0(
            s, _P0 * BLOCK + r, BLOCK, delta, vtx, vty, vtz, un, vtx, vty, vtz, ri, rj, ri * rj / rs,
            mi * mj / (mi + mj), sx, sy, sz, dt, False)
        fx = -fn * nx + ftx
        fy = -fn * ny + fty
        fz = -fn * nz + ftz
        cx = ny * fz - nz * fy
        cy = nz * fx - nx * fz
        cz = nx * fy - ny * fx
        s[_FX * BLOCK + r] = fx
        s[_FY * BLOCK + r] = fy
        s[_FZ * BLOCK + r] = fz
        s[_TIX * BLOCK + r] = ai * cx
        s[_TIY * BLOCK + r] = ai * cy
        s[_TIZ * BLOCK + r] = ai * cz
        s[_TJX * BLOCK + r] = aj * cx
        s[_TJY * BLOCK + r] = aj * cy
        s[_TJZ * BLOCK + r] = aj * cz
        s[_OX * BLOCK + r] = sx
        s[_OY * BLOCK + r] = sy
        s[_OZ * BLOCK + r] = sz


@njit(**JIT)
def _scatter_block(m, q, t, pair_i, pair_j, shear, pair_force, fbuf, tbuf, s, sel):
    """Store springs and pair forces of the block and add forces/torques to row ``t``
    of the buffers (touching pairs in pair order); zero the ``q`` others listed."""
    for r in range(m):
        k = sel[r]
        i = pair_i[k]
        j = pair_j[k]
        fx = s[_FX * BLOCK + r]
        fy = s[_FY * BLOCK + r]
        fz = s[_FZ * BLOCK + r]
        shear[k, 0] = s[_OX * BLOCK + r]
        shear[k, 1] = s[_OY * BLOCK + r]
        shear[k, 2] = s[_OZ * BLOCK + r]
        pair_force[k, 0] = fx
        pair_force[k, 1] = fy
        pair_force[k, 2] = fz
        fbuf[t, i, 0] += fx
        fbuf[t, i, 1] += fy
        fbuf[t, i, 2] += fz
        fbuf[t, j, 0] -= fx
        fbuf[t, j, 1] -= fy
        fbuf[t, j, 2] -= fz
        tbuf[t, i, 0] += s[_TIX * BLOCK + r]
        tbuf[t, i, 1] += s[_TIY * BLOCK + r]
        tbuf[t, i, 2] += s[_TIZ * BLOCK + r]
        tbuf[t, j, 0] += s[_TJX * BLOCK + r]
        tbuf[t, j, 1] += s[_TJY * BLOCK + r]
        tbuf[t, j, 2] += s[_TJZ * BLOCK + r]
    for r in range(BLOCK - q, BLOCK):
        k = sel[r]
        shear[k, 0] = 0.0
        shear[k, 1] = 0.0
        shear[k, 2] = 0.0
        pair_force[k, 0] = 0.0
        pair_force[k, 1] = 0.0
        pair_force[k, 2] = 0.0


#: pair-table columns the fast path gathers, ``1 .. BLOCK_COLUMNS - 1`` (friction and the law's
#: columns; not the slot and the rolling columns)
BLOCK_COLUMNS = 9


@kernel(**JIT_PARALLEL)
def block_sphere_sphere_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                               pair_i, pair_j, shear, pair_force, dt, fbuf, tbuf, predict, force, torque,
                               inertia, blocked, gravity, scratch, selected, predicted):
    """:func:`sphere_sphere_forces` for one block law without rolling or energies.

    Each thread's chunk of candidates is processed in blocks of ``BLOCK``:
    gather + compaction of the touching pairs into the thread's scratch row
    (:func:`_gather_block`), the law over the compacted rows as one
    branch-free loop that LLVM vectorizes (:func:`_law_block` with
    ``laws.force0``), then the scatter into the thread's buffers
    (:func:`_scatter_block`); a block follows a block with fewer than 1/8
    touching candidates in ``sparse`` mode (a loose packing, a gas). Same
    chunks and summation order as the generic kernel: identical results.
    ``scratch`` is ``(n_threads, N_SCRATCH * BLOCK)`` float64, ``selected``
    ``(n_threads, BLOCK)`` int64. When all spheres share one material, its
    parameters are written to the scratch once instead of gathered per pair.
    ``predict`` (dashpots): the predicted velocities of every sphere are first
    written to ``predicted`` ``(n, 6)`` (:func:`predict_velocities`, from the
    previous step's ``force, torque``), which the blocks gather.
    """
    if predict:
        predict_velocities(velocity, angular_velocity, force, torque, mass, inertia, blocked, gravity, dt,
                           predicted, fbuf.shape[0])
    n_threads = fbuf.shape[0]
    n_pairs = pair_i.shape[0]
    chunk = (n_pairs + n_threads - 1) // n_threads
    uniform, m0 = uniform_material(material)
    n_columns = BLOCK_COLUMNS
    for t in prange(n_threads):
        k0 = t * chunk
        k1 = min(n_pairs, k0 + chunk)
        s = scratch[t]
        sel = selected[t]
        if uniform:
            fill_uniform_parameters(s, table, m0, n_columns)
        else:
            forget_parameters(s)
        sparse = False
        for b0 in range(k0, k1, BLOCK):
            b1 = min(k1, b0 + BLOCK)
            m, q = _gather_block(b0, b1, position, velocity, angular_velocity, radius, mass, material, table,
                                 n_columns, pair_i, pair_j, False, _NO_SHIFT, _NO_MATRIX, _NO_MATRIX, shear,
                                 pair_force, uniform, sparse, predict, predicted, s, sel)
            _law_block(laws, m, dt, predict, s)
            _scatter_block(m, q, t, pair_i, pair_j, shear, pair_force, fbuf, tbuf, s, sel)
            sparse = 8 * m < b1 - b0
