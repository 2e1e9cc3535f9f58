r"""Numba kernels of the heat network (arrays in, preallocated outputs filled).

Nodes are the particles ``0 .. n_particles-1`` followed by the pores. A
*link* ``(i, j)`` with conductance :math:`G` [W/K] carries
:math:`G (T_j - T_i)` into ``i``; a *throat* ``(a, b)`` with volumetric flux
:math:`q` [m³/s] (positive from ``a`` to ``b``) carries the enthalpy
:math:`\rho_f c_f |q| T_{up}` from its upstream node to the other (first-order
upwind); a node with an external inflow :math:`e > 0` [m³/s] receives
:math:`\rho_f c_f e T_{in}`, one with :math:`e < 0` loses
:math:`\rho_f c_f |e| T_i`. The kernels do not validate: the Python layer
(:mod:`thermal.solver`) does.
"""
import numpy as np
from numba import njit

JIT = dict(cache=True, nogil=True)   # dem_core/_jit.py holds the DEM's; thermal may not import it

PIPE = 0
BATCHELOR_OBRIEN = 1
INTERSECTION = 0
HERTZ = 1


@njit(**JIT)
def contact_conductances(pair_i, pair_j, overlap, radius, conductivity, model, radius_model, out):
    """Fill ``out`` with the contact conductances [W/K] of
    :func:`thermal.conductance.contact_conductance` for each pair (contact radius
    from :func:`thermal.conductance.contact_radius`); ``model``: 0 pipe, 1
    Batchelor--O'Brien; ``radius_model``: 0 intersection, 1 Hertz."""
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        ri = radius[i]
        rj = radius[j]
        delta = overlap[c]
        if delta <= 0.0:
            out[c] = 0.0
            continue
        d = ri + rj - delta
        if radius_model == HERTZ:
            a = np.sqrt(ri * rj / (ri + rj) * delta)
        elif d <= abs(ri - rj):
            a = min(ri, rj)
        else:
            prod = (-d + ri - rj) * (-d - ri + rj) * (-d + ri + rj) * (d + ri + rj)
            a = np.sqrt(max(prod, 0.0)) / (2.0 * d)
        ki = conductivity[i]
        kj = conductivity[j]
        ks = 2.0 * ki * kj / (ki + kj) if ki + kj > 0.0 else 0.0
        if model == PIPE:
            out[c] = ks * np.pi * a * a / max(d, 1e-300)
        else:
            out[c] = 2.0 * ks * a


@njit(**JIT)
def heat_rates(temperature, link_i, link_j, link_g, throat_a, throat_b, throat_q, node_inflow,
               inlet_temperature, rho_c, source, fixed, rate, diagonal, totals):
    r"""Heat rate into every node [W] and the diagonal of the operator [W/K].

    Parameters
    ----------
    temperature : (n,) [K]
    link_i, link_j, link_g : (m,) int64, int64, float64 [W/K]
    throat_a, throat_b, throat_q : (t,) int64, int64, float64 [m³/s]
    node_inflow, inlet_temperature : (n,) [m³/s], [K]
    rho_c : float
        Volumetric heat capacity of the fluid [J/(m³ K)].
    source : (n,) [W]
    fixed : (n,) bool
        Nodes with an imposed temperature (their own rate is still filled).
    rate, diagonal : (n,) outputs
        :math:`\sum_j G_{ij}(T_j - T_i) + \mathrm{advection} + s_i` and
        :math:`\sum_j G_{ij} + \rho c \sum_{out}|q| + \rho c \max(-e, 0)`.
    totals : (4,) output
        Over free nodes only: heat from fixed nodes through links and throats
        [W], imposed sources [W], advected in and out through inflow/outflow
        nodes [W] (all positive into the system except the last, an outflow).
    """
    n = temperature.shape[0]
    for i in range(n):
        rate[i] = source[i]
        diagonal[i] = 0.0
    from_fixed = 0.0
    for c in range(link_i.shape[0]):
        i = link_i[c]
        j = link_j[c]
        g = link_g[c]
        h = g * (temperature[j] - temperature[i])
        rate[i] += h
        rate[j] -= h
        diagonal[i] += g
        diagonal[j] += g
        if fixed[j] and not fixed[i]:
            from_fixed += h
        elif fixed[i] and not fixed[j]:
            from_fixed -= h
    for t in range(throat_a.shape[0]):
        q = throat_q[t]
        if q >= 0.0:
            up = throat_a[t]
            down = throat_b[t]
        else:
            up = throat_b[t]
            down = throat_a[t]
            q = -q
        h = rho_c * q * temperature[up]
        rate[down] += h
        rate[up] -= h
        diagonal[up] += rho_c * q
        if fixed[up] and not fixed[down]:
            from_fixed += h
        elif fixed[down] and not fixed[up]:
            from_fixed -= h
    src = 0.0
    adv_in = 0.0
    adv_out = 0.0
    for i in range(n):
        e = node_inflow[i]
        if e > 0.0:
            h = rho_c * e * inlet_temperature[i]
            rate[i] += h
            if not fixed[i]:
                adv_in += h
        elif e < 0.0:
            h = -rho_c * e * temperature[i]
            rate[i] -= h
            diagonal[i] -= rho_c * e
            if not fixed[i]:
                adv_out += h
        if not fixed[i]:
            src += source[i]
    totals[0] = from_fixed
    totals[1] = src
    totals[2] = adv_in
    totals[3] = adv_out


@njit(**JIT)
def explicit_update(temperature, rate, capacity, fixed, fixed_value, dt, out):
    """Forward Euler: ``out = T + dt * rate / C`` on free nodes, imposed values on fixed ones."""
    for i in range(temperature.shape[0]):
        if fixed[i]:
            out[i] = fixed_value[i]
        else:
            out[i] = temperature[i] + dt * rate[i] / capacity[i]


@njit(**JIT)
def stored_heat(temperature, capacity, fixed):
    """:math:`\\sum_{free} C_i T_i` [J]."""
    s = 0.0
    for i in range(temperature.shape[0]):
        if not fixed[i]:
            s += capacity[i] * temperature[i]
    return s


@njit(**JIT)
def touching_faces(position, radius, lo, hi, out):
    """``out[i, f]``: sphere ``i`` reaches box face ``f`` (order ``flow.triangulation.FACES``)."""
    for i in range(position.shape[0]):
        r = radius[i]
        for a in range(3):
            out[i, 2 * a] = position[i, a] - r <= lo[a]
            out[i, 2 * a + 1] = position[i, a] + r >= hi[a]


@njit(**JIT)
def stable_step(capacity, diagonal, fixed):
    """:math:`\\min_{free,\\ D_i > 0} C_i / D_i` [s] (``inf`` if no such node)."""
    best = np.inf
    for i in range(capacity.shape[0]):
        if not fixed[i] and diagonal[i] > 0.0:
            v = capacity[i] / diagonal[i]
            if v < best:
                best = v
    return best


@njit(**JIT)
def link_rates(temperature, link_i, link_j, link_g, fixed, rate, diagonal):
    """Add the conduction of one set of links to ``rate`` and ``diagonal`` (see
    :func:`heat_rates`); returns the heat from fixed into free nodes [W]."""
    from_fixed = 0.0
    for c in range(link_i.shape[0]):
        i = link_i[c]
        j = link_j[c]
        g = link_g[c]
        h = g * (temperature[j] - temperature[i])
        rate[i] += h
        rate[j] -= h
        diagonal[i] += g
        diagonal[j] += g
        if fixed[j] and not fixed[i]:
            from_fixed += h
        elif fixed[i] and not fixed[j]:
            from_fixed -= h
    return from_fixed


@njit(**JIT)
def split_pairs(pairs, n_particles, out_i, out_j):
    """Copy the float ``pairs`` (k, 2) into int64 columns; returns 0, or 1 for a
    non-integer (or non-finite) entry, 2 for an index outside 0..n_particles-1."""
    for c in range(pairs.shape[0]):
        for k in range(2):
            v = pairs[c, k]
            if not (v == np.floor(v)):          # also false for nan and inf
                return 1
            if v < 0 or v >= n_particles:
                return 2
        out_i[c] = np.int64(pairs[c, 0])
        out_j[c] = np.int64(pairs[c, 1])
    return 0


@njit(**JIT)
def copy_finite(values, out):
    """``out[:] = values``; returns False if a value is not finite."""
    ok = True
    for c in range(values.shape[0]):
        v = values[c]
        if not np.isfinite(v):
            ok = False
        out[c] = v
    return ok


# -- fused explicit step ------------------------------------------------------------------
# One explicit step is four calls: :func:`gather_temperatures` (node temperatures with the
# imposed values, stored heat), :func:`network_rates` (the static part of the operator:
# sources, inflow, and the particle--pore, pore--pore and advection links held as one
# CSR matrix, assembled once per network / boundary conditions), :func:`contact_rates`
# (contact conductances from the overlaps and their conduction, or :func:`link_rates` with
# given conductances) and :func:`explicit_finish` (stable step, forward Euler, stored heat).

@njit(**JIT)
def gather_temperatures(particle_t, pore_t, fixed, fixed_value, capacity, out):
    """``out`` = particle then pore temperatures with the imposed values on fixed nodes;
    returns the stored heat :math:`\\sum_{free} C_i T_i` [J]."""
    n = particle_t.shape[0]
    s = 0.0
    for i in range(out.shape[0]):
        if fixed[i]:
            out[i] = fixed_value[i]
        else:
            v = particle_t[i] if i < n else pore_t[i - n]
            out[i] = v
            s += capacity[i] * v
    return s


@njit(**JIT)
def network_rates(temperature, fixed, ptr, col, weight, diag_static, base, diag_fixed,
                  outflow, rate, diagonal, totals):
    r"""Static part of the heat rates on the free nodes [W] and of the diagonal [W/K].

    ``rate[i] = base[i] + sum_k weight[k] T[col[k]] - diag_static[i] T[i]`` over the CSR
    row ``ptr[i]:ptr[i+1]``, ``diagonal[i] = diag_static[i]`` (fixed nodes: 0). Adds to
    ``totals[0]`` the heat from fixed nodes, :math:`\sum_{k\ fixed} w_{ik} T_k - d^{f}_i T_i`
    (``diag_fixed``: the part of ``diag_static`` towards fixed nodes), and to ``totals[3]``
    the advected outflow :math:`\sum_{free} \mathrm{outflow}_i T_i` [W].
    """
    from_fixed = 0.0
    out = 0.0
    for i in range(temperature.shape[0]):
        if fixed[i]:
            rate[i] = 0.0
            diagonal[i] = 0.0
            continue
        ti = temperature[i]
        acc = base[i] - diag_static[i] * ti
        for k in range(ptr[i], ptr[i + 1]):
            c = col[k]
            h = weight[k] * temperature[c]
            acc += h
            if fixed[c]:
                from_fixed += h
        rate[i] = acc
        diagonal[i] = diag_static[i]
        from_fixed -= diag_fixed[i] * ti
        out += outflow[i] * ti
    totals[0] += from_fixed
    totals[3] += out


@njit(**JIT)
def contact_rates(temperature, pair_i, pair_j, overlap, radius, conductivity, model,
                  radius_model, fixed, g_out, rate, diagonal):
    """:func:`contact_conductances` into ``g_out`` and their conduction added to ``rate``
    and ``diagonal`` as :func:`link_rates` (one pass); returns the heat from fixed into
    free nodes [W]."""
    from_fixed = 0.0
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        ri = radius[i]
        rj = radius[j]
        delta = overlap[c]
        if delta <= 0.0:
            g_out[c] = 0.0
            continue
        d = ri + rj - delta
        if radius_model == HERTZ:
            a = np.sqrt(ri * rj / (ri + rj) * delta)
        elif d <= abs(ri - rj):
            a = min(ri, rj)
        else:
            prod = (-d + ri - rj) * (-d - ri + rj) * (-d + ri + rj) * (d + ri + rj)
            a = np.sqrt(max(prod, 0.0)) / (2.0 * d)
        ki = conductivity[i]
        kj = conductivity[j]
        ks = 2.0 * ki * kj / (ki + kj) if ki + kj > 0.0 else 0.0
        if model == PIPE:
            g = ks * np.pi * a * a / max(d, 1e-300)
        else:
            g = 2.0 * ks * a
        g_out[c] = g
        h = g * (temperature[j] - temperature[i])
        rate[i] += h
        rate[j] -= h
        diagonal[i] += g
        diagonal[j] += g
        if fixed[j] and not fixed[i]:
            from_fixed += h
        elif fixed[i] and not fixed[j]:
            from_fixed -= h
    return from_fixed


@njit(**JIT)
def explicit_finish(temperature, rate, diagonal, capacity, fixed, dt, new_particle, new_pore):
    """Forward Euler into ``new_particle`` and ``new_pore`` (fixed nodes keep their imposed
    value, already in ``temperature``); returns the stable step
    :math:`\\min_{free,\\ D_i>0} C_i/D_i` [s] and the new stored heat [J]. The caller
    discards the result if ``dt`` exceeds the stable step."""
    n = new_particle.shape[0]
    best = np.inf
    s = 0.0
    for i in range(temperature.shape[0]):
        if fixed[i]:
            v = temperature[i]
        else:
            ci = capacity[i]
            di = diagonal[i]
            if di > 0.0 and ci < best * di:
                best = ci / di
            v = temperature[i] + dt * rate[i] / ci
            s += ci * v
        if i < n:
            new_particle[i] = v
        else:
            new_pore[i - n] = v
    return best, s


@njit(**JIT)
def volume_source(pore_t, old_pore_t, void_volume, beta, particle_t, old_particle_t,
                  radius0, expansion, link_particle, link_pore, link_area, dt, out):
    r"""Thermal volume source of the pore fluid [m³/s]:
    :math:`\beta_f V_f \dot T_f + \sum_p A_{pf} \dot r_p`, :math:`\dot r_p = r_{0,p}\alpha_p \dot T_p`."""
    for f in range(out.shape[0]):
        out[f] = beta * void_volume[f] * (pore_t[f] - old_pore_t[f]) / dt
    for c in range(link_particle.shape[0]):
        p = link_particle[c]
        a = expansion[p]
        if a != 0.0:
            rdot = radius0[p] * a * (particle_t[p] - old_particle_t[p]) / dt
            out[link_pore[c]] += link_area[c] * rdot
