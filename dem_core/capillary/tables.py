r"""Laplace-Young tables of the bridge force, built once per contact angle and mode.

Grid
----
For every ratio :math:`\kappa` of :data:`KAPPA` (0: sphere-plane, ..., 1: equal spheres)
and every x of a log-uniform axis (:data:`SUCTION_RANGE` or :data:`VOLUME_RANGE`, :data:`N_X`
values), the family of bridges at that suction or volume is followed from touching
bodies past its rupture (:func:`~dem_core.capillary.young_laplace.follow_branch`, then once
more with an eighth of the step around the largest separation, whose maximum a parabola
gives: :math:`s^*_c`). At constant volume the family starts from the touching bridge of
that volume (:func:`~dem_core.capillary.young_laplace.volume_touching`, or, where its
first-contact shooting fails, as at large contact angles and volumes, by following the
touching bridges from a small one: :func:`_touching_by_continuation`). Force and the other variable on the stable side are interpolated
(cubic spline) to :data:`N_W` uniform nodes of the separation coordinate :math:`w`
(:func:`~dem_core.capillary.lookup.separation_coordinate`). The scaled
values and the layout of the packed array are those of :mod:`dem_core.capillary.lookup`.

Cache
-----
A table takes a few seconds to build; it is written once (atomically) to
:func:`cache_folder` under a name holding the mode, the contact angle (its exact
``float.hex``), :data:`TABLE_VERSION` and a hash of the solver sources, and read back by
later processes; within a process it is kept in memory.
"""
from __future__ import annotations

import hashlib
import io
import logging
import math
import os
import pathlib

import numpy as np
from scipy.interpolate import CubicSpline

from coupling.io.atomic import atomic_write

from . import young_laplace as yl
from .lookup import HEADER, LAPLACE_YOUNG, MODE_CODES, pack_header, separation_coordinate

logger = logging.getLogger("dem_core")

#: ratios R1/R2 of the table (0: a sphere and a plane)
KAPPA = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
#: suctions P_c R1/gamma covered (suction mode)
SUCTION_RANGE = (1.0, 1e4)
#: volumes V/R1^3 covered (volume mode)
VOLUME_RANGE = (1e-8, 0.1)
#: points of the ln x axis
N_X = 21
#: nodes of w = sqrt(1 - s/s_c) in [0, 1]
N_W = 25
#: continuation step (in the unknowns of follow_branch) and its refinement at the fold
STEP = 0.1
FOLD_REFINEMENT = 8
#: bump when the table layout or grid changes (part of the cache file name)
TABLE_VERSION = 4

_MEMORY: dict = {}


def cache_folder() -> pathlib.Path:
    """Folder of the cached tables: ``$NUMBA_CACHE_DIR/multigrain-capillary`` when Numba's
    cache folder is set, else ``$XDG_CACHE_HOME/multigrain/capillary`` (default
    ``~/.cache/multigrain/capillary``)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return pathlib.Path(os.environ["NUMBA_CACHE_DIR"]) / "multigrain-capillary"
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    return base / "multigrain" / "capillary"


def _sources_hash() -> str:
    h = hashlib.sha256()
    here = pathlib.Path(__file__).resolve().parent
    for name in ("young_laplace.py", "tables.py", "lookup.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:12]


def cache_path(theta: float, mode: str) -> pathlib.Path:
    """File of the table for contact angle `theta` [rad] and `mode`."""
    return cache_folder() / (f"laplace_young-{mode}-theta{float(theta).hex()}"
                             f"-v{TABLE_VERSION}-{_sources_hash()}.npy")


def x_axis(mode: str) -> np.ndarray:
    """The x values of the table (log-uniform)."""
    lo, hi = SUCTION_RANGE if mode == "suction" else VOLUME_RANGE
    return np.exp(np.linspace(math.log(lo), math.log(hi), N_X))


def _arc(rows) -> np.ndarray:
    """Cumulative length of the polyline through the continuation unknowns of `rows`."""
    u = rows[:, yl.U0:yl.U0 + 3]
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(u, axis=0), axis=1))])


def _touching_by_continuation(volume, theta, kappa):
    """(beta, dp, length) of the touching bridge of `volume`, reached along the touching
    bridges from a small one (:data:`~dem_core.capillary.young_laplace.TOUCHING`); nans if
    not found."""
    small = min(volume, VOLUME_RANGE[0])
    beta0, dp0 = yl.volume_touching(small, theta, kappa)
    if not math.isfinite(beta0):
        return math.nan, math.nan, math.nan
    length0 = yl.bridge_profile(dp0, beta0, theta, kappa, yl.S_GIVE_UP)[7]
    out = np.zeros((4000, yl.N_COLUMNS))
    n = yl.follow_branch(yl.TOUCHING, volume, theta, kappa, beta0, dp0, length0,
                         np.array([math.log(beta0), dp0 * beta0 * beta0, 0.0]),
                         np.array([1.0, 0.0, 0.0]), STEP, out)
    v = out[:n, yl.VOLUME]
    if n < 2 or v[-1] < volume or np.any(np.diff(v) <= 0.0):
        return math.nan, math.nan, math.nan
    j = int(np.searchsorted(v, volume))
    ua, ub = out[j - 1, yl.U0:yl.U0 + 3], out[j, yl.U0:yl.U0 + 3]
    t = (math.log(volume) - math.log(v[j - 1])) / (math.log(v[j]) - math.log(v[j - 1]))
    return yl.touching_at_volume(volume, theta, kappa, beta0, dp0, length0, ua + t * (ub - ua))


def branch(theta: float, mode: str, kappa: float, x: float):
    """Stable bridges of one family and its rupture.

    Returns
    -------
    s_c : float
        Rupture separation :math:`s^*_c` [-].
    rows : ndarray, shape (n, N_COLUMNS)
        Bridges [-] from touching bodies to the rupture (the last row, at the parabola's
        vertex, holds interpolated values), separation increasing.

    Raises
    ------
    RuntimeError
        No touching bridge or no rupture found (the message names theta, kappa and x).
    """
    volume_mode = mode == "volume"
    where = f"contact angle {theta!r} rad, ratio {kappa}, {mode} {x!r}"
    length0 = math.nan
    if volume_mode:
        beta0, dp0 = yl.volume_touching(x, theta, kappa)
        if not math.isfinite(beta0):
            beta0, dp0, length0 = _touching_by_continuation(x, theta, kappa)
    else:
        beta0, dp0 = yl.suction_touching(x, theta, kappa), x
    if not math.isfinite(beta0):
        raise RuntimeError(f"no Laplace-Young bridge between touching bodies at {where}")
    if not math.isfinite(length0):
        length0 = yl.bridge_profile(dp0, beta0, theta, kappa, yl.S_GIVE_UP)[7]
    out = np.zeros((4000, yl.N_COLUMNS))
    u0 = np.array([math.log(beta0), dp0 * beta0 * beta0, 0.0])
    args = (volume_mode, x, theta, kappa, beta0, dp0, length0)
    n = yl.follow_branch(*args, u0, np.array([-1.0, 0.0, 0.0]), STEP, out)
    coarse = out[:n].copy()
    i = int(np.argmax(coarse[:, yl.SEPARATION])) if n else 0
    if n < 4 or i == 0 or i > n - 4:
        raise RuntimeError(f"no rupture found along the Laplace-Young bridges at {where}")
    start = coarse[i - 1]
    n = yl.follow_branch(*args, start[yl.U0:yl.U0 + 3].copy(), start[yl.T0:yl.T0 + 3].copy(),
                         STEP / FOLD_REFINEMENT, out)
    fine = out[:n].copy()
    k = int(np.argmax(fine[:, yl.SEPARATION])) if n else 0
    if n < 4 or k == 0 or k > n - 4:
        raise RuntimeError(f"no rupture found along the Laplace-Young bridges at {where}")
    tau = _arc(fine)
    # parabola through the three samples around the largest separation: its vertex
    t3 = tau[k - 1:k + 2]
    coef = np.polyfit(t3 - t3[1], fine[k - 1:k + 2, yl.SEPARATION], 2)
    t_c = -coef[1] / (2.0 * coef[0]) if coef[0] < 0.0 else 0.0
    t_c = float(np.clip(t_c, t3[0] - t3[1], t3[2] - t3[1]))
    s_c = float(np.polyval(coef, t_c))
    vertex = np.empty(yl.N_COLUMNS)
    for c in range(yl.N_COLUMNS):
        vertex[c] = np.polyval(np.polyfit(t3 - t3[1], fine[k - 1:k + 2, c], 2), t_c)
    vertex[yl.SEPARATION] = s_c
    stable_fine = fine[1:k + 1][tau[1:k + 1] < t3[1] + t_c]
    rows = np.vstack([coarse[:i], stable_fine, vertex[None, :]])
    return s_c, rows


def _scaled_branch(theta, mode, kappa, x, w_nodes):
    """(s_c scaled, F scaled at the w nodes, y scaled at the w nodes) of one family."""
    s_c, rows = branch(theta, mode, kappa, x)
    rd = 2.0 / (1.0 + kappa)
    s = rows[:, yl.SEPARATION]
    w = np.array([separation_coordinate(MODE_CODES[mode], si, s_c, x, rd) for si in s])
    w[0] = 1.0
    w[-1] = 0.0
    order = np.argsort(w)
    w = w[order]
    keep = np.concatenate([[True], np.diff(w) > 1e-12])
    rows = rows[order][keep]
    w = w[keep]
    f_hat = rows[:, yl.FORCE] / (2.0 * math.pi * rd)
    if mode == "suction":
        sc_hat = s_c * x
        y_hat = rows[:, yl.VOLUME] * x * x / rd
    else:
        sc_hat = s_c / x ** (1.0 / 3.0)
        y_hat = rows[:, yl.SUCTION] * math.sqrt(x / rd)
    return sc_hat, CubicSpline(w, f_hat)(w_nodes), CubicSpline(w, y_hat)(w_nodes)


def build_table(theta: float, mode: str) -> np.ndarray:
    """The packed Laplace-Young model for contact angle `theta` [rad] and `mode`
    (layout in :mod:`dem_core.capillary.lookup`); no cache."""
    xs = x_axis(mode)
    w_nodes = np.linspace(0.0, 1.0, N_W)
    nk = KAPPA.size
    sc = np.empty((nk, N_X))
    f = np.empty((nk, N_X, N_W))
    y = np.empty((nk, N_X, N_W))
    for a, kappa in enumerate(KAPPA):
        for b, x in enumerate(xs):
            sc[a, b], f[a, b], y[a, b] = _scaled_branch(theta, mode, float(kappa), float(x), w_nodes)
    lo, hi = SUCTION_RANGE if mode == "suction" else VOLUME_RANGE
    head = pack_header(LAPLACE_YOUNG, MODE_CODES[mode], theta, lo, hi, (nk, N_X, N_W))
    return np.concatenate([head, KAPPA, np.log(xs), w_nodes, sc.ravel(), f.ravel(), y.ravel()])


def _valid(packed, theta, mode) -> bool:
    size = HEADER + KAPPA.size + N_X + N_W + KAPPA.size * N_X * (1 + 2 * N_W)
    return (packed.ndim == 1 and packed.dtype == np.float64 and packed.size == size
            and packed[0] == LAPLACE_YOUNG and packed[1] == MODE_CODES[mode]
            and packed[2] == theta and np.isfinite(packed).all())


def packed_table(theta: float, mode: str, cache: bool = True) -> np.ndarray:
    """The packed table, from memory, from the cache file or built (then saved)."""
    key = (float(theta), mode)
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_path(theta, mode)
    packed = None
    if cache and path.is_file():
        try:
            packed = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            logger.warning("capillary table %s unreadable (%s): rebuilding it", path, err)
            packed = None
        if packed is not None and not _valid(packed, theta, mode):
            logger.warning("capillary table %s does not match its name: rebuilding it", path)
            packed = None
    if packed is None:
        logger.info("building the Laplace-Young table (contact angle %.6g rad, %s mode)",
                    theta, mode)
        packed = build_table(theta, mode)
        if cache:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                buffer = io.BytesIO()
                np.save(buffer, packed, allow_pickle=False)
                with atomic_write(path) as tmp:
                    with open(tmp, "wb") as fh:
                        fh.write(buffer.getvalue())
            except OSError as err:   # a read-only cache folder: keep the table in memory
                logger.warning("capillary table not cached in %s: %s", path.parent, err)
    packed.setflags(write=False)
    _MEMORY[key] = packed
    return packed


def laplace_young_model(theta: float, mode: str, cache: bool = True):
    """The ``"laplace_young"`` :class:`~dem_core.capillary.BridgeModel` (built or cached)."""
    from . import BridgeModel
    if not isinstance(cache, (bool, np.bool_)):
        raise TypeError(f"cache must be True or False, got {cache!r}")
    try:
        packed = packed_table(theta, mode, bool(cache))
    except RuntimeError as error:
        raise ValueError(f"contact_angle {theta!r} rad ({math.degrees(theta):.4g} deg): the "
                         f"Laplace-Young table in {mode!r} mode cannot be built ({error}); "
                         "the closed forms 'willett' and 'rabinovich' cover it") from None
    return BridgeModel("laplace_young", mode, theta, packed, (float(packed[4]), float(packed[5])))
