r"""Leapfrog (central difference) integration of translation and sphere rotation.

.. math::
    v^{t+dt/2} = v^{t-dt/2} + dt\,(F + F_{ext} + m g)/m,\qquad
    x^{t+dt} = x^t + dt\,v^{t+dt/2},

the same for the angular velocity with the torque and the scalar inertia of a
sphere; the orientation quaternion is turned by :math:`\omega\,dt` exactly (small angles
by Taylor series exact to round-off, :func:`_half_turn`).
Cundall's non-viscous local damping (YADE ``NewtonIntegrator``) scales every
force component by :math:`1 - \lambda\,\mathrm{sign}(F_k\,(v_k + \tfrac12 dt F_k/m))`.
Blocked translational DOFs get their prescribed velocity, blocked rotational
DOFs keep their angular velocity.

Energy (``ebuf`` rows per thread, ``(n_threads, 6)``): kinetic and gravitational
energy at time ``t`` (mid-step velocities ``(v^{t-dt/2}+v^{t+dt/2})/2``) are
overwritten; the work of local damping, of external forces/torques and of the
constraints of blocked DOFs during the step is accumulated.
"""
from __future__ import annotations

import math

from coupling._jit import JIT, JIT_PARALLEL, njit, prange


@njit(**JIT)
def _component(v, f, inv_m, dt, damping, fixed, v_fixed):
    r"""Damped force and new velocity of one DOF: returns ``(f_damped, v_new)``.

    The damping factor :math:`1 - \lambda\,\mathrm{sign}(s)` is formed without a branch
    (the sign of the power is random from sphere to sphere, a branch would be mispredicted
    half the time): ``copysign`` and a select give exactly ``1 - damping``,
    ``1 + damping`` or 1 (``s = 0``).
    """
    if damping > 0.0:
        s = f * (v + 0.5 * dt * f * inv_m)
        g = 1.0 - damping * math.copysign(1.0, s)
        f *= 1.0 if s == 0.0 else g
    if fixed:
        return f, v_fixed
    return f, v + dt * f * inv_m


@njit(**JIT)
def _half_turn(w2, dt):
    r"""``(cos h, sin(h) / |w|)`` with :math:`h = |w|\,dt/2`, from :math:`|w|^2` = ``w2`` > 0.

    For :math:`|h| < 0.05` (every step of a stable DEM run) the Taylor series

    .. math::
        \cos h = \sum_{k=0}^{5} \frac{(-h^2)^k}{(2k)!},\qquad
        \frac{\sin h}{|w|} = \frac{dt}{2}\sum_{k=0}^{5} \frac{(-h^2)^k}{(2k+1)!}

    (truncation below :math:`10^{-24}`, i.e. exact to round-off) replace the
    square root, ``sin``, ``cos`` and the division; larger angles use them.
    """
    h2 = 0.25 * dt * dt * w2
    if h2 < 2.5e-3:
        c = 1.0 - h2 * (1.0 / 2.0 - h2 * (1.0 / 24.0 - h2 * (1.0 / 720.0 - h2 * (
            1.0 / 40320.0 - h2 * (1.0 / 3628800.0)))))
        s = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0 - h2 * (1.0 / 5040.0 - h2 * (
            1.0 / 362880.0 - h2 * (1.0 / 39916800.0)))))
        return c, 0.5 * dt * s
    wn = math.sqrt(w2)
    half = 0.5 * wn * dt
    return math.cos(half), math.sin(half) / wn


@njit(**JIT_PARALLEL)
def leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
             external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
             gravity, damping, dt, reference, has_external, track_energy, disp2, ebuf):
    """Advance every sphere by ``dt``; zero the force buffers; ``disp2[t]`` = max squared
    displacement from ``reference`` over chunk ``t``'s spheres, ``inf`` if a sphere's new
    position or angular velocity is not finite (the displacement test then asks for a
    rebuild, whose finiteness check names the sphere: no separate pass over the state).

    ``has_external`` False skips reading the external force/torque arrays (they
    must then be zero).
    """
    n = position.shape[0]
    n_threads = fbuf.shape[0]
    n_chunks = disp2.shape[0]
    chunk = (n + n_chunks - 1) // n_chunks
    gx = gravity[0]
    gy = gravity[1]
    gz = gravity[2]
    for t in prange(n_chunks):
        dmax = 0.0
        e_kin = 0.0
        e_pot = 0.0
        w_damp = 0.0
        w_ext = 0.0
        w_con = 0.0
        for i in range(t * chunk, min(n, (t + 1) * chunk)):
            m = mass[i]
            inv_m = 1.0 / m
            inv_i = 1.0 / inertia[i]
            b = blocked[i]
            fx = fbuf[0, i, 0]
            fy = fbuf[0, i, 1]
            fz = fbuf[0, i, 2]
            tx = tbuf[0, i, 0]
            ty = tbuf[0, i, 1]
            tz = tbuf[0, i, 2]
            fbuf[0, i, 0] = 0.0
            fbuf[0, i, 1] = 0.0
            fbuf[0, i, 2] = 0.0
            tbuf[0, i, 0] = 0.0
            tbuf[0, i, 1] = 0.0
            tbuf[0, i, 2] = 0.0
            for s in range(1, n_threads):
                fx += fbuf[s, i, 0]
                fy += fbuf[s, i, 1]
                fz += fbuf[s, i, 2]
                tx += tbuf[s, i, 0]
                ty += tbuf[s, i, 1]
                tz += tbuf[s, i, 2]
                fbuf[s, i, 0] = 0.0
                fbuf[s, i, 1] = 0.0
                fbuf[s, i, 2] = 0.0
                tbuf[s, i, 0] = 0.0
                tbuf[s, i, 1] = 0.0
                tbuf[s, i, 2] = 0.0
            force[i, 0] = fx
            force[i, 1] = fy
            force[i, 2] = fz
            torque[i, 0] = tx
            torque[i, 1] = ty
            torque[i, 2] = tz
            ex = 0.0
            ey = 0.0
            ez = 0.0
            if has_external:
                ex = external_force[i, 0]
                ey = external_force[i, 1]
                ez = external_force[i, 2]
                tx += external_torque[i, 0]
                ty += external_torque[i, 1]
                tz += external_torque[i, 2]
            fx += ex + m * gx
            fy += ey + m * gy
            fz += ez + m * gz
            vx = velocity[i, 0]
            vy = velocity[i, 1]
            vz = velocity[i, 2]
            px = vy_ = pz = 0.0
            if b & 7:
                px = prescribed_velocity[i, 0]
                vy_ = prescribed_velocity[i, 1]
                pz = prescribed_velocity[i, 2]
            dfx, nvx = _component(vx, fx, inv_m, dt, damping, b & 1, px)
            dfy, nvy = _component(vy, fy, inv_m, dt, damping, b & 2, vy_)
            dfz, nvz = _component(vz, fz, inv_m, dt, damping, b & 4, pz)
            velocity[i, 0] = nvx
            velocity[i, 1] = nvy
            velocity[i, 2] = nvz
            x = position[i, 0]
            y = position[i, 1]
            z = position[i, 2]
            if track_energy:
                mx = 0.5 * (vx + nvx)
                my = 0.5 * (vy + nvy)
                mz = 0.5 * (vz + nvz)
                e_kin += 0.5 * m * (mx * mx + my * my + mz * mz)
                e_pot -= m * (gx * x + gy * y + gz * z)
                w_damp += ((fx - dfx) * mx + (fy - dfy) * my + (fz - dfz) * mz) * dt
                w_ext += (ex * mx + ey * my + ez * mz) * dt
                if b & 1:
                    w_con += (m * (nvx - vx) / dt - fx) * mx * dt
                if b & 2:
                    w_con += (m * (nvy - vy) / dt - fy) * my * dt
                if b & 4:
                    w_con += (m * (nvz - vz) / dt - fz) * mz * dt
            x += dt * nvx
            y += dt * nvy
            z += dt * nvz
            position[i, 0] = x
            position[i, 1] = y
            position[i, 2] = z
            ddx = x - reference[i, 0]
            ddy = y - reference[i, 1]
            ddz = z - reference[i, 2]
            dd = ddx * ddx + ddy * ddy + ddz * ddz
            if dd > dmax:
                dmax = dd
            elif dd != dd:          # NaN: infinite, so that the caller rebuilds and checks
                dmax = math.inf
            wx = angular_velocity[i, 0]
            wy = angular_velocity[i, 1]
            wz = angular_velocity[i, 2]
            dtx, nwx = _component(wx, tx, inv_i, dt, damping, b & 8, wx)
            dty, nwy = _component(wy, ty, inv_i, dt, damping, b & 16, wy)
            dtz, nwz = _component(wz, tz, inv_i, dt, damping, b & 32, wz)
            if track_energy:
                ax = 0.5 * (wx + nwx)
                ay = 0.5 * (wy + nwy)
                az = 0.5 * (wz + nwz)
                e_kin += 0.5 * inertia[i] * (ax * ax + ay * ay + az * az)
                w_damp += ((tx - dtx) * ax + (ty - dty) * ay + (tz - dtz) * az) * dt
                if has_external:
                    w_ext += (external_torque[i, 0] * ax + external_torque[i, 1] * ay
                              + external_torque[i, 2] * az) * dt
                if b & 8:
                    w_con -= tx * ax * dt
                if b & 16:
                    w_con -= ty * ay * dt
                if b & 32:
                    w_con -= tz * az * dt
            if nwx != wx or nwy != wy or nwz != wz:
                angular_velocity[i, 0] = nwx
                angular_velocity[i, 1] = nwy
                angular_velocity[i, 2] = nwz
            wn2 = nwx * nwx + nwy * nwy + nwz * nwz
            if not wn2 < math.inf:  # NaN or inf spin: as a NaN position
                dmax = math.inf
            if wn2 > 0.0:
                # orientation: q <- exp(w dt / 2) q
                c, sn = _half_turn(wn2, dt)
                qx_ = nwx * sn
                qy_ = nwy * sn
                qz_ = nwz * sn
                qw = orientation[i, 0]
                qx = orientation[i, 1]
                qy = orientation[i, 2]
                qz = orientation[i, 3]
                rw = c * qw - qx_ * qx - qy_ * qy - qz_ * qz
                rx = c * qx + qx_ * qw + qy_ * qz - qz_ * qy
                ry = c * qy - qx_ * qz + qy_ * qw + qz_ * qx
                rz = c * qz + qx_ * qy - qy_ * qx + qz_ * qw
                qn = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
                orientation[i, 0] = rw * qn
                orientation[i, 1] = rx * qn
                orientation[i, 2] = ry * qn
                orientation[i, 3] = rz * qn
        disp2[t] = dmax
        if track_energy:
            ebuf[t, 0] = e_kin
            ebuf[t, 1] = e_pot
            ebuf[t, 2] += w_damp
            ebuf[t, 3] += w_ext
            ebuf[t, 4] += w_con
