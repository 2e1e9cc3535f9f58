r"""Rigid-body integration of clumps (rigid aggregates of spheres).

A clump has a mass ``M``, a centre of mass ``c``, principal moments
``I = (I_1, I_2, I_3)`` and an orientation quaternion ``q`` that turns its
principal (body) frame into the world frame. Its members are spheres of the
particle arrays, placed at ``c + R(q) s_k`` (``s_k`` the member offset in the
body frame).

Translation: leapfrog, as for spheres,
:math:`v^{n+1/2} = v^{n-1/2} + dt\,F/M`, :math:`c^{n+1} = c^n + dt\,v^{n+1/2}`,
with :math:`F = \sum_k F_k + M g` and Cundall's local damping per component.

Rotation: the angular momentum :math:`L` (world frame) is the leapfrog
variable, :math:`L^{n+1/2} = L^{n-1/2} + dt\,T^n` with
:math:`T = \sum_k (x_k - c)\times F_k + T_k`, so that without torque it is
constant to round-off. The orientation follows from the Euler equations by
the explicit midpoint predictor of Omelyan (1998) in quaternion form
(the aspherical leapfrog of YADE's ``NewtonIntegrator``):

.. math::
    L^n &= L^{n-1/2} + \tfrac{dt}2 T^n,\qquad
    \omega_b^n = I^{-1} R(q^n)^T L^n,\\
    q^{n+1/2} &= q^n \otimes \exp(\tfrac{dt}{4}\,\omega_b^n),\qquad
    \omega_b^{n+1/2} = I^{-1} R(q^{n+1/2})^T L^{n+1/2},\\
    q^{n+1} &= q^n \otimes \exp(\tfrac{dt}{2}\,\omega_b^{n+1/2}),

second order in ``dt`` and exactly unit-norm (the exponential map of a body
frame rotation, :math:`\exp(\tfrac{h}{2}\omega) = (\cos\tfrac{h|\omega|}2,\
\hat\omega\sin\tfrac{h|\omega|}2)`). Member spheres then get
:math:`x_k = c + R s_k`, :math:`v_k = v + \omega\times(x_k - c)`,
:math:`\omega_k = \omega = R\,\omega_b^{n+1/2}`.

References
----------
.. [1] Omelyan, I. P. (1998). Algorithm for numerical integration of the
   rigid-body equations of motion. Phys. Rev. E 58:1169.
.. [2] Omelyan, I. P. (1998). On the numerical integration of motion for rigid
   polyatomics: the modified quaternion approach. Comput. Phys. 12:97.
"""
from __future__ import annotations

import math

from coupling._jit import JIT, njit
from .facets import quaternion_rotate


@njit(**JIT)
def _conj_rotate(qw, qx, qy, qz, vx, vy, vz):
    """``R(q)^T v``."""
    return quaternion_rotate(qw, -qx, -qy, -qz, vx, vy, vz)


@njit(**JIT)
def _turn_body(qw, qx, qy, qz, wx, wy, wz, h):
    """``q (x) exp(h w / 2)`` with ``w`` in the body frame (right multiplication), normalised."""
    w2 = wx * wx + wy * wy + wz * wz
    if w2 == 0.0:
        return qw, qx, qy, qz
    wn = math.sqrt(w2)
    a = 0.5 * wn * h
    c = math.cos(a)
    s = math.sin(a) / wn
    bx = wx * s
    by = wy * s
    bz = wz * s
    rw = qw * c - qx * bx - qy * by - qz * bz
    rx = qw * bx + qx * c + qy * bz - qz * by
    ry = qw * by - qx * bz + qy * c + qz * bx
    rz = qw * bz + qx * by - qy * bx + qz * c
    inv = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    return rw * inv, rx * inv, ry * inv, rz * inv


@njit(**JIT)
def _damped(f, v, damping):
    if damping > 0.0:
        s = f * v
        if s != 0.0:
            return f * (1.0 - damping * math.copysign(1.0, s))
    return f


@njit(**JIT)
def _remove_free_sphere_energy(k, q, gx, gy, gz, hx, hy, hz, velocity, angular_velocity, external_force,
                               external_torque, has_external, member_before, gravity, m, i_k, dt, ebuf):
    """Take the energy terms :func:`~dem_core.kernels.integrate.leapfrog` added for member ``k``
    (moved as a free, unblocked sphere by the force ``g + m gravity`` and torque ``h``) out of
    ``ebuf[0]``; the damped force is recovered from the velocity change."""
    v0x = member_before[q, 0]
    v0y = member_before[q, 1]
    v0z = member_before[q, 2]
    mx = 0.5 * (v0x + velocity[k, 0])
    my = 0.5 * (v0y + velocity[k, 1])
    mz = 0.5 * (v0z + velocity[k, 2])
    fx = gx + m * gravity[0]
    fy = gy + m * gravity[1]
    fz = gz + m * gravity[2]
    e_kin = 0.5 * m * (mx * mx + my * my + mz * mz)
    e_pot = -m * (gravity[0] * member_before[q, 6] + gravity[1] * member_before[q, 7]
                  + gravity[2] * member_before[q, 8])
    w_damp = ((fx - m * (velocity[k, 0] - v0x) / dt) * mx + (fy - m * (velocity[k, 1] - v0y) / dt) * my
              + (fz - m * (velocity[k, 2] - v0z) / dt) * mz) * dt
    w0x = member_before[q, 3]
    w0y = member_before[q, 4]
    w0z = member_before[q, 5]
    ax = 0.5 * (w0x + angular_velocity[k, 0])
    ay = 0.5 * (w0y + angular_velocity[k, 1])
    az = 0.5 * (w0z + angular_velocity[k, 2])
    e_kin += 0.5 * i_k * (ax * ax + ay * ay + az * az)
    w_damp += ((hx - i_k * (angular_velocity[k, 0] - w0x) / dt) * ax
               + (hy - i_k * (angular_velocity[k, 1] - w0y) / dt) * ay
               + (hz - i_k * (angular_velocity[k, 2] - w0z) / dt) * az) * dt
    w_ext = 0.0
    if has_external:
        w_ext = (external_force[k, 0] * mx + external_force[k, 1] * my + external_force[k, 2] * mz
                 + external_torque[k, 0] * ax + external_torque[k, 1] * ay + external_torque[k, 2] * az) * dt
    ebuf[0, 0] -= e_kin
    ebuf[0, 1] -= e_pot
    ebuf[0, 2] -= w_damp
    ebuf[0, 3] -= w_ext


@njit(**JIT)
def integrate_clumps(clump_position, clump_velocity, clump_momentum, clump_angular_velocity,
                     clump_orientation, clump_mass, clump_inertia, clump_force, clump_torque,
                     member_start, members, member_offset, member_orientation,
                     position, velocity, angular_velocity, orientation, force, torque,
                     external_force, external_torque, has_external, reference, gravity, damping, dt,
                     track_energy, mass, inertia, member_before, ebuf):
    r"""Advance every clump by ``dt`` and place its members; returns the largest squared
    displacement of a member from ``reference``.

    Energy (``track_energy``): ``member_before`` ``(m, 9)`` holds each member's
    velocity, angular velocity and position before the leapfrog call; the
    leapfrog's kinetic, gravitational, damping and external-work terms of the
    members (computed as for free spheres) are taken out of row 0 of ``ebuf``
    (the integrator's ``(n_chunks, 5)`` buffer) and the clump's own are added:
    :math:`\tfrac12 M |v^{mid}|^2 + \tfrac12 \omega_b^n\cdot I\omega_b^n`,
    :math:`-M g\cdot c^n`, the work of local damping
    :math:`(F - F_d)\cdot v^{mid}dt + (T - T_d)\cdot\omega^n dt` and of the external
    terms :math:`F_{ext}\cdot v^{mid}dt + T_{ext}\cdot\omega^n dt` (about the centre).

    Call after :func:`~dem_core.kernels.integrate.leapfrog`, which has written the
    members' contact force and torque sums of this step to ``force, torque``
    (and moved the members as free spheres: their state is overwritten here).
    ``clump_force, clump_torque`` receive the contact + external resultant
    (without gravity) about the centre. Local damping acts on each component
    of the force (with the velocity) and of the torque (with ``omega``), as in
    YADE. ``member_orientation`` is the orientation of each member relative to
    its clump's body frame.
    """
    dmax = 0.0
    for c in range(clump_mass.shape[0]):
        qw = clump_orientation[c, 0]
        qx = clump_orientation[c, 1]
        qy = clump_orientation[c, 2]
        qz = clump_orientation[c, 3]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        # external resultant and torque about the centre (energy only)
        ex = 0.0
        ey = 0.0
        ez = 0.0
        etx = 0.0
        ety = 0.0
        etz = 0.0
        for q in range(member_start[c], member_start[c + 1]):
            k = members[q]
            rx, ry, rz = quaternion_rotate(qw, qx, qy, qz, member_offset[q, 0], member_offset[q, 1],
                                           member_offset[q, 2])
            gx = force[k, 0]
            gy = force[k, 1]
            gz = force[k, 2]
            hx = torque[k, 0]
            hy = torque[k, 1]
            hz = torque[k, 2]
            if has_external:
                gx += external_force[k, 0]
                gy += external_force[k, 1]
                gz += external_force[k, 2]
                hx += external_torque[k, 0]
                hy += external_torque[k, 1]
                hz += external_torque[k, 2]
            if track_energy:
                _remove_free_sphere_energy(k, q, gx, gy, gz, hx, hy, hz, velocity, angular_velocity,
                                           external_force, external_torque, has_external, member_before,
                                           gravity, mass[k], inertia[k], dt, ebuf)
                if has_external:
                    ux = external_force[k, 0]
                    uy = external_force[k, 1]
                    uz = external_force[k, 2]
                    ex += ux
                    ey += uy
                    ez += uz
                    etx += ry * uz - rz * uy + external_torque[k, 0]
                    ety += rz * ux - rx * uz + external_torque[k, 1]
                    etz += rx * uy - ry * ux + external_torque[k, 2]
            fx += gx
            fy += gy
            fz += gz
            tx += ry * gz - rz * gy + hx
            ty += rz * gx - rx * gz + hy
            tz += rx * gy - ry * gx + hz
        clump_force[c, 0] = fx
        clump_force[c, 1] = fy
        clump_force[c, 2] = fz
        clump_torque[c, 0] = tx
        clump_torque[c, 1] = ty
        clump_torque[c, 2] = tz
        m = clump_mass[c]
        fx += m * gravity[0]
        fy += m * gravity[1]
        fz += m * gravity[2]
        # translation (local damping with the predicted mid-step velocity, as leapfrog)
        vx = clump_velocity[c, 0]
        vy = clump_velocity[c, 1]
        vz = clump_velocity[c, 2]
        ux0 = vx
        uy0 = vy
        uz0 = vz
        fx0 = fx
        fy0 = fy
        fz0 = fz
        px0 = clump_position[c, 0]
        py0 = clump_position[c, 1]
        pz0 = clump_position[c, 2]
        fx = _damped(fx, vx + 0.5 * dt * fx / m, damping)
        fy = _damped(fy, vy + 0.5 * dt * fy / m, damping)
        fz = _damped(fz, vz + 0.5 * dt * fz / m, damping)
        vx += dt * fx / m
        vy += dt * fy / m
        vz += dt * fz / m
        clump_velocity[c, 0] = vx
        clump_velocity[c, 1] = vy
        clump_velocity[c, 2] = vz
        cx = clump_position[c, 0] + dt * vx
        cy = clump_position[c, 1] + dt * vy
        cz = clump_position[c, 2] + dt * vz
        clump_position[c, 0] = cx
        clump_position[c, 1] = cy
        clump_position[c, 2] = cz
        # rotation: damping with the current angular velocity
        i1 = clump_inertia[c, 0]
        i2 = clump_inertia[c, 1]
        i3 = clump_inertia[c, 2]
        tx0 = tx
        ty0 = ty
        tz0 = tz
        tx = _damped(tx, clump_angular_velocity[c, 0], damping)
        ty = _damped(ty, clump_angular_velocity[c, 1], damping)
        tz = _damped(tz, clump_angular_velocity[c, 2], damping)
        lx = clump_momentum[c, 0]
        ly = clump_momentum[c, 1]
        lz = clump_momentum[c, 2]
        bx, by, bz = _conj_rotate(qw, qx, qy, qz, lx + 0.5 * dt * tx, ly + 0.5 * dt * ty, lz + 0.5 * dt * tz)
        if track_energy:
            # kinetic energy at t: mid-step translation, rotation from L^n; work of damping, external terms
            mvx = 0.5 * (ux0 + vx)
            mvy = 0.5 * (uy0 + vy)
            mvz = 0.5 * (uz0 + vz)
            onx, ony, onz = quaternion_rotate(qw, qx, qy, qz, bx / i1, by / i2, bz / i3)
            ebuf[0, 0] += 0.5 * m * (mvx * mvx + mvy * mvy + mvz * mvz) + 0.5 * (bx * bx / i1 + by * by / i2
                                                                                 + bz * bz / i3)
            ebuf[0, 1] -= m * (gravity[0] * px0 + gravity[1] * py0 + gravity[2] * pz0)
            ebuf[0, 2] += ((fx0 - fx) * mvx + (fy0 - fy) * mvy + (fz0 - fz) * mvz
                           + (tx0 - tx) * onx + (ty0 - ty) * ony + (tz0 - tz) * onz) * dt
            ebuf[0, 3] += (ex * mvx + ey * mvy + ez * mvz + etx * onx + ety * ony + etz * onz) * dt
        hw, hx_, hy_, hz_ = _turn_body(qw, qx, qy, qz, bx / i1, by / i2, bz / i3, 0.5 * dt)
        lx += dt * tx
        ly += dt * ty
        lz += dt * tz
        clump_momentum[c, 0] = lx
        clump_momentum[c, 1] = ly
        clump_momentum[c, 2] = lz
        bx, by, bz = _conj_rotate(hw, hx_, hy_, hz_, lx, ly, lz)
        obx = bx / i1
        oby = by / i2
        obz = bz / i3
        wx, wy, wz = quaternion_rotate(hw, hx_, hy_, hz_, obx, oby, obz)
        clump_angular_velocity[c, 0] = wx
        clump_angular_velocity[c, 1] = wy
        clump_angular_velocity[c, 2] = wz
        qw, qx, qy, qz = _turn_body(qw, qx, qy, qz, obx, oby, obz, dt)
        clump_orientation[c, 0] = qw
        clump_orientation[c, 1] = qx
        clump_orientation[c, 2] = qy
        clump_orientation[c, 3] = qz
        # members
        for q in range(member_start[c], member_start[c + 1]):
            k = members[q]
            rx, ry, rz = quaternion_rotate(qw, qx, qy, qz, member_offset[q, 0], member_offset[q, 1],
                                           member_offset[q, 2])
            x = cx + rx
            y = cy + ry
            z = cz + rz
            position[k, 0] = x
            position[k, 1] = y
            position[k, 2] = z
            velocity[k, 0] = vx + wy * rz - wz * ry
            velocity[k, 1] = vy + wz * rx - wx * rz
            velocity[k, 2] = vz + wx * ry - wy * rx
            angular_velocity[k, 0] = wx
            angular_velocity[k, 1] = wy
            angular_velocity[k, 2] = wz
            # member orientation = q (x) q_member
            pw = member_orientation[q, 0]
            px = member_orientation[q, 1]
            py = member_orientation[q, 2]
            pz = member_orientation[q, 3]
            orientation[k, 0] = qw * pw - qx * px - qy * py - qz * pz
            orientation[k, 1] = qw * px + qx * pw + qy * pz - qz * py
            orientation[k, 2] = qw * py - qx * pz + qy * pw + qz * px
            orientation[k, 3] = qw * pz + qx * py - qy * px + qz * pw
            dx = x - reference[k, 0]
            dy = y - reference[k, 1]
            dz = z - reference[k, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > dmax:
                dmax = d2
            elif d2 != d2:      # NaN: infinite, as in leapfrog
                dmax = math.inf
    return dmax
