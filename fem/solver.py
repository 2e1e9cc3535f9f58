r"""Quasi-static small-strain solver: load stepping, Newton–Raphson, step cutting.

Contract
--------
:class:`QuasiStaticSolver` owns a scikit-fem mesh and vector basis, the
boundary conditions and an evaluator of the Gauss-point constitutive points
(:mod:`fem.evaluator`). Loads are proportional to a load factor
:math:`\lambda`: prescribed displacements :math:`\lambda\,\bar u`,
tractions :math:`\lambda\,\bar t`, body force :math:`\lambda\,\bar b`.
:meth:`QuasiStaticSolver.solve` advances :math:`\lambda` to a target in
equal steps; each step is solved by Newton–Raphson on the free DOFs:

.. math::
    K(u_k)\,\delta u = f_{ext}(\lambda_{n+1}) - f_{int}(u_k),\qquad
    u_{k+1} = u_k + \delta u

with the points updated from their committed state by
:math:`\Delta\varepsilon = \nabla^s(u_k - u_n)` and their tangents assembled
into :math:`K`. Converged when
:math:`\|R_{free}\| \le tol \cdot \max(\|f_{ext}\|, \|f_{int}\|)` (the
internal force includes the reactions). If Newton fails (no convergence in
``max_iter``, a non-finite residual or a :class:`fem.points.PointFailure`),
the points are rolled back and the step is halved; after a step that
converged in at most ``max_iter // 2`` iterations the increment doubles
again, up to the nominal one. If the increment
falls below ``min_increment``, :class:`ConvergenceError` is raised with the
solver still at its last committed state (nothing half-written).

Plane strain in 2D: points see 3D strains with zero ``zz, yz, xz``; the
out-of-plane stress :math:`\sigma_{zz}` is kept in :attr:`stress`.
Points ``(n, 3)`` are multigrain's convention; ``mesh.p`` is ``(dim, n)``.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable

import numpy as np
import skfem
from skfem import FacetBasis, asm, condense, solve as sk_solve

from coupling.checks import flag
from coupling.progress import bar as progress_bar

from . import forms
from .evaluator import CopyFactory, SerialEvaluator
from .points import PointFailure


class ConvergenceError(RuntimeError):
    """Newton failed even at the smallest allowed load increment."""


@dataclasses.dataclass
class StepReport:
    """One converged load step.

    Attributes
    ----------
    load_factor : float
        Load factor at the end of the step.
    increment : float
        Load-factor increment of the step.
    iterations : int
        Newton iterations (tangent solves) of the converged attempt.
    residuals : list of float
        Relative residual norm before each solve and at convergence.
    cuts : int
        Failed attempts before this step converged (each halved the increment).
    failed_residuals : list of list of float
        Residual histories of the failed attempts.
    """

    load_factor: float
    increment: float
    iterations: int
    residuals: list
    cuts: int = 0
    failed_residuals: list = dataclasses.field(default_factory=list)


def _as_vector(name: str, value, dim: int) -> np.ndarray:
    v = np.asarray(value)
    if v.dtype.kind not in "iuf" or v.shape != (dim,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be {dim} finite real numbers, got {value!r}")
    return v.astype(float)


def _integer(name: str, value, minimum: int) -> int:
    """An integer >= `minimum` (integral floats accepted; bools, strings, inf refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _number(name: str, value) -> float:
    """A finite real number; ValueError naming `name` otherwise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return float(value)


class QuasiStaticSolver:
    """Small-strain quasi-static finite-element problem on scikit-fem.

    Parameters
    ----------
    mesh : skfem.Mesh, meshio.Mesh, str or os.PathLike
        2D (plane strain; tri/quad) or 3D (tet/hex) mesh, or a file meshio reads.
    material : point or callable
        A constitutive point (:mod:`fem.points` contract) copied to every Gauss
        point, or ``factory(index, x) -> point`` with ``x`` the Gauss point (3,) [m].
    order : int, optional
        Lagrange order 1 or 2 (default 1).
    intorder : int, optional
        Quadrature order (default :func:`fem.forms.default_intorder`).
    evaluator : SerialEvaluator or DaskEvaluator, optional
        Where the points live (default: this process).

    Raises
    ------
    ValueError
        Inverted/degenerate elements, a bad order.
    TypeError
        An unusable mesh or material.
    """

    def __init__(self, mesh, material, order: int = 1, intorder: int | None = None, evaluator=None):
        self.mesh = forms.load_mesh(mesh)
        self.dim = self.mesh.dim()
        if isinstance(order, (bool, np.bool_)) or order not in (1, 2):
            raise ValueError(f"order must be 1 or 2 for a {self.mesh.elem.refdom.__name__} mesh, got {order!r}")
        self.order = int(order)
        self.element = forms.vector_element(self.mesh, self.order)
        self.intorder = (forms.default_intorder(self.mesh, self.order) if intorder is None
                         else _integer("intorder", intorder, 1))
        if evaluator is not None and not all(callable(getattr(evaluator, m, None)) for m in (
                "setup", "update", "commit", "rollback", "measures", "save_state", "load_state")):
            raise TypeError(f"evaluator must be a SerialEvaluator or DaskEvaluator (setup/update/commit/"
                            f"rollback/measures/save_state/load_state), got {type(evaluator).__name__}")
        with np.errstate(divide="ignore", invalid="ignore"):   # degenerate cells: check_mesh raises
            self.basis = skfem.Basis(self.mesh, self.element, intorder=self.intorder)
        forms.check_mesh(self.mesh, self.basis)
        self.voigt = forms.VOIGT_INDEX[self.dim]
        self.components = forms.dof_components(self.basis)
        self.doflocs = forms.as_points(self.basis.doflocs)      # (N, 3)
        self.gauss_points = forms.gauss_points(self.basis)    # (n_gp, 3)
        self.n_gauss = len(self.gauss_points)
        if callable(material) and not hasattr(material, "update"):
            factory = material
        elif hasattr(material, "update") and hasattr(material, "commit"):
            factory = CopyFactory(material)
        else:
            raise TypeError(f"material must be a point (update/commit/rollback) or a factory, "
                            f"got {type(material).__name__}")
        self.evaluator = SerialEvaluator() if evaluator is None else evaluator
        self.evaluator.setup(factory, self.gauss_points)
        self._dirichlet: dict[int, float | np.ndarray] = {}    # dof -> value at lambda = 1
        self._dirichlet_spec: list = []
        self._tractions: list = []
        self._body = None
        self.displacement_dofs = np.zeros(self.basis.N)
        self.strain = np.zeros((self.n_gauss, 6))
        self.stress = np.zeros((self.n_gauss, 6))
        s0, _ = self._evaluate(np.zeros((self.n_gauss, 6)))     # initial (committed) stresses
        self.evaluator.rollback()
        self.stress = s0
        self.load_factor = 0.0
        self.reports: list[StepReport] = []
        self._last_increment = None       # (displacement increment, load increment) of the last step
        self._vtk_folders: set[str] = set()

    # ------------------------------------------------------------------ boundary conditions
    def _facets(self, boundary: str) -> np.ndarray:
        names = sorted(self.mesh.boundaries or {})
        if not isinstance(boundary, str) or boundary not in names:
            raise ValueError(f"boundary {boundary!r} is not a tag of the mesh; tags: {names}")
        return self.mesh.boundaries[boundary]

    def _select_dofs(self, where) -> np.ndarray:
        if isinstance(where, str):
            return np.asarray(self.basis.get_dofs(self._facets(where)).flatten())
        if callable(where):
            mask = np.asarray(where(self.doflocs), dtype=bool)
            if mask.shape != (self.basis.N,):
                raise ValueError(f"node selector must return a boolean array of shape ({self.basis.N},)")
            return np.flatnonzero(mask)
        nodes = np.asarray(where)
        if nodes.dtype.kind not in "iu" or nodes.ndim != 1:
            raise TypeError("where must be a boundary tag, a selector callable or an integer array of mesh nodes")
        n_nodes = self.mesh.p.shape[1]
        if nodes.size and (nodes.min() < 0 or nodes.max() >= n_nodes):
            raise ValueError(f"node ids must be in [0, {n_nodes}), got range [{nodes.min()}, {nodes.max()}]")
        return self.basis.nodal_dofs[:, nodes].ravel()

    def fix(self, where, components=None, value=0.0) -> int:
        """Prescribe displacements :math:`\\lambda\\,\\bar u` on a node set.

        Parameters
        ----------
        where : str, callable or int array
            A boundary tag of the mesh (its facets' DOFs, mid-side nodes
            included), ``selector(points (N, 3)) -> bool (N,)`` evaluated on the
            DOF locations, or mesh node ids.
        components : int or sequence of int, optional
            Displacement components (0 = x, 1 = y, 2 = z); default all.
        value : float, array (dim,) or callable, optional
            Displacement at load factor 1 [m]: a number for every selected
            component, one per component, or ``f(points (m, 3)) -> (m, dim)``.

        Returns
        -------
        int
            Number of DOFs prescribed.
        """
        dofs = self._select_dofs(where)
        comps = range(self.dim) if components is None else np.atleast_1d(np.asarray(components, dtype=object))
        for c in comps:
            if isinstance(c, (bool, np.bool_)) or not isinstance(c, (int, np.integer)) or c not in range(self.dim):
                raise ValueError(f"component must be in 0..{self.dim - 1} (an integer), got {c!r}")
        dofs = dofs[np.isin(self.components[dofs], np.asarray(list(comps), dtype=int))]
        if dofs.size == 0:
            raise ValueError(f"no DOF selected by {where!r}")
        if callable(value):
            vals = np.asarray(value(self.doflocs[dofs]))
            if vals.shape != (dofs.size, self.dim) or vals.dtype.kind not in "iuf":
                raise ValueError(f"value callable must return real numbers of shape ({dofs.size}, {self.dim}), "
                                 f"got {vals.dtype} {vals.shape}")
            vals = vals.astype(float)[np.arange(dofs.size), self.components[dofs]]
        else:
            v = np.asarray(value)
            if v.ndim == 0:
                vals = np.full(dofs.size, _number("value", value))
            else:
                vals = _as_vector("value", v, self.dim)[self.components[dofs]]
        if not np.all(np.isfinite(vals)):
            raise ValueError("prescribed displacements must be finite")
        for d, val in zip(dofs, vals):
            self._dirichlet[int(d)] = float(val)
        return int(dofs.size)

    def traction(self, boundary: str, value, proportional: bool = True) -> None:
        """Surface traction :math:`\\lambda\\,\\bar t` [Pa] on a tagged boundary.

        Parameters
        ----------
        boundary : str
            Boundary tag.
        value : array (dim,) or callable
            Constant traction vector [Pa], or ``f(points (m, 3)) -> (m, dim)`` at the
            facet quadrature points.
        proportional : bool, optional
            Scale with the load factor (default) or act fully from the start
            (a dead load, e.g. a confining pressure in equilibrium with the
            points' initial stress).
        """
        facets = self._facets(boundary)
        fb = FacetBasis(self.mesh, self.element, facets=facets, intorder=2 * self.order + 2)
        if callable(value):
            x = forms.as_points(np.asarray(fb.global_coordinates()))
            t = np.asarray(value(x))
            if t.shape != (len(x), self.dim) or t.dtype.kind not in "iuf" or not np.all(np.isfinite(t)):
                raise ValueError(f"traction callable must return finite real numbers of shape "
                                 f"({len(x)}, {self.dim}), got {t.dtype} {t.shape}")
            t = t.astype(float)
            load = t.T.reshape((self.dim,) + fb.dx.shape)
        else:
            load = _as_vector("traction", value, self.dim)[:, None, None] * np.ones(fb.dx.shape)
        self._tractions.append((asm(forms.vector_load, fb, load=load), bool(proportional)))

    def body_force(self, value, proportional: bool = True) -> None:
        """Body force :math:`\\lambda\\,\\bar b` [N/m^3], a constant vector (dim,).

        ``proportional=False``: a dead load acting fully from the start.
        """
        b = _as_vector("body force", value, self.dim)
        self._body = (asm(forms.vector_load, self.basis, load=b[:, None, None] * np.ones(self.basis.dx.shape)),
                      bool(proportional))

    def _rigid_modes(self) -> tuple[np.ndarray, list[str]]:
        """Rigid-body motions at the DOFs, shape (N, 3 | 6), and their names."""
        x = self.doflocs[:, : self.dim]
        scale = float(np.ptp(x, axis=0).max()) or 1.0
        x = (x - x.mean(axis=0)) / scale
        comp = self.components
        axes = "xyz"[: self.dim]
        modes, names = [], []
        for k in range(self.dim):
            modes.append((comp == k).astype(float))
            names.append(f"translate along {axes[k]}")
        # rotation about axis a: component i moves by -x_j, component j by +x_i
        rotations = [(2, 0, 1)] if self.dim == 2 else [(0, 1, 2), (1, 2, 0), (2, 0, 1)]
        for a, i, j in rotations:
            r = np.zeros(len(comp))
            r[comp == i] = -x[comp == i, j]
            r[comp == j] = x[comp == j, i]
            modes.append(r)
            names.append(f"rotate about {'xyz'[a]}")
        return np.column_stack(modes), names

    def check_supports(self) -> None:
        """Raise ``ValueError`` if the prescribed displacements leave a rigid-body motion free.

        The tangent stiffness of any material is singular on a rigid-body
        motion (no strain); tractions and body forces add no stiffness. The
        free DOFs therefore have a regular tangent only if no combination of
        translations and rotations vanishes on all fixed DOFs: the fixed rows
        of the rigid-body modes must have full rank (3 in 2D, 6 in 3D). A body
        that is not held would give a singular Newton system: no convergence,
        or a solution with an arbitrary rigid drift.
        """
        tags = sorted(self.mesh.boundaries or {})
        hint = f"fix displacements with fix(...) on boundary tags {tags} or on node ids/a selector"
        if not self._dirichlet:
            raise ValueError(f"no displacement is prescribed: the body is not held and the problem is "
                             f"singular; {hint}")
        modes, names = self._rigid_modes()
        fixed = np.fromiter(self._dirichlet.keys(), dtype=np.int64, count=len(self._dirichlet))
        _, sv, vt = np.linalg.svd(modes[fixed], full_matrices=True)
        sv = np.r_[sv, np.zeros(len(names) - len(sv))]
        free = vt[sv <= 1e-8 * max(1.0, sv.max())]
        if len(free):
            motions = []
            axes = "xyz"[: self.dim]
            moved = [axes[k] for k in range(self.dim) if np.linalg.norm(free[:, k]) > 1 - 1e-6]
            if moved:
                motions.append(f"translate along {', '.join(moved)}")
            _, sr, vr = np.linalg.svd(free[:, self.dim:], full_matrices=False)
            spun = vr[sr > 1e-6]             # rotation axes reachable (about some point)
            if self.dim == 2 and len(spun):
                motions.append("rotate about z")
            elif len(spun) == 3:
                motions.append("rotate about any axis")
            elif len(spun):
                named = [f"about {'xyz'[a]}" for a in range(3) if np.linalg.norm(spun[:, a]) > 1 - 1e-6]
                if len(spun) == 1 and not named:
                    named = [f"about the axis ({', '.join(f'{c:.2g}' for c in spun[0])})"]
                elif len(spun) == 2 and len(named) < 2:
                    normal = np.cross(*spun)
                    named = [f"about any axis normal to ({', '.join(f'{c:.2g}' for c in normal)})"]
                motions.append("rotate " + " and ".join(named))
            raise ValueError(f"the prescribed displacements ({len(fixed)} DOFs) do not hold the body: "
                             f"it can still {' and '.join(motions)} (a singular problem); {hint}")

    # ------------------------------------------------------------------ state views
    @property
    def displacement(self) -> np.ndarray:
        """Displacement at the mesh nodes [m], shape (n_nodes, 3)."""
        u = self.displacement_dofs[self.basis.nodal_dofs]     # (dim, n_nodes)
        return forms.as_points(u)

    def measures(self) -> dict[str, np.ndarray]:
        """Per-Gauss-point scalar measures of the committed points, each (n_gauss,)."""
        return self.evaluator.measures()

    def external_force(self, load_factor: float) -> np.ndarray:
        """External force vector at `load_factor` [N] (dead loads at full value)."""
        f = np.zeros(self.basis.N)
        for vec, proportional in self._tractions + ([self._body] if self._body is not None else []):
            f += load_factor * vec if proportional else vec
        return f

    # ------------------------------------------------------------------ Newton
    def _evaluate(self, de):
        return self.evaluator.update(de)

    def _internal(self, stress):
        w = forms.to_quadrature(stress[:, self.voigt], self.basis)
        return asm(forms.internal_force, self.basis, stress=w)

    def _stiffness(self, tangent):
        w = forms.to_quadrature(tangent[:, self.voigt][:, :, self.voigt], self.basis)
        return asm(forms.tangent_stiffness, self.basis, tangent=w)

    def _attempt(self, lam, tol, max_iter, guess=None, acceleration=0):
        """Newton at load factor `lam` from `guess` (default the committed displacement); returns
        (u, de, stress, residuals) or raises _StepFailed."""
        D = np.fromiter(self._dirichlet.keys(), dtype=np.int64, count=len(self._dirichlet))
        free = np.setdiff1d(np.arange(self.basis.N), D)
        u = (self.displacement_dofs if guess is None else guess).copy()
        if D.size:
            u[D] = lam * np.fromiter(self._dirichlet.values(), dtype=float, count=D.size)
        f_ext = self.external_force(lam)
        residuals = []
        history: list = []        # Anderson: (u_k, f_k) of the last `acceleration` + 1 iterates
        for it in range(max_iter + 1):
            de = forms.gauss_strain(self.basis, u - self.displacement_dofs)
            try:
                stress, tangent = self._evaluate(de)
            except PointFailure as exc:
                raise _StepFailed(residuals, str(exc)) from None
            f_int = self._internal(stress)
            r = f_ext - f_int
            ref = max(np.linalg.norm(f_ext), np.linalg.norm(f_int))
            rn = np.linalg.norm(r[free])
            rel = rn / ref if ref > 0 else rn
            if not np.isfinite(rel):
                raise _StepFailed(residuals, "non-finite residual")
            residuals.append(float(rel))
            if rn <= tol * ref or rn == 0.0:
                return u, de, stress, residuals
            if it == max_iter:
                break
            K = self._stiffness(tangent)
            du = sk_solve(*condense(K, r, D=D)) if D.size else sk_solve(K, r)
            if not np.all(np.isfinite(du)):
                raise _StepFailed(residuals, "singular tangent (no Dirichlet conditions or a mechanism?)")
            if acceleration:
                u = _anderson(history, u, du, free, acceleration)
            else:
                u = u + du
        raise _StepFailed(residuals, f"no convergence in {max_iter} iterations")

    def solve(self, load_factor: float = 1.0, n_steps: int = 1, tol: float = 1e-10, max_iter: int = 25,
              min_increment: float | None = None, callback: Callable | None = None,
              predictor: bool = False, acceleration: int = 0, progress: bool = True) -> list[StepReport]:
        r"""Advance the load factor to `load_factor` in `n_steps` equal steps.

        Parameters
        ----------
        load_factor : float
            Target load factor (> the current one).
        n_steps : int
            Nominal number of steps (more if steps are cut).
        tol : float
            Relative residual tolerance (default 1e-10).
        max_iter : int
            Newton iterations per attempt before the step is cut.
        min_increment : float, optional
            Smallest load-factor increment before giving up (default nominal / 2**10).
        callback : callable, optional
            ``callback(solver, report)`` after each converged step (e.g. output).
        predictor : bool, optional
            Start each step's iteration from the previous converged step's
            displacement increment scaled to this one,
            :math:`u^{(0)}_{n+1} = u_n + (\Delta\lambda_{n+1}/\Delta\lambda_n)(u_n - u_{n-1})`
            (a secant predictor), instead of from :math:`u_n` (default False).
        acceleration : int, optional
            Anderson acceleration depth m (default 0: plain Newton). With an
            approximate tangent (e.g. the unrelaxed contact tangent of a DEM
            RVE) Newton converges only linearly; Anderson mixing of the last m
            iterates (type II, Walker & Ni 2011 [1]_) treats
            :math:`g(u) = u + K^{-1} R(u)` as a fixed-point map and takes
            :math:`u_{k+1} = u_k + f_k - (\Delta U + \Delta F)\gamma`,
            :math:`\gamma = \arg\min \|f_k - \Delta F \gamma\|` over the free
            DOFs, with :math:`f_k = K^{-1} R(u_k)` the Newton correction and
            :math:`\Delta U, \Delta F` the differences of the last iterates.
        progress : bool, optional
            Show a progress bar over the load factor for ``n_steps > 1``, where
            :mod:`coupling.progress` allows it (stderr a terminal,
            ``MULTIGRAIN_PROGRESS`` not 0).

        Returns
        -------
        list of StepReport
            The converged steps of this call (also appended to :attr:`reports`).

        Raises
        ------
        ConvergenceError
            If a step fails at `min_increment`; the solver keeps its last
            committed state and the points are rolled back.
        ValueError
            For a target not above the current load factor or bad counts, or
            if the prescribed displacements do not hold the body
            (:meth:`check_supports`).

        References
        ----------
        .. [1] Walker, H. F. & Ni, P. (2011). Anderson acceleration for fixed-point
               iterations. SIAM J. Numer. Anal. 49(4), 1715-1735.
        """
        if _number("load_factor", load_factor) <= self.load_factor:
            raise ValueError(f"load_factor must be > the current {self.load_factor:g}, got {load_factor!r}")
        n_steps = _integer("n_steps", n_steps, 1)
        max_iter = _integer("max_iter", max_iter, 1)
        if not (_number("tol", tol) > 0 and tol < 1):
            raise ValueError(f"tol must be in (0, 1) (a relative residual), got {tol!r}")
        if isinstance(acceleration, bool) or int(acceleration) != acceleration or acceleration < 0:
            raise ValueError(f"acceleration must be an integer >= 0 (Anderson depth), got {acceleration!r}")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable(solver, report) or None, got {type(callback).__name__}")
        progress = flag("progress", progress)
        self.check_supports()
        nominal = (load_factor - self.load_factor) / n_steps
        if min_increment is None:
            min_increment = nominal / 2 ** 10
        elif not (_number("min_increment", min_increment) > 0):
            raise ValueError(f"min_increment must be > 0 (a load-factor increment), got {min_increment!r}")
        min_increment = float(min_increment)
        dlam = nominal
        done = []
        failed: list = []
        start = self.load_factor
        bar = (progress_bar(load_factor - start, "load steps", unit="", progress=progress)
               if n_steps > 1 else None)
        try:
            while self.load_factor < load_factor * (1 - 1e-14) - 1e-300:
                dlam = min(dlam, load_factor - self.load_factor)
                lam = self.load_factor + dlam
                guess = None
                if predictor and self._last_increment is not None:
                    du_prev, dlam_prev = self._last_increment
                    guess = self.displacement_dofs + (dlam / dlam_prev) * du_prev
                try:
                    u, de, stress, residuals = self._attempt(lam, tol, max_iter, guess, int(acceleration))
                except _StepFailed as exc:
                    self.evaluator.rollback()
                    failed.append(exc.residuals)
                    if dlam / 2 < min_increment:
                        raise ConvergenceError(
                            f"Newton failed at load factor {lam:.6g} with increment {dlam:.3g} "
                            f"(<{2 * min_increment:.3g} after halving): {exc.reason}; the solver is "
                            f"still at load factor {self.load_factor:.6g}") from None
                    dlam /= 2
                    continue
                self.evaluator.commit()
                self._last_increment = (u - self.displacement_dofs, dlam)
                self.displacement_dofs = u
                self.strain = self.strain + de
                self.stress = stress
                self.load_factor = lam if abs(lam - load_factor) > 1e-12 * abs(load_factor) else float(load_factor)
                report = StepReport(self.load_factor, dlam, len(residuals) - 1, residuals, len(failed), failed)
                failed = []
                self.reports.append(report)
                done.append(report)
                if callback is not None:
                    callback(self, report)
                if report.iterations <= max(1, max_iter // 2):   # easy step: grow back towards nominal
                    dlam = min(2 * dlam, nominal)
                if bar is not None:
                    bar.update(self.load_factor - start - bar.n)
        finally:
            if bar is not None:
                bar.close()
        return done

    # ------------------------------------------------------------------ output
    def write_vtk(self, folder, time: float | None = None) -> None:
        """Append the committed state to ``folder/mesh.pvd`` and ``folder/gauss.pvd``.

        The first write of this solver into a folder drops entries of older
        runs at or later than `time` (default: the load factor). See
        :func:`fem.output.write_vtk`.
        """
        from .output import write_vtk
        key = os.path.abspath(os.fspath(folder))
        write_vtk(self, folder, self.load_factor if time is None else time, restart=key not in self._vtk_folders)
        self._vtk_folders.add(key)

    def checkpoint(self, path) -> None:
        """Write the whole multiscale state to a checkpoint file, atomically
        (:func:`fem.output.save_checkpoint`: the shared HDF5 format, no pickle)."""
        from .output import save_checkpoint
        save_checkpoint(self, path)

    def restore(self, path) -> None:
        """Load a checkpoint written by :meth:`checkpoint` for the same mesh and material."""
        from .output import load_checkpoint
        load_checkpoint(self, path)
        self._last_increment = None


def _anderson(history: list, u: np.ndarray, f: np.ndarray, free: np.ndarray, depth: int) -> np.ndarray:
    """Next iterate of Anderson mixing (type II) of ``g(u) = u + f``; `history` keeps the last
    ``depth + 1`` (u, f) pairs (updated in place). See :meth:`QuasiStaticSolver.solve`."""
    history.append((u.copy(), f.copy()))
    del history[:-(depth + 1)]
    if len(history) < 2:
        return u + f
    dU = np.stack([b[0] - a[0] for a, b in zip(history[:-1], history[1:])], axis=1)
    dF = np.stack([b[1] - a[1] for a, b in zip(history[:-1], history[1:])], axis=1)
    gamma, *_ = np.linalg.lstsq(dF[free], f[free], rcond=1e-10)
    if not np.all(np.isfinite(gamma)):
        history[:] = history[-1:]
        return u + f
    return u + f - (dU + dF) @ gamma


class _StepFailed(Exception):
    def __init__(self, residuals, reason):
        super().__init__(reason)
        self.residuals, self.reason = list(residuals), reason


__all__ = ["QuasiStaticSolver", "StepReport", "ConvergenceError"]
