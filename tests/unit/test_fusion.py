"""Fusion rules (vehicle/estimation/fusion.py): covariance intersection is consistent for every
cross-correlation, its weight minimizes what it says, and the fused covariance is symmetric
positive definite; the information sum double counts; eq. 5 leaves P. Checked against
independent computations (the exact error covariance of the fused estimate, a grid search)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle.estimation import fusion as fu
from vehicle.estimation.source_model import ConstantVelocitySource, RandomWalkSource


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.05 * n * np.eye(n))


def _joint(rng: np.random.Generator, Pa: np.ndarray, Pb: np.ndarray, m: int) -> np.ndarray:
    """A random admissible cross-covariance C = Cov(e_a, e_b) of the errors (the joint
    [[Pa, C], [C^T, Pb]] is positive semi-definite), correlation up to +-1."""
    La, Lb = np.linalg.cholesky(Pa), np.linalg.cholesky(Pb)
    # e_a = La u, e_b = Lb (rho K u + sqrt(1 - rho^2) v), K a random contraction
    K = np.linalg.qr(rng.normal(size=(len(Pa), len(Pa))))[0][:m, :]
    rho = rng.uniform(-1.0, 1.0)
    return La @ (rho * K).T @ Lb.T


def _true_cov(Ka: np.ndarray, Kb: np.ndarray, Pa: np.ndarray, Pb: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Cov(Ka e_a + Kb e_b) with Cov(e_a, e_b) = C."""
    return Ka @ Pa @ Ka.T + Ka @ C @ Kb.T + Kb @ C.T @ Ka.T + Kb @ Pb @ Kb.T


def _gains(Pf: np.ndarray, Pa: np.ndarray, Pb: np.ndarray, wa: float, wb: float, n: int) -> tuple[np.ndarray, ...]:
    """The fused estimate as x_f = Ka x_a + Kb y: Ka = wa P_f Pa^-1, Kb = wb P_f H^T Pb^-1."""
    m = len(Pb)
    H = np.zeros((m, n))
    H[:, :m] = np.eye(m)
    return wa * Pf @ np.linalg.inv(Pa), wb * Pf @ H.T @ np.linalg.inv(Pb)


@settings(max_examples=120, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 10_000), n=st.sampled_from([2, 4]), criterion=st.sampled_from(["det", "trace"]),
       sa=st.floats(0.01, 100.0), sb=st.floats(0.01, 100.0))
def test_ci_is_consistent_for_any_cross_correlation(seed: int, n: int, criterion: str, sa: float, sb: float) -> None:
    """P_f - E[e_f e_f^T] is positive semi-definite for random admissible correlations, full
    (n = 2) and position-only (n = 4 own state, a 2-state teammate estimate)."""
    rng = np.random.default_rng(seed)
    Pa, Pb = _spd(rng, n, sa), _spd(rng, 2, sb)
    xa, yb = rng.normal(size=n), rng.normal(size=2)
    f = fu.covariance_intersection(list(xa), Pa.tolist(), list(yb), Pb.tolist(), criterion)  # type: ignore[arg-type]
    Pf = np.array(f.P)
    assert 0.0 <= f.omega <= 1.0
    np.testing.assert_array_equal(Pf, Pf.T)
    assert np.linalg.eigvalsh(Pf).min() > 0.0
    Ka, Kb = _gains(Pf, Pa, Pb, f.omega, 1.0 - f.omega, n)
    # the fused mean is that linear combination
    np.testing.assert_allclose(np.array(f.x), Ka @ xa + Kb @ yb, rtol=1e-8, atol=1e-8 * (1 + np.abs(f.x).max()))
    for _ in range(5):
        C = _joint(rng, Pa, Pb, 2)
        true = _true_cov(Ka, Kb, Pa, Pb, C)
        assert np.linalg.eigvalsh(Pf - true).min() >= -1e-9 * np.abs(Pf).max()


def test_ci_of_an_estimate_with_itself_changes_nothing_the_information_sum_halves_it() -> None:
    rng = np.random.default_rng(4)
    P = _spd(rng, 2, 3.0)
    x = [10.0, -4.0]
    ci = fu.covariance_intersection(x, P.tolist(), x, P.tolist())
    np.testing.assert_allclose(ci.P, P, rtol=1e-12)
    np.testing.assert_allclose(ci.x, x, rtol=1e-12)
    info = fu.information_sum(x, P.tolist(), x, P.tolist())
    np.testing.assert_allclose(info.P, P / 2.0, rtol=1e-12)  # the shared error counted twice
    # the true error covariance of either is P (e_f = e): the information sum claims half of it
    Ka, Kb = _gains(np.array(info.P), P, P, 1.0, 1.0, 2)
    true = _true_cov(Ka, Kb, P, P, P)
    np.testing.assert_allclose(true, P, rtol=1e-12)
    assert np.linalg.eigvalsh(np.array(info.P) - true).max() < 0.0


@pytest.mark.parametrize("criterion", ["det", "trace"])
@pytest.mark.parametrize("n", [2, 4])
def test_omega_minimizes_the_criterion_on_a_grid(criterion: str, n: int) -> None:
    rng = np.random.default_rng(11 + n)
    for _ in range(20):
        Pa, Pb = _spd(rng, n, rng.uniform(0.1, 10)), _spd(rng, 2, rng.uniform(0.1, 10))
        f = fu.covariance_intersection([0.0] * n, Pa.tolist(), [0.0, 0.0], Pb.tolist(), criterion)  # type: ignore[arg-type]
        Ya = np.linalg.inv(Pa)
        Yb = np.zeros((n, n))
        Yb[:2, :2] = np.linalg.inv(Pb)

        def crit(w: float, Ya: np.ndarray = Ya, Yb: np.ndarray = Yb) -> float:
            Pw = np.linalg.inv(w * Ya + (1.0 - w) * Yb)
            return float(np.linalg.det(Pw) if criterion == "det" else np.trace(Pw))

        grid = np.linspace(1e-4 if n > 2 else 0.0, 1.0, 2001)
        best = min(crit(w) for w in grid)
        assert crit(f.omega) <= best * (1.0 + 1e-9)
        # never worse than either input alone (w = 1: the own estimate)
        assert crit(f.omega) <= crit(1.0) * (1.0 + 1e-12)


def test_closed_form_omega_agrees_with_the_root_finder() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        Ya, Yb = np.linalg.inv(_spd(rng, 2, 1.0)), np.linalg.inv(_spd(rng, 2, rng.uniform(0.2, 5)))
        closed = fu.optimal_omega(Ya, Yb, "det")
        # the same problem embedded in 3 dimensions with a decoupled, equal third axis: det scales by
        # a w-independent factor, so the optimum is the same, found by brentq
        A3, B3 = np.eye(3), np.eye(3)
        A3[:2, :2], B3[:2, :2] = Ya, Yb
        assert fu.optimal_omega(A3, B3, "det") == pytest.approx(closed, abs=1e-8)


def test_orthogonal_ellipses_fuse_to_the_crossing() -> None:
    """Two thin ellipses at right angles (bearings-only estimates from lines of sight pi/2
    apart): CI takes w = 1/2 and lands where they cross; the paper's mean lands halfway."""
    f = fu.covariance_intersection([0.0, 0.0], [[100.0, 0.0], [0.0, 1.0]], [3.0, 3.0], [[1.0, 0.0], [0.0, 100.0]])
    assert f.omega == pytest.approx(0.5)
    np.testing.assert_allclose(f.x, [3.0 * 100 / 101, 3.0 / 101], rtol=1e-12)
    np.testing.assert_allclose(f.P, np.eye(2) * 200.0 / 101.0, rtol=1e-12)
    m = fu.mean([0.0, 0.0], [[100.0, 0.0], [0.0, 1.0]], [[3.0, 3.0]])
    assert m.x == [1.5, 1.5] and m.P == [[100.0, 0.0], [0.0, 1.0]]


def test_a_covariance_that_is_not_positive_definite_raises_linalg_error() -> None:
    with pytest.raises(np.linalg.LinAlgError):
        fu.covariance_intersection([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], [1.0, 1.0], [[1.0, 0.0], [0.0, 1.0]])


def test_align_moves_by_the_velocity_and_grows_the_covariance_by_the_model() -> None:
    est = fu.TeammateEstimate(2, [10.0, 20.0, 0.2, -0.1], [[4.0, 1.0], [1.0, 9.0]], True, 90.0)
    cv = ConstantVelocitySource(0.003)
    own_P = np.diag([1.0, 1.0, 0.01, 0.04]).tolist()
    a = fu.align(est, cv, 100.0, own_P)
    assert a.x == pytest.approx([12.0, 19.0, 0.2, -0.1]) and a.stamp_s == 100.0
    q = 0.003 * 1000.0 / 3.0  # q T^3 / 3 at T = 10 s
    np.testing.assert_allclose(a.P, [[4.0 + q + 100 * 0.01, 1.0], [1.0, 9.0 + q + 100 * 0.04]], rtol=1e-12)
    rw = fu.align(fu.TeammateEstimate(2, [10.0, 20.0], [[4.0, 0.0], [0.0, 4.0]], True, 90.0),
                  RandomWalkSource(0.02), 100.0)
    assert rw.x == [10.0, 20.0]
    np.testing.assert_allclose(rw.P, [[4.2, 0.0], [0.0, 4.2]], rtol=1e-12)
    assert fu.align(est, cv, 90.0, own_P) is est  # already aligned
    assert math.isclose(fu.align(est, cv, 80.0, own_P).x[0], 10.0)  # a stamp in the future is not extrapolated back
