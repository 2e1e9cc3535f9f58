r"""scikit-fem weak forms, bases and Gauss-point kinematics of small-strain solid mechanics.

Contract
--------
Pure functions on scikit-fem objects. Stresses and tangents reach the forms
as ``w`` arrays at the quadrature points of a :class:`skfem.CellBasis`:

* ``stress``  shape ``(n_voigt, n_elements, n_qp)`` [Pa],
* ``tangent`` shape ``(n_voigt, n_voigt, n_elements, n_qp)`` [Pa],

with ``n_voigt = 3`` (``xx, yy, xy``) in plane strain and ``6``
(``xx, yy, zz, yz, xz, xy``) in 3D; shears of strains are engineering
shears. Gauss points are numbered element-major: point ``g = e * n_qp + q``.
scikit-fem stores coordinates as ``(dim, n)``; functions returning points to
the rest of multigrain give ``(n, 3)`` (2D padded with z = 0).

Weak form of quasi-static equilibrium (small strain) [1]_:

.. math::
    R(u; v) = \int_\Omega \sigma(u) : \nabla^s v \,dx
              - \int_\Omega b \cdot v \,dx - \int_{\Gamma_t} t \cdot v \,ds = 0,
    \qquad
    K(du, v) = \int_\Omega \nabla^s v : \mathbb D : \nabla^s du \,dx .

References
----------
.. [1] Zienkiewicz, O. C., Taylor, R. L. & Fox, D. D. (2014). The Finite Element
       Method for Solid and Structural Mechanics, 7th ed., Elsevier, ch. 2-3.
.. [2] Gustafsson, T. & McBain, G. D. (2020). scikit-fem: A Python package for
       finite element assembly. JOSS 5(52), 2369.
"""
from __future__ import annotations

import contextlib
import io
import os

import meshio
import numpy as np
import skfem
from skfem import BilinearForm, LinearForm
from skfem.helpers import sym_grad

#: Voigt components (indices into the 3D 6-vector) used in each dimension
VOIGT_INDEX = {2: np.array([0, 1, 5]), 3: np.arange(6)}

_ELEMENTS = {
    ("RefTri", 1): skfem.ElementTriP1, ("RefTri", 2): skfem.ElementTriP2,
    ("RefQuad", 1): skfem.ElementQuad1, ("RefQuad", 2): skfem.ElementQuad2,
    ("RefTet", 1): skfem.ElementTetP1, ("RefTet", 2): skfem.ElementTetP2,
    ("RefHex", 1): skfem.ElementHex1, ("RefHex", 2): skfem.ElementHex2,
}
_SIMPLEX = ("RefTri", "RefTet")


#: meshio formats that hold surfaces or drawings, not the 2D/3D cells of a FEM mesh
_SURFACE_FORMATS = {"obj", "off", "ply", "stl", "svg", "wkt"}
#: formats tried first where meshio lists several for one extension (.msh: gmsh, then ansys)
_PREFERRED = {"gmsh": 0}


def mesh_formats() -> dict[str, list[str]]:
    """File extensions :func:`load_mesh` reads -> meshio formats tried in order."""
    return {ext: sorted(fmts, key=lambda f: _PREFERRED.get(f, 1))
            for ext, fmts in sorted(meshio.extension_to_filetypes.items())
            if not set(fmts) & _SURFACE_FORMATS}


def _check_gmsh_complete(path: str) -> None:
    """Every gmsh section closes with ``$End<Section>``: a file whose last line is not such a
    line was cut, and meshio may have read a cut last line as a wrong element or node."""
    with open(path, "rb") as fh:
        fh.seek(max(0, os.path.getsize(path) - 256))
        tail = fh.read().rstrip()
    last = tail.rsplit(b"\n", 1)[-1].strip()
    if not last.startswith(b"$End"):
        end = last[-40:]
        shown = repr(end.decode("ascii")) if all(32 <= c < 127 for c in end) else "binary data"
        raise ValueError(f"mesh file {path!r} is truncated: a gmsh file ends with a $End<Section> "
                         f"line, this one with {shown}")


def _read_mesh_file(path: str) -> skfem.Mesh:
    """Read a mesh file with meshio; ValueError naming the file and what is wrong."""
    formats = mesh_formats()
    name = os.path.basename(path).lower()
    ext = max((e for e in formats if name.endswith(e)), key=len, default=None)
    if ext is None:
        shown = os.path.splitext(name)[1] or "(none)"
        raise ValueError(f"mesh file {path!r} has an unsupported extension {shown!r}; supported: "
                         f"{', '.join(formats)}")
    if os.path.isdir(path):
        raise IsADirectoryError(f"mesh file {path!r} is a folder")
    if os.path.getsize(path) == 0:
        raise ValueError(f"mesh file {path!r} is empty (0 bytes)")
    reasons, unusable = [], False
    for fmt in formats[ext]:
        log = io.StringIO()
        try:
            # meshio prints a reader's ReadError and calls sys.exit(1): keep both in here
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                m = meshio.read(path, file_format=fmt)
        except SystemExit:
            lines = [ln.strip() for ln in log.getvalue().splitlines() if ln.strip()
                     and not ln.lstrip().startswith(("Warning", "Error: Couldn't read"))]
            reasons.append(f"{fmt}: {lines[0] if lines else 'no valid ' + fmt + ' data'}")
            continue
        except Exception as exc:   # noqa: BLE001 - meshio readers raise anything on garbage
            reasons.append(f"{fmt}: {type(exc).__name__}: {exc}")
            continue
        if fmt == "gmsh":
            _check_gmsh_complete(path)
        try:
            from skfem.io.meshio import from_meshio
            with np.errstate(all="ignore"):
                return from_meshio(m)
        except Exception as exc:   # noqa: BLE001 - no usable cells, bad connectivity
            cells = sorted({c.type for c in m.cells}) or ["none"]
            unusable = True
            reasons.append(f"{fmt}: read {len(m.points)} points and cells {cells}, but scikit-fem cannot "
                           f"use them ({type(exc).__name__}: {exc})")
    if "gmsh" in formats[ext] and not unusable:
        with open(path, "rb") as fh:
            if fh.read(11) == b"$MeshFormat":
                _check_gmsh_complete(path)              # name a cut file as truncated
    what = "has no cells a FEM mesh can use" if unusable else "cannot be read (garbage or truncated?)"
    raise ValueError(f"mesh file {path!r} {what} as {' or '.join(formats[ext])}: {'; '.join(reasons)}")


def load_mesh(mesh) -> skfem.Mesh:
    """A scikit-fem mesh from a mesh, a :class:`meshio.Mesh` or a file meshio reads.

    Parameters
    ----------
    mesh : skfem.Mesh, meshio.Mesh, str or os.PathLike
        A file (gmsh ``.msh``, ``.vtu``, ... :func:`mesh_formats`) is read with
        meshio and converted like :meth:`skfem.Mesh.load`, which keeps gmsh
        physical groups as named boundaries/subdomains.

    Raises
    ------
    FileNotFoundError
        If a file name does not exist.
    ValueError
        If a file has an unsupported extension (the message lists the supported
        ones), cannot be read (garbage, truncated) or holds no 2D/3D cells.
    TypeError
        If `mesh` is none of the above or not 2D/3D.
    """
    source = None
    if isinstance(mesh, (str, os.PathLike)):
        source = os.fspath(mesh)
        if not os.path.exists(source):
            raise FileNotFoundError(f"mesh file {source!r} does not exist")
        mesh = _read_mesh_file(source)
    elif type(mesh).__name__ == "Mesh" and type(mesh).__module__.startswith("meshio"):
        from skfem.io.meshio import from_meshio
        mesh = from_meshio(mesh)
    if not isinstance(mesh, skfem.Mesh):
        raise TypeError(f"mesh must be a skfem.Mesh, a meshio.Mesh or a file name, got {type(mesh).__name__}")
    if mesh.dim() not in (2, 3):
        if source is not None:
            raise ValueError(f"mesh file {source!r} holds a {mesh.dim()}D mesh "
                             f"({type(mesh).__name__}); need 2D or 3D cells")
        raise TypeError(f"mesh must be 2D or 3D, got dimension {mesh.dim()}")
    return mesh


def vector_element(mesh: skfem.Mesh, order: int) -> skfem.ElementVector:
    """Lagrange vector element of `order` (1 or 2) for the cell type of `mesh`."""
    key = (mesh.elem.refdom.__name__, int(order))
    if order not in (1, 2) or key not in _ELEMENTS:
        raise ValueError(f"order must be 1 or 2 for a {key[0]} mesh, got {order!r}")
    return skfem.ElementVector(_ELEMENTS[key]())


def default_intorder(mesh: skfem.Mesh, order: int) -> int:
    """Quadrature order integrating the stiffness of an undistorted element exactly.

    Simplices: ``max(1, 2 (order - 1))`` (1 point for P1); tensor cells:
    ``2 order`` (2^d Gauss points for Q1, 3^d for Q2).
    """
    if mesh.elem.refdom.__name__ in _SIMPLEX:
        return max(1, 2 * (order - 1))
    return 2 * order


def check_mesh(mesh: skfem.Mesh, basis: skfem.CellBasis) -> None:
    """Raise ``ValueError`` naming inverted or degenerate elements.

    Simplices (affine maps; scikit-fem integrates with ``|det J|`` so the node
    order does not matter): an element whose volume is below ``1e-12 h^d`` is
    degenerate. Quadrilaterals/hexahedra (isoparametric): ``det J`` at every
    quadrature point and at every corner must have one sign within each
    element, otherwise the element is inverted (tangled).
    """
    dim = mesh.dim()
    scale = float(np.ptp(mesh.p, axis=1).max()) or 1.0
    h = scale / max(1.0, mesh.t.shape[1] ** (1.0 / dim))
    refdom = mesh.elem.refdom
    det_q = basis.mapping.detDF(basis.X)                      # (n_el, n_qp)
    if refdom.__name__ in _SIMPLEX:
        bad = np.flatnonzero(np.abs(det_q[:, 0]) <= 1e-12 * h ** dim)
        if bad.size:
            raise ValueError(f"mesh has {bad.size} degenerate (zero-volume) element(s), first ids {bad[:10].tolist()}")
        return
    corners = np.asarray(refdom.p, float)                      # (dim, n_corners)
    det_c = basis.mapping.detDF(corners)
    det = np.concatenate([det_q, det_c], axis=1)
    tiny = 1e-12 * h ** dim
    bad = np.flatnonzero(~((det > tiny).all(axis=1) | (det < -tiny).all(axis=1)))
    if bad.size:
        raise ValueError(f"mesh has {bad.size} inverted (tangled or degenerate) element(s): the "
                         f"Jacobian determinant changes sign or vanishes; first ids {bad[:10].tolist()}")


def dof_components(basis: skfem.CellBasis) -> np.ndarray:
    """Component (0 = x, 1 = y, 2 = z) of every global DOF of a vector basis, shape (N,)."""
    comp = np.full(basis.N, -1, dtype=np.int64)
    for rows in (basis.nodal_dofs, basis.facet_dofs, basis.edge_dofs, basis.interior_dofs):
        if rows.size:
            for c in range(rows.shape[0]):
                comp[rows[c]] = c
    if (comp < 0).any():
        raise ValueError("basis has DOFs that are not vector components")
    return comp


def as_points(x: np.ndarray) -> np.ndarray:
    """scikit-fem coordinates ``(dim, ...)`` -> multigrain points ``(n, 3)`` (z = 0 in 2D)."""
    x = np.asarray(x)
    flat = x.reshape(x.shape[0], -1).T
    out = np.zeros((flat.shape[0], 3))
    out[:, : x.shape[0]] = flat
    return out


def gauss_points(basis: skfem.CellBasis) -> np.ndarray:
    """Coordinates of all Gauss points [m], shape (n_elements * n_qp, 3), element-major."""
    return as_points(basis.mapping.F(basis.X))


def gauss_weights(basis: skfem.CellBasis) -> np.ndarray:
    """Integration weights ``|det J| w_q`` [m^dim] of all Gauss points, shape (n_gp,)."""
    return np.asarray(basis.dx).reshape(-1)


def strain_voigt(grad: np.ndarray) -> np.ndarray:
    r"""Engineering Voigt strain of a displacement gradient.

    Parameters
    ----------
    grad : ndarray, shape (dim, dim, ...)
        :math:`\partial u_i / \partial x_j` [-].

    Returns
    -------
    ndarray, shape (n_voigt, ...)
        Strain [-]; 2D: :math:`(\varepsilon_{xx}, \varepsilon_{yy}, \gamma_{xy})`;
        3D: :math:`(\varepsilon_{xx}, \varepsilon_{yy}, \varepsilon_{zz}, \gamma_{yz}, \gamma_{xz}, \gamma_{xy})`.
    """
    if grad.shape[0] == 2:
        return np.array([grad[0, 0], grad[1, 1], grad[0, 1] + grad[1, 0]])
    return np.array([grad[0, 0], grad[1, 1], grad[2, 2], grad[1, 2] + grad[2, 1],
                     grad[0, 2] + grad[2, 0], grad[0, 1] + grad[1, 0]])


def gauss_strain(basis: skfem.CellBasis, u: np.ndarray) -> np.ndarray:
    """Full 3D engineering Voigt strain at all Gauss points, shape (n_gp, 6).

    Plane strain: ``zz, yz, xz`` components are zero.
    """
    grad = basis.interpolate(u).grad                          # (dim, dim, n_el, n_qp)
    e = strain_voigt(grad)
    out = np.zeros((e.shape[1] * e.shape[2], 6))
    out[:, VOIGT_INDEX[grad.shape[0]]] = e.reshape(e.shape[0], -1).T
    return out


def to_quadrature(values: np.ndarray, basis: skfem.CellBasis) -> np.ndarray:
    """Per-Gauss-point arrays ``(n_gp, *shape)`` -> scikit-fem ``w`` layout ``(*shape, n_el, n_qp)``."""
    n_el, n_qp = basis.dx.shape
    values = np.asarray(values)
    v = values.reshape((n_el, n_qp) + values.shape[1:])
    return np.moveaxis(np.moveaxis(v, 0, -1), 0, -1)


@LinearForm
def internal_force(v, w):
    r""":math:`\int \sigma : \nabla^s v\,dx` with ``w['stress']`` in reduced Voigt form."""
    return np.einsum("i...,i...->...", w["stress"], strain_voigt(v.grad))


@BilinearForm
def tangent_stiffness(u, v, w):
    r""":math:`\int \nabla^s v : \mathbb D : \nabla^s u\,dx` with ``w['tangent']`` in reduced Voigt form."""
    return np.einsum("i...,ij...,j...->...", strain_voigt(v.grad), w["tangent"], strain_voigt(u.grad))


@LinearForm
def vector_load(v, w):
    r""":math:`\int f \cdot v` with ``w['load']`` of shape (dim, ...) (body force [N/m^3] or traction [Pa])."""
    return np.einsum("i...,i...->...", w["load"], v)
