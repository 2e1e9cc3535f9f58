"""Many time steps in one compiled call.

:func:`advance` runs the step sequence (contact forces, leapfrog, wall motion,
Verlet check) up to ``n_steps`` times without returning to Python, and stops
early when the candidate lists must be rebuilt. This keeps the per-step cost of
small scenes at the cost of the kernels instead of the Python dispatch.
"""
from __future__ import annotations

import math

from coupling._jit import JIT, kernel, njit
from .forces import sphere_sphere_forces, sphere_wall_forces
from .integrate import leapfrog


@kernel(**JIT)
def contact_forces(laws, position, velocity, angular_velocity, radius, mass, material, table, pair_i, pair_j,
                   shear, rolling, pair_force, wall_point, wall_normal, wall_velocity, wall_material,
                   wall_particle, wall_index, wall_shear, wall_rolling, wall_force, use_rolling, dt,
                   fbuf, tbuf, wbuf, ec, predict, force, torque, inertia, blocked, gravity,
                   fast, scratch, selected):
    """Sphere–sphere then sphere–wall contact forces of one step into the buffers."""
    sphere_sphere_forces(laws, position, velocity, angular_velocity, radius, mass, material, table,
                         pair_i, pair_j, shear, rolling, pair_force, use_rolling, dt, fbuf, tbuf, ec,
                         predict, force, torque, inertia, blocked, gravity,
                         fast, scratch, selected)
    if wall_particle.shape[0] > 0:
        sphere_wall_forces(laws, position, velocity, angular_velocity, radius, mass, material,
                           wall_point, wall_normal, wall_velocity, wall_material, table,
                           wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                           use_rolling, dt, fbuf, tbuf, wbuf, ec, predict, force, torque, inertia,
                           blocked, gravity)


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


@kernel(**JIT)
def advance(laws, n_steps, dt, position, velocity, angular_velocity, orientation, force, torque,
            external_force, external_torque, prescribed_velocity, radius, mass, inertia, material,
            blocked, table, pair_i, pair_j, shear, rolling, pair_force,
            wall_point, wall_normal, wall_velocity, wall_material, wall_force_total,
            wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
            use_rolling, gravity, damping, reference, wall_reference, margin, has_external,
            track_energy, predict, fbuf, tbuf, wbuf, ec, ei, disp2, clock, work_walls,
            fast, scratch, selected):
    """Advance up to ``n_steps`` steps; returns ``(steps_done, needs_rebuild)``.

    ``clock = [time, step_count]`` is updated in place; ``work_walls[0]``
    accumulates the work done by moving walls on the spheres [J].
    ``laws``: the scene's law tuple (:func:`dem_core.laws.slots`);
    ``fast, scratch, selected``: the block fast path of
    :func:`~dem_core.kernels.forces.sphere_sphere_forces` and its work arrays.
    """
    for k in range(n_steps):
        contact_forces(laws, position, velocity, angular_velocity, radius, mass, material, table, pair_i,
                       pair_j, shear, rolling, pair_force, wall_point, wall_normal, wall_velocity,
                       wall_material, wall_particle, wall_index, wall_shear, wall_rolling, wall_force,
                       use_rolling, dt, fbuf, tbuf, wbuf, ec, predict, force, torque, inertia,
                       blocked, gravity, fast, scratch, selected)
        sum_wall_forces(wbuf, wall_force_total)
        leapfrog(position, velocity, angular_velocity, orientation, force, torque, external_force,
                 external_torque, prescribed_velocity, mass, inertia, blocked, fbuf, tbuf,
                 gravity, damping, dt, reference, has_external, track_energy, disp2, ei)
        wdisp = move_walls(wall_point, wall_normal, wall_velocity, wall_reference, wall_force_total,
                           track_energy, work_walls, dt)
        clock[0] += dt
        clock[1] += 1.0
        dmax = 0.0
        for t in range(disp2.shape[0]):
            dmax = max(dmax, disp2[t])
        disp = math.sqrt(dmax)
        if 2.0 * disp > margin or disp + wdisp > margin:
            return k + 1, True
    return n_steps, False
