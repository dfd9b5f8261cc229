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
    return np.array([(f(x + d * e) - f(x - d * e)) / (2 * d) for e in np.eye(2)])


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


def _embed(P2: np.ndarray, dim: int) -> np.ndarray:
    """A dim-state covariance (source position + velocity) with position-velocity cross terms."""
    if dim == 2:
        return P2
    C = 0.1 * np.diag(np.sqrt(np.diag(P2)))
    return np.block([[P2, C], [C.T, np.eye(2)]])  # Schur complement > 0 for |corr| <= 0.95


# ------------------------------------------------------------------ (1) step = Fisher / Newton step
def _pad(M: np.ndarray, dim: int) -> np.ndarray:
    out = np.zeros((dim,) * M.ndim)
    out[(slice(0, 2),) * M.ndim] = M
    return out


@pytest.mark.parametrize("dim", [2, 4])
def test_robust_fisher_step_implies_the_fd_score_and_covariance(dim: int) -> None:
    P = _embed(4.0 * np.eye(2), dim)  # 2 m std at 100 m: warm-up off
    _, _, sig, h, U = model_terms(X0)
    z = h + 0.5 * math.sqrt(sig)  # zeta^2/sigma = 0.25: no clipping
    x0 = _pad(X0, dim) + np.r_[0.0, 0.0, 0.3, -0.2][:dim]
    res = _run("robust", P, z, x=x0)
    assert res.accepted and res.step == "fisher"
    assert res.sigma == pytest.approx(sig, rel=1e-12)
    info = np.linalg.inv(P) + _pad(U, dim)
    s_implied = info @ (x0 - np.array(res.x))
    s_fd = _pad(fd_grad(lambda x: negative_log_likelihood(list(x), z, Q_N, Q_E, PSI, MODEL), X0), dim)
    assert np.linalg.norm(s_implied - s_fd) <= 1e-5 * np.linalg.norm(s_fd)
    # the radial component is the variance part of the score alone (a is perpendicular to l)
    l = _pad(X0 / np.linalg.norm(X0), dim)
    assert abs(l @ s_fd) > 1e-3 * np.linalg.norm(s_fd)
    assert l @ s_implied == pytest.approx(l @ s_fd, rel=1e-5)
    np.testing.assert_allclose(np.array(res.P), np.linalg.inv(info), rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("dim", [2, 4])
@pytest.mark.parametrize("variant", ["newton", "paper_literal"])
def test_newton_step_uses_the_documented_R(variant: str, dim: int) -> None:
    P = _embed(4.0 * np.eye(2), dim)
    a, b, sig, h, U = model_terms(X0)
    zeta = -1.5 * math.sqrt(sig)
    res = _run(variant, P, h + zeta, x=_pad(X0, dim))
    assert res.accepted and res.step == "newton"
    R = R_corrected(a, b, sig, zeta) if variant == "newton" else R_paper_literal(a, b, sig, zeta)
    s_fd = fd_grad(lambda x: negative_log_likelihood(list(x), h + zeta, Q_N, Q_E, PSI, MODEL), X0)
    dx = -np.linalg.solve(np.linalg.inv(P) + _pad(R, dim), _pad(s_fd, dim))
    np.testing.assert_allclose(np.array(res.x) - _pad(X0, dim), dx, rtol=1e-5, atol=1e-7 * np.abs(dx).max())
    np.testing.assert_allclose(np.array(res.P), np.linalg.inv(np.linalg.inv(P) + _pad(U, dim)), rtol=1e-7,
                               atol=1e-12)


def test_corrected_R_is_the_first_derivative_part_of_the_fd_hessian() -> None:
    """math.md 1.1: Hess l = R - (zeta/sigma) Hess h + (1 - zeta^2/sigma)/(2 sigma) Hess sigma."""
    a, b, sig, h, _ = model_terms(X0)
    zeta = 2.0 * math.sqrt(sig)
    d = 1e-2

    def nll(x) -> float:
        return negative_log_likelihood(list(x), h + zeta, Q_N, Q_E, PSI, MODEL)

    def hess(f) -> np.ndarray:
        return np.array([fd_grad(lambda x, k=k: fd_grad(f, x, d)[k], X0, d) for k in range(2)])

    second_order = -zeta / sig * hess(h_of) + (1 - zeta**2 / sig) / (2 * sig) * hess(sigma_of)
    H_fd = hess(nll)
    assert np.abs(R_corrected(a, b, sig, zeta) + second_order - H_fd).max() <= 1e-5 * np.abs(H_fd).max()
    assert np.abs(R_paper_literal(a, b, sig, zeta) + second_order - H_fd).max() > 1e-2 * np.abs(H_fd).max()


def test_robust_clips_the_variance_part_of_the_score() -> None:
    P = 4.0 * np.eye(2)
    a, b, sig, h, U = model_terms(X0)
    zeta = 3.0 * math.sqrt(sig)  # zeta^2/sigma = 9: inside the gate, above the clip (4)
    res = _run("robust", P, h + zeta)
    assert res.accepted
    s_clipped = -(zeta / sig) * a + (1 - 4.0) / (2 * sig) * b
    expected_dx = -np.linalg.solve(np.linalg.inv(P) + U, s_clipped)
    np.testing.assert_allclose(np.array(res.x) - X0, expected_dx, rtol=1e-6)


# ------------------------------------------------------------------ (2) reduction to the EKF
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
        loglik = -0.5 * (math.log(2 * math.pi * S_e) + zeta**2 / S_e)
        assert res.log_likelihood == pytest.approx(loglik, rel=1e-9)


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


# ------------------------------------------------------------------ (3) Bartlett identity by Monte Carlo
def _whitened_error(M: np.ndarray, U: np.ndarray) -> float:
    """Spectral norm of U^-1/2 (M - U) U^-1/2: weighs the tiny variance direction (b b^T ~ 1e-5 of
    a a^T/sigma here) as much as the bearing direction."""
    w, V = np.linalg.eigh(U)
    Wh = V @ np.diag(w**-0.5) @ V.T
    return float(np.linalg.norm(Wh @ (M - U) @ Wh, 2))


def test_bartlett_identity_monte_carlo() -> None:
    a, b, sig, h, U = model_terms(X0)  # at the true state
    rng = np.random.default_rng(20240601)
    aa, ab, bb = np.outer(a, a), np.outer(a, b) + np.outer(b, a), np.outer(b, b)
    chunks, N = 5, 200_000  # 1e6 draws: the whitened error has std ~0.3 % (E[R]) and ~0.4 % (Cov[s])
    sum_R, sum_R_lit, scores = np.zeros((2, 2)), np.zeros((2, 2)), []
    for _ in range(chunks):
        zeta = rng.normal(h, math.sqrt(sig), N) - h  # z ~ N(h, sigma)
        R = (aa / sig + (zeta / sig**2)[:, None, None] * ab
             + ((zeta**2 / sig - 0.5) / sig**2)[:, None, None] * bb)
        R_lit = (aa / sig + (zeta / (2 * sig**2))[:, None, None] * ab
                 + ((zeta**2 / sig + 1.0 / math.log(sig)) / (4 * sig**2))[:, None, None] * bb)
        sum_R += R.sum(axis=0)
        sum_R_lit += R_lit.sum(axis=0)
        scores.append(-(zeta / sig)[:, None] * a + ((1 - zeta**2 / sig) / (2 * sig))[:, None] * b)
    assert _whitened_error(sum_R / (chunks * N), U) < 0.01
    # expected: the b-direction of E[R_lit] is (1 + 1/ln sigma)/2 = 0.42 of U's
    assert _whitened_error(sum_R_lit / (chunks * N), U) > 0.3
    # the score: zero mean, covariance U
    s = np.concatenate(scores)
    m = s.mean(axis=0)
    assert len(s) * m @ np.linalg.solve(U, m) < 20.0  # chi2_2 of the sample mean
    assert _whitened_error(np.cov(s.T), U) < 0.015


# ------------------------------------------------------------------ (4) bad input
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("bad", [(math.nan, 0, 0, PSI), (math.inf, 0.0, 0.0, PSI), (0.1, math.nan, 0.0, PSI),
                                 (0.1, 0.0, -math.inf, PSI), (0.1, 0.0, 0.0, math.nan)],
                         ids=["z_nan", "z_inf", "qn_nan", "qe_inf", "psi_nan"])
def test_nonfinite_input_is_rejected_and_prior_kept(variant: str, bad: tuple[float, ...]) -> None:
    x, P = [60.0, 80.0], [[4.0, 0.5], [0.5, 9.0]]
    z, q_n, q_e, psi = bad
    res = update(list(x), [list(r) for r in P], z, q_n, q_e, psi, MODEL,
                 GekfSettings(variant=variant))  # type: ignore[arg-type]
    assert not res.accepted
    assert res.reason == "nonfinite_input"
    assert res.x == x and res.P == P


@pytest.mark.parametrize("g", [0.0, -1.0, math.nan, math.inf])
def test_bad_measured_snr_is_rejected(g: float) -> None:
    res = _run("robust", 4.0 * np.eye(2), h_of(X0), noise_source="measured", g_measured=g)
    assert not res.accepted and res.reason == "bad_snr"
    assert res.x == list(X0)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("P", [[[4.0, 5.0], [5.0, 4.0]], [[4.0, 4.0], [4.0, 4.0]], [[0.0, 0.0], [0.0, 0.0]],
                               [[-4.0, 0.0], [0.0, -4.0]], [[1e300, 0.0], [0.0, 1e300]]],
                         ids=["indefinite", "singular", "zero", "negative", "huge"])
def test_bad_covariance_falls_back_without_raising(variant: str, P) -> None:
    res = update([60.0, 80.0], P, h_of(X0) + 0.001, Q_N, Q_E, PSI, MODEL, GekfSettings(variant=variant))  # type: ignore[arg-type]
    assert all(math.isfinite(v) for v in res.x)
    assert all(math.isfinite(v) for row in res.P for v in row)
    if res.accepted:
        assert np.all(np.linalg.eigvalsh(np.array(res.P)) > 0.0)


@pytest.mark.parametrize(("P", "dim"), [
    pytest.param([[math.inf, 0.0], [0.0, 4.0]], 2, id="inf00-n2"),
    pytest.param([[math.nan, 0.0], [0.0, 4.0]], 2, id="nan00-n2"),
    pytest.param([[math.inf, 0.0], [0.0, 4.0]], 4, id="inf00-n4"),
    pytest.param([[math.nan, 0.0], [0.0, 4.0]], 4, id="nan00-n4"),
    pytest.param([[4.0, 0.0], [0.0, math.nan]], 2, id="nan11-n2"),
    pytest.param([[4.0, math.nan], [math.nan, 4.0]], 2, id="nan01-n2"),
    pytest.param([[4.0, 0.0], [0.0, math.nan]], 4, id="nan11-n4"),
])
def test_nonfinite_covariance_is_rejected(P, dim: int) -> None:
    """"Never raises on numerics: a rejected measurement returns the prior unchanged" (update's docstring)."""
    PP = [row + [0.0] * (dim - 2) for row in P]
    PP += [[1.0 if j == i else 0.0 for j in range(dim)] for i in range(2, dim)]
    x = [60.0, 80.0] + [0.0] * (dim - 2)
    res = update(list(x), [list(r) for r in PP], h_of(X0) + 0.001, Q_N, Q_E, PSI, MODEL, GekfSettings())
    assert not res.accepted
    assert res.x == x


def test_huge_residual_is_gated_except_paper_literal() -> None:
    P = 4.0 * np.eye(2)
    z = h_of(X0) + 0.5  # ~11 sigma: zeta^2/sigma = 120 and zeta^2/(a^T P a + sigma) = 100, both > 10.83
    for variant in ("robust", "newton", "ekf"):
        res = _run(variant, P, z)
        assert not res.accepted and res.reason == "gate"
        assert res.x == list(X0) and res.P == _lists(P)
    res = _run("paper_literal", P, z)
    assert res.reason != "gate"


# ------------------------------------------------------------------ (5) random geometries
@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(
    variant=st.sampled_from(VARIANTS),
    dim=st.sampled_from([2, 4]),
    noise_source=st.sampled_from(["measured", "range_model"]),
    r=st.floats(5.0, 2000.0),
    beta=st.floats(-math.pi, math.pi),
    psi=st.floats(-math.pi, math.pi),
    std_n=st.floats(0.1, 300.0),
    std_e=st.floats(0.1, 300.0),
    corr=st.floats(-0.95, 0.95),
    resid_sigmas=st.floats(-5.0, 5.0),
    g=st.floats(0.01, 100.0),
)
def test_every_variant_returns_finite_results(variant, dim, noise_source, r, beta, psi, std_n, std_e, corr,
                                              resid_sigmas, g) -> None:
    x = [r * math.cos(beta), r * math.sin(beta), 0.1, -0.2][:dim]
    P = _lists(_embed(np.array([[std_n**2, corr * std_n * std_e], [corr * std_n * std_e, std_e**2]]), dim))
    geo = geometry(x[0], x[1], 0.0, 0.0, psi)
    sig = variance(MODEL, geo.h, g if noise_source == "measured" else MODEL.inverse_snr(geo.r)[0])[0]
    z = geo.h + resid_sigmas * math.sqrt(sig)
    res = update(x, P, z, 0.0, 0.0, psi, MODEL, GekfSettings(variant=variant, noise_source=noise_source), g)
    assert all(math.isfinite(v) for v in res.x)
    assert all(math.isfinite(v) for row in res.P for v in row)
    if res.accepted:
        Pn = np.array(res.P)
        np.testing.assert_allclose(Pn, Pn.T, rtol=0, atol=1e-12 * np.abs(Pn).max())
        assert np.all(np.linalg.eigvalsh(Pn) > 0.0)
        # information never decreases: P+ <= P- (Loewner)
        assert np.linalg.eigvalsh(np.array(P) - Pn).min() >= -1e-9 * np.abs(P).max()
    else:
        assert res.x == x
