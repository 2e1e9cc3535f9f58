"""Bad input of the direct factorisation and its orderings (flow.solver, flow.ordering):
unknown names list the valid ones, a backend asked for but not installed names its pip
package."""
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from flow import StokesSolver
from flow.ordering import nested_dissection
from flow.solver import factorize, predict_factor_nnz

pytestmark = pytest.mark.bad_input

A = sp.csr_matrix(np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]]))
POS = np.arange(9.0).reshape(3, 3)


@pytest.mark.parametrize("name", ["umfpack", "CVXOPT", ""])
def test_unknown_backend_lists_the_valid_ones(name):
    with pytest.raises(ValueError, match=rf"backend must be one of 'auto', 'cvxopt', "
                                         rf"'cholmod', 'superlu', got '{name}'"):
        factorize(A, backend=name)


@pytest.mark.parametrize("call", ["factorize", "predict", "stokes"])
@pytest.mark.parametrize("name", ["amd", "nested"])
def test_unknown_ordering_lists_the_valid_ones(call, name):
    pattern = rf"ordering must be one of 'auto', 'metis', 'geometric', got '{name}'"
    with pytest.raises(ValueError, match=pattern):
        if call == "factorize":
            factorize(A, POS, ordering=name)
        elif call == "predict":
            predict_factor_nnz(A, POS, ordering=name)
        else:
            StokesSolver(None, ordering=name)


@pytest.mark.parametrize("value", [1, "yes", None, 1.0])
def test_single_solve_must_be_a_bool(value):
    with pytest.raises(TypeError, match=rf"single_solve must be True or False, got {value!r}"):
        StokesSolver(None, single_solve=value)


@pytest.mark.parametrize("backend, modules, package", [
    ("cvxopt", ["cvxopt", "cvxopt.cholmod"], "pip install cvxopt"),
    ("cholmod", ["sksparse", "sksparse.cholmod"], "pip install scikit-sparse"),
])
def test_backend_not_installed_names_its_pip_package(monkeypatch, backend, modules, package):
    for module in modules:
        monkeypatch.setitem(sys.modules, module, None)     # import raises ImportError
    with pytest.raises(ValueError, match=rf"backend '{backend}' needs .*\({package}\)"):
        factorize(A, POS, backend=backend)


def test_metis_without_pymetis_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymetis", None)
    with pytest.raises(ValueError, match=r"ordering 'metis' needs pymetis \(pip install pymetis\)"):
        factorize(A, POS, backend="superlu", ordering="metis")
    with pytest.raises(ValueError, match=r"needs pymetis"):
        predict_factor_nnz(A, ordering="metis")


@pytest.mark.parametrize("backend", ["cvxopt", "superlu"])
def test_geometric_without_positions(backend):
    with pytest.raises(ValueError, match="ordering 'geometric' needs the node positions"):
        factorize(A, backend=backend, ordering="geometric")


@pytest.mark.parametrize("position", [np.zeros((2, 3)), np.zeros((3, 2))])
def test_positions_of_the_wrong_shape(position):
    with pytest.raises(ValueError, match=rf"position must have shape \(3, 3\), got \({position.shape[0]}, {position.shape[1]}\)"):
        factorize(A, position)


def test_non_square_matrix():
    with pytest.raises(ValueError, match=r"matrix must be square, got shape \(3, 2\)"):
        factorize(sp.csr_matrix(np.ones((3, 2))))


def test_not_positive_definite_with_cvxopt():
    from flow.solver import backend_available
    if not backend_available("cvxopt"):
        pytest.skip("cvxopt is not installed")
    with pytest.raises(ValueError, match="not positive definite"):
        factorize(sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]])), backend="cvxopt")


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(leaf_size=0), r"leaf_size must be >= 1, got 0"),
    (dict(n_cuts=0), r"n_cuts must be >= 1, got 0"),
    (dict(position=np.zeros((2, 3))), r"position must have shape \(3, 3\), got \(2, 3\)"),
    (dict(position=np.full((3, 3), np.nan)), r"position must be finite"),
])
def test_nested_dissection_arguments(kwargs, pattern):
    args = dict(position=POS) | kwargs
    with pytest.raises(ValueError, match=pattern):
        nested_dissection(A, args.pop("position"), **args)
