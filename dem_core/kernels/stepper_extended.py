"""Many time steps in one compiled call for scenes with bonds, clumps or facets.

The step of :func:`~dem_core.kernels.stepper.advance` with three more terms
(a scene without bonds, clumps and facets never comes here, so its path is
unchanged)::

    sphere-sphere, sphere-wall contact forces          (as advance)
    bond forces (cohesion.bond_forces)                  -> buffers row 0
    sphere-facet forces (facets.sphere_facet_forces)    -> buffers row 0
    leapfrog of all spheres                             (as advance)
    clumps: member forces -> rigid bodies, members placed (clumps.integrate_clumps)
    walls move; meshes move (facets.move_meshes)
    Verlet check: spheres, clump members, walls and facet vertices

It stops early when the candidate lists must be rebuilt, including right
after a bond broke (the pair then needs an ordinary contact candidate).
"""
from __future__ import annotations

import math

from coupling._jit import JIT, kernel
from .clumps import integrate_clumps
from .cohesion import bond_forces
from .facets import move_meshes, sphere_facet_forces
from .integrate import leapfrog
from .stepper import contact_forces, move_walls, sum_wall_forces


@kernel(**JIT)
def advance_extended(laws, n_steps, dt, position, velocity, angular_velocity, orientation, force, torque,
                     external_force, external_torque, prescribed_velocity, radius, mass, inertia, material,
                     blocked, table, pair_i, pair_j, shear, rolling, pair_force,
                     wall_point, wall_normal, wall_velocity, wall_material, wall_force_total,
                     wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                     use_rolling, gravity, damping, reference, wall_reference, margin, has_external,
                     track_energy, predict, fbuf, tbuf, wbuf, ec, ei, disp2, clock, work_walls,
                     fast, scratch, selected,
                     bond_i, bond_j, bond_rest, bond_kn, bond_ks, bond_kr, bond_kt, bond_fn_max, bond_fs_max,
                     bond_mb_max, bond_mt_max, bond_friction, bond_fragile, bond_shear, bond_bending,
                     bond_twisting, bond_normal_force, bond_state, bond_break_time, bond_break_position,
                     vertices, vertex_local, vertex_mesh, vertex_reference, triangles, facet_mesh,
                     facet_material, facet_force, mesh_center, mesh_orientation, mesh_velocity,
                     mesh_angular_velocity, mesh_force, mesh_torque, facet_particle, facet_index,
                     facet_shear, facet_rolling, facet_contact_force, facet_point, facet_dist, facet_region,
                     clump_position, clump_velocity, clump_momentum, clump_angular_velocity,
                     clump_orientation, clump_mass, clump_inertia, clump_force, clump_torque,
                     member_start, members, member_offset, member_orientation, member_before):
    """Advance up to ``n_steps`` steps; returns ``(steps_done, needs_rebuild, bonds_broken)``.

    Arguments up to ``selected`` are those of :func:`~dem_core.kernels.stepper.advance`;
    then the bond arrays (:class:`~dem_core.bonds.BondState`), the facet arrays
    (:class:`~dem_core.facets.FacetState`) and the clump arrays
    (:class:`~dem_core.clumps.ClumpState`) and ``member_before`` (``(m, 9)`` scratch for
    the members' energy with ``track_energy``); empty arrays switch a term off.
    """
    broken = 0
    for k in range(n_steps):
        contact_forces(laws, position, velocity, angular_velocity, radius, mass, material, table, pair_i,
                       pair_j, shear, rolling, pair_force, wall_point, wall_normal, wall_velocity,
                       wall_material, wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                       use_rolling, dt, fbuf, tbuf, wbuf, ec, predict, force, torque, inertia,
                       blocked, gravity, fast, scratch, selected)
        if bond_i.shape[0] > 0:
            broken += bond_forces(position, velocity, angular_velocity, radius, bond_i, bond_j, bond_rest,
                                  bond_kn, bond_ks, bond_kr, bond_kt, bond_fn_max, bond_fs_max, bond_mb_max,
                                  bond_mt_max, bond_friction, bond_fragile, bond_shear, bond_bending,
                                  bond_twisting, bond_normal_force, bond_state, bond_break_time,
                                  bond_break_position, clock[0], dt, fbuf, tbuf, ec)
        if triangles.shape[0] > 0:
            sphere_facet_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                                vertices, triangles, facet_mesh, facet_material, mesh_center, mesh_velocity,
                                mesh_angular_velocity, facet_particle, facet_index, facet_shear, facet_rolling,
                                facet_contact_force, facet_point, facet_dist, facet_region, use_rolling, dt,
                                fbuf, tbuf, facet_force, mesh_force, mesh_torque, ec, work_walls, predict,
                                force, torque, inertia, blocked, gravity)
        sum_wall_forces(wbuf, wall_force_total)
        if track_energy:
            for q in range(members.shape[0]):
                k = members[q]
                for d in range(3):
                    member_before[q, d] = velocity[k, d]
                    member_before[q, 3 + d] = angular_velocity[k, d]
                    member_before[q, 6 + d] = position[k, d]
        leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
                 external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
                 gravity, damping, dt, reference, has_external, track_energy, disp2, ei)
        dmax = 0.0
        if clump_mass.shape[0] > 0:
            dmax = integrate_clumps(clump_position, clump_velocity, clump_momentum, clump_angular_velocity,
                                    clump_orientation, clump_mass, clump_inertia, clump_force, clump_torque,
                                    member_start, members, member_offset, member_orientation,
                                    position, velocity, angular_velocity, orientation, force, torque,
                                    external_force, external_torque, has_external, reference, gravity,
                                    damping, dt, track_energy, mass, inertia, member_before, ei)
        wdisp = move_walls(wall_point, wall_normal, wall_velocity, wall_reference, wall_force_total,
                           track_energy, work_walls, dt)
        if mesh_center.shape[0] > 0:
            wdisp = max(wdisp, move_meshes(mesh_center, mesh_orientation, mesh_velocity, mesh_angular_velocity,
                                           vertex_mesh, vertex_local, vertices, vertex_reference, dt))
        clock[0] += dt
        clock[1] += 1.0
        for t in range(disp2.shape[0]):
            dmax = max(dmax, disp2[t])
        disp = math.sqrt(dmax)
        if broken > 0 or 2.0 * disp > margin or disp + wdisp > margin:
            return k + 1, True, broken
    return n_steps, False, broken
