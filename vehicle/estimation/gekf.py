"""Generalized EKF update for state-dependent observation noise (paper eq. 4, corrected in math.md 1).

One bearing ``z = h(x) + v``, ``v ~ N(0, sigma(x))``. With ``a = grad_x h``, ``b = grad_x sigma``
and ``zeta = wrap(z - h)`` at the prior mean, the update is a Newton / Fisher-scoring step
on the negative log-likelihood ``l = 1/2 ln sigma + zeta^2/(2 sigma)`` plus the Gaussian prior:

    s = -(zeta/sigma) a + (1 - zeta^2/sigma)/(2 sigma) b                       (4b)
    R = a a^T/sigma + zeta/sigma^2 (a b^T + b a^T) + (zeta^2/sigma - 1/2)/sigma^2 b b^T   (4c, corrected)
    U = a a^T/sigma + b b^T/(2 sigma^2)                                        (4e)
    x+ = x- - A^{-1} s,    P+^{-1} = P-^{-1} + U                               (4a, 4d)

Variants (math.md 1.4):

* ``robust`` (default): Fisher scoring ``A = P^-1 + U``, chi-square gate (99.9 %) on the
  innovation ``zeta^2/(a^T P a + sigma)``, the
  variance part of the score clipped at ``zeta^2/sigma <= 4``, and plain-EKF warm-up
  (``b = 0``) until the prior is informative (position std <= 10 m and range std <= 0.1 r).
* ``newton``: the same safeguards with ``A = P^-1 + R``; falls back to U if not positive definite.
* ``paper_literal``: the coefficients as printed (cross term zeta/(2 sigma^2), b b^T term
  (zeta^2/sigma + 1/ln sigma)/(4 sigma^2)), no gate, no clipping, no warm-up; U when not PD.
* ``ekf``: sigma evaluated at the estimate, ``b = 0``: exactly the EKF (with the gate).

Where ``sigma`` comes from (math.md 2.5): ``measured`` uses the inverse SNR the beamformer
measured (``b`` then has only the angular part, no fictitious range information);
``range_model`` uses g(r) of the noise model (``b`` has the radial part too).

The state is ``n``-dimensional with the source position in components 0 and 1, so a
constant-velocity model (receding-horizon issue) only changes the predict step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from vehicle.estimation import smallmat as sm
from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.geometry import wrap_pi

Variant = Literal["robust", "newton", "paper_literal", "ekf"]
NoiseSource = Literal["measured", "range_model"]
CHI2_1_999 = 10.83


@dataclass(frozen=True, slots=True)
class GekfSettings:
    variant: Variant = "robust"
    noise_source: NoiseSource = "measured"
    gate_chi2: float = CHI2_1_999
    clip_chi2: float = 4.0
    warmup_pos_std_m: float = 10.0
    warmup_range_frac: float = 0.1


@dataclass(frozen=True, slots=True)
class UpdateResult:
    x: list[float]
    P: list[list[float]]
    accepted: bool
    reason: str
    zeta: float
    sigma: float
    innovation_var: float
    log_likelihood: float
    step: str


def update(
    x: list[float],
    P: list[list[float]],
    z: float,
    q_n: float,
    q_e: float,
    psi: float,
    model: NoiseModel,
    settings: GekfSettings,
    g_measured: float | None = None,
    ambiguous: bool = True,
) -> UpdateResult:
    """One GEKF measurement update (paper eq. 4). Never raises on numerics: a rejected
    measurement returns the prior unchanged with ``accepted = False`` and a reason."""
    n = len(x)
    variant = settings.variant
    if not (math.isfinite(z) and math.isfinite(q_n) and math.isfinite(q_e) and math.isfinite(psi)):
        return _reject(x, P, "nonfinite_input")
    if not (all(math.isfinite(v) for v in x) and all(math.isfinite(v) for row in P for v in row)):
        return _reject(x, P, "nonfinite_prior")
    geo = geometry(x[0], x[1], q_n, q_e, psi, ambiguous)
    if settings.noise_source == "measured" and g_measured is not None:
        if not (g_measured > 0.0 and math.isfinite(g_measured)):
            return _reject(x, P, "bad_snr")
        g, eta = g_measured, 0.0
    else:
        g, eta, _ = model.inverse_snr(geo.r)
    sigma, sigma_v, tau, _ = variance(model, geo.h, g)
    zeta = wrap_pi(z - geo.h)
    a = [geo.a_n, geo.a_e] + [0.0] * (n - 2)
    # grad_x sigma = sigma_v (eta l + tau grad_x h)   (math.md 2.4-2.5, floor kept out of the gradient)
    b = [sigma_v * (eta * geo.l_n + tau * geo.a_n), sigma_v * (eta * geo.l_e + tau * geo.a_e)] + [0.0] * (n - 2)
    S_innov = sm.quad(P, a) + sigma
    loglik = -0.5 * (math.log(2.0 * math.pi * S_innov) + zeta * zeta / S_innov)
    c = zeta * zeta / sigma
    # chi-square gate on the innovation: its variance is a^T P a + sigma, not sigma alone
    # (with a weak prior, a sigma-only gate rejects most bearings until the prior lines up)
    if variant != "paper_literal" and zeta * zeta / S_innov > settings.gate_chi2:
        return UpdateResult(x, P, False, "gate", zeta, sigma, S_innov, loglik, "none")
    if variant == "ekf":
        b = [0.0] * n
    elif variant in ("robust", "newton"):
        pos_var = P[0][0] + P[1][1]
        rad_var = geo.l_n * (P[0][0] * geo.l_n + P[0][1] * geo.l_e) + geo.l_e * (P[1][0] * geo.l_n + P[1][1] * geo.l_e)
        if pos_var > settings.warmup_pos_std_m**2 or rad_var > (settings.warmup_range_frac * geo.r) ** 2:
            b = [0.0] * n
    if variant in ("robust", "newton"):
        c_v = min(c, settings.clip_chi2)
        zeta_v = math.copysign(math.sqrt(c_v * sigma), zeta)
    else:
        c_v, zeta_v = c, zeta
    inv_s = 1.0 / sigma
    # score s (4b)
    ks = (1.0 - c_v) * 0.5 * inv_s
    score = [-(zeta * inv_s) * a[i] + ks * b[i] for i in range(n)]
    # R's coefficients for a a^T, (a b^T + b a^T) and b b^T (4c): corrected (newton) or as printed
    if variant in ("newton", "paper_literal") and (b[0] != 0.0 or b[1] != 0.0):
        if variant == "newton":
            rc: tuple[float, float, float] | None = (inv_s, zeta_v * inv_s * inv_s, (c_v - 0.5) * inv_s * inv_s)
        else:
            kb = (zeta * zeta * inv_s + 1.0 / math.log(sigma)) * 0.25 * inv_s * inv_s
            rc = (inv_s, 0.5 * zeta * inv_s * inv_s, kb)
    else:
        rc = None
    uc = (inv_s, 0.5 * inv_s * inv_s)  # U = uc0 a a^T + uc1 b b^T  (4e)
    if n == 2:
        solved = _solve_2x2(P, a, b, score, uc, rc)
    else:
        solved = _solve_general(P, a, b, score, uc, rc, n)
    if solved is None:
        return _reject(x, P, "singular_information")
    dx, P_new, step = solved
    x_new = [x[i] - dx[i] for i in range(n)]
    if not all(math.isfinite(v) for v in x_new) or not all(math.isfinite(v) for row in P_new for v in row):
        return _reject(x, P, "nonfinite_result")
    return UpdateResult(x_new, P_new, True, "ok", zeta, sigma, S_innov, loglik, step)


def _solve_2x2(P: list[list[float]], a: list[float], b: list[float], score: list[float],
               uc: tuple[float, float], rc: tuple[float, float, float] | None
               ) -> tuple[list[float], list[list[float]], str] | None:
    """Closed-form 2x2 version of ``_solve_general`` (the filter's hot path)."""
    p11, p12, p22 = P[0][0], 0.5 * (P[0][1] + P[1][0]), P[1][1]
    det = p11 * p22 - p12 * p12
    if not (p11 > 0.0 and det > 0.0 and math.isfinite(det)):
        Q = sm.repair_spd(P)
        p11, p12, p22 = Q[0][0], Q[0][1], Q[1][1]
        det = p11 * p22 - p12 * p12
    i11, i12, i22 = p22 / det, -p12 / det, p11 / det  # P^-1
    a0, a1, b0, b1 = a[0], a[1], b[0], b[1]
    f11 = i11 + uc[0] * a0 * a0 + uc[1] * b0 * b0
    f12 = i12 + uc[0] * a0 * a1 + uc[1] * b0 * b1
    f22 = i22 + uc[0] * a1 * a1 + uc[1] * b1 * b1
    fdet = f11 * f22 - f12 * f12
    if not (f11 > 0.0 and fdet > 0.0 and math.isfinite(fdet)):
        return None
    s11, s12, s22, sdet, step = f11, f12, f22, fdet, "fisher"
    if rc is not None:
        n11 = i11 + rc[0] * a0 * a0 + 2.0 * rc[1] * a0 * b0 + rc[2] * b0 * b0
        n12 = i12 + rc[0] * a0 * a1 + rc[1] * (a0 * b1 + b0 * a1) + rc[2] * b0 * b1
        n22 = i22 + rc[0] * a1 * a1 + 2.0 * rc[1] * a1 * b1 + rc[2] * b1 * b1
        ndet = n11 * n22 - n12 * n12
        if n11 > 0.0 and ndet > 0.0:
            s11, s12, s22, sdet, step = n11, n12, n22, ndet, "newton"
    g0, g1 = score
    dx = [(s22 * g0 - s12 * g1) / sdet, (s11 * g1 - s12 * g0) / sdet]
    P_new = [[f22 / fdet, -f12 / fdet], [-f12 / fdet, f11 / fdet]]
    return dx, P_new, step


def _solve_general(P: list[list[float]], a: list[float], b: list[float], score: list[float],
                   uc: tuple[float, float], rc: tuple[float, float, float] | None, n: int
                   ) -> tuple[list[float], list[list[float]], str] | None:
    """dx = A^-1 s with A = P^-1 + U (Fisher) or P^-1 + R (Newton, when positive definite),
    and P+ = (P^-1 + U)^-1 (4a, 4d), by Cholesky solves (math.md 1.4)."""
    U = sm.outer_sum([(uc[0], a, a), (uc[1], b, b)], n)
    Lp = sm.cholesky(P)
    if Lp is None:
        P = sm.repair_spd(P)
        Lp = sm.cholesky(P)
        assert Lp is not None
    Pinv = sm.chol_inverse(Lp)
    L_info = sm.cholesky(sm.add(Pinv, U))
    if L_info is None:
        return None
    L_step, step = L_info, "fisher"
    if rc is not None:
        R = sm.outer_sum([(rc[0], a, a), (rc[1], a, b), (rc[1], b, a), (rc[2], b, b)], n)
        L_newton = sm.cholesky(sm.add(Pinv, R))
        if L_newton is not None:
            L_step, step = L_newton, "newton"
    return sm.chol_solve(L_step, score), sm.chol_inverse(L_info), step


def _reject(x: list[float], P: list[list[float]], reason: str) -> UpdateResult:
    return UpdateResult(x, P, False, reason, 0.0, 0.0, 0.0, 0.0, "none")


def negative_log_likelihood(
    x: list[float], z: float, q_n: float, q_e: float, psi: float, model: NoiseModel,
    g_measured: float | None = None, ambiguous: bool = True,
) -> float:
    """l(x) = 1/2 ln sigma(x) + zeta(x)^2/(2 sigma(x)) (math.md 1.1), for tests and line searches."""
    geo = geometry(x[0], x[1], q_n, q_e, psi, ambiguous)
    g = g_measured if g_measured is not None else model.inverse_snr(geo.r)[0]
    sigma = variance(model, geo.h, g)[0]
    zeta = wrap_pi(z - geo.h)
    return 0.5 * math.log(sigma) + zeta * zeta / (2.0 * sigma)
