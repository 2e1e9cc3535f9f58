r"""3-D pictures of scenes, pore networks and meshes with pyvista, off-screen or in a window.

Contract
--------
:func:`snapshot` renders one picture (PNG, JPEG, BMP or TIFF, chosen by the
file's extension) without a display and writes it atomically
(:mod:`coupling.io.atomic`: a reader sees the previous picture or the new
one). What it draws:

* the spheres of a :class:`dem_core.Scene` with their true radii, coloured by
  a named field (:data:`PARTICLE_FIELDS`: velocity, force, stress,
  temperature, ...) or by any per-sphere array given, with a scalar bar
  showing the field's name and unit;
* the scene's walls (the planes clipped to the box of the scene, seen from
  inside: a wall is drawn only from the side its normal points to, so the
  walls between the camera and the spheres do not hide them), the outline of
  the periodic cell of a :class:`dem_core.cell.PeriodicScene`, and its facet
  meshes;
* optionally a pore network (:class:`flow.PoreNetwork`, or a
  :class:`flow.FlowParticipant` whose current network and pressure are read):
  pores as points at their power centres coloured by pressure [Pa], throats as
  lines;
* optionally a mesh (:class:`meshio.Mesh`, a scikit-fem mesh or a pyvista
  data set), coloured by one of its point or cell arrays or by an array given;
* or the content of a file written by multigrain: a ``.vtu`` or ``.pvd``
  series of the VTK writers (:meth:`dem_core.Scene.write_vtk`,
  :class:`flow.vtk.NetworkSeries`, ...) or a scene checkpoint
  (:meth:`dem_core.Scene.save`, ``.h5``).

:class:`Snapshots` renders such pictures on a schedule, as a scene callback
(every ``N`` steps, like ``scene.add_callback(lambda s: s.write_vtk(folder),
every=N)``) or as a writer of a :class:`coupling.manager.CouplingManager`
(every ``N`` windows or every ``interval`` seconds, like
``manager.write_vtk``), into numbered files ``<prefix>_000000.png``, ...

:func:`view` opens an interactive window (``multigrain view FILE``); without a
display it raises :class:`NoDisplayError`, whose message says to render off-screen
with :func:`snapshot` (``multigrain view FILE --screenshot OUT.png``).

Camera: isometric view from the ``+x, +y, +z`` octant with ``z`` up (gravity
along ``-z``), fitted to what is drawn; ``camera`` takes the other pyvista
views (``"xy"``, ``"xz"``, ``"yz"``, ...) or an explicit camera position
``[(position), (focal point), (view up)]`` [m].

Off-screen rendering needs no X server: VTK renders through EGL or OSMesa
(Mesa's software renderer) when no display is set; ``.ci/run`` installs the
Debian packages it needs, and without any of them
:class:`OffscreenUnavailableError` names them (where VTK alone would crash).
pyvista is imported when the first picture is made; without it an
``ImportError`` says how to install it.

This module is the one place besides the command line that knows every
package (it draws DEM scenes, pore networks and FEM meshes); the physics
packages do not import it.
"""
from __future__ import annotations

import logging
import math
import os
import sys
from collections.abc import Callable, Mapping

import numpy as np

from coupling.io.atomic import atomic_write

__all__ = ["NoDisplayError", "OffscreenUnavailableError", "PARTICLE_FIELDS", "Snapshots",
           "display_available", "offscreen_problem", "snapshot", "view"]

log = logging.getLogger("multigrain")

#: file extensions :func:`snapshot` writes (pyvista's screenshot formats)
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: file extensions :func:`snapshot` and :func:`view` read
FILE_EXTENSIONS = (".vtu", ".vtk", ".vtp", ".pvd", ".h5", ".hdf5")


class NoDisplayError(RuntimeError):
    """An interactive window was asked for where there is no display."""


# ----------------------------------------------------------------------------- particle fields
def _norm(values: np.ndarray) -> np.ndarray:
    return np.linalg.norm(values, axis=1) if values.size else np.zeros(values.shape[0])


def _branches(scene) -> np.ndarray:
    """Branch vectors ``x_j - x_i`` of the candidate sphere pairs (periodic images included)."""
    if hasattr(scene, "branch_vectors"):
        return scene.branch_vectors()
    ps, cs = scene.particles, scene.contacts
    return ps.position[cs.pair_j] - ps.position[cs.pair_i]


def particle_mean_stress(scene) -> np.ndarray:
    r"""Mean stress of each sphere from its contact forces [Pa], tension positive.

    .. math:: \sigma_p = \frac{1}{3 V_p} \sum_{c \in p} l^c \cdot f^c,
       \qquad V_p = \tfrac43 \pi r_p^3,

    with :math:`f^c` the contact force on sphere ``p`` and :math:`l^c` the
    vector from its centre to the contact point: ``(r_p - delta/2) n`` towards
    the other sphere (the point in the middle of the overlap ``delta``, so that
    the two levers of a contact add up to its branch vector and the
    volume-weighted sum over the spheres is the trace of the Love-Weber sum of
    :meth:`dem_core.Scene.stress`), ``-r_p n_w`` towards a wall of inward
    normal :math:`n_w`, the contact point of a facet. Spheres in compression
    have negative values. The force of a candidate pair that does not touch is
    zero, so the sum runs over the candidate lists as they are.

    References
    ----------
    .. [1] Christoffersen, J., Mehrabadi, M. M., Nemat-Nasser, S. (1981). A
       micromechanical description of granular material behavior. J. Appl.
       Mech. 48, 339-344.
    """
    ps, cs = scene.particles, scene.contacts
    n = ps.n
    total = np.zeros(n)
    if cs.pair_i.size:
        d = _branches(scene)
        length = np.linalg.norm(d, axis=1)
        unit = d / np.maximum(length, 1e-300)[:, None]
        fn = np.einsum("ij,ij->i", unit, cs.pair_force)       # n . f_i (< 0 in compression)
        ri, rj = ps.radius[cs.pair_i], ps.radius[cs.pair_j]
        half_overlap = 0.5 * (ri + rj - length)               # contact point mid-overlap
        total += np.bincount(cs.pair_i, (ri - half_overlap) * fn, minlength=n)
        total += np.bincount(cs.pair_j, (rj - half_overlap) * fn, minlength=n)
    if cs.wall_particle.size:
        nw = scene.walls.normal[cs.wall_index]
        p = cs.wall_particle
        total += np.bincount(p, -ps.radius[p] * np.einsum("ij,ij->i", nw, cs.wall_force),
                             minlength=n)
    fs = getattr(scene, "facets", None)
    if fs is not None and fs.particle.size:
        on = fs.dist >= 0.0
        p = fs.particle[on]
        lever = fs.point[on] - ps.position[p]
        total += np.bincount(p, np.einsum("ij,ij->i", lever, fs.contact_force[on]), minlength=n)
    volume = 4.0 / 3.0 * math.pi * ps.radius ** 3
    return total / (3.0 * volume) if n else total


def _coordination(scene) -> np.ndarray:
    ps, cs = scene.particles, scene.contacts
    n = ps.n
    count = np.zeros(n)
    if cs.pair_i.size:
        on = np.any(cs.pair_force != 0.0, axis=1)
        count += np.bincount(cs.pair_i[on], minlength=n) + np.bincount(cs.pair_j[on], minlength=n)
    if cs.wall_particle.size:
        on = np.any(cs.wall_force != 0.0, axis=1)
        count += np.bincount(cs.wall_particle[on], minlength=n)
    return count


#: named per-sphere fields of a scene for ``color_by``: ``name -> (label, unit, function(scene))``
PARTICLE_FIELDS: dict[str, tuple[str, str, Callable]] = {
    "velocity": ("velocity magnitude", "m/s", lambda s: _norm(s.particles.velocity)),
    "angular_velocity": ("angular velocity magnitude", "rad/s",
                         lambda s: _norm(s.particles.angular_velocity)),
    "force": ("contact force magnitude", "N", lambda s: _norm(s.particles.force)),
    "external_force": ("external force magnitude", "N",
                       lambda s: _norm(s.particles.external_force)),
    "stress": ("mean stress (tension > 0)", "Pa", particle_mean_stress),
    "coordination": ("contacts per sphere", "", _coordination),
    "temperature": ("temperature", "K", lambda s: s.particles.temperature.copy()),
    "radius": ("radius", "m", lambda s: s.particles.radius.copy()),
    "mass": ("mass", "kg", lambda s: s.particles.mass.copy()),
    "height": ("height z", "m", lambda s: s.particles.position[:, 2].copy()),
    "material": ("material", "", lambda s: s.particles.material.astype(np.float64)),
    "id": ("sphere index", "", lambda s: np.arange(s.particles.n, dtype=np.float64)),
}

#: units of the arrays our VTK writers store, for the scalar bars of files
_FILE_UNITS = {
    "velocity": "m/s", "velocity_magnitude": "m/s", "angular_velocity": "rad/s",
    "force": "N", "normal_force": "N", "external_force": "N", "mass": "kg", "radius": "m",
    "temperature": "K", "pressure": "Pa", "stress": "Pa", "flux": "m^3/s",
    "conductance": "m^3/(Pa s)", "fluid_area": "m^2", "void_volume": "m^3",
    "inflow": "m^3/s", "bending_moment": "N m", "heat_flux": "W", "displacement": "m",
}


# ----------------------------------------------------------------------------- pyvista
#: ``(libraries that must load, VTK render window)`` tried in order without a display
_OFFSCREEN_WINDOWS = (
    (("libEGL.so.1", "libEGL_mesa.so.0"), "vtkEGLRenderWindow"),     # Mesa's EGL (llvmpipe)
    (("libEGL.so.1", "libEGL_nvidia.so.0"), "vtkEGLRenderWindow"),   # a GPU driver's EGL
    (("libOSMesa.so.8",), "vtkOSOpenGLRenderWindow"),
    (("libOSMesa.so.6",), "vtkOSOpenGLRenderWindow"),
)


class OffscreenUnavailableError(RuntimeError):
    """No library for off-screen rendering (EGL, OSMesa) loads on a machine without a display."""


_INSTALL_HINT = ("on Debian or Ubuntu: `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` "
                 "(Mesa's EGL and its software renderer), or `apt-get install libosmesa6`")


def _choose_offscreen_window() -> None:
    """Without a display, point VTK at an off-screen window it can open.

    VTK (9.4 and later) loads its GL libraries at run time and tries X first,
    which fails with a warning on a machine without a display, then EGL, then
    OSMesa. Where no display exists and the user has not chosen
    (``VTK_DEFAULT_OPENGL_WINDOW`` unset), the first of
    :data:`_OFFSCREEN_WINDOWS` whose libraries load is set for this process.
    If none loads, :class:`OffscreenUnavailableError` is raised here: VTK
    itself would crash the process (a segmentation fault, seen on a Debian
    machine without any GL library).
    """
    if (display_available() or os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
            or not sys.platform.startswith("linux")):
        return
    import ctypes

    for libraries, window in _OFFSCREEN_WINDOWS:
        try:
            for library in libraries:
                ctypes.CDLL(library)
        except OSError:
            continue
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = window
        log.debug("no display: VTK renders off-screen with %s", window)
        return
    tried = "; ".join(" + ".join(libraries) for libraries, _ in _OFFSCREEN_WINDOWS)
    raise OffscreenUnavailableError(
        f"cannot render off-screen: there is no display (DISPLAY is not set) and none of the "
        f"off-screen GL libraries loads (tried {tried}); install them, {_INSTALL_HINT}")


def _pyvista():
    """Import pyvista (and choose VTK's off-screen window), or an ImportError that says
    how to get it; :class:`OffscreenUnavailableError` without a display or a GL library."""
    try:
        import pyvista
    except ImportError as error:
        raise ImportError(
            f"3-D pictures need pyvista, which is not importable here ({error}); install it "
            "with `pip install pyvista` (a dependency of multigrain: `pip install -e .`); "
            f"off-screen rendering on Linux also needs Mesa's EGL or OSMesa, {_INSTALL_HINT}"
        ) from error
    _choose_offscreen_window()
    return pyvista


def display_available() -> bool:
    """Whether an interactive window can be opened: on Linux and BSD a ``DISPLAY`` or
    ``WAYLAND_DISPLAY`` is set; elsewhere (macOS, Windows) True."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def offscreen_problem() -> str | None:
    """Why off-screen rendering does not work here, or None when it does.

    Renders a sphere into a small picture in memory and checks that it is not
    blank (for ``multigrain info``).
    """
    try:
        pv = _pyvista()
        plotter = pv.Plotter(off_screen=True, window_size=(64, 64))
        try:
            plotter.set_background("white")
            plotter.add_mesh(pv.Sphere(), color="red")
            image = plotter.screenshot(return_img=True)
        finally:
            plotter.close()
    except Exception as error:       # report any failure of the GL stack, do not raise it
        return f"{type(error).__name__}: {error}"
    if image is None or np.ptp(np.asarray(image)[..., :3].reshape(-1, 3), axis=0).max() == 0:
        return "a test picture came out blank"
    return None


# ----------------------------------------------------------------------------- checks
def _check_image_path(path) -> str:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a file name (str or os.PathLike), got {path!r}")
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in IMAGE_EXTENSIONS:
        raise ValueError(f"picture file {path!r} must end with one of "
                         f"{', '.join(IMAGE_EXTENSIONS)}, got {ext or 'no extension'!r}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path!r}: folder {folder!r} does not exist")
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write {path!r}: it is a folder")
    return path


def _window_size(value) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in value)
        ok = all(float(v) == int(v) for v in value)
    except (TypeError, ValueError):
        ok = False
    if not ok or not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise ValueError(f"window_size must be two integers (width, height) in [16, 8192] "
                         f"pixels, got {value!r}")
    return width, height


def _per_item_array(name: str, values, n: int, what: str) -> np.ndarray:
    """`values` as a float (n,) array (vectors (n, k) become their magnitude)."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers, got {type(values).__name__}") \
            from None
    if array.ndim == 2 and array.shape[0] == n:
        array = _norm(array)
    if array.shape != (n,):
        raise ValueError(f"{name} must have one value per {what} (shape ({n},) or ({n}, k)), "
                         f"got shape {array.shape}")
    return array


def _labelled(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def _particle_scalars(scene, color_by, fields, unit):
    """``(values (n,), title)`` of the spheres, or ``(None, None)`` for a uniform colour."""
    n = scene.particles.n
    fields = dict(fields or {})
    for key in fields:
        if not isinstance(key, str) or not key:
            raise TypeError(f"fields names must be non-empty strings, got {key!r}")
    if color_by is None:
        return None, None
    if isinstance(color_by, str):
        if color_by in fields:
            value = fields[color_by]
            given_unit = ""
            if isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str):
                value, given_unit = value
            values = _per_item_array(f"fields[{color_by!r}]", value, n, "sphere")
            return values, _labelled(color_by, unit if unit is not None else given_unit)
        if color_by not in PARTICLE_FIELDS:
            valid = sorted(PARTICLE_FIELDS) + sorted(fields)
            raise ValueError(f"unknown color_by field {color_by!r}; valid fields: "
                             f"{', '.join(valid)} (or an array with one value per sphere)")
        label, field_unit, func = PARTICLE_FIELDS[color_by]
        return np.asarray(func(scene), dtype=np.float64), \
            _labelled(label, field_unit if unit is None else unit)
    values = _per_item_array("color_by", color_by, n, "sphere")
    return values, _labelled("value", unit or "")


def _clim(values: np.ndarray, clim):
    if clim is not None:
        try:
            lo, hi = (float(v) for v in clim)
        except (TypeError, ValueError):
            raise ValueError(f"clim must be two numbers (low, high), got {clim!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"clim must be two finite numbers with low < high, got {clim!r}")
        return lo, hi
    finite = values[np.isfinite(values)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    if lo == hi:                       # a constant field: one colour mid-scale
        pad = 0.5 * abs(lo) if lo else 0.5
        lo, hi = lo - pad, hi + pad
    return lo, hi


#: width of the strip at the right of a picture taken by one scalar bar (fraction of the width)
_BAR_STRIP = 0.16


def _bar(title: str, slot: int) -> dict:
    """Scalar-bar settings: vertical bars side by side at the right edge of the picture."""
    return dict(title=title, vertical=True, position_x=1.0 - _BAR_STRIP * (slot + 1) + 0.03,
                position_y=0.12, width=0.05, height=0.72, color="black", title_font_size=14,
                label_font_size=13, fmt="%.3g", n_labels=5)


# ----------------------------------------------------------------------------- drawing
class _Picture:
    """One pyvista plotter with the settings of a picture and its scalar bars."""

    def __init__(self, pv, *, off_screen: bool, window_size, background, cmap):
        self.pv = pv
        self.plotter = pv.Plotter(off_screen=off_screen, window_size=list(window_size))
        self.plotter.set_background(background)
        self.cmap = cmap
        self.bars = 0
        self.extent = []               # (lo, hi) of each drawn item, for the drawing box

    def add(self, mesh, *, title=None, values=None, clim=None, **kwargs):
        """Add `mesh`, coloured by `values` (an array stored on it as `title`) if given."""
        if values is None:
            self.plotter.add_mesh(mesh, **kwargs)
            return
        name = title or "value"
        self.plotter.add_mesh(mesh, scalars=name, cmap=self.cmap, clim=_clim(values, clim),
                              nan_color="lightgray", scalar_bar_args=_bar(name, self.bars),
                              show_scalar_bar=True, **kwargs)
        self.bars += 1

    def close(self):
        self.plotter.close()


def _sphere_resolution(n: int, resolution) -> int:
    if resolution is not None:
        from coupling import checks as chk
        return chk.integer("sphere_resolution", resolution, lo=3, hi=128)
    return 20 if n <= 500 else 12 if n <= 5000 else 8 if n <= 50000 else 6


def _draw_spheres(pic: _Picture, position, radius, values, title, clim, resolution, opacity):
    pv = pic.pv
    if position.shape[0] == 0:
        return
    cloud = pv.PolyData(np.ascontiguousarray(position, dtype=np.float64))
    cloud.point_data["radius"] = np.asarray(radius, dtype=np.float64)
    if values is not None:
        cloud.point_data[title] = values
    res = _sphere_resolution(position.shape[0], resolution)
    ball = pv.Sphere(radius=1.0, theta_resolution=res, phi_resolution=res)
    glyphs = cloud.glyph(scale="radius", geom=ball, orient=False, factor=1.0)
    if values is None:
        pic.add(glyphs, color="#d9b38c", smooth_shading=True, opacity=opacity)
    else:
        pic.add(glyphs, title=title, values=values, clim=clim, smooth_shading=True,
                opacity=opacity)
    r = float(np.max(radius))
    pic.extent.append((position.min(axis=0) - r, position.max(axis=0) + r))


def _scene_box(scene) -> tuple[np.ndarray, np.ndarray]:
    """The box walls are clipped to: the scene's first box, else the spheres' extent."""
    ps = scene.particles
    if scene.boxes:
        return scene.box_bounds()
    lo = hi = None
    if ps.n:
        r = float(ps.radius.max())
        lo, hi = ps.position.min(axis=0) - r, ps.position.max(axis=0) + r
    fs = getattr(scene, "facets", None)
    if fs is not None and fs.n:
        vlo, vhi = fs.vertices.min(axis=0), fs.vertices.max(axis=0)
        lo = vlo if lo is None else np.minimum(lo, vlo)
        hi = vhi if hi is None else np.maximum(hi, vhi)
    if lo is None:
        return -np.ones(3), np.ones(3)
    centre, half = 0.5 * (lo + hi), 0.5 * np.maximum(hi - lo, 1e-12)
    pad = 0.1 * half.max()
    return centre - half - pad, centre + half + pad


def _draw_walls(pic: _Picture, scene, opacity):
    from dem_core.io.vtk import wall_polygon

    ws = scene.walls
    if not ws.n:
        return
    lo, hi = _scene_box(scene)
    points, faces, start = [], [], 0
    for k in range(ws.n):
        poly = wall_polygon(ws.point[k], ws.normal[k], lo, hi)   # counter-clockwise about the normal
        points.append(poly)
        faces.append([poly.shape[0], *range(start, start + poly.shape[0])])
        start += poly.shape[0]
    mesh = pic.pv.PolyData(np.concatenate(points), faces=np.concatenate(faces))
    # seen from the side the normal points to (inside the box): the walls nearer the camera
    # than the spheres are culled, the far ones stay as a backdrop
    pic.add(mesh, color="#b0b8c8", opacity=opacity, culling="back", show_edges=True,
            edge_color="#606878", line_width=1.5)
    pic.extent.append((lo, hi))


def _draw_cell(pic: _Picture, scene):
    cell = getattr(scene, "cell", None)
    if cell is None:
        return
    h = np.asarray(cell.hsize, dtype=np.float64)
    corners = np.array([h @ np.array([c & 1, c >> 1 & 1, c >> 2 & 1], float) for c in range(8)])
    edges = [(c, c | bit) for bit in (1, 2, 4) for c in range(8) if not c & bit]
    lines = np.concatenate([[2, a, b] for a, b in edges])
    pic.add(pic.pv.PolyData(corners, lines=lines), color="black", line_width=2)
    pic.extent.append((corners.min(axis=0), corners.max(axis=0)))


def _draw_facets(pic: _Picture, scene, opacity):
    fs = getattr(scene, "facets", None)
    if fs is None or not fs.n:
        return
    tri = np.asarray(fs.triangles, dtype=np.int64)
    faces = np.hstack([np.full((tri.shape[0], 1), 3), tri]).ravel()
    pic.add(pic.pv.PolyData(np.asarray(fs.vertices, np.float64), faces=faces), color="#8c9bb0",
            opacity=opacity, show_edges=True, edge_color="#505a68", line_width=0.5)
    pic.extent.append((fs.vertices.min(axis=0), fs.vertices.max(axis=0)))


def _network_of(network, pressure):
    """``(PoreNetwork, pressure or None)`` of a network or of a flow participant."""
    if hasattr(network, "triangulation") and hasattr(network, "throats"):
        return network, pressure
    if hasattr(network, "network") and hasattr(network, "pressure"):
        net = network.network
        if net is None:
            raise ValueError(f"{getattr(network, 'name', 'the flow participant')!r} has no pore "
                             "network yet (it is built at its first step)")
        return net, network.pressure if pressure is None else pressure
    raise TypeError(f"network must be a flow.PoreNetwork or a participant with .network and "
                    f".pressure (flow.FlowParticipant), got {type(network).__name__}")


def _draw_network(pic: _Picture, network, pressure, clim, point_size):
    net, pressure = _network_of(network, pressure)
    centre = np.asarray(net.geometry["centre"], dtype=np.float64)[net.cells]
    pores = pic.pv.PolyData(centre)
    title = None
    if pressure is not None:
        pressure = _per_item_array("pressure", pressure, net.n_pores, "pore")
        title = _labelled("pore pressure", "Pa")
        pores.point_data[title] = pressure
    t = np.asarray(net.throats, dtype=np.int64)
    if t.size:
        lines = np.hstack([np.full((t.shape[0], 1), 2), t]).ravel()
        pic.add(pic.pv.PolyData(centre, lines=lines), color="#4a6fa5", line_width=1.0,
                opacity=0.6)
    if pressure is None:
        pic.add(pores, color="#2b5d9b", point_size=point_size, render_points_as_spheres=True)
    else:
        pic.add(pores, title=title, values=pressure, clim=clim, point_size=point_size,
                render_points_as_spheres=True)
    if centre.size:
        pic.extent.append((centre.min(axis=0), centre.max(axis=0)))


def _as_pyvista_mesh(pv, mesh):
    if isinstance(mesh, pv.DataSet):
        return mesh
    if hasattr(mesh, "p") and hasattr(mesh, "t") and hasattr(mesh, "refined"):   # scikit-fem
        from skfem.io.meshio import to_meshio
        mesh = to_meshio(mesh)
    try:
        import meshio
    except ImportError:                # pragma: no cover - meshio is a dependency
        meshio = None
    if meshio is not None and isinstance(mesh, meshio.Mesh):
        return pv.from_meshio(mesh)
    raise TypeError(f"mesh must be a meshio.Mesh, a scikit-fem mesh or a pyvista data set, "
                    f"got {type(mesh).__name__}")


def _dataset_scalars(grid, color_by, unit, what: str):
    """``(values, title, association)`` of a data set's array `color_by` (or an array)."""
    if color_by is None:
        return None, None, None
    if isinstance(color_by, str):
        for association, data, count in (("point", grid.point_data, grid.n_points),
                                         ("cell", grid.cell_data, grid.n_cells)):
            if color_by in data:
                values = _per_item_array(f"{what} array {color_by!r}", data[color_by], count,
                                         f"{association}")
                return values, _labelled(color_by, _FILE_UNITS.get(color_by, "") if unit is None
                                         else unit), association
        valid = sorted(set(grid.point_data.keys()) | set(grid.cell_data.keys()))
        raise ValueError(f"unknown color_by field {color_by!r} for {what}; valid fields: "
                         f"{', '.join(valid) or 'none (it has no data arrays)'}")
    array = np.asarray(color_by, dtype=np.float64)
    n = array.shape[0] if array.ndim else -1
    if n == grid.n_points:
        return _per_item_array("color_by", array, n, "point"), _labelled("value", unit or ""), \
            "point"
    if n == grid.n_cells:
        return _per_item_array("color_by", array, n, "cell"), _labelled("value", unit or ""), \
            "cell"
    raise ValueError(f"color_by array for {what} must have one value per point "
                     f"({grid.n_points}) or per cell ({grid.n_cells}), got shape {array.shape}")


def _draw_dataset(pic: _Picture, grid, color_by, unit, clim, what, opacity=1.0, edges=True,
                  resolution=None, culling=None):
    """A data set as our writers store it: a sphere cloud (vertices + ``radius``) as
    spheres, anything else as its surface."""
    if grid.n_points == 0 or grid.n_cells == 0:
        return
    values, title, association = _dataset_scalars(grid, color_by, unit, what)
    radius = grid.point_data.get("radius")
    cell_types = set(np.unique(np.asarray(grid.celltypes))) if hasattr(grid, "celltypes") \
        else {1}
    if radius is not None and cell_types <= {1} and association != "cell":
        _draw_spheres(pic, np.asarray(grid.points), np.asarray(radius), values, title, clim,
                      resolution, opacity)
        return
    surface = grid.copy()
    if values is not None:
        (surface.point_data if association == "point" else surface.cell_data)[title] = values
        pic.add(surface, title=title, values=values, clim=clim, opacity=opacity,
                show_edges=edges and surface.n_cells < 20000, edge_color="#404040",
                preference=association, line_width=2)
    else:
        pic.add(surface, color="#a0b4c8", opacity=opacity, culling=culling,
                show_edges=edges and surface.n_cells < 20000, edge_color="#404040",
                line_width=2)
    pic.extent.append((np.array(grid.bounds[0::2]), np.array(grid.bounds[1::2])))


# ----------------------------------------------------------------------------- files
def _read_dataset(pv, path: str, time=None):
    """The data set of a ``.vtu``/``.vtk``/``.vtp`` file, or one frame of a ``.pvd``
    series (the last, or the first at or after `time` [s])."""
    if path.lower().endswith(".pvd"):
        reader = pv.get_reader(path)
        times = list(reader.time_values)
        if not times:
            raise ValueError(f"series {path!r} lists no data files")
        if time is None:
            chosen = times[-1]
        else:
            later = [t for t in times if t >= float(time) - 1e-12 * max(1.0, abs(float(time)))]
            if not later:
                raise ValueError(f"series {path!r} has no frame at or after t = {time!r} s "
                                 f"(its last is at {times[-1]!r} s)")
            chosen = later[0]
        reader.set_active_time_value(chosen)
        data = reader.read()
        if isinstance(data, pv.MultiBlock):
            blocks = [b for b in data if b is not None]
            data = blocks[0] if len(blocks) == 1 else data.combine()
        return data, chosen
    return pv.read(path), None


def _check_source_file(path) -> str:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"file not found: {path!r}")
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path!r} is a folder, not a .vtu/.pvd file or a checkpoint")
    ext = os.path.splitext(path)[1].lower()
    if ext not in FILE_EXTENSIONS:
        raise ValueError(f"cannot show {path!r}: expected one of {', '.join(FILE_EXTENSIONS)} "
                         f"(VTK files and series of multigrain's writers, scene checkpoints), "
                         f"got {ext or 'no extension'!r}")
    return path


def _load_checkpoint(path: str):
    """The scene of a checkpoint of :meth:`dem_core.Scene.save` (plain or periodic)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            kind = f.attrs.get("kind")
    except OSError as error:
        raise ValueError(f"{path!r} is not an HDF5 file ({error})") from None
    kind = kind.decode() if isinstance(kind, bytes) else None if kind is None else str(kind)
    if kind == "dem.periodic_scene":
        from dem_core.cell import PeriodicScene
        return PeriodicScene.load(path)
    if kind not in (None, "dem.scene"):
        raise ValueError(f"{path!r} is a checkpoint of kind {kind!r}; only scene checkpoints "
                         f"('dem.scene', 'dem.periodic_scene') can be shown")
    from dem_core import Scene
    return Scene.load(path)


def _companions(path: str, dataset_time):
    """``(kind, file, time)`` of the walls and facets written with a particle file
    (the same frame of their series, or the file of the same number)."""
    folder, name = os.path.split(os.path.abspath(path))
    stem, ext = os.path.splitext(name)
    out = []
    if ext.lower() == ".pvd" and stem == "particles":
        for other in ("walls", "facets"):
            candidate = os.path.join(folder, f"{other}.pvd")
            if os.path.isfile(candidate):
                out.append((other, candidate, dataset_time))
    elif ext.lower() == ".vtu" and stem.startswith("particles_"):
        number = stem[len("particles_"):]
        for other in ("walls", "facets"):
            candidate = os.path.join(folder, f"{other}_{number}.vtu")
            if os.path.isfile(candidate):
                out.append((other, candidate, None))
    return out


# ----------------------------------------------------------------------------- building a picture
def _is_scene(obj) -> bool:
    from dem_core import Scene
    return isinstance(obj, Scene)


def _build(pic: _Picture, source, *, color_by, fields, unit, clim, network, pressure, mesh,
           mesh_color_by, walls, facets, wall_opacity, facet_opacity, particle_opacity,
           mesh_opacity, sphere_resolution, pore_size, time, companions):
    if isinstance(source, (str, os.PathLike)):
        path = _check_source_file(source)
        if path.lower().endswith((".h5", ".hdf5")):
            source = _load_checkpoint(path)
        else:
            if fields:
                raise ValueError("fields (per-sphere arrays) apply to a Scene, not to a file")
            data, chosen = _read_dataset(pic.pv, path, time)
            _draw_dataset(pic, data, color_by, unit, clim, f"file {path!r}",
                          resolution=sphere_resolution, opacity=particle_opacity)
            if companions:
                for kind, other, t in _companions(path, chosen):
                    if not (walls if kind == "walls" else facets):
                        continue
                    try:
                        extra, _ = _read_dataset(pic.pv, other, t)
                    except ValueError:         # an empty series (a scene without walls)
                        continue
                    walls_file = kind == "walls"
                    _draw_dataset(pic, extra, None, None, None, f"file {other!r}",
                                  opacity=wall_opacity if walls_file else facet_opacity,
                                  culling="back" if walls_file else None)
            source = None
    elif source is not None and not _is_scene(source):
        if hasattr(source, "triangulation") or hasattr(source, "network"):
            if network is not None:
                raise ValueError("give the network either as source or as network=, not both")
            network, source = source, None
        else:
            if mesh is not None:
                raise ValueError("give the mesh either as source or as mesh=, not both")
            try:
                _as_pyvista_mesh(pic.pv, source)
            except TypeError:
                raise TypeError(f"source must be a dem_core.Scene, a file name (.vtu, .pvd, "
                                f".h5 checkpoint), a pore network, a mesh or None, got "
                                f"{type(source).__name__}") from None
            mesh, source = source, None
            mesh_color_by = color_by if mesh_color_by is None else mesh_color_by
            color_by = None
    if source is not None:
        values, title = _particle_scalars(source, color_by, fields, unit)
        _draw_spheres(pic, source.particles.position, source.particles.radius, values, title,
                      clim, sphere_resolution, particle_opacity)
        if walls:
            _draw_walls(pic, source, wall_opacity)
        _draw_cell(pic, source)
        if facets:
            _draw_facets(pic, source, facet_opacity)
    elif fields:
        raise ValueError("fields (per-sphere arrays) need a Scene as source")
    if network is not None:
        _draw_network(pic, network, pressure, None, pore_size)
    if mesh is not None:
        grid = _as_pyvista_mesh(pic.pv, mesh)
        _draw_dataset(pic, grid, mesh_color_by, None, None, "the mesh", opacity=mesh_opacity)
    if not pic.extent:
        raise ValueError("nothing to draw: the source has no spheres, walls, facets, network "
                         "or mesh")


def _camera(pic: _Picture, camera, zoom):
    plotter = pic.plotter
    if camera is None or (isinstance(camera, str) and camera == "iso"):
        plotter.view_isometric()
    elif isinstance(camera, str):
        views = ("xy", "xz", "yz", "yx", "zx", "zy")
        if camera not in views:
            raise ValueError(f"unknown camera {camera!r}; use 'iso', {', '.join(map(repr, views))} "
                             "or [(position), (focal point), (view up)]")
        plotter.camera_position = camera
    else:
        try:
            position = [tuple(float(c) for c in v) for v in camera]
        except (TypeError, ValueError):
            position = []
        if len(position) != 3 or any(len(v) != 3 for v in position):
            raise ValueError(f"camera must be 'iso', a view such as 'xz', or three 3-vectors "
                             f"[(position), (focal point), (view up)] [m], got {camera!r}")
        plotter.camera_position = position
        return
    plotter.reset_camera()
    strip = _BAR_STRIP * pic.bars
    if strip:      # leave the strip of the scalar bars free: shrink and move the view left
        width, height = plotter.window_size
        zoom *= min(1.0, (1.0 - strip) * width / height)
        plotter.camera.SetWindowCenter(strip, 0.0)
    if zoom != 1.0:
        plotter.camera.zoom(zoom)


def _options(window_size, zoom, background, cmap):
    from coupling import checks as chk

    zoom = chk.real_scalar("zoom", zoom, lo=0.0, lo_open=True)
    if not isinstance(cmap, str) or not cmap:
        raise TypeError(f"cmap must be the name of a colour map, got {cmap!r}")
    try:
        import matplotlib
        matplotlib.colormaps[cmap]
    except KeyError:
        raise ValueError(f"unknown colour map cmap={cmap!r}, e.g. 'viridis', 'coolwarm', "
                         "'plasma', 'turbo'") from None
    except ImportError:                # pragma: no cover - matplotlib is a dependency
        pass
    return _window_size(window_size), zoom, background, cmap


def _picture(source, *, off_screen, color_by=None, fields=None, unit=None, clim=None,
             network=None, pressure=None, mesh=None, mesh_color_by=None, walls=True,
             facets=True, camera="iso", zoom=1.0, window_size=(1024, 768),
             background="white", cmap="viridis", title=None, wall_opacity=1.0,
             facet_opacity=0.5, particle_opacity=1.0, mesh_opacity=1.0,
             sphere_resolution=None, pore_size=6.0, time=None, companions=True) -> _Picture:
    window_size, zoom, background, cmap = _options(window_size, zoom, background, cmap)
    if fields is not None and not isinstance(fields, Mapping):
        raise TypeError(f"fields must be a mapping name -> per-sphere array, got "
                        f"{type(fields).__name__}")
    pv = _pyvista()
    pic = _Picture(pv, off_screen=off_screen, window_size=window_size, background=background,
                   cmap=cmap)
    try:
        _build(pic, source, color_by=color_by, fields=fields, unit=unit, clim=clim,
               network=network, pressure=pressure, mesh=mesh, mesh_color_by=mesh_color_by,
               walls=walls, facets=facets, wall_opacity=wall_opacity, facet_opacity=facet_opacity,
               particle_opacity=particle_opacity, mesh_opacity=mesh_opacity,
               sphere_resolution=sphere_resolution, pore_size=pore_size, time=time,
               companions=companions)
        if title is not None:
            pic.plotter.add_text(str(title), position="upper_left", font_size=12, color="black")
        _camera(pic, camera, zoom)
    except BaseException:
        pic.close()
        raise
    return pic


def snapshot(source, path, *, color_by=None, fields=None, unit=None, clim=None, network=None,
             pressure=None, mesh=None, mesh_color_by=None, walls=True, facets=True,
             camera="iso", zoom=1.0, window_size=(1024, 768), background="white",
             cmap="viridis", title=None, wall_opacity=1.0, facet_opacity=0.5,
             particle_opacity=1.0, mesh_opacity=1.0, sphere_resolution=None, pore_size=6.0,
             time=None) -> str:
    """Render a scene, a pore network, a mesh or a file off-screen into a picture.

    Parameters
    ----------
    source : dem_core.Scene, str, os.PathLike, flow.PoreNetwork, mesh or None
        A scene (spheres, walls, periodic cell, facets); a ``.vtu``/``.vtk``/
        ``.vtp`` file, a ``.pvd`` series (its last frame, or the frame at
        `time`) or a scene checkpoint (``.h5``); a pore network or flow
        participant (as `network`); a mesh (as `mesh`, coloured by
        `color_by`); or None to draw only `network` and `mesh`.
    path : str or os.PathLike
        Picture file ``*.png`` (or ``.jpg``, ``.bmp``, ``.tif``); its folder
        must exist. Written to a temporary file and renamed.
    color_by : str or array_like, optional
        For a scene: a name of :data:`PARTICLE_FIELDS` (``"velocity"``,
        ``"force"``, ``"stress"``, ``"temperature"``, ...) or of `fields`, or
        an array with one value per sphere (``(n,)``, or ``(n, k)`` drawn as
        its magnitude). For a file or a mesh: one of its point or cell arrays,
        or an array per point or per cell. None: one colour, no scalar bar.
    fields : mapping of str to array_like, optional
        Extra per-sphere arrays of a scene, selectable by name in `color_by`;
        a value may be ``(array, unit)``.
    unit : str, optional
        Unit shown in the scalar bar (default the field's own, none for arrays).
    clim : (float, float), optional
        Colour range of the spheres (default the field's range).
    network : flow.PoreNetwork or flow.FlowParticipant, optional
        Pores drawn as points coloured by pore pressure [Pa], throats as lines.
    pressure : array_like, shape (n_pores,), optional
        Pore pressures [Pa] (default: the participant's current pressure; a
        bare network without it is drawn in one colour).
    mesh : meshio.Mesh, skfem.Mesh or pyvista.DataSet, optional
        A mesh drawn with its edges.
    mesh_color_by : str or array_like, optional
        Point or cell array of `mesh` (name or values) to colour it by.
    walls, facets : bool
        Draw the scene's walls and facet meshes (default True).
    camera : str or sequence, optional
        ``"iso"`` (default), ``"xy"``, ``"xz"``, ``"yz"``, ... or
        ``[(position), (focal point), (view up)]`` [m].
    zoom : float
        Zoom factor after fitting the view, > 0 (default 1).
    window_size : (int, int)
        Picture size in pixels (default 1024 x 768).
    background, cmap : str
        Background colour and colour map (a matplotlib name, default ``"viridis"``).
    title : str, optional
        Text in the upper-left corner (e.g. the time).
    wall_opacity, facet_opacity, particle_opacity, mesh_opacity : float
        Opacities in [0, 1].
    sphere_resolution : int, optional
        Facets per sphere along each angle (default from the number of spheres).
    pore_size : float
        Size of the pore points [pixels].
    time : float, optional
        Frame of a ``.pvd`` series: the first at or after `time` [s] (default the last).

    Returns
    -------
    str
        `path`.

    Raises
    ------
    ValueError
        Unknown `color_by` field (the message lists the valid ones), an array
        of the wrong length, a bad extension of `path` or of a source file, a
        bad `window_size`, `clim`, `camera` or `cmap`, nothing to draw.
    TypeError
        A source, network or mesh of an unsupported type.
    FileNotFoundError
        The folder of `path` or a source file does not exist.
    ImportError
        pyvista is not installed.
    """
    path = _check_image_path(path)
    pic = _picture(source, off_screen=True, color_by=color_by, fields=fields, unit=unit,
                   clim=clim, network=network, pressure=pressure, mesh=mesh,
                   mesh_color_by=mesh_color_by, walls=walls, facets=facets, camera=camera,
                   zoom=zoom, window_size=window_size, background=background, cmap=cmap,
                   title=title, wall_opacity=wall_opacity, facet_opacity=facet_opacity,
                   particle_opacity=particle_opacity, mesh_opacity=mesh_opacity,
                   sphere_resolution=sphere_resolution, pore_size=pore_size, time=time)
    try:
        with atomic_write(path, keep_extension=True) as tmp:
            pic.plotter.screenshot(tmp)
    finally:
        pic.close()
    log.debug("snapshot written: %s", path)
    return path


def view(source, **options) -> None:
    """Open an interactive window on `source` (the arguments of :func:`snapshot`, no path).

    Blocks until the window is closed.

    Raises
    ------
    NoDisplayError
        If there is no display (``DISPLAY`` and ``WAYLAND_DISPLAY`` unset on
        Linux); render off-screen with :func:`snapshot` instead.
    """
    if not display_available():
        raise NoDisplayError("no display to open a window on (DISPLAY and WAYLAND_DISPLAY are "
                             "not set); render off-screen to a picture instead: "
                             "multigrain.render.snapshot(source, 'OUT.png') or "
                             "`multigrain view FILE --screenshot OUT.png`")
    pic = _picture(source, off_screen=False, **options)
    try:
        pic.plotter.show()
    finally:
        pic.close()


# ----------------------------------------------------------------------------- schedule
class _WindowSchedule:
    """Every `every` windows or each time the time crosses a multiple of `interval` [s]
    (the schedule of the coupling manager's writers)."""

    def __init__(self, every, interval):
        from coupling import checks as chk

        if (every is None) == (interval is None):
            raise ValueError(f"give exactly one of every (windows) and interval (seconds) with "
                             f"a manager, got every={every!r}, interval={interval!r}")
        self.every = None if every is None else chk.integer("every", every, lo=1)
        self.interval = None if interval is None else chk.real_scalar(
            "interval", interval, lo=0.0, lo_open=True, unit="s")

    def due(self, window_index: int, t_before: float, t_after: float) -> bool:
        if self.every is not None:
            return window_index % self.every == 0
        return (math.floor(t_after / self.interval + 1e-9)
                > math.floor(t_before / self.interval + 1e-9))


class Snapshots:
    """Pictures of a scene on a schedule: ``<folder>/<prefix>_000000.png``, ...

    Parameters
    ----------
    scene : dem_core.Scene
        The scene drawn.
    folder : str or os.PathLike
        Output folder, created if missing.
    every : int
        Without `manager` (required): a picture after every ``every``-th step
        of the scene (registered with :meth:`dem_core.Scene.add_callback`).
        With `manager`: every ``every`` coupling windows (or give `interval`).
    color_by, fields, unit, clim, network, pressure, mesh, mesh_color_by, camera, zoom,
    window_size, ... :
        As :func:`snapshot`; `network` may be a flow participant, whose
        current network and pressure are drawn each time.
    manager : coupling.manager.CouplingManager, optional
        Render as one of its writers (after the windows due, like
        ``manager.write_vtk``) instead of as a scene callback.
    interval : float, optional
        With `manager`: a picture each time the time crosses a multiple of
        `interval` [s] (instead of `every`).
    prefix : str
        File stem (default ``"snapshot"``).
    title : str or callable, optional
        Text on each picture; default ``"t = <time> s"``; a callable gets the
        scene and returns the text; ``""`` for none.
    extension : str
        ``".png"`` (default) or another of the formats of :func:`snapshot`.

    Attributes
    ----------
    files : list of str
        The pictures written, in order.
    times : list of float
        The scene time [s] of each.

    Notes
    -----
    Frames are numbered from 0 by this object (as the VTK writer numbers its
    frames): files of an earlier run in the same folder are overwritten as the
    numbers come round. Call the object (``snaps(scene)``) to take one picture
    now, e.g. from a callback of your own.

    Examples
    --------
    >>> snaps = Snapshots(scene, "results/pictures", every=500, color_by="velocity")  # doctest: +SKIP
    >>> scene.run(5000)                        # 10 pictures                         # doctest: +SKIP
    >>> Snapshots(scene, "results/coupled", every=10, manager=manager,
    ...           network=flow_participant, color_by="stress")                     # doctest: +SKIP
    """

    def __init__(self, scene, folder, *, every=None, color_by=None, manager=None,
                 interval=None, prefix="snapshot", title=None, extension=".png", **options):
        from coupling import checks as chk

        if not _is_scene(scene):
            raise TypeError(f"scene must be a dem_core.Scene, got {type(scene).__name__}")
        if not isinstance(folder, (str, os.PathLike)):
            raise TypeError(f"folder must be a folder name (str or os.PathLike), got {folder!r}")
        if not isinstance(prefix, str) or not prefix or os.sep in prefix:
            raise ValueError(f"prefix must be a non-empty file stem without {os.sep!r}, "
                             f"got {prefix!r}")
        if not isinstance(extension, str) or extension.lower() not in IMAGE_EXTENSIONS:
            raise ValueError(f"extension must be one of {', '.join(IMAGE_EXTENSIONS)}, "
                             f"got {extension!r}")
        unknown = set(options) - set(_SNAPSHOT_OPTIONS)
        if unknown:
            raise TypeError(f"unknown option {sorted(unknown)[0]!r} of Snapshots; valid: "
                            f"{', '.join(sorted(_SNAPSHOT_OPTIONS))}")
        if title is not None and not (isinstance(title, str) or callable(title)):
            raise TypeError(f"title must be a str or callable(scene) -> str, got {title!r}")
        self.scene = scene
        self.folder = os.fspath(folder)
        if os.path.exists(self.folder) and not os.path.isdir(self.folder):
            raise NotADirectoryError(f"folder {self.folder!r} exists and is not a folder")
        self.prefix = prefix
        self.extension = extension
        self.title = title
        self.options = dict(options, color_by=color_by)
        self.files: list[str] = []
        self.times: list[float] = []
        # check the picture settings now, not at the first picture of a long run
        _options(options.get("window_size", (1024, 768)), options.get("zoom", 1.0),
                 options.get("background", "white"), options.get("cmap", "viridis"))
        _particle_scalars(scene, color_by, options.get("fields"), options.get("unit"))
        _pyvista()
        os.makedirs(self.folder, exist_ok=True)
        if manager is None:
            if interval is not None:
                raise ValueError("interval (seconds) needs a manager; a scene schedule counts "
                                 "steps (every)")
            if every is None:
                raise ValueError("give every (a picture every N steps of the scene), got "
                                 "every=None")
            self.every = chk.integer("every", every, lo=1)
            self.schedule = None
            scene.add_callback(self, every=self.every)
        else:
            if not hasattr(manager, "writers") or not hasattr(manager, "participants"):
                raise TypeError(f"manager must be a coupling.manager.CouplingManager, got "
                                f"{type(manager).__name__}")
            self.every = every
            self.schedule = _WindowSchedule(every, interval)
            manager.writers.append(self)

    def _title(self) -> str:
        if self.title is None:
            return f"t = {self.scene.time:.4g} s"
        return self.title(self.scene) if callable(self.title) else self.title

    def __call__(self, _obj=None) -> str:
        """Render the next picture now; returns its file name."""
        name = f"{self.prefix}_{len(self.files):06d}{self.extension}"
        path = os.path.join(self.folder, name)
        os.makedirs(self.folder, exist_ok=True)
        options = self.options
        network = options.get("network")
        if network is not None and getattr(network, "network", True) is None:
            options = dict(options, network=None)  # a flow participant before its first step
        snapshot(self.scene, path, title=self._title() or None, **options)
        self.files.append(path)
        self.times.append(float(self.scene.time))
        return path

    def write(self, manager) -> None:
        """A coupling-manager writer's hook (see `manager`)."""
        self(manager)


_SNAPSHOT_OPTIONS = ("fields", "unit", "clim", "network", "pressure", "mesh", "mesh_color_by",
                     "walls", "facets", "camera", "zoom", "window_size", "background", "cmap",
                     "wall_opacity", "facet_opacity", "particle_opacity", "mesh_opacity",
                     "sphere_resolution", "pore_size")
