"""Team objective ln J = -ln det U (math.md 3): analytic gradients against central finite
differences of the cost, and the two-sensor steady state against its closed form."""

from __future__ import annotations

import math
import zlib
from dataclasses import replace

import numpy as np
import pytest

from vehicle.control.objective import Information, ObjectiveSettings, evaluate, information, one_sensor, sensor_terms
from vehicle.estimation.bearing_model import NoiseModel

LOW_SNR = NoiseModel(sigma0_rad2=math.radians(0.5) ** 2, kappa_rad2=1.206e-3 / 16, eps=0.03, snr_ref_db=-10.0,
                     r_ref_m=100.0, absorption_db_per_m=0.002, elements=8, low_snr_correction=True)
NOISES = {"default": NoiseModel(), "low_snr": LOW_SNR}
STANDOFF = 50.0


def _random_case(rng: np.random.Generator, n_vehicles: int, inside_standoff: bool):
    """Source and poses away from the kinks: the array axis (gamma = 0, pi) and r = standoff."""
    x_n, x_e = rng.uniform(-100.0, 100.0, size=2)
    poses = []
    for i in range(n_vehicles):
        while True:
            inside = inside_standoff and i == 0
            r = rng.uniform(15.0, STANDOFF - 5.0) if inside else rng.uniform(STANDOFF + 5.0, 300.0)
            phi = rng.uniform(-math.pi, math.pi)  # angular position around the source
            psi = rng.uniform(-math.pi, math.pi)
            gamma = (phi + math.pi) - psi  # bearing from the vehicle to the source, relative to the bow
            if abs(math.sin(gamma)) > 0.15:
                break
        poses.append((float(x_n + r * math.cos(phi)), float(x_e + r * math.sin(phi)), float(psi)))
    return float(x_n), float(x_e), poses


def _fd_grads(x_n: float, x_e: float, poses, st: ObjectiveSettings) -> np.ndarray:
    out = np.zeros((len(poses), 3))
    for i in range(len(poses)):
        for k, d in ((0, 1e-4), (1, 1e-4), (2, 1e-5)):
            plus, minus = list(poses), list(poses)
            p = list(poses[i])
            p[k] += d
            plus[i] = (p[0], p[1], p[2])
            p[k] -= 2 * d
            minus[i] = (p[0], p[1], p[2])
            out[i, k] = (evaluate(x_n, x_e, plus, st).cost - evaluate(x_n, x_e, minus, st).cost) / (2 * d)
    return out


@pytest.mark.parametrize("noise", ["default", "low_snr"])
@pytest.mark.parametrize("n_vehicles", [2, 3])
@pytest.mark.parametrize("inside_standoff", [False, True])
@pytest.mark.parametrize("variance_info", ["full", "radial", "none"])
def test_gradient_matches_finite_differences(variance_info: str, inside_standoff: bool, n_vehicles: int,
                                             noise: str) -> None:
    st = ObjectiveSettings(noise=NOISES[noise], variance_info=variance_info, prior_std_m=30.0,  # type: ignore[arg-type]
                           standoff_m=STANDOFF, standoff_weight=20.0)
    key = repr((variance_info, inside_standoff, n_vehicles, noise)).encode()
    rng = np.random.default_rng(zlib.crc32(key))  # stable across processes (hash() of str is salted)
    for _ in range(4):
        x_n, x_e, poses = _random_case(rng, n_vehicles, inside_standoff)
        res = evaluate(x_n, x_e, poses, st)
        assert (res.standoff_cost > 0.0) == inside_standoff
        g = np.array(res.grads)
        fd = _fd_grads(x_n, x_e, poses, st)
        scale = np.abs(fd).max()
        err = np.abs(g - fd)
        assert np.all(err <= 1e-5 * np.abs(fd) + 1e-8 * scale), (poses, g, fd)
        assert np.linalg.norm(g - fd) <= 1e-5 * np.linalg.norm(fd)


def test_objective_components() -> None:
    """ln J is -ln det of information(); the standoff term has its closed form."""
    st = ObjectiveSettings(noise=LOW_SNR, variance_info="radial", prior_std_m=30.0, standoff_m=STANDOFF,
                           standoff_weight=20.0)
    poses = [(30.0, 0.0, 0.3), (0.0, -120.0, 2.0)]
    res = evaluate(0.0, 0.0, poses, st)
    u = information(0.0, 0.0, poses, st)
    assert res.ln_j == pytest.approx(-math.log(u[0] * u[2] - u[1] ** 2), rel=1e-12)
    assert res.standoff_cost == pytest.approx(20.0 * ((50.0 - 30.0) / 50.0) ** 2, rel=1e-12)
    assert res.cost == pytest.approx(res.ln_j + res.standoff_cost, rel=1e-15)


# ----------------------------------------------------------------------------- two-sensor steady state (3.2)
def _hand_sigma(nm: NoiseModel, r: float, h: float = 0.0) -> float:
    snr_db = nm.snr_ref_db - 20.0 * math.log10(r / nm.r_ref_m) - nm.absorption_db_per_m * (r - nm.r_ref_m)
    rho = 10.0 ** (-snr_db / 10.0)
    g = rho * (1.0 + rho / nm.elements)
    return nm.sigma0_rad2 + nm.kappa_rad2 * g / (math.cos(h) ** 2 + nm.eps)


def _broadside_pose(x_n: float, x_e: float, r: float, phi: float) -> tuple[float, float, float]:
    """On the circle of radius r at angular position phi, the source at starboard broadside."""
    return (x_n + r * math.cos(phi), x_e + r * math.sin(phi), phi + math.pi / 2)  # LOS phi + pi, gamma = pi/2


@pytest.mark.parametrize("noise", ["default", "low_snr"])
def test_information_two_sensors_at_broadside_matches_closed_form(noise: str) -> None:
    nm = NOISES[noise]
    x_n, x_e, r, phi1 = 12.0, -7.0, 100.0, 0.4
    for sep in (math.pi / 2, 1.0, 2.5):
        poses = [_broadside_pose(x_n, x_e, r, phi1), _broadside_pose(x_n, x_e, r, phi1 + sep)]
        s = _hand_sigma(nm, r)
        closed = math.sin(sep) ** 2 / (s * s * r**4)
        u = information(x_n, x_e, poses, ObjectiveSettings(noise=nm, variance_info="none"), with_prior=False)
        assert u[0] * u[2] - u[1] ** 2 == pytest.approx(closed, rel=1e-10)  # exact without the variance term
        # at broadside tau = 0: full and radial coincide
        u = information(x_n, x_e, poses, ObjectiveSettings(noise=nm, variance_info="radial"), False)
        uf = information(x_n, x_e, poses, ObjectiveSettings(noise=nm, variance_info="full"), False)
        assert uf == pytest.approx(u, rel=1e-12)
        if sep == math.pi / 2:
            # U_i = n n^T/(sigma r^2) + beta l l^T, beta = 1/2 (d ln sigma/dr)^2; orthogonal LOS:
            # U = (alpha + beta) I
            d = 1e-3
            dlns = (math.log(_hand_sigma(nm, r + d)) - math.log(_hand_sigma(nm, r - d))) / (2 * d)
            beta = 0.5 * dlns**2
            alpha = 1.0 / (s * r * r)
            assert u[0] * u[2] - u[1] ** 2 == pytest.approx(closed * (1 + beta / alpha) ** 2, rel=1e-7)
            assert 0.0 < beta / alpha < 0.01  # the variance term is a small correction (~2 sigma)
    # pi/2 apart and equal weights: U is isotropic
    poses = [_broadside_pose(x_n, x_e, r, phi1), _broadside_pose(x_n, x_e, r, phi1 + math.pi / 2)]
    u = information(x_n, x_e, poses, ObjectiveSettings(noise=nm, variance_info="none"), with_prior=False)
    assert u[1] == pytest.approx(0.0, abs=1e-12 * u[0])
    assert u[0] == pytest.approx(u[2], rel=1e-12)
    assert u[0] == pytest.approx(1.0 / (_hand_sigma(nm, r) * r**2), rel=1e-10)


@pytest.mark.parametrize("variance_info", ["full", "radial", "none"])
@pytest.mark.parametrize("noise", ["default", "low_snr"])
def test_ln_j_is_minimized_at_right_angle_separation(variance_info: str, noise: str) -> None:
    st = ObjectiveSettings(noise=NOISES[noise], variance_info=variance_info, prior_std_m=30.0,  # type: ignore[arg-type]
                           standoff_m=0.0)
    x_n, x_e, r, phi1 = -40.0, 25.0, 80.0, -1.1
    seps = np.linspace(0.05, math.pi - 0.05, 3001)
    first = _broadside_pose(x_n, x_e, r, phi1)
    lnj = np.array([evaluate(x_n, x_e, [first, _broadside_pose(x_n, x_e, r, phi1 + d)], st).ln_j
                    for d in seps])
    best = seps[np.argmin(lnj)]
    assert abs(best - math.pi / 2) <= (seps[1] - seps[0])
    np.testing.assert_allclose(lnj, lnj[::-1], rtol=0, atol=1e-9)  # symmetric about pi/2
    assert lnj[0] > lnj.min() + 1.0  # and the dependence is not flat
    # the heading derivative vanishes at broadside, and ln J is minimal there in heading too
    poses = [_broadside_pose(x_n, x_e, r, phi1), _broadside_pose(x_n, x_e, r, phi1 + math.pi / 2)]
    res = evaluate(x_n, x_e, poses, st)
    assert abs(res.grads[0][2]) < 1e-9 and abs(res.grads[1][2]) < 1e-9
    for dpsi in (-0.3, 0.3):
        turned = [(poses[0][0], poses[0][1], poses[0][2] + dpsi), poses[1]]
        assert evaluate(x_n, x_e, turned, st).ln_j > res.ln_j


def test_no_finite_optimal_radius_without_standoff() -> None:
    """math.md 3.2: with sigma ~ r^2 (no floor, high SNR) J ~ r^8 at the optimal geometry."""
    nm = NoiseModel(sigma0_rad2=0.0, snr_ref_db=40.0, low_snr_correction=False, eps=0.0)
    st = ObjectiveSettings(noise=nm, variance_info="none", standoff_m=0.0, prior_std_m=1e9)
    ratios = []
    for r in (25.0, 50.0, 100.0, 200.0, 400.0):
        poses = [_broadside_pose(0.0, 0.0, r, 0.0), _broadside_pose(0.0, 0.0, r, math.pi / 2)]
        ratios.append(evaluate(0.0, 0.0, poses, replace(st)).ln_j - 8.0 * math.log(r))
    assert np.ptp(ratios) < 1e-6


def test_keep_clear_points_add_a_standoff_around_each() -> None:
    """A second place the source may be (the mirror image) gets its own standoff, with the
    gradient pushing the vehicle away from it; against central differences."""
    st = ObjectiveSettings(standoff_m=50.0, standoff_weight=20.0)
    poses = [(10.0, 5.0, 0.3), (-40.0, 60.0, 2.0)]
    mirror = ((20.0, 30.0),)
    plain = evaluate(0.0, 100.0, poses, st)
    both = evaluate(0.0, 100.0, poses, st, mirror)
    assert both.standoff_cost > plain.standoff_cost
    h = 1e-6
    for k in range(3):
        up = [list(p) for p in poses]
        dn = [list(p) for p in poses]
        up[0][k] += h
        dn[0][k] -= h
        fd = (evaluate(0.0, 100.0, [tuple(p) for p in up], st, mirror).cost
              - evaluate(0.0, 100.0, [tuple(p) for p in dn], st, mirror).cost) / (2 * h)
        assert both.grads[0][k] == pytest.approx(fd, rel=1e-5, abs=1e-7)
    # the added gradient points from the vehicle toward the mirror point (descent moves away)
    extra = (both.grads[0][0] - plain.grads[0][0], both.grads[0][1] - plain.grads[0][1])
    toward = (20.0 - 10.0, 30.0 - 5.0)
    assert extra[0] * toward[0] + extra[1] * toward[1] > 0.0


def test_information_shares_are_each_sensors_part_of_tr_u_inverse_u() -> None:
    """shares[i] = tr(U^-1 U_i): non-negative, summing to tr(U^-1 (U - prior)) < 2 (2-D)."""
    st = ObjectiveSettings(prior_std_m=30.0)
    poses = [(0.0, 0.0, 0.4), (120.0, -30.0, 2.0), (400.0, 400.0, 1.0)]
    res = evaluate(60.0, 50.0, poses, st)
    u = information(60.0, 50.0, poses, st)
    U = np.array([[u[0], u[1]], [u[1], u[2]]])
    prior = np.eye(2) / 30.0**2
    assert all(s >= 0.0 for s in res.shares)
    assert sum(res.shares) == pytest.approx(float(np.trace(np.linalg.solve(U, U - prior))), rel=1e-9)
    assert res.shares[2] < res.shares[0]  # the far sensor adds the least


@pytest.mark.parametrize("noise", ["default", "low_snr"])
@pytest.mark.parametrize("variance_info", ["full", "radial", "none"])
def test_heading_curvature_matches_finite_differences(variance_info: str, noise: str) -> None:
    """d2 ln J/dpsi2 (analytic, O(1) per sensor) against central differences of d ln J/dpsi."""
    st = ObjectiveSettings(noise=NOISES[noise], variance_info=variance_info, prior_std_m=30.0,  # type: ignore[arg-type]
                           standoff_m=0.0)
    rng = np.random.default_rng(zlib.crc32(repr((variance_info, noise)).encode()))
    for _ in range(6):
        x_n, x_e, poses = _random_case(rng, 3, False)
        info = Information(sensor_terms(x_n, x_e, poses, st), st.prior_std_m)
        for i, (q_n, q_e, psi) in enumerate(poses):
            h = 1e-5
            g = []
            for d in (h, -h):
                t = one_sensor(x_n, x_e, q_n, q_e, psi + d, st)
                g.append(info.replaced(i, t).grad(t)[2])
            fd = (g[0] - g[1]) / (2 * h)
            assert info.heading_curvature(info.terms[i]) == pytest.approx(fd, rel=2e-5, abs=1e-9)


def test_replacing_one_sensor_matches_a_fresh_sum() -> None:
    st = ObjectiveSettings(prior_std_m=30.0)
    poses = [(0.0, 0.0, 0.4), (120.0, -30.0, 2.0), (40.0, 90.0, 1.0)]
    info = Information(sensor_terms(60.0, 50.0, poses, st), st.prior_std_m)
    moved = list(poses)
    moved[1] = (110.0, -20.0, 2.3)
    fresh = Information(sensor_terms(60.0, 50.0, moved, st), st.prior_std_m)
    swapped = info.replaced(1, one_sensor(60.0, 50.0, *moved[1], st))
    assert swapped.ln_j == pytest.approx(fresh.ln_j, rel=1e-12)
    for t_a, t_b in zip(swapped.terms, fresh.terms):
        assert swapped.grad(t_a) == pytest.approx(fresh.grad(t_b), rel=1e-10)


@pytest.mark.parametrize("noise", ["default", "low_snr"])
@pytest.mark.parametrize("r", [40.0, 62.0, 200.0, 400.0])
def test_heading_curvature_at_broadside_is_bounded_by_the_share(noise: str, r: float) -> None:
    """At broadside, d2 ln J/dpsi2 <= 2/(1 + eps) times the sensor's share of the information, at
    any range and noise: the bound the gradient law's circulation weight is twice of."""
    nm = NOISES[noise]
    for vi in ("radial", "none"):
        st = ObjectiveSettings(noise=nm, variance_info=vi, prior_std_m=30.0)  # type: ignore[arg-type]
        for sep in (0.3, math.pi / 2, 2.8):
            poses = [_broadside_pose(0.0, 0.0, r, 0.2), _broadside_pose(0.0, 0.0, 1.3 * r, 0.2 + sep)]
            info = Information(sensor_terms(0.0, 0.0, poses, st), st.prior_std_m)
            for t in info.terms:
                k = info.heading_curvature(t)
                assert 0.0 < k <= 2.0 / (1.0 + nm.eps) * info.share(t) + 1e-12
