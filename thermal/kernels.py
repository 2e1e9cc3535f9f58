r"""Numba kernels of the heat network (arrays in, preallocated outputs filled).

Nodes are the particles ``0 .. n_particles-1`` followed by the pores. A
*link* ``(i, j)`` with conductance :math:`G` [W/K] carries
:math:`G (T_j - T_i)` into ``i``; a *throat* ``(a, b)`` with volumetric flux
:math:`q` [m³/s] (positive from ``a`` to ``b``) carries the enthalpy
:math:`\rho_f c_f |q| T_{up}` from its upstream node to the other (first-order
upwind); a node with an external inflow :math:`e > 0` [m³/s] receives
:math:`\rho_f c_f e T_{in}`, one with :math:`e < 0` loses
:math:`\rho_f c_f |e| T_i`. The kernels do not validate: the Python layer
(:mod:`thermal.participant`) does.
"""
import numpy as np
from numba import typeof
from numba.core.registry import CPUDispatcher

from coupling._jit import JIT, JIT_PARALLEL, JIT_VECTOR, kernel, njit, prange

try:    # Numba's fingerprint of an argument's type (private, as in coupling._jit)
    from numba._dispatcher import compute_fingerprint as _fingerprint
except ImportError:   # pragma: no cover - only with an incompatible Numba
    _fingerprint = None

_ENTRY_POINTS = {}


def call(dispatcher, *args):
    """``dispatcher(*args)`` for a kernel taking compiled functions (the models).

    Numba types every argument of every call; a compiled function costs about
    20 µs to type (``numba.typeof``), more than a whole contact pass of a small
    packing. Here the compiled overload is looked up by the function objects and
    the type fingerprints of the other arguments (under a microsecond), resolved
    through the dispatcher on the first call of each combination. Arguments
    without a fingerprint fall back to the plain call.
    """
    try:
        key = (dispatcher, *[a if type(a) is CPUDispatcher else _fingerprint(a) for a in args])
    except (NotImplementedError, TypeError, ValueError):
        return dispatcher(*args)
    entry = _ENTRY_POINTS.get(key)
    if entry is None:
        out = dispatcher(*args)
        overload = dispatcher.overloads.get(tuple(typeof(a) for a in args))
        if overload is not None:       # else Numba converted an argument: no shortcut
            _ENTRY_POINTS[key] = overload.entry_point
        return out
    return entry(*args)


# -- contact conductances -------------------------------------------------------------------
# ``model`` and ``radius_model`` are the compiled functions of a contact conductance model
# and a contact radius model (:mod:`thermal.models`): ``model(ks, a2, d, inv_d, ri, rj)``
# [W/K] and ``radius_model(ri, rj, delta, d, inv_d)`` [m^2]. Every contact conductance of
# the package is :func:`pair_conductance` of them.
#
# The helpers that take the models and are called only from other kernels are not cached
# on their own (``_INNER``): they are compiled into the cached kernels that call them. A
# cached overload with function arguments, loaded in a new process, can be called from
# Python but not from a kernel compiled in that process (Numba registers it for lowering
# under the function types of the process that saved it).
_INNER = dict(JIT_VECTOR, cache=False)


@njit(**JIT_VECTOR)
def series_conductivity(ki, kj):
    """:math:`k_s = 2 k_i k_j / (k_i + k_j)` [W/(m K)] of two solids in series (0 if both
    are 0), the mixing rule of every contact conductance model."""
    return 2.0 * ki * kj / (ki + kj) if ki + kj > 0.0 else 0.0


@njit(**_INNER)
def pair_conductance(model, radius_model, ri, rj, delta, ks):
    """Conductance [W/K] of the contact of two spheres of radii ``ri``, ``rj`` [m] with
    overlap ``delta`` [m] and series conductivity ``ks`` [W/(m K)]: ``model`` of the
    contact radius of ``radius_model`` at the centre distance ``d = ri + rj - delta``
    (and ``inv_d = 1/d``, ``d`` clamped at 1e-300 m: one division per contact); 0 if
    ``delta <= 0`` (evaluated and selected away: branch-free)."""
    d = ri + rj - delta
    inv_d = 1.0 / max(d, 1e-300)
    g = model(ks, radius_model(ri, rj, delta, d, inv_d), d, inv_d, ri, rj)
    return g if delta > 0.0 else 0.0


@kernel(error_model="numpy")
def contact_conductances(pair_i, pair_j, overlap, radius, conductivity, model, radius_model, out):
    """Fill ``out`` with the conductance [W/K] (:func:`pair_conductance`) of each pair
    ``(pair_i[c], pair_j[c])`` of ``overlap[c]`` [m] (``radius`` [m], ``conductivity``
    [W/(m K)] per particle)."""
    for c in range(pair_i.shape[0]):
        i = pair_i[c]
        j = pair_j[c]
        ks = series_conductivity(conductivity[i], conductivity[j])
        out[c] = pair_conductance(model, radius_model, radius[i], radius[j], overlap[c], ks)


@kernel(error_model="numpy")
def model_conductances(model, radius_squared, distance, conductivity_i, conductivity_j,
                       radius_i, radius_j, out):
    """``out[c] = model(ks, radius_squared[c], d, 1/d, radius_i[c], radius_j[c])`` [W/K],
    ``d = distance[c]`` (clamped at 1e-300 m in ``1/d``), ``ks`` the
    :func:`series_conductivity` of ``conductivity_i[c]`` and ``conductivity_j[c]``; 0
    where ``radius_squared[c] <= 0`` (no contact; the NumPy function
    :func:`thermal.conductance.contact_conductance`)."""
    for c in range(out.shape[0]):
        ks = series_conductivity(conductivity_i[c], conductivity_j[c])
        d = distance[c]
        a2 = radius_squared[c]
        g = model(ks, a2, d, 1.0 / max(d, 1e-300), radius_i[c], radius_j[c])
        out[c] = g if a2 > 0.0 else 0.0


@kernel(error_model="numpy")
def contact_radii_squared(radius_model, overlap, radius_i, radius_j, out):
    """``out[c]`` = :math:`a^2` [m²] of ``radius_model`` for the overlap ``overlap[c]`` [m]
    of spheres of radii ``radius_i[c]``, ``radius_j[c]`` [m]; 0 where the overlap is
    <= 0 (the NumPy function :func:`thermal.conductance.contact_radius`)."""
    for c in range(out.shape[0]):
        ri = radius_i[c]
        rj = radius_j[c]
        delta = overlap[c]
        d = ri + rj - delta
        a2 = radius_model(ri, rj, delta, d, 1.0 / max(d, 1e-300))
        out[c] = a2 if delta > 0.0 else 0.0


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
    """:math:`\\min_{free,\\ D_i > 0} C_i / D_i` [s] (``inf`` if no such node; ``fixed``:
    the nodes to leave out)."""
    best = np.inf
    for i in range(capacity.shape[0]):
        if not fixed[i] and diagonal[i] > 0.0:
            v = capacity[i] / diagonal[i]
            if v < best:
                best = v
    return best


@njit(**JIT_VECTOR)
def split_pairs(pairs, n_particles, out_i, out_j):
    """Copy the float ``pairs`` (k, 2) into integer columns; returns 0, or 1 for a
    non-integer (or non-finite) entry, 2 for an index outside 0..n_particles-1
    (branch-free, so that LLVM vectorizes it: every row is checked)."""
    non_integer = 0
    outside = 0
    top = np.float64(n_particles)
    flat = pairs.reshape(-1)
    for c in range(pairs.shape[0]):
        a = flat[2 * c]
        b = flat[2 * c + 1]
        inside = (a >= 0.0) & (a < top) & (b >= 0.0) & (b < top)     # false for nan
        whole = (a == np.floor(a)) & (b == np.floor(b))
        outside += not inside
        non_integer += not whole
        ok = inside & whole
        out_i[c] = np.int32(a if ok else 0.0)
        out_j[c] = np.int32(b if ok else 0.0)
    if non_integer:
        return 1
    if outside:
        return 2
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
# CSR matrix, assembled once per network and boundary conditions), :func:`contact_rates`
# (contact conductances from the overlaps and their conduction) and
# :func:`explicit_finish` (stable step, forward Euler, stored heat, and the heat the
# contacts carry from fixed nodes: minus the contact rates summed over the fixed nodes,
# whose own rate :func:`network_rates` leaves at zero).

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


@njit(**JIT_PARALLEL)
def network_rates(temperature, fixed, ptr, col, weight, diag_static, base, diag_fixed,
                  outflow, rate, diagonal, totals):
    r"""Static part of the heat rates on the free nodes [W] and of the diagonal [W/K].

    ``rate[i] = base[i] + sum_k weight[k] T[col[k]] - diag_static[i] T[i]`` over the CSR
    row ``ptr[i]:ptr[i+1]`` (free columns only: the heat from fixed nodes at their
    imposed temperatures is in ``base``), ``diagonal[i] = diag_static[i]``; fixed nodes
    get 0 (see :func:`explicit_finish`). Adds :math:`-\sum_{free} d^{f}_i T_i` to
    ``totals[0]`` (``diag_fixed``: the part of ``diag_static`` towards fixed nodes) and
    the advected outflow :math:`\sum_{free} \mathrm{outflow}_i T_i` [W] to ``totals[3]``.
    Rows run in parallel.
    """
    from_fixed = 0.0
    out = 0.0
    for i in prange(temperature.shape[0]):
        if fixed[i]:
            rate[i] = 0.0
            diagonal[i] = 0.0
        else:
            ti = temperature[i]
            acc = base[i] - diag_static[i] * ti
            for k in range(ptr[i], ptr[i + 1]):
                acc += weight[k] * temperature[col[k]]
            rate[i] = acc
            diagonal[i] = diag_static[i]
            from_fixed -= diag_fixed[i] * ti
            out += outflow[i] * ti
    totals[0] += from_fixed
    totals[3] += out


@njit(**_INNER)
def _chunk(c0, c1, temperature, pair_i, pair_j, overlap, given, radius, conductivity,
           k_uniform, model, radius_model, rate, diagonal):
    """Conduction of contacts ``c0:c1`` added to ``rate`` and ``diagonal``; the
    conductance is ``given[c]``, or with ``given=None`` the :func:`pair_conductance` of the
    models (``k_uniform``: the conductivity of every particle, or None: the
    :func:`series_conductivity` of the pair's). The ``is None`` tests are decided when
    Numba compiles (one loop per combination). The sums into ``pair_i`` (sorted contacts
    repeat it) stay in registers."""
    cur = -1
    acc_r = 0.0
    acc_d = 0.0
    for c in range(c0, c1):
        i = pair_i[c]
        if i != cur:
            if cur >= 0:
                rate[cur] += acc_r
                diagonal[cur] += acc_d
            cur = i
            acc_r = 0.0
            acc_d = 0.0
        j = pair_j[c]
        if given is not None:
            g = given[c]
        else:
            if k_uniform is None:
                ks = series_conductivity(conductivity[i], conductivity[j])
            else:
                ks = k_uniform
            g = pair_conductance(model, radius_model, radius[i], radius[j], overlap[c], ks)
        h = g * (temperature[j] - temperature[i])
        acc_r += h
        acc_d += g
        rate[j] -= h
        diagonal[j] += g
    if cur >= 0:
        rate[cur] += acc_r
        diagonal[cur] += acc_d


@kernel()
def contact_rates(temperature, pair_i, pair_j, overlap, given, radius, conductivity, k_uniform,
                  model, radius_model, rate, diagonal):
    """Contact conduction added to ``rate`` [W] and ``diagonal`` [W/K] in one pass: the
    conductances ``given`` [W/K], or (``given=None``) those of the conductance model
    ``model`` with the contact radius model ``radius_model`` (:func:`pair_conductance`;
    ``k_uniform``: the conductivity of every particle [W/(m K)], or None: per particle,
    ``conductivity``)."""
    _chunk(0, pair_i.shape[0], temperature, pair_i, pair_j, overlap, given, radius,
           conductivity, k_uniform, model, radius_model, rate, diagonal)


@kernel(parallel=True)
def contact_rates_parallel(temperature, pair_i, pair_j, overlap, given, radius, conductivity,
                           k_uniform, model, radius_model, rate, diagonal, buffer_rate,
                           buffer_diag):
    """:func:`contact_rates` with the contacts cut into ``m = buffer_rate.shape[0]`` chunks
    run in parallel, each into its own row of the buffers ``(m, n_particles)``, then
    summed per particle (the result depends on ``m`` to round-off)."""
    m = buffer_rate.shape[0]
    k = pair_i.shape[0]
    n = buffer_rate.shape[1]
    for t in prange(m):
        br = buffer_rate[t]
        bd = buffer_diag[t]
        for i in range(n):
            br[i] = 0.0
            bd[i] = 0.0
        _chunk(t * k // m, (t + 1) * k // m, temperature, pair_i, pair_j, overlap,
               given, radius, conductivity, k_uniform, model, radius_model, br, bd)
    for i in prange(n):
        sr = 0.0
        sd = 0.0
        for t in range(m):
            sr += buffer_rate[t, i]
            sd += buffer_diag[t, i]
        rate[i] += sr
        diagonal[i] += sd


@njit(**JIT)
def explicit_finish(temperature, rate, diagonal, capacity, inv_capacity, fixed, stiff, dt,
                    new_particle, new_pore):
    """Forward Euler (``inv_capacity`` = 1/C) into ``new_particle`` and ``new_pore``
    (fixed nodes keep their imposed value, already in ``temperature``); returns the stable step
    :math:`\\min C_i/D_i` [s] over the free, non-``stiff`` nodes with :math:`D_i > 0`, the
    new stored heat [J] and minus the sum of
    ``rate`` over the fixed nodes (the heat the contacts carry from them [W]). The caller
    discards the result if ``dt`` exceeds the stable step."""
    n = new_particle.shape[0]
    best = np.inf
    s = 0.0
    from_fixed = 0.0
    for i in range(temperature.shape[0]):
        if fixed[i]:
            v = temperature[i]
            from_fixed -= rate[i]
        else:
            ci = capacity[i]
            di = diagonal[i]
            if di > 0.0 and ci < best * di and not stiff[i]:
                best = ci / di
            v = temperature[i] + dt * rate[i] * inv_capacity[i]
            s += ci * v
        if i < n:
            new_particle[i] = v
        else:
            new_pore[i - n] = v
    return best, s, from_fixed


@njit(**JIT)
def fixed_rate_sum(rate, fixed):
    """:math:`\\sum_{fixed} \\mathrm{rate}_i` [W]."""
    s = 0.0
    for i in range(rate.shape[0]):
        if fixed[i]:
            s += rate[i]
    return s


@njit(**JIT)
def volume_source(pore_t, old_pore_t, void_volume, beta, particle_t, old_particle_t,
                  radius0, expansion, link_particle, link_pore, link_area, dt, out):
    r"""Thermal volume source of the pore fluid [m³/s]:
    :math:`\beta_f V_f \dot T_f + \sum_p A_{pf} \dot r_p`,
    :math:`\dot r_p = r_{0,p}\alpha_p \dot T_p` (no links given: no radius change)."""
    for f in range(out.shape[0]):
        out[f] = beta * void_volume[f] * (pore_t[f] - old_pore_t[f]) / dt
    for c in range(link_particle.shape[0]):
        p = link_particle[c]
        a = expansion[p]
        if a != 0.0:
            rdot = radius0[p] * a * (particle_t[p] - old_particle_t[p]) / dt
            out[link_pore[c]] += link_area[c] * rdot


# -- assembly of the static operator (once per network or flow field) ----------------------
@njit(**JIT)
def link_diagonals(li, lj, g, fixed, diag, diag_fixed):
    """Conduction links ``(li, lj, g)`` added to the diagonal [W/K] of both ends and, for
    an end whose other end is fixed, to ``diag_fixed``."""
    for k in range(li.shape[0]):
        i = li[k]
        j = lj[k]
        gk = g[k]
        diag[i] += gk
        diag[j] += gk
        if fixed[j]:
            diag_fixed[i] += gk
        if fixed[i]:
            diag_fixed[j] += gk


@njit(**JIT)
def advection_diagonals(throat_a, throat_b, q, rho_c, fixed, diag, diag_fixed, aq):
    """Upwind advection ``aq = rho_c |q|`` [W/K] of each throat added to the diagonal of
    its upstream node (and to ``diag_fixed`` when the downstream node is fixed)."""
    for t in range(q.shape[0]):
        a = rho_c * abs(q[t])
        aq[t] = a
        up = throat_a[t] if q[t] >= 0 else throat_b[t]
        down = throat_b[t] if q[t] >= 0 else throat_a[t]
        diag[up] += a
        if fixed[down]:
            diag_fixed[up] += a


@njit(**JIT)
def link_weights(inverse, values, slot_ab, slot_ba, q, aq, ptr, col, fixed, value, weight,
                 to_fixed):
    """CSR weights of the network: entry ``e`` takes the link conductance
    ``values[inverse[e]]`` (each entry is one link in one direction), plus the
    advection ``aq`` in the row of the downstream node and the column of the
    upstream one; fixed rows zeroed, fixed columns moved to ``to_fixed`` (their heat at
    the imposed ``value``) and zeroed. Returns the sum of ``to_fixed`` over free rows."""
    for e in range(weight.shape[0]):
        weight[e] = values[inverse[e]]
    for t in range(q.shape[0]):
        weight[slot_ba[t] if q[t] >= 0 else slot_ab[t]] += aq[t]
    total = 0.0
    for i in range(ptr.shape[0] - 1):
        if fixed[i]:
            for e in range(ptr[i], ptr[i + 1]):
                weight[e] = 0.0
            continue
        s = 0.0
        for e in range(ptr[i], ptr[i + 1]):
            c = col[e]
            if fixed[c]:
                s += weight[e] * value[c]
                weight[e] = 0.0
        to_fixed[i] += s
        total += s
    return total


@njit(**JIT)
def stiff_blocks(ptr, col, transpose, weight, stiff_index, local, diag):
    """COO triplets of the stiff-pore blocks of the weight matrix ``W`` (CSR, symmetric
    pattern; ``transpose[e]`` is the entry of ``(j, i)`` for entry ``e = (i, j)``):
    ``ss`` (stiff rows and columns, local indices), ``so`` (stiff rows, local; the other
    columns, global) and ``corr`` = ``W[:, S] - diag`` on the stiff diagonal (global
    rows, local columns, without zeros). Only the rows of the stiff nodes are read."""
    n_ss = 0
    n_so = 0
    n_c = 0
    for q in range(stiff_index.shape[0]):
        i = stiff_index[q]
        for e in range(ptr[i], ptr[i + 1]):
            if local[col[e]] >= 0:
                n_ss += 1
            else:
                n_so += 1
            if weight[transpose[e]] != 0.0:
                n_c += 1
        if diag[i] != 0.0:
            n_c += 1
    ss_r = np.empty(n_ss, np.int64)
    ss_c = np.empty(n_ss, np.int64)
    ss_v = np.empty(n_ss)
    so_r = np.empty(n_so, np.int64)
    so_c = np.empty(n_so, np.int64)
    so_v = np.empty(n_so)
    c_r = np.empty(n_c, np.int64)
    c_c = np.empty(n_c, np.int64)
    c_v = np.empty(n_c)
    a = 0
    b = 0
    d = 0
    for q in range(stiff_index.shape[0]):
        i = stiff_index[q]
        for e in range(ptr[i], ptr[i + 1]):
            c = col[e]
            if local[c] >= 0:
                ss_r[a] = q
                ss_c[a] = local[c]
                ss_v[a] = weight[e]
                a += 1
            else:
                so_r[b] = q
                so_c[b] = c
                so_v[b] = weight[e]
                b += 1
            wt = weight[transpose[e]]             # entry (c, i): row c, stiff column i
            if wt != 0.0:
                c_r[d] = c
                c_c[d] = q
                c_v[d] = wt
                d += 1
        if diag[i] != 0.0:
            c_r[d] = i
            c_c[d] = q
            c_v[d] = -diag[i]
            d += 1
    return ss_r, ss_c, ss_v, so_r, so_c, so_v, c_r, c_c, c_v
