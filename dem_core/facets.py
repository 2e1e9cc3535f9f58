"""Triangular facets (container geometry) and surface-mesh import.

Contract
--------
:class:`FacetState` holds every facet of a scene as SoA arrays: vertices are
stored per mesh (a mesh is one rigid body: it moves with a prescribed velocity
and angular velocity about its centre), triangles index the global vertex
array. The candidate list of sphere–facet pairs and its history live in the
same dataclass (rows sorted by particle, then facet). Forces reported are
those the spheres exert on the facets [N] and on each mesh (force [N] and
torque about the mesh centre [N m]) during the last step.

:func:`read_surface_mesh` reads any surface mesh meshio reads (STL, Gmsh
``.msh``, VTK/VTU, OBJ, PLY, ...): triangles are taken as they are, quads are
split into two triangles along their first diagonal; other cells (lines,
vertices, volume cells) are ignored.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, fields

import numpy as np


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


@dataclass
class FacetState:
    """Facets, meshes and sphere–facet candidates.

    Attributes
    ----------
    vertices : (v, 3) float64
        Current vertex positions [m].
    vertex_local : (v, 3) float64
        Vertex positions in the body frame of their mesh [m] (``x = c + R(q) x_local``).
    vertex_mesh : (v,) int32
    vertex_reference : (v, 3) float64
        Vertex positions at the last candidate-list rebuild [m].
    triangles : (f, 3) int32
        Vertex indices of each facet.
    facet_mesh, material : (f,) int32
    group_mask : (f,) uint32
    force : (f, 3) float64
        Force of the spheres on each facet in the last step [N].
    mesh_center, mesh_velocity, mesh_angular_velocity : (m, 3) float64
        Centre of rotation [m], prescribed velocity [m/s] and angular velocity
        [rad/s] (world frame) of each mesh.
    mesh_orientation : (m, 4) float64
        Rotation ``(w, x, y, z)`` of each mesh since it was added.
    mesh_force, mesh_torque : (m, 3) float64
        Resultant force [N] and torque about the centre [N m] on each mesh.
    particle, index : (q,) int32
        Sphere–facet candidates (sorted by particle, then facet).
    shear, rolling, contact_force : (q, 3) float64
        Tangential spring and rolling moment on the sphere, and the contact force
        on the sphere [N] of the last step.
    point : (q, 3) float64; dist : (q,) float64; region : (q,) int8
        Contact point, centre distance (< 0: inactive) and region (0 face, 1 edge,
        2 vertex) of the last step.
    """

    vertices: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    vertex_local: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    vertex_mesh: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    vertex_reference: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    triangles: np.ndarray = field(default_factory=lambda: _empty((0, 3), np.int32))
    facet_mesh: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    material: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    group_mask: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint32))
    force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    mesh_center: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    mesh_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    mesh_angular_velocity: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    mesh_orientation: np.ndarray = field(default_factory=lambda: _empty((0, 4)))
    mesh_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    mesh_torque: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    particle: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    index: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    rolling: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    contact_force: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    point: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    dist: np.ndarray = field(default_factory=lambda: _empty((0,)))
    region: np.ndarray = field(default_factory=lambda: _empty((0,), np.int8))

    @property
    def n(self) -> int:
        """Number of facets (triangles)."""
        return self.triangles.shape[0]

    @property
    def n_meshes(self) -> int:
        """Number of meshes (rigid groups of facets)."""
        return self.mesh_center.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def read_surface_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(v, 3)`` [file units] and triangles ``(f, 3)`` of a surface mesh file.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If meshio cannot read the file (the message names it and meshio's
        reason), or the mesh has no triangles (nor quads).
    """
    import meshio

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"mesh file {path!r} does not exist")
    try:
        mesh = meshio.read(path)
    except Exception as error:  # meshio raises many types (ReadError, KeyError, ...)
        raise ValueError(f"meshio cannot read mesh file {path!r}: {type(error).__name__}: {error}") from None
    return mesh_triangles(mesh, name=repr(path))


def mesh_triangles(mesh, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a :class:`meshio.Mesh` (quads split, other cells ignored)."""
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f"{name}: points must have shape (n, 3), got {points.shape}")
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(len(points))])
    tris = []
    kinds = []
    for block in mesh.cells:
        kinds.append(block.type)
        data = np.asarray(block.data, dtype=np.int64)
        if block.type == "triangle":
            tris.append(data)
        elif block.type == "quad":
            tris.append(data[:, [0, 1, 2]])
            tris.append(data[:, [0, 2, 3]])
    if not tris or sum(len(t) for t in tris) == 0:
        raise ValueError(f"{name} has no triangles (cell types: {sorted(set(kinds)) or 'none'})")
    tri = np.concatenate(tris)
    return points, tri
