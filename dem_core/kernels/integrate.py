r"""Leapfrog (central difference) integration of translation and sphere rotation.

.. math::
    v^{t+dt/2} = v^{t-dt/2} + dt\,(F + F_{ext} + m g)/m,\qquad
    x^{t+dt} = x^t + dt\,v^{t+dt/2},

the same for the angular velocity with the torque and the scalar inertia of a
sphere; the orientation quaternion is turned by :math:`\omega\,dt` exactly.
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

from .._jit import JIT_PARALLEL, njit, prange


@njit(**JIT_PARALLEL)
def leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
             external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
             gravity, damping, dt, reference, track_energy, disp2, ebuf):
    """Advance every sphere by ``dt``; zero the force buffers; ``disp2[t]`` = max squared
    displacement from ``reference`` over thread ``t``'s spheres."""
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
            for d in range(3):
                fc = 0.0
                tc = 0.0
                for s in range(n_threads):
                    fc += fbuf[s, i, d]
                    tc += tbuf[s, i, d]
                    fbuf[s, i, d] = 0.0
                    tbuf[s, i, d] = 0.0
                force[i, d] = fc
                torque[i, d] = tc
            for d in range(3):
                g = gx if d == 0 else (gy if d == 1 else gz)
                v = velocity[i, d]
                f = force[i, d] + external_force[i, d] + m * g
                f0 = f
                if damping > 0.0:
                    s = f * (v + 0.5 * dt * f * inv_m)
                    if s > 0.0:
                        f *= 1.0 - damping
                    elif s < 0.0:
                        f *= 1.0 + damping
                if b & (1 << d):
                    vnew = prescribed_velocity[i, d]
                else:
                    vnew = v + dt * f * inv_m
                if track_energy:
                    vm = 0.5 * (v + vnew)
                    e_kin += 0.5 * m * vm * vm
                    e_pot -= m * g * position[i, d]
                    w_damp += (f0 - f) * vm * dt
                    w_ext += external_force[i, d] * vm * dt
                    if b & (1 << d):
                        w_con += (m * (vnew - v) / dt - f0) * vm * dt
                velocity[i, d] = vnew
                x = position[i, d] + dt * vnew
                position[i, d] = x
            dd = 0.0
            for d in range(3):
                dx = position[i, d] - reference[i, d]
                dd += dx * dx
            if dd > dmax:
                dmax = dd
            for d in range(3):
                w = angular_velocity[i, d]
                tq = torque[i, d] + external_torque[i, d]
                t0 = tq
                if damping > 0.0:
                    s = tq * (w + 0.5 * dt * tq * inv_i)
                    if s > 0.0:
                        tq *= 1.0 - damping
                    elif s < 0.0:
                        tq *= 1.0 + damping
                if b & (8 << d):
                    wnew = w
                else:
                    wnew = w + dt * tq * inv_i
                if track_energy:
                    wm = 0.5 * (w + wnew)
                    e_kin += 0.5 * inertia[i] * wm * wm
                    w_damp += (t0 - tq) * wm * dt
                    w_ext += external_torque[i, d] * wm * dt
                    if b & (8 << d):
                        w_con += (inertia[i] * (wnew - w) / dt - t0) * wm * dt
                angular_velocity[i, d] = wnew
            # orientation: q <- exp(w dt / 2) q
            wx = angular_velocity[i, 0]
            wy = angular_velocity[i, 1]
            wz = angular_velocity[i, 2]
            wn = math.sqrt(wx * wx + wy * wy + wz * wz)
            if wn > 0.0:
                half = 0.5 * wn * dt
                s = math.sin(half) / wn
                c = math.cos(half)
                ax = wx * s
                ay = wy * s
                az = wz * s
                qw = orientation[i, 0]
                qx = orientation[i, 1]
                qy = orientation[i, 2]
                qz = orientation[i, 3]
                rw = c * qw - ax * qx - ay * qy - az * qz
                rx = c * qx + ax * qw + ay * qz - az * qy
                ry = c * qy - ax * qz + ay * qw + az * qx
                rz = c * qz + ax * qy - ay * qx + az * qw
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
