"""The singularity indicators that the kernels append (codegen.kernels.singularity_indicator),
checked against numpy on small matrices of known structure."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from codegen.kernels import singularity_indicator


def rho(M, kind: str) -> float:
    M = np.asarray(M, dtype=float)
    A = ca.SX.sym("A", *M.shape)
    return float(ca.Function("rho", [A], [singularity_indicator(A, kind)])(M))


def test_general_indicator_is_det_over_row_norms():
    rng = np.random.default_rng(3)
    for _ in range(20):
        M = rng.normal(size=(4, 4)) * rng.uniform(0.01, 100, size=(4, 1))  # mixed row units
        expected = abs(np.linalg.det(M)) / np.prod(np.linalg.norm(M, axis=1))
        assert rho(M, "general") == pytest.approx(expected, rel=1e-12)
        assert 0 <= rho(M, "general") <= 1
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    assert rho(Q * [[1.0], [5.0], [0.1], [3.0]], "general") == pytest.approx(1.0, rel=1e-12)
    assert rho([[1.0, 2.0], [2.0, 4.0]], "general") == 0.0


def test_spd_indicator_is_det_over_diagonal_for_positive_definite():
    rng = np.random.default_rng(4)
    for _ in range(20):
        B = rng.normal(size=(3, 3))
        M = B @ B.T + 0.1 * np.eye(3)
        D = np.diag(rng.uniform(0.1, 10, size=3))  # a change of units
        expected = np.linalg.det(M) / np.prod(np.diag(M))
        assert rho(M, "spd") == pytest.approx(expected, rel=1e-12)
        assert rho(D @ M @ D, "spd") == pytest.approx(expected, rel=1e-10)
        assert 0 < rho(M, "spd") <= 1
    assert rho(np.diag([2.0, 3.0, 4.0]), "spd") == 1.0


@pytest.mark.parametrize("M", [
    [[1.0, 2.0], [2.0, 1.0]],  # det < 0
    -np.eye(2),  # det > 0, negative diagonal
    [[1.0, 1.5, 1.5], [1.5, 1.0, 1.5], [1.5, 1.5, 1.0]],  # eigenvalues 4, -0.5, -0.5: det 1
    np.zeros((3, 3)),
])
def test_spd_indicator_is_zero_for_matrices_that_are_not_positive_definite(M):
    assert np.linalg.eigvalsh(np.asarray(M)).min() <= 0
    assert rho(M, "spd") == 0.0


def test_unknown_kind_and_non_square_are_errors():
    with pytest.raises(ValueError, match="unknown matrix kind"):
        singularity_indicator(ca.SX.sym("A", 2, 2), "symmetric")
    with pytest.raises(ValueError, match="non-square"):
        singularity_indicator(ca.SX.sym("A", 2, 3), "general")
