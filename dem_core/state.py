"""Structure-of-arrays state of a DEM scene.

Contract
--------
Every attribute is one C-contiguous NumPy array; kernels receive these arrays,
never the dataclass. Row ``k`` of every particle array describes particle ``k``;
the order is the order in which particles were added and never changes, so a
particle index is a stable id for the exchange interface and for checkpoints.

Units are SI (m, kg, s, N, rad, K).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

#: bit masks of the blocked degrees of freedom, ``ParticleState.blocked``
DOF_X, DOF_Y, DOF_Z, DOF_RX, DOF_RY, DOF_RZ = 1, 2, 4, 8, 16, 32
DOF_ALL = 63
DOF_NAMES = {"x": DOF_X, "y": DOF_Y, "z": DOF_Z, "rx": DOF_RX, "ry": DOF_RY, "rz": DOF_RZ}


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


@dataclass
class ParticleState:
    """Per-sphere arrays.

    Attributes
    ----------
    position, velocity, angular_velocity : (n, 3) float64
        Centre [m], velocity [m/s] and angular velocity [rad/s]. With the
        leapfrog integrator velocities live at half steps, ``t - dt/2``.
    orientation : (n, 4) float64
        Unit quaternion ``(w, x, y, z)``.
    force, torque : (n, 3) float64
        Sum of contact forces [N] and torques [N m] of the last step (no gravity,
        no external terms).
    external_force, external_torque : (n, 3) float64
        Extra terms [N], [N m] added every step (written by coupled solvers).
    prescribed_velocity : (n, 3) float64
        Velocity [m/s] imposed on the blocked translational DOFs.
    radius, mass, inertia : (n,) float64
        Radius [m], mass [kg], moment of inertia [kg m^2] (``2/5 m r^2``).
    temperature : (n,) float64
        Temperature [K], carried for coupled heat solvers.
    material : (n,) int32
        Index into the scene's material table.
    blocked : (n,) uint8
        Bit mask of blocked DOFs (``DOF_X | DOF_Y ...``).
    group_mask : (n,) uint32
        Two bodies interact only when ``mask_a & mask_b != 0``.
    """

    position: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    angular_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    orientation: np.ndarray = field(default_factory=lambda: _empty((0, 4)))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    external_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    external_torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    prescribed_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    radius: np.ndarray = field(default_factory=lambda: _empty((0,)))
    mass: np.ndarray = field(default_factory=lambda: _empty((0,)))
    inertia: np.ndarray = field(default_factory=lambda: _empty((0,)))
    temperature: np.ndarray = field(default_factory=lambda: _empty((0,)))
    material: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    blocked: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    group_mask: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint32))

    @property
    def n(self) -> int:
        return self.radius.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def append(self, **values: np.ndarray) -> None:
        """Append rows; ``values`` must hold every attribute with matching length."""
        for f in fields(self):
            old = getattr(self, f.name)
            new = np.ascontiguousarray(values[f.name], dtype=old.dtype)
            setattr(self, f.name, np.ascontiguousarray(np.concatenate([old, new])))


@dataclass
class WallState:
    """Infinite planar walls; a sphere touches a wall from the side its normal points to.

    Attributes
    ----------
    point, normal, velocity : (m, 3) float64
        A point on the plane [m], the unit normal pointing into the domain, and
        the prescribed translation velocity [m/s].
    force : (m, 3) float64
        Force exerted by the particles on the wall during the last step [N].
    material : (m,) int32
    group_mask : (m,) uint32
    """

    point: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    normal: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    material: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    group_mask: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint32))

    @property
    def n(self) -> int:
        return self.point.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def append(self, **values: np.ndarray) -> None:
        for f in fields(self):
            old = getattr(self, f.name)
            new = np.ascontiguousarray(values[f.name], dtype=old.dtype)
            setattr(self, f.name, np.ascontiguousarray(np.concatenate([old, new])))


@dataclass
class ContactState:
    """Candidate pairs of the Verlet list and their history.

    Sphere–sphere pairs are sorted by ``(i, j)`` with ``i < j``; sphere–wall pairs
    by ``(particle, wall)``. A candidate whose bodies do not touch has zero
    history and zero force.

    Attributes
    ----------
    pair_i, pair_j : (p,) int32
    shear : (p, 3) float64
        Elastic tangential spring force on ``i`` [N], kept across steps.
    rolling : (p, 3) float64
        Elastic rolling moment on ``i`` [N m] (zeros when no material rolls).
    pair_force : (p, 3) float64
        Total contact force on ``i`` [N] of the last step (``j`` gets the opposite).
    wall_particle, wall_index : (q,) int32
    wall_shear, wall_rolling, wall_force : (q, 3) float64
        Same for sphere–wall candidates (force on the particle).
    """

    pair_i: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    pair_j: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    rolling: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    pair_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_particle: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    wall_index: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    wall_shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_rolling: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    wall_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}
