"""vehicle.estimation.smallmat against numpy on small random matrices."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle.estimation import smallmat as sm


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.normal(size=(n, n))
    # well conditioned, but with a spread of eigenvalues
    return A @ A.T + n * np.diag(rng.uniform(0.1, 10.0, size=n))


def _lists(A: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in A]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_cholesky_matches_numpy(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(20):
        A = _random_spd(rng, n)
        L = sm.cholesky(_lists(A))
        assert L is not None
        Ln = np.array(L)
        assert np.allclose(np.triu(Ln, 1), 0.0)
        np.testing.assert_allclose(Ln, np.linalg.cholesky(A), rtol=1e-12, atol=1e-12 * np.abs(A).max())
        np.testing.assert_allclose(Ln @ Ln.T, A, rtol=1e-12, atol=1e-12 * np.abs(A).max())


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_chol_solve_and_inverse_match_numpy(n: int) -> None:
    rng = np.random.default_rng(200 + n)
    for _ in range(20):
        A = _random_spd(rng, n)
        b = rng.normal(size=n)
        L = sm.cholesky(_lists(A))
        assert L is not None
        x = np.array(sm.chol_solve(L, [float(v) for v in b]))
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
        Ainv = np.array(sm.chol_inverse(L))
        np.testing.assert_allclose(Ainv, np.linalg.inv(A), rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(Ainv, Ainv.T)  # symmetrized


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_cholesky_rejects_indefinite_and_singular(n: int) -> None:
    rng = np.random.default_rng(300 + n)
    for _ in range(20):
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        eig = rng.uniform(0.5, 5.0, size=n)
        eig[rng.integers(n)] = -rng.uniform(0.1, 5.0)
        A = Q @ np.diag(eig) @ Q.T
        A = 0.5 * (A + A.T)
        assert sm.cholesky(_lists(A)) is None
    assert sm.cholesky([[0.0] * n for _ in range(n)]) is None
    assert sm.cholesky([[float("nan")] * n for _ in range(n)]) is None
    if n >= 2:
        ones = np.ones((n, n))  # rank 1, PSD but singular
        assert sm.cholesky(_lists(ones)) is None


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_repair_spd_makes_indefinite_positive_definite(n: int) -> None:
    rng = np.random.default_rng(400 + n)
    for _ in range(20):
        A = rng.normal(size=(n, n)) * rng.uniform(0.01, 100.0)
        A = 0.5 * (A + A.T)
        A[0, 0] = -abs(A[0, 0]) - 1.0  # certainly indefinite or negative definite
        R = np.array(sm.repair_spd(_lists(A)))
        np.testing.assert_array_equal(R, R.T)
        assert np.all(np.linalg.eigvalsh(R) > 0.0)
        assert sm.cholesky(_lists(R)) is not None
        # only the diagonal is changed
        off = ~np.eye(n, dtype=bool)
        np.testing.assert_allclose(R[off], A[off], rtol=0, atol=1e-15)


def test_repair_spd_leaves_spd_matrix_alone_and_symmetrizes() -> None:
    rng = np.random.default_rng(5)
    A = _random_spd(rng, 3)
    np.testing.assert_allclose(np.array(sm.repair_spd(_lists(A))), A, rtol=0, atol=0)
    B = A.copy()
    B[0, 1] += 1e-3  # slightly asymmetric, still PD after symmetrizing
    np.testing.assert_allclose(np.array(sm.repair_spd(_lists(B))), 0.5 * (B + B.T), rtol=0, atol=1e-15)
    # singular (rank 1) and all-zero matrices get a small jitter
    for S in (np.ones((2, 2)) * 4.0, np.zeros((2, 2))):
        R = np.array(sm.repair_spd(_lists(S)))
        assert np.all(np.linalg.eigvalsh(R) > 0.0)
        assert np.abs(R - S).max() < 1e-6 * max(1.0, np.abs(S).max())


def test_helpers_match_numpy() -> None:
    rng = np.random.default_rng(6)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 4))
    v = rng.normal(size=4)
    u = rng.normal(size=4)
    np.testing.assert_allclose(np.array(sm.add(_lists(A), _lists(B))), A + B, rtol=1e-15)
    np.testing.assert_allclose(np.array(sm.matvec(_lists(A), list(v))), A @ v, rtol=1e-13)
    assert sm.quad(_lists(A), list(v)) == pytest.approx(float(v @ A @ v), rel=1e-12)
    M = sm.outer_sum([(2.0, list(u), list(v)), (-0.5, list(v), list(v))], 4)
    expected = 2.0 * np.outer(u, v) - 0.5 * np.outer(v, v)
    np.testing.assert_allclose(np.array(M), expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.array(sm.symmetrize(_lists(A))), 0.5 * (A + A.T), rtol=1e-15)
