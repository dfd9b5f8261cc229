"""Generalized EKF update (math.md 1): checked against finite differences of the model,
a hand-written EKF, and Monte Carlo (Bartlett identity)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.estimation.gekf import GekfSettings, negative_log_likelihood, update

# 8-element half-wavelength ULA, K = 16 snapshots, -10 dB per element at 100 m, 0.5 deg floor
MODEL = NoiseModel(sigma0_rad2=math.radians(0.5) ** 2, kappa_rad2=1.206e-3 / 16, eps=0.03, snr_ref_db=-10.0,
                   r_ref_m=100.0, absorption_db_per_m=0.001, elements=8, low_snr_correction=True)
Q_N, Q_E, PSI = 0.0, 0.0, -0.2
X0 = np.array([60.0, 80.0])  # r = 100 m, h ~ -0.44 rad (25 deg off broadside)
VARIANTS = ("robust", "newton", "paper_literal", "ekf")


def h_of(x, psi: float = PSI) -> float:
    return geometry(float(x[0]), float(x[1]), Q_N, Q_E, psi).h


def sigma_of(x, g_measured: float | None = None) -> float:
    geo = geometry(float(x[0]), float(x[1]), Q_N, Q_E, PSI)
    g = MODEL.inverse_snr(geo.r)[0] if g_measured is None else g_measured
    return variance(MODEL, geo.h, g)[0]


def fd_grad(f, x, d: float = 1e-3) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    out = np.zeros(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = d
        out[k] = (f(x + e) - f(x - e)) / (2 * d)
    return out


def model_terms(x):
    """a = grad h, b = grad sigma (FD), sigma and h at x, and U = a a^T/sigma + b b^T/(2 sigma^2)."""
    a, b = fd_grad(h_of, x), fd_grad(sigma_of, x)
    sig = sigma_of(x)
    U = np.outer(a, a) / sig + np.outer(b, b) / (2 * sig**2)
    return a, b, sig, h_of(x), U


def R_corrected(a, b, sig, zeta):
    return (np.outer(a, a) / sig + zeta / sig**2 * (np.outer(a, b) + np.outer(b, a))
            + (zeta**2 / sig - 0.5) / sig**2 * np.outer(b, b))


def R_paper_literal(a, b, sig, zeta):
    return (np.outer(a, a) / sig + zeta / (2 * sig**2) * (np.outer(a, b) + np.outer(b, a))
            + (zeta**2 / sig + 1.0 / math.log(sig)) / (4 * sig**2) * np.outer(b, b))


def _lists(A) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(A)]


def _run(variant: str, P, z: float, noise_source: str = "range_model", x=X0, g_measured: float | None = None):
    return update([float(v) for v in x], _lists(P), z, Q_N, Q_E, PSI, MODEL,
                  GekfSettings(variant=variant, noise_source=noise_source), g_measured)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- (1) step = Fisher / Newton step
def test_robust_fisher_step_implies_the_fd_score_and_covariance() -> None:
    P = 4.0 * np.eye(2)  # 2 m std at 100 m: warm-up off
    a, b, sig, h, U = model_terms(X0)
    z = h + 0.5 * math.sqrt(sig)  # zeta^2/sigma = 0.25: no clipping
    res = _run("robust", P, z)
    assert res.accepted and res.step == "fisher"
    assert res.sigma == pytest.approx(sig, rel=1e-12)
    info = np.linalg.inv(P) + U
    s_implied = info @ (X0 - np.array(res.x))
    s_fd = fd_grad(lambda x: negative_log_likelihood(list(x), z, Q_N, Q_E, PSI, MODEL), X0)
    assert np.linalg.norm(s_implied - s_fd) <= 1e-5 * np.linalg.norm(s_fd)
    # the radial component is the variance part of the score alone (a is perpendicular to l)
    l = X0 / np.linalg.norm(X0)
    assert abs(l @ s_fd) > 1e-3 * np.linalg.norm(s_fd)
    assert l @ s_implied == pytest.approx(l @ s_fd, rel=1e-5)
    np.testing.assert_allclose(np.array(res.P), np.linalg.inv(info), rtol=1e-7)


@pytest.mark.parametrize("variant", ["newton", "paper_literal"])
def test_newton_step_uses_the_documented_R(variant: str) -> None:
    P = 4.0 * np.eye(2)
    a, b, sig, h, U = model_terms(X0)
    zeta = -1.5 * math.sqrt(sig)
    res = _run(variant, P, h + zeta)
    assert res.accepted and res.step == "newton"
    R = R_corrected(a, b, sig, zeta) if variant == "newton" else R_paper_literal(a, b, sig, zeta)
    s_fd = fd_grad(lambda x: negative_log_likelihood(list(x), h + zeta, Q_N, Q_E, PSI, MODEL), X0)
    expected = X0 - np.linalg.solve(np.linalg.inv(P) + R, s_fd)
    np.testing.assert_allclose(np.array(res.x) - X0, expected - X0, rtol=1e-5)
    np.testing.assert_allclose(np.array(res.P), np.linalg.inv(np.linalg.inv(P) + U), rtol=1e-7)


def test_corrected_R_is_the_first_derivative_part_of_the_fd_hessian() -> None:
    """math.md 1.1: Hess l = R - (zeta/sigma) Hess h + (1 - zeta^2/sigma)/(2 sigma) Hess sigma."""
    a, b, sig, h, _ = model_terms(X0)
    zeta = 2.0 * math.sqrt(sig)
    z = h + zeta
    nll = lambda x: negative_log_likelihood(list(x), z, Q_N, Q_E, PSI, MODEL)  # noqa: E731
    d = 1e-2

    def hess(f):
        return np.array([fd_grad(lambda x, k=k: fd_grad(f, x, d)[k], X0, d) for k in range(2)])

    H_model = R_corrected(a, b, sig, zeta) - zeta / sig * hess(h_of) + (1 - zeta**2 / sig) / (2 * sig) * hess(sigma_of)
    H_fd = hess(nll)
    assert np.abs(H_model - H_fd).max() <= 1e-5 * np.abs(H_fd).max()
    H_lit = R_paper_literal(a, b, sig, zeta) - zeta / sig * hess(h_of) + (1 - zeta**2 / sig) / (2 * sig) * hess(sigma_of)
    assert np.abs(H_lit - H_fd).max() > 1e-2 * np.abs(H_fd).max()


def test_robust_clips_the_variance_part_of_the_score() -> None:
    P = 4.0 * np.eye(2)
    a, b, sig, h, U = model_terms(X0)
    zeta = 3.0 * math.sqrt(sig)  # zeta^2/sigma = 9: inside the gate, above the clip (4)
    res = _run("robust", P, h + zeta)
    assert res.accepted
    s_clipped = -(zeta / sig) * a + (1 - 4.0) / (2 * sig) * b
    np.testing.assert_allclose(np.array(res.x) - X0, -np.linalg.solve(np.linalg.inv(P) + U, s_clipped), rtol=1e-6)


# ----------------------------------------------------------------------------- (2) reduction to the EKF
def _hand_ekf(x, P, z, q_n, q_e, psi, sig_fn):
    d = np.asarray(x[:2]) - np.array([q_n, q_e])
    r2 = d @ d
    gamma = (math.atan2(d[1], d[0]) - psi + math.pi) % (2 * math.pi) - math.pi
    s = 1.0 if gamma >= 0 else -1.0
    h = abs(gamma) - math.pi / 2
    a = np.zeros(len(x))
    a[:2] = s * np.array([-d[1], d[0]]) / r2
    sig = sig_fn(h, math.sqrt(r2))
    zeta = (z - h + math.pi) % (2 * math.pi) - math.pi
    S = a @ P @ a + sig
    K = P @ a / S
    return np.asarray(x) + K * zeta, P - np.outer(P @ a, P @ a) / S, S, zeta


def _hand_sigma(g: float):
    return lambda h, r: MODEL.sigma0_rad2 + MODEL.kappa_rad2 * g / (math.cos(h) ** 2 + MODEL.eps)


def _hand_sigma_range(h: float, r: float) -> float:
    rho = 10.0 ** (1.0 + 0.1 * (20.0 * math.log10(r / 100.0) + 0.001 * (r - 100.0)))
    return _hand_sigma(rho * (1.0 + rho / 8.0))(h, r)


@pytest.mark.parametrize("noise_source", ["measured", "range_model"])
@pytest.mark.parametrize("dim", [2, 4])
def test_ekf_variant_is_the_plain_ekf(noise_source: str, dim: int) -> None:
    rng = np.random.default_rng(7 + dim)
    g_meas = 3.0
    sig_fn = _hand_sigma(g_meas) if noise_source == "measured" else _hand_sigma_range
    for _ in range(20):
        x = np.concatenate([rng.uniform(-200, 200, 2), rng.normal(0, 0.5, dim - 2)])
        A = rng.normal(size=(dim, dim))
        P = A @ A.T * rng.uniform(1, 200) + np.eye(dim)
        q_n, q_e, psi = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi)
        z = geometry(x[0], x[1], q_n, q_e, psi).h + rng.normal(0, 0.03)
        res = update(list(x), _lists(P), z, q_n, q_e, psi, MODEL,
                     GekfSettings(variant="ekf", noise_source=noise_source), g_meas)  # type: ignore[arg-type]
        x_e, P_e, S_e, zeta = _hand_ekf(x, P, z, q_n, q_e, psi, sig_fn)
        if not res.accepted:
            assert res.reason == "gate"
            continue
        np.testing.assert_allclose(np.array(res.x), x_e, rtol=1e-9, atol=1e-9 * np.abs(x_e).max())
        np.testing.assert_allclose(np.array(res.P), P_e, rtol=1e-9, atol=1e-9 * np.abs(P_e).max())
        assert res.innovation_var == pytest.approx(S_e, rel=1e-9)
        assert res.log_likelihood == pytest.approx(-0.5 * (math.log(2 * math.pi * S_e) + zeta**2 / S_e), rel=1e-9)


@pytest.mark.parametrize("case", ["warm_up", "broadside_measured"])
def test_robust_reduces_to_the_ekf_when_b_vanishes(case: str) -> None:
    if case == "warm_up":  # 20 m std > 10 m: plain EKF with sigma(x_hat) (math.md 1.4)
        x, P, psi, src, g = X0, 400.0 * np.eye(2), PSI, "range_model", None
        sig_fn = _hand_sigma_range
    else:  # measured SNR at broadside: b = sigma_v tau a with tau(0) = 0
        x, P, psi, src, g = np.array([0.0, 100.0]), 4.0 * np.eye(2), 0.0, "measured", 3.0
        sig_fn = _hand_sigma(3.0)
    z = h_of(x, psi) + 0.01
    res = update(list(x), _lists(P), z, Q_N, Q_E, psi, MODEL,
                 GekfSettings(variant="robust", noise_source=src), g)  # type: ignore[arg-type]
    x_e, P_e, _, _ = _hand_ekf(x, P, z, Q_N, Q_E, psi, sig_fn)
    assert res.accepted
    np.testing.assert_allclose(np.array(res.x), x_e, rtol=1e-9)
    np.testing.assert_allclose(np.array(res.P), P_e, rtol=1e-9, atol=1e-12)
