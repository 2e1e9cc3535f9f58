r"""Clumps: rigid aggregates of spheres, their state and mass properties.

Contract
--------
A clump is made of member spheres that stay in the particle arrays (they
collide, appear in VTK output and have the clump's velocity field); the
clump itself is one rigid body (:class:`ClumpState`, integrated by
:mod:`dem_core.kernels.clumps`). Contacts between members of the same clump
are never created (the pairs are removed from the candidate list).
Blocking DOFs of members has no effect (a clump moves as a whole).

Mass properties of the union of the members
-------------------------------------------
With uniform density ``rho``, mass, centre of mass and inertia tensor of the
*union* of the member spheres (an overlap counts once):

* members that do not overlap: exact, from the sphere terms
  :math:`m_k = \tfrac43\pi\rho r_k^3`, :math:`I_k = \tfrac25 m_k r_k^2` and the
  parallel-axis theorem :math:`I = \sum_k I_k\,\mathbb 1 + m_k(|s_k|^2\mathbb 1 - s_k s_k^T)`;
* overlapping members: voxel (midpoint-rule) integration over the bounding box
  of the union on a ``resolution^3`` grid, each cell counted once if its
  centre lies in any member (grid centred on the box), and the sums of the cell masses ``rho h^3``,
  moments and second moments; the error decreases as ``O(h)`` at worst
  (``~1e-3`` relative at the default 160 cells per box edge, see
  tests/test_clumps.py).

The principal axes (eigenvectors of the tensor) become the body frame; the
clump orientation is the rotation from that frame to the world.

References
----------
.. [1] Goldstein, H., Poole, C., Safko, J. (2002). Classical Mechanics, 3rd ed., ch. 5.
.. [2] Ferellec, J.-F., McDowell, G. R. (2010). A method to model realistic particle
   shape and inertia in DEM. Granular Matter 12:459 (overlapping clumps need a
   volume integration of the union).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


@dataclass
class ClumpState:
    """Per-clump arrays and the member lists.

    Attributes
    ----------
    position, velocity : (c, 3) float64
        Centre of mass [m] and its velocity [m/s] (half steps, as spheres).
    angular_momentum : (c, 3) float64
        Angular momentum about the centre, world frame [kg m^2/s] (half steps).
    angular_velocity : (c, 3) float64
        World-frame angular velocity [rad/s] at the last half step.
    orientation : (c, 4) float64
        Unit quaternion ``(w, x, y, z)`` from the body (principal) frame to the world.
    mass : (c,) float64; inertia : (c, 3) float64
        Mass [kg] and principal moments [kg m^2].
    force, torque : (c, 3) float64
        Contact + external resultant [N] and torque about the centre [N m] of the last step.
    member_start : (c + 1,) int64
        Members of clump ``c`` are ``members[member_start[c]:member_start[c+1]]``.
    members : (m,) int32
        Particle indices.
    member_offset : (m, 3) float64
        Member centre in the body frame [m].
    member_orientation : (m, 4) float64
        Member orientation relative to the body frame.
    """

    position: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    angular_momentum: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    angular_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    orientation: np.ndarray = field(default_factory=lambda: _empty((0, 4)))
    mass: np.ndarray = field(default_factory=lambda: _empty((0,)))
    inertia: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    member_start: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    members: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    member_offset: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    member_orientation: np.ndarray = field(default_factory=lambda: _empty((0, 4)))

    @property
    def n(self) -> int:
        """Number of clumps."""
        return self.mass.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def clump_of(self, n_particles: int) -> np.ndarray:
        """``(n_particles,)`` int64: clump index of each particle, -1 for free spheres."""
        out = np.full(n_particles, -1, np.int64)
        counts = np.diff(self.member_start)
        out[self.members] = np.repeat(np.arange(self.n), counts)
        return out


def _overlapping(centers, radii) -> bool:
    d = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=2)
    s = radii[:, None] + radii[None, :]
    np.fill_diagonal(d, np.inf)
    return bool(np.any(d < s))


def mass_properties(centers, radii, density, resolution=160):
    """Mass [kg], centre of mass [m] and inertia tensor about it [kg m^2] of a union of spheres.

    Parameters
    ----------
    centers : (k, 3) ndarray
        Member centres [m].
    radii : (k,) ndarray
        Member radii [m].
    density : float
        [kg/m^3].
    resolution : int
        Voxel cells along the longest edge of the bounding box (overlapping
        members only).

    Returns
    -------
    mass, center, tensor, exact : float, (3,), (3, 3), bool
        Mass [kg], centre of mass [m], inertia tensor [kg m^2]; ``exact`` is False
        when the voxel integration was used.
    """
    centers = np.asarray(centers, np.float64)
    radii = np.asarray(radii, np.float64)
    if not _overlapping(centers, radii):
        m = density * 4.0 / 3.0 * np.pi * radii ** 3
        mass = float(m.sum())
        com = (m[:, None] * centers).sum(0) / mass
        s = centers - com
        tensor = np.zeros((3, 3))
        for mk, rk, sk in zip(m, radii, s):
            tensor += (0.4 * mk * rk ** 2 + mk * sk @ sk) * np.eye(3) - mk * np.outer(sk, sk)
        return mass, com, tensor, True
    lo = (centers - radii[:, None]).min(0)
    hi = (centers + radii[:, None]).max(0)
    h = float((hi - lo).max()) / int(resolution)
    dims = np.maximum(np.ceil((hi - lo) / h).astype(int), 1)
    mid = 0.5 * (lo + hi)  # grid centred on the box: symmetric clumps keep their symmetry
    axes = [mid[a] + (np.arange(dims[a]) - 0.5 * (dims[a] - 1)) * h for a in range(3)]
    cell = density * h ** 3
    mass = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))
    gx, gy = np.meshgrid(axes[0], axes[1], indexing="ij")
    gx = gx.ravel()
    gy = gy.ravel()
    for z in axes[2]:  # one z slab at a time keeps the memory at dims[0] * dims[1]
        inside = np.zeros(gx.size, bool)
        for c, r in zip(centers, radii):
            dz2 = (z - c[2]) ** 2
            if dz2 >= r * r:
                continue
            inside |= (gx - c[0]) ** 2 + (gy - c[1]) ** 2 < r * r - dz2
        if not inside.any():
            continue
        p = np.column_stack([gx[inside], gy[inside], np.full(int(inside.sum()), z)])
        mass += cell * p.shape[0]
        first += cell * p.sum(0)
        second += cell * p.T @ p
    com = first / mass
    cov = second - mass * np.outer(com, com)  # sum m x x^T about the centre
    tensor = np.trace(cov) * np.eye(3) - cov
    return mass, com, tensor, False


def quaternion_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a proper rotation matrix (Shepperd's method)."""
    m = rot
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
