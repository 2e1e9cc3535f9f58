r"""The heat-network operator of the explicit scheme (pure functions over arrays).

Contract
--------
:func:`assemble` builds the static part of the operator as a dict (``op``): node
capacities [J/K], imposed temperatures, sources [W], external inflow, the network
links (particle--pore and pore--pore conductances [W/K]) and, by
:func:`static_operator`, one CSR matrix of them in the sparsity pattern of
:func:`pattern` with its diagonal, constant rates and the stiff-pore blocks
(:mod:`thermal.stiff`). The contacts change every step: :func:`rates` adds them to the
static rates (:func:`thermal.kernels.contact_rates`). Nodes are the particles, then
the pores.
"""

from __future__ import annotations

import numpy as np
from numba import get_num_threads

from . import kernels, models
from .boundary import impose
from .conductance import particle_fluid_conductance
from .stiff import stiff_blocks, stiff_set

__all__ = ["assemble", "pattern", "rates", "static_operator"]


def assemble(*, r, capacity_particles, heat_source, reference_temperature, touch, lo, hi,
             network, nd, fluid, expanding, conductivity, pore_heat_source, face_temperature,
             face_flux, inlet_temperature, fixed_particles, scheme, stiff_pores,
             fluid_face_temperature=(None,) * 6, gaps=None):
    """The static part of the operator (see the module docstring).

    ``r``: current radii [m]; ``touch``: particles touching each face (n, 6) (``gaps``:
    a callable returning their gaps to the faces [m], for the messages of
    :func:`thermal.boundary.impose`); ``nd``:
    the data of :func:`thermal.pores.network_links` of ``network`` with its current
    ``flux``, ``inflow`` and ``nusselt`` (None without network; it keeps the
    particle--fluid conductances ``gp`` unless ``expanding`` and the pattern).
    """
    n = r.shape[0]
    links = []
    n_pores = 0 if network is None else network.n_pores
    n_nodes = n + n_pores
    fixed = np.zeros(n_nodes, bool)
    value = np.zeros(n_nodes)
    source = np.zeros(n_nodes)
    source[:n] = heat_source
    inflow = np.zeros(n_nodes)
    t_in = np.full(n_nodes, reference_temperature)
    capacity = np.empty(n_nodes)
    capacity[:n] = capacity_particles
    ta = tb = np.zeros(0, np.int64)
    tq = np.zeros(0)
    if n_pores:
        capacity[n:] = nd["capacity"]
        flux, e = nd["flux"], nd["inflow"]
        if expanding or "gp" not in nd:
            nd["gp"] = particle_fluid_conductance(
                nd["link_area"], 2.0 * r[nd["link_particle"]], fluid.conductivity,
                nd["nusselt"][nd["link_pore"]])
        links += [(nd["node_particle"], nd["node_pore"], nd["gp"]),
                  (nd["node_throat_a"], nd["node_throat_b"], nd["pore_g"])]
        if flux.size:
            ta, tb, tq = n + network.throats[:, 0], n + network.throats[:, 1], flux
            inflow[n:] = e
        source[n:] = pore_heat_source
    impose(n, r, touch, lo, hi, face_temperature, face_flux, inlet_temperature,
           fixed_particles, network, nd["porosity"] if n_pores else None,
           fixed, value, source, t_in, fluid_face_temperature, gaps)
    links = [tuple(np.ascontiguousarray(a, dtype=t) for a, t in
                   zip(lk, (np.int64, np.int64, np.float64))) for lk in links]
    op = dict(links=links,
              throat_a=np.ascontiguousarray(ta, dtype=np.int64),
              throat_b=np.ascontiguousarray(tb, dtype=np.int64),
              throat_q=np.ascontiguousarray(tq, dtype=np.float64),
              inflow=inflow, t_in=t_in, source=source, fixed=fixed, value=value,
              capacity=capacity, n_nodes=n_nodes)
    rho_c = 0.0 if fluid is None else fluid.density * fluid.heat_capacity
    op.update(static_operator(op, rho_c, nd, n, scheme, stiff_pores))
    k = conductivity
    op["k_uniform"] = float(k[0]) if k.size and np.all(k == k[0]) else None
    return op


def static_operator(op, rho_c, nd, n_particles, scheme, stiff_pores):
    """CSR matrix of the network links (conduction both ways, advection into the
    downstream node) on the free rows and columns, its diagonal and the part of it
    towards fixed nodes, the constant rates (sources, inflow at ``t_in``, heat from
    the fixed nodes at their imposed values) and their totals over the free nodes, the
    stiff pores and the work arrays of the explicit step (see
    :func:`kernels.network_rates`). ``rho_c``: :math:`\\rho_f c_f` [J/(m³ K)]."""
    n_nodes, fixed = op["n_nodes"], op["fixed"]
    diag = np.zeros(n_nodes)
    diag_fixed = np.zeros(n_nodes)
    for li, lj, lg in op["links"]:
        kernels.link_diagonals(li, lj, lg, fixed, diag, diag_fixed)
    q = op["throat_q"]
    aq = np.empty(q.size)
    if q.size:
        kernels.advection_diagonals(op["throat_a"], op["throat_b"], q, rho_c, fixed, diag,
                                    diag_fixed, aq)
    e = op["inflow"]
    outflow = rho_c * np.maximum(-e, 0.0)
    diag += outflow
    base = op["source"] + rho_c * np.maximum(e, 0.0) * op["t_in"]
    free = ~fixed
    from_fixed = 0.0
    if op["links"]:
        # values summed into the CSR pattern of the network (kept per network);
        # advection: row downstream, column upstream; free rows only; the fixed
        # columns hold constant temperatures: their heat goes into ``base``
        ptr, col, inverse, transpose, slot_ab, slot_ba = pattern(op, nd)
        values = np.concatenate([x for _, _, lg in op["links"] for x in (lg, lg)])
        weight = np.empty(col.size)
        to_fixed = np.zeros(n_nodes)
        from_fixed = kernels.link_weights(inverse, values, slot_ab, slot_ba, q, aq, ptr,
                                          col, fixed, op["value"], weight, to_fixed)
        base = base + to_fixed
    else:
        ptr, col, weight = np.zeros(n_nodes + 1, np.int64), np.zeros(0, np.uint32), np.zeros(0)
        transpose = None
    inflow_heat = rho_c * np.maximum(e, 0.0) * op["t_in"]
    outflow = np.where(free, outflow, 0.0)
    base[fixed] = 0.0                # fixed rows stay 0 (see kernels.explicit_finish)
    diag[fixed] = 0.0
    stiff = stiff_set(op, diag, n_particles, scheme, stiff_pores)
    extra = {}
    if stiff.any():
        extra = stiff_blocks(ptr, col, transpose, weight, stiff, diag, n_nodes)
    return dict(extra, ptr=ptr, col=col, weight=weight, diag_static=diag,
                diag_fixed=diag_fixed, stiff=stiff, skip=fixed | stiff,
                base=base, outflow=outflow, inv_capacity=1.0 / op["capacity"],
                from_fixed_total=from_fixed,
                links_static=bool(col.size or outflow.any()),
                source_total=float(op["source"][free].sum()),
                advected_in_total=float(inflow_heat[free].sum()),
                work_t=np.empty(n_nodes), work_rate=np.empty(n_nodes),
                work_diag=np.empty(n_nodes))


def pattern(op, nd):
    """CSR pattern of the network links in both directions (sorted columns), kept
    in the network data ``nd``: ``indptr``, ``indices`` (uint32), for each entry the
    link end it holds (index into the links of ``op["links"]`` concatenated in both
    directions; every pair of nodes has one link), the entry of its transpose, and the
    entry of each throat ``(a, b)`` and ``(b, a)``."""
    n_nodes = op["n_nodes"]
    pat = nd.get("pattern")
    if pat is not None and pat[0] == (n_nodes, 3):      # 3: layout of this version
        return pat[1]
    rows = np.concatenate([x for li, lj, _ in op["links"] for x in (li, lj)])
    cols = np.concatenate([x for li, lj, _ in op["links"] for x in (lj, li)])
    keys = rows * n_nodes + cols
    order = np.argsort(keys, kind="stable")
    uniq = keys[order]
    if uniq.size > 1 and np.any(uniq[1:] == uniq[:-1]):
        raise ValueError("two links join the same pair of nodes; the network's links "
                         "must be unique")
    prow, pcol = uniq // n_nodes, uniq % n_nodes
    indptr = np.concatenate([[0], np.cumsum(np.bincount(prow, minlength=n_nodes))])
    ta, tb = nd["node_throat_a"], nd["node_throat_b"]
    out = (indptr.astype(np.int64), pcol.astype(np.uint32), order.astype(np.int64),
           np.searchsorted(uniq, pcol * n_nodes + prow),
           np.searchsorted(uniq, ta * n_nodes + tb),
           np.searchsorted(uniq, tb * n_nodes + ta))
    nd["pattern"] = ((n_nodes, 3), out)
    return out


def rates(op, particle_t, pore_t, pi, pj, overlap, given, r, conductivity, contact_model,
          radius_model):
    """Node temperatures (imposed values on fixed nodes), heat rates [W], diagonal
    [W/K], totals (heat from fixed nodes through the network links only, imposed
    sources, advected in, advected out [W]; the contacts' share from fixed nodes is
    minus the rates of the fixed nodes, see :func:`kernels.explicit_finish`) and
    stored heat [J] at temperatures ``particle_t``, ``pore_t`` [K], with the contacts
    ``(pi, pj)`` of ``overlap`` [m] (conductances ``given``, or an empty array: from
    the models named); the arrays are work arrays of ``op``, overwritten by the next
    call."""
    temp, rate, diag = op["work_t"], op["work_rate"], op["work_diag"]
    fixed = op["fixed"]
    stored = kernels.gather_temperatures(particle_t, pore_t, fixed,
                                         op["value"], op["capacity"], temp)
    totals = np.array([op["from_fixed_total"], op["source_total"], op["advected_in_total"],
                       0.0])
    if op["links_static"]:
        kernels.network_rates(temp, fixed, op["ptr"], op["col"], op["weight"],
                              op["diag_static"], op["base"], op["diag_fixed"],
                              op["outflow"], rate, diag, totals)
    else:                            # no network: the constant part only
        rate[:] = op["base"]
        diag[:] = op["diag_static"]
    args = (temp, pi, pj, overlap, given if given.shape[0] else None, r, conductivity,
            op["k_uniform"], models.get(contact_model).conductance,
            models.get_radius(radius_model).radius_squared, rate, diag)
    n = r.shape[0]
    chunks = get_num_threads() if pi.shape[0] >= 20_000 else 1
    if chunks > 1:
        if op.get("buffers") is None or op["buffers"][0].shape[0] != chunks:
            op["buffers"] = (np.empty((chunks, n)), np.empty((chunks, n)))
        kernels.call(kernels.contact_rates_parallel, *args, *op["buffers"])
    else:
        kernels.call(kernels.contact_rates, *args)
    return temp, rate, diag, totals, stored
