"""Bad input to the iterative pressure solve, :func:`flow.iterative.solve_iterative`.

Each case is refused with a ``ValueError``/``TypeError`` whose message names the parameter
and the bad value; the legitimate uses are tested in tests/test_flow_iterative.py."""
import numpy as np
import pytest
import scipy.sparse as sp

from flow.iterative import solve_iterative

pytestmark = pytest.mark.bad_input

N = 5
A = sp.diags([-np.ones(N - 1), 2.0 * np.ones(N), -np.ones(N - 1)], [-1, 0, 1], format="csr")
B = np.ones(N)


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(a_uu=np.eye(N)), ValueError, r"a_uu must be a square sparse matrix, got ndarray"),
    (dict(a_uu=sp.csr_matrix((N, N + 1))), ValueError, r"a_uu .* shape \(5, 6\)"),
    (dict(rhs=np.ones(N + 1)), ValueError, r"rhs must have shape \(5,\), got \(6,\)"),
    (dict(rhs="ones"), TypeError, r"rhs must be an array of real numbers, got 'ones'"),
    (dict(rhs=np.full(N, 1j)), TypeError, r"rhs must hold real numbers, got dtype complex"),
    (dict(rhs=np.array([1.0, np.nan, 1.0, 1.0, 1.0])), ValueError, r"rhs must be finite, got nan"),
    (dict(x0=np.zeros((N, 1))), ValueError, r"x0 must have shape \(5,\), got \(5, 1\)"),
    (dict(x0=np.full(N, np.inf)), ValueError, r"x0 must be finite, got inf"),
    (dict(rtol=0.0), ValueError, r"rtol must be in \(0, 1\), got 0.0"),
    (dict(rtol=1.5), ValueError, r"rtol must be in \(0, 1\), got 1.5"),
    (dict(rtol=float("nan")), ValueError, r"rtol must be in \(0, 1\), got nan"),
    (dict(rtol=True), TypeError, r"rtol must be a real number, got True"),
    (dict(rtol="1e-12"), TypeError, r"rtol must be a real number, got '1e-12'"),
    (dict(maxiter=0), ValueError, r"maxiter must be >= 1, got 0"),
    (dict(maxiter=2.5), TypeError, r"maxiter must be an integer, got 2.5"),
    (dict(maxiter=False), TypeError, r"maxiter must be an integer, got False"),
    (dict(position=np.zeros((N, 2))), ValueError, r"position must have shape \(5, 3\), "
                                                  r"got \(5, 2\)"),
])
def test_bad_arguments_are_refused(kwargs, error, match):
    args = dict(a_uu=A, rhs=B)
    args.update(kwargs)
    a_uu, rhs = args.pop("a_uu"), args.pop("rhs")
    with pytest.raises(error, match=match):
        solve_iterative(a_uu, rhs, **args)


@pytest.mark.parametrize("matrix, match", [
    (sp.csr_matrix(np.diag([1.0, 0.0, 1.0, 1.0, 1.0])), r"zero on its diagonal \(row 1\)"),
    (sp.csr_matrix(np.diag([1.0, 1.0, 1.0, 1.0, 0.0])), r"zero on its diagonal \(row 4\)"),
    (sp.diags([1.0, -2.0, 1.0, 1.0, 1.0], format="csr"), r"not positive definite"),
])
def test_matrix_not_positive_definite_is_refused(matrix, match):
    with pytest.raises(ValueError, match=match):
        solve_iterative(matrix, B)
