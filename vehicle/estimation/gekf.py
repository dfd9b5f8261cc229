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

``angular_info`` (``tracker.angular_variance_info``): with ``False`` the angular part of
``b`` (``sigma_v tau grad_x h``) is dropped, the information the data-processing inequality
says is not in the array data (math.md 2.5a, 3.3); with measured SNR ``b`` is then 0 and the
update is an EKF whose sigma depends on the state (evaluated at the prior mean).

Where ``sigma`` comes from (math.md 2.5): ``measured`` uses the inverse SNR the beamformer
measured (``b`` then has only the angular part, no fictitious range information);
``range_model`` uses g(r) of the noise model (``b`` has the radial part too).

The state is ``n``-dimensional with the source position in components 0 and 1, so a
constant-velocity model (receding-horizon issue) only changes the predict step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from math import atan2, copysign, cos, fmod, hypot, isfinite, log, sin, sqrt
from typing import Literal, NamedTuple

from vehicle.estimation import smallmat as sm
from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.geometry import wrap_pi

Variant = Literal["robust", "newton", "paper_literal", "ekf"]
NoiseSource = Literal["measured", "range_model"]
CHI2_1_999 = 10.83
HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi
INF = math.inf
PI = math.pi


@dataclass(frozen=True, slots=True)
class GekfSettings:
    variant: Variant = "robust"
    noise_source: NoiseSource = "measured"
    gate_chi2: float = CHI2_1_999
    clip_chi2: float = 4.0
    warmup_pos_std_m: float = 10.0
    warmup_range_frac: float = 0.1
    angular_info: bool = True  # keep the tau part of b (paper eq. 4); False: b = sigma_v eta l (math.md 3.3)
    # variance of the relative error of the scale on sin h the beamformer applies (its
    # assumed sound speed over the true one, (std_c / c)^2): adds sine_scale_var tan^2 h to sigma,
    # with tan^2 h regularized as c(h); like the floor, outside the gradient b
    sine_scale_var: float = 0.0
    # derived once (the update reads them on its hot path)
    warmup_pos_var_m2: float = field(init=False, repr=False, compare=False)
    warmup_range_frac2: float = field(init=False, repr=False, compare=False)
    robust_like: bool = field(init=False, repr=False, compare=False)  # robust or newton: warm-up and clipping

    def __post_init__(self) -> None:
        object.__setattr__(self, "warmup_pos_var_m2", self.warmup_pos_std_m**2)
        object.__setattr__(self, "warmup_range_frac2", self.warmup_range_frac**2)
        object.__setattr__(self, "robust_like", self.variant in ("robust", "newton"))


class UpdateResult(NamedTuple):
    """The outcome of one update (a tuple: cheap to build on the filter's hot path)."""

    x: list[float]
    P: list[list[float]]
    accepted: bool
    reason: str
    zeta: float
    sigma: float
    innovation_var: float
    log_likelihood: float
    step: str


_TUPLE_NEW = tuple.__new__  # builds an UpdateResult without NamedTuple's Python-level __new__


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
    noise_scale: float = 1.0,
) -> UpdateResult:
    """One GEKF measurement update (paper eq. 4). Never raises on numerics: a rejected
    measurement returns the prior unchanged with ``accepted = False`` and a reason.

    ``noise_scale`` (>= 1) inflates sigma in the update (score, information, clipping) but
    not in the gate or the predictive likelihood, which see the bearing's marginal variance:
    for bearing errors correlated in time, a bearing carries ``1/noise_scale`` of the
    information a white one would (``tracker.bearing_correlation_s``).

    The bearing terms live in the position components 0 and 1 only, so everything up to
    the solve is scalar arithmetic (the hot path: no vectors, no helper objects); the
    solve is closed form for n = 2, a 2x2 block update for a Fisher step at n > 2
    (``_solve_block``), and Cholesky solves for a Newton step at n > 2."""
    n = len(x)
    variant = settings.variant
    if not -INF < z + q_n + q_e + psi < INF and not (isfinite(z) and isfinite(q_n) and isfinite(q_e)
                                                      and isfinite(psi)):
        return _reject(x, P, "nonfinite_input")
    P0, P1 = P[0], P[1]
    p00, p01, p10, p11 = P0[0], P0[1], P1[0], P1[1]
    # one sum is finite iff every term is (an overflowing sum falls through to the exact test)
    total = x[0] + x[1] + p00 + p01 + p10 + p11 if n == 2 else sum(x) + sum(map(sum, P))
    if not -INF < total < INF and not (all(isfinite(v) for v in x) and all(isfinite(v) for row in P for v in row)):
        return _reject(x, P, "nonfinite_prior")
    # geometry (bearing_model.geometry, math.md 2.1), inline
    d_n = x[0] - q_n
    d_e = x[1] - q_e
    r = hypot(d_n, d_e)
    if r < 1e-6:
        r = 1e-6
    l_n = d_n / r
    l_e = d_e / r
    gamma = fmod(atan2(d_e, d_n) - psi + PI, TWO_PI)  # wrap_pi, inline
    gamma = gamma + TWO_PI - PI if gamma <= 0.0 else gamma - PI
    if ambiguous:
        s = 1.0 if gamma >= 0.0 else -1.0
        h = abs(gamma) - HALF_PI
    else:
        s = 1.0
        h = wrap_pi(gamma - HALF_PI)
    a0 = -s * l_e / r
    a1 = s * l_n / r
    if settings.noise_source == "measured" and g_measured is not None:
        if not (g_measured > 0.0 and isfinite(g_measured)):
            return _reject(x, P, "bad_snr")
        g, eta = g_measured, 0.0
    else:
        g, eta, _ = model.inverse_snr(r)
    # sigma = sigma0 + kappa g c(h) (bearing_model.variance, paper eq. 3), inline
    den = cos(h) ** 2 + model.eps
    tau = sin(2.0 * h) / den
    sigma_v = model.kappa_rad2 * g * (1.0 / den)
    sigma = model.sigma0_rad2 + sigma_v
    if settings.sine_scale_var:  # an unknown scale on sin h (sound speed): d h = tan h d k / k
        sh = sin(h)
        sigma += settings.sine_scale_var * sh * sh / den
    zeta = fmod(z - h + PI, TWO_PI)  # wrap_pi, inline
    zeta = zeta + TWO_PI - PI if zeta <= 0.0 else zeta - PI
    # grad_x sigma = sigma_v (eta l + tau grad_x h)   (math.md 2.4-2.5, floor kept out of the gradient);
    # without the angular variance information (math.md 3.3) only the radial part eta l remains
    if settings.angular_info:
        b0 = sigma_v * (eta * l_n + tau * a0)
        b1 = sigma_v * (eta * l_e + tau * a1)
    else:
        b0 = sigma_v * (eta * l_n)
        b1 = sigma_v * (eta * l_e)
    S_innov = a0 * (p00 * a0 + p01 * a1) + a1 * (p10 * a0 + p11 * a1) + sigma
    loglik = -0.5 * (log(TWO_PI * S_innov) + zeta * zeta / S_innov)
    c = zeta * zeta / sigma
    # chi-square gate on the innovation: its variance is a^T P a + sigma, not sigma alone
    # (with a weak prior, a sigma-only gate rejects most bearings until the prior lines up)
    if variant != "paper_literal" and zeta * zeta / S_innov > settings.gate_chi2:
        return _TUPLE_NEW(UpdateResult, (x, P, False, "gate", zeta, sigma, S_innov, loglik, "none"))
    sigma_marginal = sigma
    if noise_scale != 1.0:  # the information of a correlated bearing (docstring)
        sigma *= noise_scale
        b0 *= noise_scale
        b1 *= noise_scale
        c /= noise_scale
    robust_like = settings.robust_like
    if robust_like:
        pos_var = p00 + p11
        rad_var = l_n * (p00 * l_n + p01 * l_e) + l_e * (p10 * l_n + p11 * l_e)
        if pos_var > settings.warmup_pos_var_m2 or rad_var > settings.warmup_range_frac2 * (r * r):
            b0 = b1 = 0.0
        c_v = settings.clip_chi2 if c > settings.clip_chi2 else c
    else:
        if variant == "ekf":
            b0 = b1 = 0.0
        c_v = c
    inv_s = 1.0 / sigma
    # score s (4b)
    ks = (1.0 - c_v) * 0.5 * inv_s
    kz = zeta * inv_s
    g0 = -kz * a0 + ks * b0
    g1 = -kz * a1 + ks * b1
    # R's coefficients for a a^T, (a b^T + b a^T) and b b^T (4c): corrected (newton) or as printed
    rc: tuple[float, float, float] | None = None
    if (b0 != 0.0 or b1 != 0.0) and variant in ("newton", "paper_literal"):
        if variant == "newton":
            zeta_v = copysign(sqrt(c_v * sigma), zeta)
            rc = (inv_s, zeta_v * inv_s * inv_s, (c_v - 0.5) * inv_s * inv_s)
        else:
            kb = (zeta * zeta * inv_s + 1.0 / log(sigma)) * 0.25 * inv_s * inv_s
            rc = (inv_s, 0.5 * zeta * inv_s * inv_s, kb)
    uc1 = 0.5 * inv_s * inv_s  # U = inv_s a a^T + uc1 b b^T  (4e)
    if n == 2 and rc is None:
        # Fisher step, closed form (the hot path; _solve_2x2 without its Newton branch, inline)
        p12 = 0.5 * (p01 + p10)
        det = p00 * p11 - p12 * p12
        if not (p00 > 0.0 and det > 0.0 and det < INF):
            Q = sm.repair_spd(P)
            p00, p12, p11 = Q[0][0], Q[0][1], Q[1][1]
            det = p00 * p11 - p12 * p12
        f11 = p11 / det + inv_s * a0 * a0 + uc1 * b0 * b0
        f12 = -p12 / det + inv_s * a0 * a1 + uc1 * b0 * b1
        f22 = p00 / det + inv_s * a1 * a1 + uc1 * b1 * b1
        fdet = f11 * f22 - f12 * f12
        if not (f11 > 0.0 and fdet > 0.0 and fdet < INF):
            return _reject(x, P, "singular_information")
        x0 = x[0] - (f22 * g0 - f12 * g1) / fdet
        x1 = x[1] - (f11 * g1 - f12 * g0) / fdet
        c11, c12, c22 = f22 / fdet, -f12 / fdet, f11 / fdet
        if not -INF < x0 + x1 + c11 + c12 + c22 < INF and not all(isfinite(v) for v in (x0, x1, c11, c12, c22)):
            return _reject(x, P, "nonfinite_result")
        return _TUPLE_NEW(UpdateResult, ([x0, x1], [[c11, c12], [c12, c22]], True, "ok", zeta, sigma_marginal,
                                         S_innov, loglik, "fisher"))
    if n == 2:
        solved = _solve_2x2(p00, 0.5 * (p01 + p10), p11, P, a0, a1, b0, b1, g0, g1, inv_s, uc1, rc)
    else:
        a = [a0, a1] + [0.0] * (n - 2)
        b = [b0, b1] + [0.0] * (n - 2)
        score = [g0, g1] + [0.0] * (n - 2)
        solved = _solve_block(P, n, a0, a1, b0, b1, g0, g1, inv_s, uc1) if rc is None else None
        if solved is None:
            solved = _solve_general(P, a, b, score, (inv_s, uc1), rc, n)
    if solved is None:
        return _reject(x, P, "singular_information")
    dx, P_new, step = solved
    x_new = [x[i] - dx[i] for i in range(n)]
    if not isfinite(sum(x_new) + sum(map(sum, P_new))) and not (
            all(isfinite(v) for v in x_new) and all(isfinite(v) for row in P_new for v in row)):
        return _reject(x, P, "nonfinite_result")
    return UpdateResult(x_new, P_new, True, "ok", zeta, sigma_marginal, S_innov, loglik, step)


def _solve_2x2(p11: float, p12: float, p22: float, P: list[list[float]], a0: float, a1: float, b0: float,
               b1: float, g0: float, g1: float, uc0: float, uc1: float, rc: tuple[float, float, float] | None
               ) -> tuple[list[float], list[list[float]], str] | None:
    """Closed-form 2x2 version of ``_solve_general`` (the filter's hot path)."""
    det = p11 * p22 - p12 * p12
    if not (p11 > 0.0 and det > 0.0 and isfinite(det)):
        Q = sm.repair_spd(P)
        p11, p12, p22 = Q[0][0], Q[0][1], Q[1][1]
        det = p11 * p22 - p12 * p12
    i11, i12, i22 = p22 / det, -p12 / det, p11 / det  # P^-1
    f11 = i11 + uc0 * a0 * a0 + uc1 * b0 * b0
    f12 = i12 + uc0 * a0 * a1 + uc1 * b0 * b1
    f22 = i22 + uc0 * a1 * a1 + uc1 * b1 * b1
    fdet = f11 * f22 - f12 * f12
    if not (f11 > 0.0 and fdet > 0.0 and isfinite(fdet)):
        return None
    s11, s12, s22, sdet, step = f11, f12, f22, fdet, "fisher"
    if rc is not None:
        n11 = i11 + rc[0] * a0 * a0 + 2.0 * rc[1] * a0 * b0 + rc[2] * b0 * b0
        n12 = i12 + rc[0] * a0 * a1 + rc[1] * (a0 * b1 + b0 * a1) + rc[2] * b0 * b1
        n22 = i22 + rc[0] * a1 * a1 + 2.0 * rc[1] * a1 * b1 + rc[2] * b1 * b1
        ndet = n11 * n22 - n12 * n12
        if n11 > 0.0 and ndet > 0.0:
            s11, s12, s22, sdet, step = n11, n12, n22, ndet, "newton"
    dx = [(s22 * g0 - s12 * g1) / sdet, (s11 * g1 - s12 * g0) / sdet]
    return dx, [[f22 / fdet, -f12 / fdet], [-f12 / fdet, f11 / fdet]], step


def _solve_block(P: list[list[float]], n: int, a0: float, a1: float, b0: float, b1: float, g0: float, g1: float,
                 uc0: float, uc1: float) -> tuple[list[float], list[list[float]], str] | None:
    """Fisher step at n > 2 with the bearing terms in the position block only:
    ``W = uc0 a a^T + uc1 b b^T`` (2x2), ``P+ = (P^-1 + H^T W H)^-1 = P - P H^T C H P`` with
    ``C = W (I + P_pp W)^-1`` (the push-through identity; W may be singular), and
    ``dx = P+ s`` (math.md 1.4: with A = P^-1 + U the step is P+ s). Only for a positive
    definite prior; ``None`` sends the caller to the Cholesky path, which repairs it."""
    if not (_pd4(P) if n == 4 else sm.is_positive_definite(P)):
        return None
    w11 = uc0 * a0 * a0 + uc1 * b0 * b0
    w12 = uc0 * a0 * a1 + uc1 * b0 * b1
    w22 = uc0 * a1 * a1 + uc1 * b1 * b1
    P0, P1 = P[0], P[1]
    p00, p01, p11 = P0[0], 0.5 * (P0[1] + P1[0]), P1[1]
    m11, m12 = 1.0 + p00 * w11 + p01 * w12, p00 * w12 + p01 * w22  # M = I + P_pp W
    m21, m22 = p01 * w11 + p11 * w12, 1.0 + p01 * w12 + p11 * w22
    det = m11 * m22 - m12 * m21
    if not det > 0.0:
        return None
    c11 = (w11 * m22 - w12 * m21) / det  # C = W M^-1 (symmetric)
    c12 = (w12 * m11 - w11 * m12) / det
    c22 = (w22 * m11 - w12 * m12) / det
    col0 = [row[0] for row in P]  # P H^T = the first two columns
    col1 = [row[1] for row in P]
    k0 = [c11 * col0[i] + c12 * col1[i] for i in range(n)]  # rows of P H^T C
    k1 = [c12 * col0[i] + c22 * col1[i] for i in range(n)]
    Q = [[0.0] * n for _ in range(n)]
    for i in range(n):
        Pi, Qi, ki0, ki1 = P[i], Q[i], k0[i], k1[i]
        for j in range(i, n):
            v = 0.5 * (Pi[j] + P[j][i]) - ki0 * col0[j] - ki1 * col1[j]
            Qi[j] = v
            Q[j][i] = v
        if not Qi[i] > 0.0:
            return None
    return [Q[i][0] * g0 + Q[i][1] * g1 for i in range(n)], Q, "fisher"


def _pd4(P: list[list[float]]) -> bool:
    """``smallmat.is_positive_definite`` unrolled for 4x4 (pivots of elimination on the upper triangle)."""
    p00, p01, p02, p03 = P[0]
    _, p11, p12, p13 = P[1]
    p22, p23, p33 = P[2][2], P[2][3], P[3][3]
    if not (1e-300 < p00 < INF):
        return False
    k1, k2, k3 = p01 / p00, p02 / p00, p03 / p00
    s11 = p11 - k1 * p01
    if not (1e-300 < s11 < INF):
        return False
    s12, s13 = p12 - k1 * p02, p13 - k1 * p03
    l2, l3 = s12 / s11, s13 / s11
    t22 = p22 - k2 * p02 - l2 * s12
    if not (1e-300 < t22 < INF):
        return False
    t23 = p23 - k2 * p03 - l2 * s13
    u33 = p33 - k3 * p03 - l3 * s13 - t23 / t22 * t23
    return 1e-300 < u33 < INF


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
