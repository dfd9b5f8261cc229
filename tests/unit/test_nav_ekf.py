"""The navigation EKF's algebra (``vehicle/navigation/ekf.py``) against independent
computations: a batch least-squares solution of the linear-Gaussian case, finite differences
of the range model, the exact error covariance of a split-CI update under correlation, and
NEES in a Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from vehicle.navigation.ekf import (
    CS,
    DIM,
    NavEkf,
    past_position_jacobian,
    range_model,
    split_ci_trace,
    split_ci_weight,
)

C_NOM = 1480.0


def _random_spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T / n + 0.2 * np.eye(n))


def _transition(dt: float, q_c: float) -> tuple[np.ndarray, np.ndarray]:
    """F and the current's random-walk Q over dt, written out independently of the module."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    Q = np.zeros((4, 4))
    for p in (0, 1):
        Q[p, p] = q_c * dt**3 / 3
        Q[p, p + 2] = Q[p + 2, p] = q_c * dt**2 / 2
        Q[p + 2, p + 2] = q_c * dt
    return F, Q


# ----------------------------------------------------------------------------- linear-Gaussian case
def _filter_and_batch(max_lag_steps: int, qw_scale: float) -> tuple[NavEkf, np.ndarray, np.ndarray]:
    """Dead reckoning with known displacements and position fixes, some taken up to
    ``max_lag_steps`` earlier than they are applied (placed there through the dead reckoning):
    the filter, and the batch least-squares (MAP) solution of the same problem with each fix a
    direct measurement of the state at its own time (last state, its marginal covariance)."""
    rng = np.random.default_rng(5)
    K, dt, q_c = 40, 0.5, 2e-4
    m0 = np.array([10.0, -5.0, 0.1, -0.2])
    P0 = np.diag([4.0, 4.0, 0.09, 0.09])
    ekf = NavEkf(np.append(m0, C_NOM), np.pad(P0, ((0, 1), (0, 1))))  # sound speed frozen (variance 0)
    d = rng.normal(0.0, 0.6, size=(K, 2))
    Qw = [_random_spd(rng, 2, qw_scale) for _ in range(K)]
    meas = []  # (step k of the state it refers to, H (2x4), z, R)
    cum = np.zeros((K + 1, 2))  # water displacement since the start, per step
    for k in range(K):
        cum[k + 1] = cum[k] + d[k]
    for k in range(K):
        ekf.predict(dt, (d[k, 0], d[k, 1]), Qw[k], q_c)
        if k % 3 == 2:
            lag_steps = int(rng.integers(0, max_lag_steps + 1))
            j = k + 1 - lag_steps  # the fix was taken at step j, is applied at step k + 1
            lag = lag_steps * dt
            D = cum[k + 1] - cum[j]
            R = _random_spd(rng, 2, 2.0)
            z = rng.normal(0.0, 3.0, size=2)
            H5 = past_position_jacobian(lag)
            nu = z - (H5 @ ekf.x - D)
            ekf.update(nu, H5, R)
            # in the batch the same fix is a direct measurement of the state at step j
            meas.append((j, np.hstack([np.eye(2), np.zeros((2, 2))]), z, R))
    # batch: unknowns x_0..x_K (4 each); whitened residuals stacked
    n = 4 * (K + 1)
    rows, rhs = [], []

    def add(block: dict[int, np.ndarray], target: np.ndarray, cov: np.ndarray) -> None:
        L = np.linalg.cholesky(np.linalg.inv(cov))  # W = L L^T; whiten by L^T
        A = np.zeros((len(target), n))
        for idx, M in block.items():
            A[:, 4 * idx:4 * idx + 4] = M
        rows.append(L.T @ A)
        rhs.append(L.T @ target)

    add({0: np.eye(4)}, m0, P0)
    for k in range(K):
        F, Qc = _transition(dt, q_c)
        Q = Qc.copy()
        Q[:2, :2] += Qw[k]
        add({k + 1: np.eye(4), k: -F}, np.append(d[k], [0.0, 0.0]), Q)
    for j, H, z, R in meas:
        add({j: H}, z, R)
    A, b = np.vstack(rows), np.concatenate(rhs)
    x_hat = np.linalg.lstsq(A, b, rcond=None)[0]
    cov = np.linalg.inv(A.T @ A)
    return ekf, x_hat[-4:], cov[-4:, -4:]


def test_filter_equals_the_batch_least_squares_solution() -> None:
    """The linear-Gaussian case, fixes applied at their own time: the Kalman filter is exact."""
    ekf, x_hat, cov = _filter_and_batch(0, 0.01)
    np.testing.assert_allclose(ekf.x[:4], x_hat, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(ekf.P[:4, :4], cov, rtol=1e-7, atol=1e-10)
    assert ekf.x[CS] == C_NOM and ekf.P[CS, CS] == 0.0 and not ekf.P[CS].any()


def test_late_fixes_placed_through_the_dead_reckoning_stay_close_to_the_batch_solution() -> None:
    """Fixes applied up to 1 s late: the filter neglects the process noise between the fix and
    its application (it correlates the fix with the state); with dead-reckoning noise small
    against the fixes' (as for the seconds a range takes to arrive) the difference from the exact
    batch solution is a small fraction of the posterior std."""
    ekf, x_hat, cov = _filter_and_batch(2, 1e-4)
    std = np.sqrt(np.diag(cov))
    assert np.all(np.abs(ekf.x[:4] - x_hat) <= 0.05 * std)
    np.testing.assert_allclose(np.sqrt(np.diag(ekf.P[:4, :4])), std, rtol=0.05)


# ----------------------------------------------------------------------------- range model
@pytest.mark.parametrize("seed", range(6))
def test_range_jacobian_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = np.array([*rng.normal(0.0, 200.0, 2), *rng.normal(0.0, 0.3, 2), 1450.0 + 60.0 * rng.random()])
    d_lag = tuple(rng.normal(0.0, 3.0, 2))
    lag = 4.0 * rng.random()
    sender = rng.normal(0.0, 200.0, 2)
    h0, H = range_model(x, d_lag, lag, sender[0], sender[1], C_NOM)
    # independent value: the distance from p - D - lag c to the sender, times c_nom / c
    p = x[:2] - np.asarray(d_lag) - lag * x[2:4]
    assert h0 == pytest.approx(np.linalg.norm(p - sender) * C_NOM / x[4], rel=1e-12)
    for i in range(DIM):
        step = 1e-4 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += step
        xm[i] -= step
        hp = range_model(xp, d_lag, lag, *sender, C_NOM)[0]
        hm = range_model(xm, d_lag, lag, *sender, C_NOM)[0]
        fd = (hp - hm) / (2 * step)
        assert H[i] == pytest.approx(fd, rel=1e-6, abs=1e-9), i


# ----------------------------------------------------------------------------- split CI
def _true_posterior_cov(P: np.ndarray, h: np.ndarray, r_ind: float, s_cov: np.ndarray, cross: np.ndarray,
                        K: np.ndarray) -> np.ndarray:
    """Exact covariance of the posterior error for gain K when the measurement error is
    h_s . e_s + v (v independent, variance r_ind), e_s the sender's error with covariance
    s_cov and cross-covariance ``cross`` = E[e_own e_s^T] with the own error."""
    # the range depends on the sender's position with Jacobian -h_pos (a unit vector times scale)
    hs = -h[:2]
    A = np.eye(DIM) - np.outer(K, h)
    C = A @ P @ A.T + np.outer(K, K) * (hs @ s_cov @ hs + r_ind)
    # cross terms: e+ = A e - K (hs . e_s + v)  ->  -A cross hs K^T - K hs^T cross^T A^T
    c = cross @ hs
    C -= np.outer(A @ c, K) + np.outer(K, A @ c)
    return C


@pytest.mark.parametrize("rho", [-0.95, -0.5, 0.0, 0.5, 0.95])
def test_split_ci_is_consistent_whatever_the_correlation(rho: float) -> None:
    rng = np.random.default_rng(3)
    P = _random_spd(rng, DIM, 1.0)
    P[:2, :2] *= 25.0
    h = np.zeros(DIM)
    u = np.array([0.6, 0.8])
    h[:2] = u
    h[2:4] = -2.0 * u
    h[CS] = -0.1
    s_std = 4.0
    s_cov = s_std**2 * np.eye(2)
    r_ind = 0.2
    # own position error and sender error correlated with coefficient rho along every axis
    own_std = np.sqrt(np.diag(P)[:2])
    cross = np.zeros((DIM, 2))
    cross[0, 0] = rho * own_std[0] * s_std
    cross[1, 1] = rho * own_std[1] * s_std
    ekf = NavEkf(np.array([0, 0, 0, 0, C_NOM]), P)
    ekf.split_ci_update(1.0, h, r_ind, s_std**2)
    # the gain it used, recovered from the mean shift for a unit innovation
    K = ekf.x - np.array([0, 0, 0, 0, C_NOM])
    C_true = _true_posterior_cov(P, h, r_ind, s_cov, cross, K)
    assert np.linalg.eigvalsh(ekf.P - C_true).min() >= -1e-9
    assert np.trace(ekf.P[:2, :2]) <= np.trace(P[:2, :2])


def test_independent_treatment_is_overconfident_under_strong_correlation() -> None:
    """Why the default is split CI: the plain update, right for an uncorrelated sender, claims
    less than the true error when the two errors are correlated (a common current)."""
    P = np.diag([25.0, 25.0, 0.01, 0.01, 0.0])
    h = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    s_std, r_ind, rho = 5.0, 0.1, 0.9
    cross = np.zeros((DIM, 2))
    cross[0, 0] = rho * 5.0 * s_std
    ekf = NavEkf(np.array([0, 0, 0, 0, C_NOM]), P)
    H = h.reshape(1, DIM)
    ekf.update(np.array([1.0]), H, np.array([[r_ind + s_std**2]]))
    K = ekf.x - np.array([0, 0, 0, 0, C_NOM])
    C_true = _true_posterior_cov(P, h, r_ind, s_std**2 * np.eye(2), cross, K)
    assert C_true[0, 0] > 1.5 * ekf.P[0, 0]


def test_split_ci_weight_minimizes_the_trace() -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        P = _random_spd(rng, DIM, 10.0)
        h = rng.normal(size=DIM)
        r_ind, r_dep = float(rng.random()), float(5 * rng.random() + 0.1)
        w = split_ci_weight(P, h, r_ind, r_dep)
        grid = np.linspace(1e-3, 1 - 1e-4, 4001)
        best = min(split_ci_trace(g, P, h, r_ind, r_dep) for g in grid)
        at_w = split_ci_trace(w, P, h, r_ind, r_dep) if w < 1.0 else float(np.trace(P[:2, :2]))
        assert at_w <= best + 1e-6 * abs(best)


def test_split_ci_without_a_dependent_part_is_the_plain_update() -> None:
    rng = np.random.default_rng(2)
    P = _random_spd(rng, DIM, 3.0)
    h = rng.normal(size=DIM)
    a = NavEkf(np.ones(DIM), P)
    b = NavEkf(np.ones(DIM), P)
    res = a.split_ci_update(0.7, h, 0.5, 0.0)
    b.update(np.array([0.7]), h.reshape(1, DIM), np.array([[0.5]]))
    assert res.weight == 1.0
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-14)


# ----------------------------------------------------------------------------- NEES
def test_nees_is_consistent_in_a_monte_carlo() -> None:
    """Truth drawn from exactly the filter's model (dead reckoning errors, current random walk,
    position fixes at the start, then only ranges to beacons whose positions have a reported
    error): the mean NEES of (position, current) over the runs lies in its 99 % chi-square band."""
    rng = np.random.default_rng(17)
    runs, steps, dt, q_c = 200, 160, 0.5, 1e-5
    Qw = np.diag([0.01, 0.004])
    beacons = np.array([[300.0, 0.0], [0.0, 250.0]])
    beacon_std, timing_std = 1.5, 0.4
    nees = []
    for _ in range(runs):
        P0 = np.diag([4.0, 4.0, 0.04, 0.04, 0.0])
        x_true = np.array([0.0, 0.0, *rng.normal(0.0, 0.2, 2), C_NOM])
        ekf = NavEkf(np.array([*rng.normal(0.0, 2.0, 2), 0.0, 0.0, C_NOM]), P0)
        F, Qc = _transition(dt, q_c)
        Q = Qc.copy()
        Q[:2, :2] += Qw
        noise = rng.standard_normal((steps, 4)) @ np.linalg.cholesky(Q).T
        for k in range(steps):
            d = np.array([0.6, 0.1 * math.sin(0.05 * k)])
            x_true[:4] = F @ x_true[:4] + np.append(d, [0.0, 0.0]) + noise[k]
            ekf.predict(dt, (d[0], d[1]), Qw, q_c)
            if k % 20 == 10:
                b = beacons[(k // 20) % 2]
                reported = b + rng.normal(0.0, beacon_std, 2)
                z = np.linalg.norm(x_true[:2] - b) + rng.normal(0.0, timing_std)
                pred, h = range_model(ekf.x, (0.0, 0.0), 0.0, reported[0], reported[1], C_NOM)
                ekf.update(np.array([z - pred]), h.reshape(1, DIM), np.array([[timing_std**2 + beacon_std**2]]))
        e = x_true[:4] - ekf.x[:4]
        nees.append(float(e @ np.linalg.solve(ekf.P[:4, :4], e)))
    mean = float(np.mean(nees))
    lo, hi = chi2.ppf(0.005, 4 * runs) / runs, chi2.ppf(0.995, 4 * runs) / runs
    assert lo <= mean <= hi, (mean, lo, hi)


def test_sound_speed_is_learnt_from_ranges_between_known_positions() -> None:
    """Both ends known (GPS at the surface): the travel times alone fix the sound speed."""
    rng = np.random.default_rng(4)
    c_true, timing_std_s = 1452.0, 3e-4
    ekf = NavEkf(np.array([0.0, 0.0, 0.0, 0.0, C_NOM]), np.diag([1e-4, 1e-4, 1e-8, 1e-8, 20.0**2]))
    for _ in range(200):
        sender = rng.normal(0.0, 400.0, 2)
        owtt = np.linalg.norm(sender) / c_true + rng.normal(0.0, timing_std_s)
        pred, h = range_model(ekf.x, (0.0, 0.0), 0.0, sender[0], sender[1], C_NOM)
        ekf.update(np.array([C_NOM * owtt - pred]), h.reshape(1, DIM), np.array([[(C_NOM * timing_std_s) ** 2]]))
        ekf.P[:4, :4] = np.diag([1e-4, 1e-4, 1e-8, 1e-8])  # position known again (GPS)
    assert abs(ekf.x[CS] - c_true) < 3.0 * math.sqrt(ekf.P[CS, CS]) and math.sqrt(ekf.P[CS, CS]) < 3.0
