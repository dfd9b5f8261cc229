"""Bearing model of the towed ULA (math.md 2): h, grad h, inverse SNR and angular factor,
checked against closed forms and central finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.estimation.bearing_model import NoiseModel, angular_factor, geometry, variance

HALF_PI = 0.5 * math.pi


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _random_poses(seed: int, count: int, min_abs_sin_gamma: float = 0.2, avoid_port_broadside: bool = False):
    """(x_n, x_e, q_n, q_e, psi) with the source away from the array axis (and, for the signed
    model, away from port broadside where h wraps)."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float, float, float]] = []
    while len(out) < count:
        q_n, q_e = rng.uniform(-300.0, 300.0, size=2)
        r = rng.uniform(10.0, 800.0)
        beta = rng.uniform(-math.pi, math.pi)
        psi = rng.uniform(-math.pi, math.pi)
        gamma = _wrap(beta - psi)
        if abs(math.sin(gamma)) < min_abs_sin_gamma or (avoid_port_broadside and abs(gamma + HALF_PI) < 0.7):
            continue
        out.append((q_n + r * math.cos(beta), q_e + r * math.sin(beta), float(q_n), float(q_e), float(psi)))
    return out


# ----------------------------------------------------------------------------- h for known geometries
@pytest.mark.parametrize("ambiguous", [True, False])
def test_known_geometries(ambiguous: bool) -> None:
    # array at (10, -20) heading north-east
    q_n, q_e, psi = 10.0, -20.0, math.pi / 4
    fwd = (math.cos(psi), math.sin(psi))
    stb = (-math.sin(psi), math.cos(psi))  # starboard: heading + 90 deg clockwise
    r = 150.0

    def h_at(d):
        return geometry(q_n + r * d[0], q_e + r * d[1], q_n, q_e, psi, ambiguous).h

    assert h_at(stb) == pytest.approx(0.0, abs=1e-12)  # starboard broadside
    assert h_at(fwd) == pytest.approx(-HALF_PI, abs=1e-12)  # bow endfire
    assert h_at((-fwd[0], -fwd[1])) == pytest.approx(HALF_PI, abs=1e-12)  # stern endfire
    port = h_at((-stb[0], -stb[1]))
    if ambiguous:
        assert port == pytest.approx(0.0, abs=1e-12)
    else:
        assert abs(port) == pytest.approx(math.pi, abs=1e-12)
    # 45 deg forward on either side
    fs = ((fwd[0] + stb[0]) / math.sqrt(2), (fwd[1] + stb[1]) / math.sqrt(2))
    fp = ((fwd[0] - stb[0]) / math.sqrt(2), (fwd[1] - stb[1]) / math.sqrt(2))
    assert h_at(fs) == pytest.approx(-math.pi / 4, abs=1e-12)
    assert h_at(fp) == pytest.approx(-math.pi / 4 if ambiguous else -3 * math.pi / 4, abs=1e-12)


def test_relative_bearing_and_range() -> None:
    g = geometry(100.0, 100.0, 0.0, 0.0, 0.0)
    assert g.r == pytest.approx(100.0 * math.sqrt(2), rel=1e-14)
    assert g.gamma == pytest.approx(math.pi / 4, abs=1e-14)  # clockwise from north: to starboard
    assert (g.l_n, g.l_e) == pytest.approx((1 / math.sqrt(2), 1 / math.sqrt(2)), abs=1e-14)
    assert g.s == 1.0
    assert geometry(100.0, -100.0, 0.0, 0.0, 0.0).s == -1.0


def test_ambiguous_model_is_symmetric_across_the_array_axis() -> None:
    for x_n, x_e, q_n, q_e, psi in _random_poses(1, 200, min_abs_sin_gamma=0.0):
        # mirror the source across the line through q along e_a
        ea = np.array([math.cos(psi), math.sin(psi)])
        d = np.array([x_n - q_n, x_e - q_e])
        m = 2.0 * (d @ ea) * ea - d
        g1 = geometry(x_n, x_e, q_n, q_e, psi)
        g2 = geometry(q_n + m[0], q_e + m[1], q_n, q_e, psi)
        assert g1.h == pytest.approx(g2.h, abs=1e-12)
        assert -HALF_PI <= g1.h <= HALF_PI


@pytest.mark.parametrize("ambiguous", [True, False])
def test_sin_h_is_minus_ea_dot_l(ambiguous: bool) -> None:
    for x_n, x_e, q_n, q_e, psi in _random_poses(2, 200, min_abs_sin_gamma=0.0):
        g = geometry(x_n, x_e, q_n, q_e, psi, ambiguous)
        r = math.hypot(x_n - q_n, x_e - q_e)
        ea_l = (math.cos(psi) * (x_n - q_n) + math.sin(psi) * (x_e - q_e)) / r
        assert math.sin(g.h) == pytest.approx(-ea_l, abs=1e-12)
        if not ambiguous:  # the signed model also keeps the side: cos h = e_starboard . l
            stb_l = (-math.sin(psi) * (x_n - q_n) + math.cos(psi) * (x_e - q_e)) / r
            assert math.cos(g.h) == pytest.approx(stb_l, abs=1e-12)


# ----------------------------------------------------------------------------- derivatives of h
@pytest.mark.parametrize("ambiguous", [True, False])
def test_grad_h_against_finite_differences(ambiguous: bool) -> None:
    # signed model: stay away from port broadside where h jumps from -pi to pi
    if ambiguous:
        poses = _random_poses(3, 100, min_abs_sin_gamma=0.2)
    else:
        poses = _random_poses(4, 100, min_abs_sin_gamma=0.0, avoid_port_broadside=True)
    for x_n, x_e, q_n, q_e, psi in poses:
        geo = geometry(x_n, x_e, q_n, q_e, psi, ambiguous)
        d = 1e-4 * geo.r

        def h(xn, xe, qn, qe, ps):
            return geometry(xn, xe, qn, qe, ps, ambiguous).h

        fd_n = _wrap(h(x_n + d, x_e, q_n, q_e, psi) - h(x_n - d, x_e, q_n, q_e, psi)) / (2 * d)
        fd_e = _wrap(h(x_n, x_e + d, q_n, q_e, psi) - h(x_n, x_e - d, q_n, q_e, psi)) / (2 * d)
        scale = 1.0 / geo.r
        assert geo.a_n == pytest.approx(fd_n, abs=1e-7 * scale)
        assert geo.a_e == pytest.approx(fd_e, abs=1e-7 * scale)
        assert math.hypot(geo.a_n, geo.a_e) == pytest.approx(scale, rel=1e-12)
        # perpendicular to the line of sight
        assert geo.a_n * geo.l_n + geo.a_e * geo.l_e == pytest.approx(0.0, abs=1e-12 * scale)
        # grad_q h = -grad_x h and dh/dpsi = -s
        fq_n = _wrap(h(x_n, x_e, q_n + d, q_e, psi) - h(x_n, x_e, q_n - d, q_e, psi)) / (2 * d)
        assert fq_n == pytest.approx(-geo.a_n, abs=1e-7 * scale)
        dp = 1e-6
        fpsi = _wrap(h(x_n, x_e, q_n, q_e, psi + dp) - h(x_n, x_e, q_n, q_e, psi - dp)) / (2 * dp)
        assert fpsi == pytest.approx(-geo.s, abs=1e-7)
        if not ambiguous:
            assert geo.s == 1.0


# ----------------------------------------------------------------------------- inverse SNR g(r)
@pytest.mark.parametrize("low_snr", [True, False])
@pytest.mark.parametrize("absorption", [0.0, 0.004])
@pytest.mark.parametrize("snr_ref_db", [-10.0, 6.0])
def test_inverse_snr_and_its_log_derivatives(low_snr: bool, absorption: float, snr_ref_db: float) -> None:
    m = NoiseModel(snr_ref_db=snr_ref_db, r_ref_m=100.0, absorption_db_per_m=absorption, elements=8,
                   low_snr_correction=low_snr)

    def g_indep(r: float) -> float:
        # passive sonar equation: SNR_dB = SNR_ref - 20 log10(r/r_ref) - alpha (r - r_ref)
        snr_db = snr_ref_db - 20.0 * math.log10(r / 100.0) - absorption * (r - 100.0)
        rho = 10.0 ** (-snr_db / 10.0)
        return rho * (1.0 + rho / 8.0) if low_snr else rho

    for r in (7.0, 50.0, 100.0, 333.0, 1500.0):
        g, eta, eta_p = m.inverse_snr(r)
        assert g == pytest.approx(g_indep(r), rel=1e-12)
        dr = 1e-4 * r
        fd_eta = (math.log(g_indep(r + dr)) - math.log(g_indep(r - dr))) / (2 * dr)
        assert eta == pytest.approx(fd_eta, rel=1e-7)
        fd_eta_p = (m.inverse_snr(r + dr)[1] - m.inverse_snr(r - dr)[1]) / (2 * dr)
        assert eta_p == pytest.approx(fd_eta_p, rel=1e-6, abs=1e-12 / r**2)
        if not low_snr:  # closed forms of math.md 2.3
            an = absorption * math.log(10.0) / 10.0
            assert eta == pytest.approx(2.0 / r + an, rel=1e-13)
            assert eta_p == pytest.approx(-2.0 / r**2, rel=1e-13)
    assert m.snr_db(100.0) == pytest.approx(snr_ref_db, abs=1e-12)


# ----------------------------------------------------------------------------- angular factor c(h)
@pytest.mark.parametrize("eps", [0.03, 0.0])
def test_angular_factor_against_finite_differences(eps: float) -> None:
    hmax = 1.45 if eps == 0.0 else HALF_PI  # eps = 0 diverges at endfire
    for h in np.linspace(-hmax, hmax, 59):
        h = float(h)
        c, tau, tau_p = angular_factor(h, eps)
        assert c == pytest.approx(1.0 / (math.cos(h) ** 2 + eps), rel=1e-14)
        dh = 1e-5
        lnc = [math.log(1.0 / (math.cos(v) ** 2 + eps)) for v in (h - dh, h + dh)]
        scale = max(1.0, abs(tau))
        assert tau == pytest.approx((lnc[1] - lnc[0]) / (2 * dh), abs=2e-7 * scale)
        fd_tau_p = (angular_factor(h + dh, eps)[1] - angular_factor(h - dh, eps)[1]) / (2 * dh)
        assert tau_p == pytest.approx(fd_tau_p, abs=2e-6 * max(1.0, abs(tau_p)))
        if eps == 0.0:  # closed forms: tau = 2 tan h, tau' = 2 sec^2 h
            assert tau == pytest.approx(2.0 * math.tan(h), rel=1e-12, abs=1e-14)
            assert tau_p == pytest.approx(2.0 / math.cos(h) ** 2, rel=1e-12)
    # eps caps c at endfire (math.md 2.4)
    assert angular_factor(HALF_PI, 0.03)[0] == pytest.approx(1.0 / 0.03, rel=1e-12)


def test_variance_adds_floor_and_scales_with_g() -> None:
    m = NoiseModel(sigma0_rad2=1e-4, kappa_rad2=2e-3, eps=0.03)
    for h in (-1.2, -0.3, 0.0, 0.8, 1.5):
        for g in (0.1, 1.0, 7.5):
            sigma, sigma_v, tau, tau_p = variance(m, h, g)
            assert sigma_v == pytest.approx(2e-3 * g / (math.cos(h) ** 2 + 0.03), rel=1e-13)
            assert sigma == pytest.approx(1e-4 + sigma_v, rel=1e-13)
            assert (tau, tau_p) == angular_factor(h, 0.03)[1:]
