r"""Constitutive points: the material law evaluated at one Gauss point.

Contract
--------
Every quantity is 3D and in Voigt order ``(xx, yy, zz, yz, xz, xy)``:
strains carry engineering shears (:math:`\gamma_{xy} = 2\varepsilon_{xy}`),
stresses [Pa] are tension positive, tangents are
:math:`D_{IJ} = \partial\sigma_I / \partial\varepsilon_J`, shape ``(6, 6)``.
Plane-strain problems pass strains with zero ``zz, yz, xz`` components.

A point has a *committed* state (the end of the last converged load step)
and at most one *trial* state:

``update(strain_increment) -> (stress, tangent)``
    Strain increment [-] measured from the committed state (the whole load
    step so far, not the last Newton correction). Calling it again replaces
    the trial; the committed state is never changed by ``update``. May raise
    :class:`PointFailure` (the solver then cuts the step).
``commit()``
    The last trial becomes the committed state (after a converged step).
``rollback()``
    The trial is discarded (before a step is retried with a smaller increment).
``measures() -> dict[str, float]``
    Scalars of the committed state written per Gauss point (e.g. the
    equivalent plastic strain; an RVE adds void ratio, coordination number,
    mean rotation, fabric anisotropy).
``save_state() / load_state(s)``
    The committed state as a state tree (:mod:`coupling.io.checkpoint`: a
    dict of arrays and scalars, no objects), for checkpoints and Dask
    recovery; ``load_state`` takes what :func:`coupling.io.read_checkpoint`
    gives back (NumPy scalars come back as Python scalars).

Points pickle, so that groups of them can live on Dask workers
(:mod:`fem.evaluator`). An RVE with the STYLE interface
``solve(strain_increment, dt) -> (stress, tangent)`` becomes a point through
:class:`fem.rve.RVEPoint`.
"""
from __future__ import annotations

import copy
import numbers

import numpy as np

#: Voigt index -> tensor indices (xx, yy, zz, yz, xz, xy)
VOIGT_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
#: identity 1 as a Voigt stress-like vector
ONE = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
#: symmetric fourth-order identity in Voigt form (stress-like rows, engineering-strain columns)
I_SYM = np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
#: deviatoric projector I_sym - 1/3 (1 x 1) in the same form
I_DEV = I_SYM - np.outer(ONE, ONE) / 3.0
#: factor turning a stress-like Voigt vector into its tensor double contraction weights
_CONTRACT = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])


class PointFailure(RuntimeError):
    """A constitutive point cannot take the strain increment (the step must be cut)."""


def voigt_norm(s: np.ndarray) -> float:
    """Frobenius norm of a symmetric tensor given as a stress-like Voigt vector."""
    return float(np.sqrt(np.dot(_CONTRACT * s, s)))


def strain_tensor_to_voigt(eps: np.ndarray) -> np.ndarray:
    """Engineering Voigt vectors of symmetric strain tensors, shape (..., 3, 3) -> (..., 6)."""
    eps = np.asarray(eps)
    out = np.empty(eps.shape[:-2] + (6,))
    for k, (i, j) in enumerate(VOIGT_PAIRS):
        out[..., k] = eps[..., i, j] * (1.0 if i == j else 2.0)
    return out


def stress_voigt_to_tensor(sig: np.ndarray) -> np.ndarray:
    """Symmetric tensors of stress-like Voigt vectors, shape (..., 6) -> (..., 3, 3)."""
    sig = np.asarray(sig)
    out = np.empty(sig.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(VOIGT_PAIRS):
        out[..., i, j] = sig[..., k]
        out[..., j, i] = sig[..., k]
    return out


def _real(name: str, value) -> float:
    """`value` as a float; TypeError for strings, bools, complex numbers and other non-reals."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _stress_vector(name: str, value) -> np.ndarray:
    """A Voigt stress (6,) [Pa] of finite reals; None -> zeros."""
    if value is None:
        return np.zeros(6)
    v = np.asarray(value)
    if v.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be 6 real numbers [Pa], got dtype {v.dtype} ({value!r})")
    v = v.astype(float)
    if v.shape != (6,):
        raise ValueError(f"{name} must have shape (6,), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _positive(name, value):
    value = _real(name, value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def isotropic_elasticity(young: float, poisson: float) -> np.ndarray:
    r"""Isotropic linear-elastic stiffness in Voigt form, shape (6, 6) [Pa].

    Parameters
    ----------
    young : float
        Young's modulus E [Pa], > 0.
    poisson : float
        Poisson's ratio, -1 < nu < 0.5.

    Notes
    -----
    .. math:: D = K\,\mathbf 1\otimes\mathbf 1 + 2G\,\mathbb I_{dev},\quad
              K = \frac{E}{3(1-2\nu)},\ G = \frac{E}{2(1+\nu)}
    """
    young = _positive("young", young)
    poisson = _real("poisson", poisson)
    if not (-1.0 < poisson < 0.5):
        raise ValueError(f"poisson must be in (-1, 0.5), got {poisson!r}")
    bulk = young / (3.0 * (1.0 - 2.0 * poisson))
    shear = young / (2.0 * (1.0 + poisson))
    return bulk * np.outer(ONE, ONE) + 2.0 * shear * I_DEV


def _check_increment(strain_increment) -> np.ndarray:
    de = np.asarray(strain_increment, dtype=float)
    if de.shape != (6,):
        raise ValueError(f"strain_increment must have shape (6,), got {de.shape}")
    if not np.all(np.isfinite(de)):
        raise PointFailure(f"non-finite strain increment {de}")
    return de


class MaterialPoint:
    """Base class of a constitutive point (see the module contract).

    Subclasses keep their committed state in ``self._committed`` (a dict of
    arrays/floats), write the trial into ``self._trial`` in :meth:`update` and
    may override :meth:`measures`.
    """

    def __init__(self):
        self._committed: dict = {}
        self._trial: dict | None = None

    def update(self, strain_increment):  # pragma: no cover - abstract
        """Trial state for the Voigt ``strain_increment`` (6,) [-] from the committed state;
        returns ``(stress (6,) [Pa], tangent (6, 6) [Pa])``."""
        raise NotImplementedError

    def commit(self) -> None:
        """Make the last trial state the committed one (no-op without a trial)."""
        if self._trial is not None:
            self._committed = self._trial
            self._trial = None

    def rollback(self) -> None:
        """Discard the trial state."""
        self._trial = None

    def measures(self) -> dict[str, float]:
        """Scalar measures of the committed state, written per Gauss point."""
        return {}

    def save_state(self) -> dict:
        """Copy of the committed state, a state tree (arrays and scalars)."""
        return copy.deepcopy(self._committed)

    def check_state(self, state) -> None:
        """Raise ``ValueError`` unless `state` has the layout of this point's committed state
        (the same keys: e.g. not the state of another material)."""
        if not isinstance(state, dict) or set(state) != set(self._committed):
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"state {got} is not a {type(self).__name__} state "
                             f"(keys {sorted(self._committed)}): saved for another material?")

    def load_state(self, state: dict) -> None:
        """Restore a committed state from :meth:`save_state`; drops any trial.

        Raises
        ------
        ValueError
            If `state` is not a state of this kind of point (:meth:`check_state`).
        """
        self.check_state(state)
        self._committed = copy.deepcopy(state)
        self._trial = None


class LinearElasticPoint(MaterialPoint):
    r"""Isotropic linear elasticity, :math:`\sigma = \sigma_n + D\,\Delta\varepsilon`.

    Parameters
    ----------
    young : float
        Young's modulus [Pa].
    poisson : float
        Poisson's ratio [-].
    initial_stress : array_like, shape (6,), optional
        Stress of the committed state at the start [Pa], tension positive (e.g. a
        confining stress: negative normal components).
    """

    def __init__(self, young: float, poisson: float, initial_stress=None):
        super().__init__()
        self.stiffness = isotropic_elasticity(young, poisson)
        self.young, self.poisson = float(young), float(poisson)
        s0 = _stress_vector("initial_stress", initial_stress)
        self._committed = {"stress": s0.copy(), "strain": np.zeros(6)}

    def update(self, strain_increment):
        de = _check_increment(strain_increment)
        stress = self._committed["stress"] + self.stiffness @ de
        self._trial = {"stress": stress, "strain": self._committed["strain"] + de}
        return stress.copy(), self.stiffness.copy()

    def measures(self) -> dict[str, float]:
        s = self._committed["stress"]
        return {"mean_stress": float(s[:3].mean())}
