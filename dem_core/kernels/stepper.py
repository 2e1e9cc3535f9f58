"""Many time steps in one compiled call.

:func:`advance` runs the step sequence up to ``n_steps`` times without
returning to Python, and stops early when the candidate lists must be
rebuilt. This keeps the per-step cost of small scenes at the cost of the
kernels instead of the Python dispatch. One step::

    sphere-sphere, sphere-wall contact forces           -> per-thread buffers
    bond forces (cohesion.bond_forces)                  -> buffers row 0
    capillary bridges (capillary.capillary_step)        -> per-thread buffers
    sphere-facet forces (facets.sphere_facet_forces)    -> per-thread buffers
    leapfrog of all spheres
    clumps: member forces -> rigid bodies, members placed (clumps.integrate_clumps)
    walls move; meshes move (facets.move_meshes)
    Verlet check: spheres, clump members, walls and facet vertices

Bonds, capillary bridges, facets and clumps are switched off by ``None`` (a
specialisation of the stepper without their terms) or by empty arrays. The call also stops right after a
bond broke (the pair then needs an ordinary contact candidate).
"""
from __future__ import annotations

import math

from coupling._jit import JIT, kernel, njit
from .capillary import capillary_step
from .clumps import integrate_clumps
from .cohesion import bond_forces
from .facets import move_meshes, sphere_facet_forces
from .forces import sphere_sphere_forces, sphere_wall_forces
from .integrate import leapfrog


@kernel(**JIT)
def contact_forces(laws, position, velocity, angular_velocity, radius, mass, material, table, pair_i, pair_j,
                   shear, rolling, pair_force, wall_point, wall_normal, wall_velocity, wall_material,
                   wall_particle, wall_index, wall_shear, wall_rolling, wall_force, use_rolling, dt,
                   fbuf, tbuf, wbuf, ec, predict, force, torque, inertia, blocked, gravity,
                   fast, scratch, selected, predicted, track_energy):
    """Sphere–sphere then sphere–wall contact forces of one step into the buffers."""
    sphere_sphere_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                         pair_i, pair_j, shear, rolling, pair_force, use_rolling, dt, fbuf, tbuf, ec,
                         predict, force, torque, inertia, blocked, gravity,
                         fast, scratch, selected, predicted)
    if wall_particle.shape[0] > 0:
        sphere_wall_forces(laws, position, velocity, angular_velocity, radius, mass, material,
                           wall_point, wall_normal, wall_velocity, wall_material, table,
                           wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                           use_rolling, dt, fbuf, tbuf, wbuf, ec, predict, force, torque, inertia,
                           blocked, gravity, predicted, track_energy)


@njit(**JIT)
def sum_wall_forces(wbuf, wall_force_total):
    """``wall_force_total[w] = sum_t wbuf[t, w]`` and reset the per-thread rows."""
    for w in range(wall_force_total.shape[0]):
        for d in range(3):
            s = 0.0
            for t in range(wbuf.shape[0]):
                s += wbuf[t, w, d]
                wbuf[t, w, d] = 0.0
            wall_force_total[w, d] = s


@njit(**JIT)
def move_walls(wall_point, wall_normal, wall_velocity, wall_reference, wall_force_total,
               track_energy, work_walls, dt):
    """Move the walls by their prescribed velocity over ``dt`` (accumulating their work on
    the spheres with ``track_energy``); returns the largest normal displacement of a wall
    since the last neighbour-list build [m]."""
    wdisp = 0.0
    for w in range(wall_point.shape[0]):
        if track_energy:
            work_walls[0] -= (wall_force_total[w, 0] * wall_velocity[w, 0]
                              + wall_force_total[w, 1] * wall_velocity[w, 1]
                              + wall_force_total[w, 2] * wall_velocity[w, 2]) * dt
        dn = 0.0
        for d in range(3):
            wall_point[w, d] += wall_velocity[w, d] * dt
            dn += (wall_point[w, d] - wall_reference[w, d]) * wall_normal[w, d]
        wdisp = max(wdisp, abs(dn))
    return wdisp


@njit(**JIT)
def _bond_term(bonds, position, velocity, angular_velocity, radius, time, dt, fbuf, tbuf, ec):
    """Bond forces (``bonds`` None or empty: none); returns the number of bonds broken."""
    if bonds is None:
        return 0
    b = bonds
    if b.bond_i.shape[0] == 0:
        return 0
    return bond_forces(position, velocity, angular_velocity, radius, b.bond_i, b.bond_j, b.rest, b.kn, b.ks,
                       b.kr, b.kt, b.fn_max, b.fs_max, b.mb_max, b.mt_max, b.friction, b.fragile, b.shear,
                       b.bending, b.twisting, b.normal_force, b.state, b.break_time, b.break_position,
                       time, dt, fbuf, tbuf, ec)


@njit(**JIT)
def _bridge_term(bridges, pairs, walls, position, radius, fbuf, wbuf):
    """Capillary bridges (``bridges`` None: none); returns the number of bridges broken."""
    if bridges is None:
        return 0
    c = bridges
    return capillary_step(c.packed, c.setting, position, radius, walls[0], walls[1], c.pair_start, pairs[1],
                          pairs[2], c.wall_start, walls[5], walls[6], c.wet, c.film, c.bridge_i, c.bridge_j,
                          c.bridge_wall, c.volume, c.force, c.broken, c.cache, c.n_bridges, c.events, c.pair_bridge,
                          c.wall_bridge, c.count, c.gift, fbuf, wbuf)


@kernel(**JIT)
def _facet_term(laws, facets, position, velocity, angular_velocity, radius, mass, material, table, use_rolling,
                dt, fbuf, tbuf, ec, work_walls, predict, force, torque, inertia, blocked, gravity, track_energy,
                predicted):
    """Sphere–facet forces (``facets`` None or without triangles: none)."""
    if facets is None:
        return
    f = facets
    if f.triangles.shape[0] == 0:
        return
    sphere_facet_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                        f.vertices, f.triangles, f.facet_mesh, f.material, f.mesh_center, f.mesh_velocity,
                        f.mesh_angular_velocity, f.particle, f.index, f.shear, f.rolling, f.contact_force,
                        f.point, f.dist, f.region, use_rolling, dt, fbuf, tbuf, f.force, f.mesh_force,
                        f.mesh_torque, ec, work_walls, predict, force, torque, inertia, blocked, gravity,
                        track_energy, f.partial, predicted)


@njit(**JIT)
def _remember_members(clumps, position, velocity, angular_velocity):
    """Velocities, spins and positions of the clump members before the step (energy terms)."""
    if clumps is None:
        return
    members = clumps.members
    member_before = clumps.member_before
    for q in range(members.shape[0]):
        m = members[q]
        for d in range(3):
            member_before[q, d] = velocity[m, d]
            member_before[q, 3 + d] = angular_velocity[m, d]
            member_before[q, 6 + d] = position[m, d]


@njit(**JIT)
def _clump_term(clumps, position, velocity, angular_velocity, orientation, force, torque, external_force,
                external_torque, has_external, reference, gravity, damping, dt, track_energy, mass, inertia, ei):
    """Clumps as rigid bodies, members placed; returns the largest squared member displacement."""
    if clumps is None:
        return 0.0
    c = clumps
    if c.mass.shape[0] == 0:
        return 0.0
    return integrate_clumps(c.position, c.velocity, c.angular_momentum, c.angular_velocity, c.orientation,
                            c.mass, c.inertia, c.force, c.torque, c.member_start, c.members, c.member_offset,
                            c.member_orientation, position, velocity, angular_velocity, orientation, force,
                            torque, external_force, external_torque, has_external, reference, gravity,
                            damping, dt, track_energy, mass, inertia, c.member_before, ei)


@njit(**JIT)
def _move_meshes(facets, wdisp, dt):
    """Move the facet meshes; returns ``max(wdisp, largest vertex displacement)``."""
    if facets is None:
        return wdisp
    f = facets
    if f.mesh_center.shape[0] == 0:
        return wdisp
    return max(wdisp, move_meshes(f.mesh_center, f.mesh_orientation, f.mesh_velocity, f.mesh_angular_velocity,
                                  f.vertex_mesh, f.vertex_local, f.vertices, f.vertex_reference, dt))


@kernel(**JIT)
def advance(laws, n_steps, bodies, pairs, walls, bonds, facets, clumps, settings, work, bridges):
    """Advance up to ``n_steps`` steps; returns ``(steps_done, needs_rebuild, bonds_broken)``.

    ``laws``: the scene's :class:`~dem_core.laws.SceneLaws`; the state in the
    containers of :mod:`~dem_core.kernels.containers`, ``bonds``, ``facets`` and
    ``clumps`` ``None`` for a scene without them (a specialisation without
    their terms), likewise ``bridges`` (capillary bridges,
    :class:`~dem_core.kernels.containers.Bridges`). ``settings.clock = [time,
    step_count]`` is updated in place;
    ``work.work_walls[0]`` accumulates the work done by moving walls and facets
    on the spheres [J]; ``settings.fast``, ``work.scratch, work.selected``: the
    block fast path of :func:`~dem_core.kernels.forces.sphere_sphere_forces`
    and its work arrays (``work.predicted`` too, with dashpots).
    """
    (position, velocity, angular_velocity, orientation, force, torque, external_force, external_torque,
     prescribed_velocity, radius, mass, inertia, material, blocked) = bodies
    table, pair_i, pair_j, shear, rolling, pair_force = pairs
    (wall_point, wall_normal, wall_velocity, wall_material, wall_force_total, wall_particle, wall_index,
     wall_shear, wall_rolling, wall_force, wall_reference) = walls
    dt, gravity, damping, margin, use_rolling, has_external, track_energy, predict, fast, clock = settings
    fbuf, tbuf, wbuf, ec, ei, disp2, work_walls, scratch, selected, reference, predicted = work
    broken = 0
    for k in range(n_steps):
        contact_forces(laws, position, velocity, angular_velocity, radius, mass, material, table, pair_i,
                       pair_j, shear, rolling, pair_force, wall_point, wall_normal, wall_velocity,
                       wall_material, wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                       use_rolling, dt, fbuf, tbuf, wbuf, ec, predict, force, torque, inertia,
                       blocked, gravity, fast, scratch, selected, predicted, track_energy)
        broken += _bond_term(bonds, position, velocity, angular_velocity, radius, clock[0], dt, fbuf, tbuf, ec)
        _bridge_term(bridges, pairs, walls, position, radius, fbuf, wbuf)
        _facet_term(laws, facets, position, velocity, angular_velocity, radius, mass, material, table,
                    use_rolling, dt, fbuf, tbuf, ec, work_walls, predict, force, torque, inertia, blocked,
                    gravity, track_energy, predicted)
        sum_wall_forces(wbuf, wall_force_total)
        if track_energy:
            _remember_members(clumps, position, velocity, angular_velocity)
        leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
                 external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
                 gravity, damping, dt, reference, has_external, track_energy, disp2, ei)
        dmax = _clump_term(clumps, position, velocity, angular_velocity, orientation, force, torque,
                           external_force, external_torque, has_external, reference, gravity, damping, dt,
                           track_energy, mass, inertia, ei)
        wdisp = move_walls(wall_point, wall_normal, wall_velocity, wall_reference, wall_force_total,
                           track_energy, work_walls, dt)
        wdisp = _move_meshes(facets, wdisp, dt)
        clock[0] += dt
        clock[1] += 1.0
        for t in range(disp2.shape[0]):
            dmax = max(dmax, disp2[t])
        disp = math.sqrt(dmax)
        if broken > 0 or 2.0 * disp > margin or disp + wdisp > margin:
            return k + 1, True, broken
    return n_steps, False, broken
