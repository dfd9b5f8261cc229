"""GEKF solve paths and the angular variance information (issue 7 item 14, issue 11).

* The closed-form 2-state path, the rank-one 4-state path and numpy agree to 1e-10 or better.
* ``angular_info``: with b kept, at h = 70 deg and g = 300 the filter claims 2.5 times the
  information of 1/sigma and a 2 sigma residual moves the estimate away from the
  measurement; with b = 0 the update moves toward it (math.md 2.5a, 3.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.config.vehicle_config import ArrayConfig
from vehicle.estimation.bearing_model import angular_factor, geometry, variance
from vehicle.estimation.gekf import GekfSettings, update

NOISE = ArrayConfig().noise_model()  # the vehicles' array: M = 8, K = 16, eps = 0.03, 0.5 deg floor


def _random_case(rng: np.random.Generator, n: int):
    r, beta, psi = rng.uniform(20, 400), rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
    x = [r * math.cos(beta), r * math.sin(beta), *list(rng.normal(0, 0.3, n - 2))]
    A = rng.normal(size=(n, n))
    P = A @ A.T * rng.uniform(0.05, 20) + 0.05 * np.eye(n)
    g = float(rng.uniform(0.1, 300.0))
    geo = geometry(x[0], x[1], 0.0, 0.0, psi)
    z = geo.h + rng.normal() * math.sqrt(variance(NOISE, geo.h, g)[0])
    return x, P, z, psi, g


@pytest.mark.parametrize("variant", ["robust", "ekf"])
@pytest.mark.parametrize("n", [2, 4])
def test_fisher_step_matches_numpy(variant: str, n: int) -> None:
    """x+ = x- - (P^-1 + U)^-1 s and P+ = (P^-1 + U)^-1 (math.md 1.4), U and s rebuilt from the result."""
    rng = np.random.default_rng(100 + n)
    checked = 0
    for _ in range(300):
        x, P, z, psi, g = _random_case(rng, n)
        st = GekfSettings(variant=variant)  # type: ignore[arg-type]
        res = update(list(x), P.tolist(), z, 0.0, 0.0, psi, NOISE, st, g)
        if not res.accepted:
            continue
        geo = geometry(x[0], x[1], 0.0, 0.0, psi)
        sig, sig_v, tau, _ = variance(NOISE, geo.h, g)
        a = np.zeros(n)
        a[:2] = [geo.a_n, geo.a_e]
        warm = P[0, 0] + P[1, 1] > 100.0 or np.array([geo.l_n, geo.l_e]) @ P[:2, :2] @ [geo.l_n, geo.l_e] > (
            0.1 * geo.r) ** 2
        b = np.zeros(n) if variant == "ekf" or warm else sig_v * tau * a
        c_v = min(res.zeta**2 / sig, 4.0)
        s = -(res.zeta / sig) * a + (1.0 - c_v) / (2.0 * sig) * b
        info = np.linalg.inv(P) + np.outer(a, a) / sig + np.outer(b, b) / (2.0 * sig**2)
        Pn = np.linalg.inv(info)
        scale = np.abs(Pn).max()
        np.testing.assert_allclose(np.array(res.P), Pn, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(np.array(res.x), np.array(x) - Pn @ s, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(Pn @ s).max()))
        checked += 1
    assert checked > 200


def test_the_two_state_closed_form_and_the_rank_one_path_agree_to_1e12() -> None:
    """The same update as a 2-state and as a 3-state with a decoupled third component: the
    closed form (n = 2) and the Sherman-Morrison path (n > 2) are independent computations."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(500):
        x, P, z, psi, g = _random_case(rng, 2)
        r2 = update(list(x), P.tolist(), z, 0.0, 0.0, psi, NOISE, GekfSettings(), g)
        P3 = np.eye(3)
        P3[:2, :2] = P
        r3 = update([*list(x), 0.5], P3.tolist(), z, 0.0, 0.0, psi, NOISE, GekfSettings(), g)
        assert (r2.accepted, r2.reason) == (r3.accepted, r3.reason)
        if r2.accepted:
            assert r3.x[2] == 0.5 and r3.P[2] == [0.0, 0.0, 1.0]
            dx = np.abs(np.array(r2.x) - np.array(r3.x[:2])).max() / max(1.0, np.abs(np.array(r2.x) - x).max())
            dP = np.abs(np.array(r2.P) - np.array(r3.P)[:2, :2]).max() / np.abs(np.array(r2.P)).max()
            worst = max(worst, dx, dP)
    assert worst < 1e-12


# ------------------------------------------------------------------ angular variance information
def _info_ratio(h: float, g: float) -> float:
    """a^T U a / (a^T a / sigma) with U = a a^T/sigma + b b^T/(2 sigma^2), b = sigma_v tau a."""
    sig, sig_v, tau, _ = variance(NOISE, h, g)
    return 1.0 + (sig_v * tau) ** 2 / (2.0 * sig)


@pytest.mark.parametrize(("h_deg", "claimed"), [(60.0, 1.4), (70.0, 2.5), (75.0, 4.1)])
def test_the_angular_part_claims_more_information_than_the_array_data_hold(h_deg: float, claimed: float) -> None:
    """Issue 7 item 14: at g = 300 the Gaussian model claims 1.4, 2.5 and 4.1 times 1/sigma;
    1/sigma is already at most the raw-data information cos^2 h/(kappa g) (math.md 3.3)."""
    h = math.radians(h_deg)
    assert _info_ratio(h, 300.0) == pytest.approx(claimed, abs=0.05)
    c = angular_factor(h, NOISE.eps)[0]
    assert 1.0 / variance(NOISE, h, 300.0)[0] <= 1.0 / (NOISE.kappa_rad2 * 300.0 * c)


@pytest.mark.parametrize("angular_info", [True, False])
def test_a_2_sigma_residual_at_70_deg(angular_info: bool) -> None:
    """h = 70 deg off broadside, g = 300 (inverse SNR near the 220 m detection edge), an informed
    prior (warm-up over), a residual of -2 sigma (the measurement nearer broadside). With b kept
    the variance part of the score outweighs the residual and the predicted bearing moves AWAY
    from the measurement; with b = 0 it moves toward it and does not overshoot."""
    q_n, q_e, psi = 0.0, 0.0, 0.0
    r, h_true = 150.0, math.radians(70.0)
    gamma = h_true + 0.5 * math.pi  # starboard, toward the stern
    x = [r * math.cos(gamma), r * math.sin(gamma)]
    P = [[9.0, 0.0], [0.0, 9.0]]  # 4.2 m position std, 3 m range std: b is in use
    g = 300.0
    h0 = geometry(x[0], x[1], q_n, q_e, psi).h
    sig = variance(NOISE, h0, g)[0]
    z = h0 - 2.0 * math.sqrt(sig)
    res = update(x, P, z, q_n, q_e, psi, NOISE, GekfSettings(angular_info=angular_info), g)
    assert res.accepted and res.zeta == pytest.approx(-2.0 * math.sqrt(sig))
    h1 = geometry(res.x[0], res.x[1], q_n, q_e, psi).h
    if angular_info:
        assert abs(z - h1) > abs(z - h0)  # away from the measurement
        assert h1 > h0
    else:
        assert z < h1 < h0  # toward it, no overshoot
        # and then the update is the plain EKF with sigma evaluated at the prior mean
        a = np.array([geometry(x[0], x[1], q_n, q_e, psi).a_n, geometry(x[0], x[1], q_n, q_e, psi).a_e])
        Pm = np.array(P)
        S = a @ Pm @ a + sig
        np.testing.assert_allclose(res.x, np.array(x) + Pm @ a * res.zeta / S, rtol=1e-12)


# ------------------------------------------------------------------ model-error terms (the world is not the model)
def test_noise_scale_inflates_the_update_but_not_the_gate_or_the_likelihood() -> None:
    """``noise_scale`` s: the update of a bearing whose errors are correlated with its
    neighbours' is the EKF with s sigma; the gate and the predictive likelihood keep sigma."""
    x, P = [60.0, 80.0], np.array([[30.0, 4.0], [4.0, 20.0]])  # b = 0 (measured SNR, no angular part): the EKF form
    psi, g = -0.2, 3.0
    geo = geometry(x[0], x[1], 0.0, 0.0, psi)
    sig = variance(NOISE, geo.h, g)[0]
    z = geo.h + 0.02
    a = np.array([geo.a_n, geo.a_e])
    for s in (1.0, 6.05):
        res = update(list(x), P.tolist(), z, 0.0, 0.0, psi, NOISE, GekfSettings(angular_info=False), g, True, s)
        S_eff = a @ P @ a + s * sig
        np.testing.assert_allclose(res.x, np.array(x) + P @ a * res.zeta / S_eff, rtol=1e-12)
        np.testing.assert_allclose(res.P, P - np.outer(P @ a, P @ a) / S_eff, rtol=1e-12)
        S = a @ P @ a + sig
        assert res.sigma == pytest.approx(sig, rel=1e-14) and res.innovation_var == pytest.approx(S, rel=1e-14)
        assert res.log_likelihood == pytest.approx(-0.5 * (math.log(2 * math.pi * S) + res.zeta**2 / S), rel=1e-12)


@pytest.mark.parametrize("h_deg", [0.0, 30.0, 60.0, 74.0])
def test_a_sound_speed_uncertainty_adds_its_bearing_variance(h_deg: float) -> None:
    """A relative error e of the beamformer's sound speed scales sin h by 1 + e: dh = e tan h;
    ``sine_scale_var`` = var(e) adds var(e) sin^2 h / (cos^2 h + eps) to sigma."""
    h = math.radians(h_deg)
    gamma = h + 0.5 * math.pi
    x = [100.0 * math.cos(gamma), 100.0 * math.sin(gamma)]
    rel = 20.0 / 1480.0
    base = update(x, [[4.0, 0.0], [0.0, 4.0]], h, 0.0, 0.0, 0.0, NOISE, GekfSettings(), 3.0)
    with_c = update(x, [[4.0, 0.0], [0.0, 4.0]], h, 0.0, 0.0, 0.0, NOISE, GekfSettings(sine_scale_var=rel**2), 3.0)
    extra = rel**2 * math.sin(h) ** 2 / (math.cos(h) ** 2 + NOISE.eps)
    assert with_c.sigma - base.sigma == pytest.approx(extra, rel=1e-9, abs=1e-18)
    if h_deg == 60.0:  # the error's own size: 1.4 deg at 60 deg for 1460 against 1480 m/s (eps trims it later)
        assert math.sqrt(extra) == pytest.approx(rel * math.tan(h), rel=0.15)
