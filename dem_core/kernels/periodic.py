r"""Kernels of the deformable periodic cell: broad phase with image shifts, contact
forces across the boundary, affine motion and the in-kernel stress servo.

Geometry
--------
The cell is the parallelepiped spanned by the columns of the cell matrix ``H``
(``x = H s``, ``s`` the reduced coordinates). Bodies are never wrapped: a
contact joins sphere ``i`` and the periodic image of sphere ``j`` shifted by the
integer cell vector ``S`` (``pair_shift``), with branch vector

.. math:: l = x_j + H S - x_i .

``S`` is fixed for the life of a contact, so a sphere that leaves the cell keeps
its contacts (its position simply runs on). The velocity stored for a sphere is
its *fluctuation* :math:`\tilde v` about the homogeneous field :math:`L x`
(``L`` the velocity gradient), so the relative velocity at a contact is
:math:`\tilde v_j - \tilde v_i + L\,l` plus the spin terms.

Time step (``advance_periodic``), with :math:`A = (I - \tfrac{dt}2 L)^{-1}(I + \tfrac{dt}2 L)`
(Cayley/midpoint increment: second order, exactly orthogonal for a pure spin)::

    forces at x^t (and per-thread sums of f (x) l and of the servo stiffness)
    servo: L_ab of stress-controlled components from sigma_ab (see below)
    x <- A x,  reference <- A reference,  H <- A H           (affine part)
    leapfrog: v~ += dt F/m (local damping on v~), x += dt v~ (fluctuation)
    rebuild when 2 max|x - reference| + |A_tot - I|_F (2 r_max + margin) > margin

with :math:`A_{tot} = H H_{ref}^{-1}` since the last rebuild (the affine change of
the distance of two spheres at most :math:`|A_{tot}-I|` times their distance).
The fluctuation obeys :math:`m\,d\tilde v/dt = F` (the fictitious terms of the
deforming frame, of order :math:`m L \tilde v`, are dropped, as in YADE's
``NewtonIntegrator`` with ``Cell.homoDeform``), valid for quasi-static strain rates.

Broad phase
-----------
Reduced coordinates are wrapped into :math:`[0, 1)^3`; the cell is cut into
``dims[a]`` slabs along each reduced axis so that every slab is at least
``2 r_max + margin`` thick (perpendicular width ``det H / |h_b x h_c| / dims[a]``),
and the 27 neighbouring cells are scanned with periodic wrap of the cell index,
the wrap count giving the image shift. This is complete for any sheared cell
and any ``dims >= 1`` provided no sphere can touch its own image (checked by
the caller). Rows are sorted by ``(j, S)`` for the history merge.

Stress servo (PeriTriaxController-like)
---------------------------------------
Components with ``control[a, b] = 1`` follow a target stress: with the contact
stress :math:`\sigma` (tension positive) and the affine stiffness estimate

.. math:: K_{ab} = \frac1V\sum_c |l|^2 \big(k_n n_a^2 n_b^2 + k_t n_b^2 (1 - n_a^2)\big)

(:math:`d\sigma_{ab}/dL_{ab}\,dt` of an affine motion; an upper bound of the real
stiffness, so the servo does not overshoot for ``gain <= 1``), the velocity gradient is

.. math:: L_{ab} = \operatorname{clip}\big(g\,(\sigma^*_{ab} - \sigma_{ab}) / (K_{ab}\,dt + C_{ab}),\ \pm\dot\varepsilon_{max}\big),

with :math:`C_{ab}` the same sum with the dashpot coefficients :math:`c_n, c_t`
instead of :math:`k_n, k_t` (Hertz–Mindlin with restitution < 1, viscoelastic
law): a dashpot answers a strain *rate* at once, so without :math:`C` the servo
would overshoot every step where :math:`c/(k\,dt) > 1/g`.

Other components keep the prescribed ``L_ab``. The stiffness sums are
re-evaluated every :data:`STIFFNESS_EVERY` steps (and at the first step of each
compiled call), the stress every step.
"""
from __future__ import annotations

import math

import numpy as np

from coupling._jit import JIT, JIT_PARALLEL, JIT_VECTOR, kernel, njit, prange
from .contact_laws import law_dashpots, law_stiffness
from .forces import (BLOCK, BLOCK_COLUMNS, NO_PREDICTED, _D2, _DX, _DY, _DZ, _FX, _FY, _FZ, _MI, _MJ,
                     _P0, _RI, _RJ, _gather_block, _law_block, _scatter_block, fill_uniform_parameters,
                     forget_parameters, touching_pair, uniform_material)
from .integrate import leapfrog
from .neighbors import sort_into_cells

#: columns of the per-thread accumulator ``acc``: 9 of sum f (x) l (row major), 9 of the stiffness
#: sums K, 9 of the dashpot sums C (generic kernel only)
N_ACC = 27
#: steps between two evaluations of the servo stiffness sums (it changes slowly); the stress every step
STIFFNESS_EVERY = 10


# ------------------------------------------------------------------------ broad phase
@njit(**JIT)
def bin_periodic(position, h_inv, dims, period, cell_of, cell_start, cell_items, reduced):
    """Wrap reduced coordinates, record the period ``floor(s)`` and counting-sort into cells."""
    n = position.shape[0]
    n_cells = dims[0] * dims[1] * dims[2]
    cell_start[:] = 0
    for i in range(n):
        c = 0
        for a in (2, 1, 0):
            s = h_inv[a, 0] * position[i, 0] + h_inv[a, 1] * position[i, 1] + h_inv[a, 2] * position[i, 2]
            p = math.floor(s)
            w = s - p
            if w >= 1.0:  # round-off of s - floor(s)
                w -= 1.0
                p += 1.0
            period[i, a] = int(p)
            reduced[i, a] = w
            ca = min(int(w * dims[a]), dims[a] - 1)
            c = c * dims[a] + ca if a != 2 else ca
        cell_of[i] = c
        cell_start[c + 1] += 1
    sort_into_cells(cell_of, cell_start, cell_items, n_cells)


@njit(**JIT)
def _key_less(ja, a0, a1, a2, jb, b0, b1, b2):
    if ja != jb:
        return ja < jb
    if a0 != b0:
        return a0 < b0
    if a1 != b1:
        return a1 < b1
    return a2 < b2


@njit(**JIT)
def _wrap(c, n):
    """Cell index ``c`` of a neighbour, wrapped into ``0..n-1``, and the image offset (-1, 0, 1)."""
    if c < 0:
        return c + n, -1
    if c >= n:
        return c - n, 1
    return c, 0


@njit(**JIT_PARALLEL)
def scan_periodic_pairs(reduced, period, radius, group_mask, margin, h, dims, cell_start, cell_items,
                        counts, start, out_j, out_shift):
    """Count (``out_j`` empty) or fill the candidates ``(j > i, S)`` of every ``i``; rows sorted by ``(j, S)``."""
    n = reduced.shape[0]
    fill = out_j.shape[0] > 0
    nx = dims[0]
    ny = dims[1]
    nz = dims[2]
    for i in prange(n):
        ri = radius[i] + margin
        gi = group_mask[i]
        cx = min(int(reduced[i, 0] * nx), nx - 1)
        cy = min(int(reduced[i, 1] * ny), ny - 1)
        cz = min(int(reduced[i, 2] * nz), nz - 1)
        c_count = 0
        base = start[i] if fill else 0
        for oz in range(-1, 2):
            z, gz = _wrap(cz + oz, nz)
            for oy in range(-1, 2):
                y, gy = _wrap(cy + oy, ny)
                for ox in range(-1, 2):
                    x, gx = _wrap(cx + ox, nx)
                    c = (z * ny + y) * nx + x
                    for q in range(cell_start[c], cell_start[c + 1]):
                        j = cell_items[q]
                        if j <= i or (gi & group_mask[j]) == 0:
                            continue
                        s0 = reduced[j, 0] - reduced[i, 0] + gx
                        s1 = reduced[j, 1] - reduced[i, 1] + gy
                        s2 = reduced[j, 2] - reduced[i, 2] + gz
                        dx = h[0, 0] * s0 + h[0, 1] * s1 + h[0, 2] * s2
                        dy = h[1, 0] * s0 + h[1, 1] * s1 + h[1, 2] * s2
                        dz = h[2, 0] * s0 + h[2, 1] * s1 + h[2, 2] * s2
                        rr = ri + radius[j]
                        if dx * dx + dy * dy + dz * dz < rr * rr:
                            if fill:
                                k = base + c_count
                                out_j[k] = j
                                out_shift[k, 0] = gx + period[i, 0] - period[j, 0]
                                out_shift[k, 1] = gy + period[i, 1] - period[j, 1]
                                out_shift[k, 2] = gz + period[i, 2] - period[j, 2]
                            c_count += 1
        if fill:
            for a in range(base + 1, base + c_count):
                v = out_j[a]
                v0 = out_shift[a, 0]
                v1 = out_shift[a, 1]
                v2 = out_shift[a, 2]
                b = a - 1
                while b >= base and _key_less(v, v0, v1, v2, out_j[b], out_shift[b, 0], out_shift[b, 1],
                                              out_shift[b, 2]):
                    out_j[b + 1] = out_j[b]
                    out_shift[b + 1, 0] = out_shift[b, 0]
                    out_shift[b + 1, 1] = out_shift[b, 1]
                    out_shift[b + 1, 2] = out_shift[b, 2]
                    b -= 1
                out_j[b + 1] = v
                out_shift[b + 1, 0] = v0
                out_shift[b + 1, 1] = v1
                out_shift[b + 1, 2] = v2
        else:
            counts[i] = c_count


@njit(**JIT_PARALLEL)
def transfer_history_periodic(old_start, old_j, old_shift, old_a, old_b, old_c,
                              new_start, new_j, new_shift, new_a, new_b, new_c):
    """Copy the rows of ``(i, j, S)`` present in both lists (rows sorted by ``(j, S)``)."""
    n = new_start.shape[0] - 1
    copy_b = old_b.shape[0] > 0 and new_b.shape[0] > 0
    for i in prange(n):
        p = old_start[i]
        pe = old_start[i + 1]
        for q in range(new_start[i], new_start[i + 1]):
            j = new_j[q]
            s0 = new_shift[q, 0]
            s1 = new_shift[q, 1]
            s2 = new_shift[q, 2]
            while p < pe and _key_less(old_j[p], old_shift[p, 0], old_shift[p, 1], old_shift[p, 2], j, s0, s1, s2):
                p += 1
            same = (p < pe and old_j[p] == j and old_shift[p, 0] == s0 and old_shift[p, 1] == s1
                    and old_shift[p, 2] == s2)
            for d in range(3):
                new_a[q, d] = old_a[p, d] if same else 0.0
                new_c[q, d] = old_c[p, d] if same else 0.0
                if copy_b:
                    new_b[q, d] = old_b[p, d] if same else 0.0


# ------------------------------------------------------------------------ forces
@njit(**JIT_VECTOR)
def _stress_block(m, s, acc):
    """Add ``f (x) l`` of scratch rows ``0..m-1`` to ``acc[0:9]``."""
    a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
    for r in range(m):
        lx = s[_DX * BLOCK + r]
        ly = s[_DY * BLOCK + r]
        lz = s[_DZ * BLOCK + r]
        fx = s[_FX * BLOCK + r]
        fy = s[_FY * BLOCK + r]
        fz = s[_FZ * BLOCK + r]
        a00 += fx * lx
        a01 += fx * ly
        a02 += fx * lz
        a10 += fy * lx
        a11 += fy * ly
        a12 += fy * lz
        a20 += fz * lx
        a21 += fz * ly
        a22 += fz * lz
    acc[0] += a00
    acc[1] += a01
    acc[2] += a02
    acc[3] += a10
    acc[4] += a11
    acc[5] += a12
    acc[6] += a20
    acc[7] += a21
    acc[8] += a22


@kernel(**JIT_VECTOR)
def _stiffness_block(laws, m, s, acc):
    """Add the servo stiffness sums of scratch rows ``0..m-1`` to ``acc[9:18]``
    (``kn, kt`` from ``laws.stiffness0``)."""
    k00 = k01 = k02 = k10 = k11 = k12 = k20 = k21 = k22 = 0.0
    for r in range(m):
        lx = s[_DX * BLOCK + r]
        ly = s[_DY * BLOCK + r]
        lz = s[_DZ * BLOCK + r]
        ri = s[_RI * BLOCK + r]
        rj = s[_RJ * BLOCK + r]
        d2 = s[_D2 * BLOCK + r]
        mi = s[_MI * BLOCK + r]
        mj = s[_MJ * BLOCK + r]
        delta = ri + rj - math.sqrt(d2)
        kn, kt, _ = laws.stiffness0(s, _P0 * BLOCK + r, BLOCK, delta, ri, rj, ri * rj / (ri + rj),
                                    mi * mj / (mi + mj))
        inv = 1.0 / d2
        x2 = lx * lx * inv
        y2 = ly * ly * inv
        z2 = lz * lz * inv
        # |l|^2 (kn na^2 nb^2 + kt nb^2 (1 - na^2))
        k00 += d2 * (kn * x2 * x2 + kt * x2 * (1.0 - x2))
        k01 += d2 * (kn * x2 * y2 + kt * y2 * (1.0 - x2))
        k02 += d2 * (kn * x2 * z2 + kt * z2 * (1.0 - x2))
        k10 += d2 * (kn * y2 * x2 + kt * x2 * (1.0 - y2))
        k11 += d2 * (kn * y2 * y2 + kt * y2 * (1.0 - y2))
        k12 += d2 * (kn * y2 * z2 + kt * z2 * (1.0 - y2))
        k20 += d2 * (kn * z2 * x2 + kt * x2 * (1.0 - z2))
        k21 += d2 * (kn * z2 * y2 + kt * y2 * (1.0 - z2))
        k22 += d2 * (kn * z2 * z2 + kt * z2 * (1.0 - z2))
    acc[9] += k00
    acc[10] += k01
    acc[11] += k02
    acc[12] += k10
    acc[13] += k11
    acc[14] += k12
    acc[15] += k20
    acc[16] += k21
    acc[17] += k22


@kernel(**JIT_PARALLEL)
def periodic_block_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                           pair_i, pair_j, pair_shift, h, vel_grad, shear, pair_force, dt,
                           fbuf, tbuf, scratch, selected, acc, stiffness):
    """One block law (slot 0), no rolling, no dashpots: blocks of gather (with shifts) /
    vectorized law (:func:`~dem_core.kernels.forces._law_block`) / scatter, plus the ``acc``
    sums (the stiffness columns only when ``stiffness``)."""
    n_threads = fbuf.shape[0]
    n_pairs = pair_i.shape[0]
    chunk = (n_pairs + n_threads - 1) // n_threads
    uniform, m0 = uniform_material(material)
    for t in prange(n_threads):
        k0 = t * chunk
        k1 = min(n_pairs, k0 + chunk)
        s = scratch[t]
        sel = selected[t]
        for c in range(N_ACC if stiffness else 9):
            acc[t, c] = 0.0
        if uniform:
            fill_uniform_parameters(s, table, m0, BLOCK_COLUMNS)
        else:
            forget_parameters(s)
        sparse = False
        for b0 in range(k0, k1, BLOCK):
            b1 = min(k1, b0 + BLOCK)
            m, q = _gather_block(b0, b1, position, velocity, angular_velocity, radius, mass, material, table,
                                 BLOCK_COLUMNS, pair_i, pair_j, True, pair_shift, h, vel_grad, shear,
                                 pair_force, uniform, sparse, False, NO_PREDICTED, s, sel)
            _law_block(laws, m, dt, False, s)
            _stress_block(m, s, acc[t])
            if stiffness:
                _stiffness_block(laws, m, s, acc[t])
            _scatter_block(m, q, t, pair_i, pair_j, shear, pair_force, fbuf, tbuf, s, sel)
            sparse = 8 * m < b1 - b0


@kernel(**JIT_PARALLEL)
def periodic_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                    pair_i, pair_j, pair_shift, h, vel_grad, shear, rolling, pair_force, use_rolling, dt,
                    fbuf, tbuf, predict, force, torque, inertia, blocked, gravity, acc, stiffness):
    """Any contact law (:func:`~dem_core.kernels.contact_laws.law_force`), rolling resistance
    and dashpots (normal: predicted velocity), as :func:`~dem_core.kernels.forces.sphere_sphere_forces`
    but across periodic images; fills ``acc`` (stiffness from ``fn/delta`` and ``ks``)."""
    n_threads = fbuf.shape[0]
    n_pairs = pair_i.shape[0]
    chunk = (n_pairs + n_threads - 1) // n_threads
    for t in prange(n_threads):
        for c in range(N_ACC if stiffness else 9):
            acc[t, c] = 0.0
        k0 = t * chunk
        k1 = min(n_pairs, k0 + chunk)
        for k in range(k0, k1):
            i = pair_i[k]
            j = pair_j[k]
            a = float(pair_shift[k, 0])
            b = float(pair_shift[k, 1])
            c = float(pair_shift[k, 2])
            dx = position[j, 0] - position[i, 0] + h[0, 0] * a + h[0, 1] * b + h[0, 2] * c
            dy = position[j, 1] - position[i, 1] + h[1, 0] * a + h[1, 1] * b + h[1, 2] * c
            dz = position[j, 2] - position[i, 2] + h[2, 0] * a + h[2, 1] * b + h[2, 2] * c
            d2 = dx * dx + dy * dy + dz * dz
            ri = radius[i]
            rj = radius[j]
            rs = ri + rj
            if d2 >= rs * rs or d2 == 0.0:
                for d in range(3):
                    shear[k, d] = 0.0
                    pair_force[k, d] = 0.0
                    if use_rolling:
                        rolling[k, d] = 0.0
                continue
            lvx = vel_grad[0, 0] * dx + vel_grad[0, 1] * dy + vel_grad[0, 2] * dz
            lvy = vel_grad[1, 0] * dx + vel_grad[1, 1] * dy + vel_grad[1, 2] * dz
            lvz = vel_grad[2, 0] * dx + vel_grad[2, 1] * dy + vel_grad[2, 2] * dz
            (fx, fy, fz, fn, ks, nx, ny, nz, delta, _, _, _, _) = touching_pair(
                laws, k, i, j, t, dx, dy, dz, d2, lvx, lvy, lvz, velocity, angular_velocity, radius, mass,
                material, table, shear, rolling, pair_force, use_rolling, dt, fbuf, tbuf, predict,
                force, torque, inertia, blocked, gravity)
            acc[t, 0] += fx * dx
            acc[t, 1] += fx * dy
            acc[t, 2] += fx * dz
            acc[t, 3] += fy * dx
            acc[t, 4] += fy * dy
            acc[t, 5] += fy * dz
            acc[t, 6] += fz * dx
            acc[t, 7] += fz * dy
            acc[t, 8] += fz * dz
            if stiffness:
                kn = fn / delta if delta > 0.0 else 0.0
                mi = mass[i]
                mj = mass[j]
                p = table[material[i], material[j]]
                r_eff = ri * rj / rs
                m_eff = mi * mj / (mi + mj)
                k_tangent, _, _ = law_stiffness(laws, p, delta, ri, rj, r_eff, m_eff)
                cn, ct = law_dashpots(laws, p, delta, k_tangent, ks, r_eff, m_eff)
                n2 = (nx * nx, ny * ny, nz * nz)
                for u in range(3):
                    for w in range(3):
                        acc[t, 9 + 3 * u + w] += d2 * (kn * n2[u] * n2[w] + ks * n2[w] * (1.0 - n2[u]))
                        acc[t, 18 + 3 * u + w] += d2 * (cn * n2[u] * n2[w] + ct * n2[w] * (1.0 - n2[u]))


@njit(**JIT)
def branch_vectors(position, pair_i, pair_j, pair_shift, h, out):
    """``out[k] = x_j + H S_k - x_i`` for every candidate pair (no temporaries)."""
    for k in range(pair_i.shape[0]):
        i = pair_i[k]
        j = pair_j[k]
        a = float(pair_shift[k, 0])
        b = float(pair_shift[k, 1])
        c = float(pair_shift[k, 2])
        for d in range(3):
            out[k, d] = position[j, d] - position[i, d] + h[d, 0] * a + h[d, 1] * b + h[d, 2] * c


# ------------------------------------------------------------------------ motion
@njit(**JIT)
def cayley_increment(vel_grad, dt, out):
    """``out = (I - dt/2 L)^{-1} (I + dt/2 L)``."""
    m = np.empty((3, 3))
    p = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            e = 1.0 if a == b else 0.0
            m[a, b] = e - 0.5 * dt * vel_grad[a, b]
            p[a, b] = e + 0.5 * dt * vel_grad[a, b]
    det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
           - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
           + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
    inv = np.empty((3, 3))
    inv[0, 0] = (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) / det
    inv[0, 1] = (m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) / det
    inv[0, 2] = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) / det
    inv[1, 0] = (m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]) / det
    inv[1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) / det
    inv[1, 2] = (m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) / det
    inv[2, 0] = (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]) / det
    inv[2, 1] = (m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) / det
    inv[2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) / det
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += inv[a, c] * p[c, b]
            out[a, b] = s


#: below this many spheres the affine map runs serially (a parallel region costs more than it saves)
AFFINE_PARALLEL_MIN = 32768


@njit(**JIT)
def _affine_rows(position, reference, amat, i0, i1):
    for i in range(i0, i1):
        x = position[i, 0]
        y = position[i, 1]
        z = position[i, 2]
        position[i, 0] = amat[0, 0] * x + amat[0, 1] * y + amat[0, 2] * z
        position[i, 1] = amat[1, 0] * x + amat[1, 1] * y + amat[1, 2] * z
        position[i, 2] = amat[2, 0] * x + amat[2, 1] * y + amat[2, 2] * z
        x = reference[i, 0]
        y = reference[i, 1]
        z = reference[i, 2]
        reference[i, 0] = amat[0, 0] * x + amat[0, 1] * y + amat[0, 2] * z
        reference[i, 1] = amat[1, 0] * x + amat[1, 1] * y + amat[1, 2] * z
        reference[i, 2] = amat[2, 0] * x + amat[2, 1] * y + amat[2, 2] * z


@njit(**JIT_PARALLEL)
def _affine_parallel(position, reference, amat, n_chunks):
    n = position.shape[0]
    chunk = (n + n_chunks - 1) // n_chunks
    for t in prange(n_chunks):
        _affine_rows(position, reference, amat, t * chunk, min(n, (t + 1) * chunk))


@njit(**JIT)
def affine_map(position, reference, amat, n_chunks):
    """``x <- A x`` and ``reference <- A reference`` for every sphere (in parallel chunks
    from :data:`AFFINE_PARALLEL_MIN` spheres on)."""
    n = position.shape[0]
    if n_chunks > 1 and n >= AFFINE_PARALLEL_MIN:
        _affine_parallel(position, reference, amat, n_chunks)
    else:
        _affine_rows(position, reference, amat, 0, n)


@njit(**JIT)
def _det3(h):
    return (h[0, 0] * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1])
            - h[0, 1] * (h[1, 0] * h[2, 2] - h[1, 2] * h[2, 0])
            + h[0, 2] * (h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0]))


@kernel(**JIT)
def advance_periodic(laws, n_steps, bodies, pairs, cell, settings, work):
    """Advance up to ``n_steps`` periodic steps; returns ``(steps_done, needs_rebuild)``.

    The state in the containers of :mod:`~dem_core.kernels.containers` (``walls``,
    bonds, facets and clumps do not exist in a cell; ``settings.track_energy`` is
    not read). ``cell.h`` (cell matrix) and ``cell.vel_grad`` are updated in place
    (the servo writes the stress-controlled components of ``vel_grad``);
    ``cell.sums[0:9]`` receives the contact stress sum ``sum f (x) l`` of the last
    step, ``sums[9:18]`` the stiffness and ``sums[18:27]`` the dashpot sums (none
    divided by the volume). ``settings.clock = [time, step_count]``.
    """
    (position, velocity, angular_velocity, orientation, force, torque, external_force, external_torque,
     prescribed_velocity, radius, mass, inertia, material, blocked) = bodies
    table, pair_i, pair_j, shear, rolling, pair_force = pairs
    pair_shift, h, h_ref_inv, vel_grad, control, target, gain, max_rate, r_max, acc, sums = cell
    dt, gravity, damping, margin, use_rolling, has_external, _, predict, fast, clock = settings
    fbuf, tbuf, _, _, ei, disp2, _, scratch, selected, reference, _ = work
    amat = np.empty((3, 3))
    atot = np.empty((3, 3))
    n_chunks = disp2.shape[0]
    any_control = False
    for a in range(3):
        for b in range(3):
            if control[a, b]:
                any_control = True
    for k in range(n_steps):
        stiff = any_control and (k % STIFFNESS_EVERY == 0)
        if fast:
            periodic_block_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                                  pair_i, pair_j, pair_shift, h, vel_grad, shear, pair_force, dt,
                                  fbuf, tbuf, scratch, selected, acc, stiff)
        else:
            periodic_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                            pair_i, pair_j, pair_shift, h, vel_grad, shear, rolling, pair_force, use_rolling,
                            dt, fbuf, tbuf, predict, force, torque, inertia, blocked, gravity, acc, stiff)
        for c in range(N_ACC if stiff else 9):
            s = 0.0
            for t in range(acc.shape[0]):
                s += acc[t, c]
            sums[c] = s
        if any_control:
            vol = _det3(h)
            for a in range(3):
                for b in range(3):
                    if control[a, b]:
                        sig = sums[3 * a + b] / vol
                        kk = sums[9 + 3 * a + b] / vol * dt + sums[18 + 3 * a + b] / vol
                        err = target[a, b] - sig
                        if kk > 0.0:
                            rate = gain * err / kk
                        else:
                            rate = max_rate if err > 0.0 else -max_rate
                        vel_grad[a, b] = min(max(rate, -max_rate), max_rate)
        cayley_increment(vel_grad, dt, amat)
        affine_map(position, reference, amat, n_chunks)
        for a in range(3):
            c0 = amat[a, 0] * h[0, 0] + amat[a, 1] * h[1, 0] + amat[a, 2] * h[2, 0]
            c1 = amat[a, 0] * h[0, 1] + amat[a, 1] * h[1, 1] + amat[a, 2] * h[2, 1]
            c2 = amat[a, 0] * h[0, 2] + amat[a, 1] * h[1, 2] + amat[a, 2] * h[2, 2]
            atot[a, 0] = c0
            atot[a, 1] = c1
            atot[a, 2] = c2
        for a in range(3):
            for b in range(3):
                h[a, b] = atot[a, b]
        leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
                 external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
                 gravity, damping, dt, reference, has_external, False, disp2, ei)
        clock[0] += dt
        clock[1] += 1.0
        dmax = 0.0
        for t in range(n_chunks):
            dmax = max(dmax, disp2[t])
        # |H H_ref^-1 - I|_F
        dev = 0.0
        for a in range(3):
            for b in range(3):
                v = h[a, 0] * h_ref_inv[0, b] + h[a, 1] * h_ref_inv[1, b] + h[a, 2] * h_ref_inv[2, b]
                v -= 1.0 if a == b else 0.0
                dev += v * v
        # not <=: a NaN cell or position (disp2 inf, see leapfrog) asks for a rebuild too
        if not 2.0 * math.sqrt(dmax) + math.sqrt(dev) * (2.0 * r_max + margin) <= margin:
            return k + 1, True
    return n_steps, False


@kernel(**JIT)
def force_pass(laws, bodies, pairs, cell, settings, work):
    """One force evaluation without motion (affine probes); buffers are zeroed afterwards
    (containers as :func:`advance_periodic`)."""
    b, p, w = bodies, pairs, work
    if settings.fast:
        periodic_block_forces(laws, b.position, b.velocity, b.angular_velocity, b.radius, b.mass, b.material,
                              p.table,
                              p.pair_i, p.pair_j, cell.pair_shift, cell.h, cell.vel_grad, p.shear, p.pair_force,
                              settings.dt, w.fbuf, w.tbuf, w.scratch, w.selected, cell.acc, True)
    else:
        periodic_forces(laws, b.position, b.velocity, b.angular_velocity, b.radius, b.mass, b.material, p.table,
                        p.pair_i, p.pair_j, cell.pair_shift, cell.h, cell.vel_grad, p.shear, p.rolling, p.pair_force,
                        settings.use_rolling, settings.dt, w.fbuf, w.tbuf, settings.predict, b.force, b.torque,
                        b.inertia, b.blocked, settings.gravity, cell.acc, True)
    acc, sums, fbuf, tbuf = cell.acc, cell.sums, w.fbuf, w.tbuf
    for c in range(N_ACC):
        s = 0.0
        for t in range(acc.shape[0]):
            s += acc[t, c]
        sums[c] = s
    fbuf[:] = 0.0
    tbuf[:] = 0.0


@kernel(**JIT)
def contact_stiffness(laws, table, material, radius, mass, pair_i, pair_j, delta, kn, ks, fel):
    """``kn, ks, fel`` [N/m, N/m, N] of the law of each listed pair at overlap ``delta`` [m]
    (the law's ``stiffness``: tangent normal and tangential stiffness, elastic normal force)."""
    for q in range(pair_i.shape[0]):
        i = pair_i[q]
        j = pair_j[q]
        ri = radius[i]
        rj = radius[j]
        mi = mass[i]
        mj = mass[j]
        kn[q], ks[q], fel[q] = law_stiffness(laws, table[material[i], material[j]], delta[q], ri, rj,
                                              ri * rj / (ri + rj), mi * mj / (mi + mj))
