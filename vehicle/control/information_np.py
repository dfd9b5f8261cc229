"""Every sensor's information ``U_i`` and the pieces of its derivatives at once, on numpy
arrays of poses (any shape, e.g. vehicles x horizon steps): the same formulas as
``vehicle.control.objective.one_sensor`` (math.md 3.1, 3.3), for the receding-horizon
law, whose objective needs them at N H poses per evaluation.

``trace_with(M, t)`` gives ``tr(M dU_i/d theta)`` for theta = north, east, heading, with a
symmetric 2x2 ``M`` per pose (``W = U^-1`` for the gradient of ln det U, or the adjoint of
the predicted information), in the cheap form

    tr(M dU) = -(ln sigma)_theta / sigma a^T M a + (2/sigma) a_theta^T M a + m_theta^T M m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle.control.objective import ObjectiveSettings

DB_TO_NEPER_POWER = math.log(10.0) / 10.0


@dataclass
class Terms:
    """Arrays of the same shape as the poses; vectors as (north, east) pairs of arrays."""

    U: tuple[np.ndarray, np.ndarray, np.ndarray]
    a: tuple[np.ndarray, np.ndarray]
    m: tuple[np.ndarray, np.ndarray]
    sigma: np.ndarray
    lns: tuple[np.ndarray, np.ndarray, np.ndarray]  # (ln sigma)_theta
    a_th: tuple[tuple[np.ndarray, np.ndarray], ...]  # a_theta for theta = n, e, psi
    m_th: tuple[tuple[np.ndarray, np.ndarray], ...]  # m_theta


def sensor_terms(x_n: np.ndarray, x_e: np.ndarray, q_n: np.ndarray, q_e: np.ndarray, psi: np.ndarray,
                 st: ObjectiveSettings) -> Terms:
    nm = st.noise
    d_n, d_e = x_n - q_n, x_e - q_e
    r = np.maximum(np.hypot(d_n, d_e), 1e-6)
    l_n, l_e = d_n / r, d_e / r
    n_n, n_e = -l_e, l_n
    gamma = np.arctan2(d_e, d_n) - psi
    gamma = np.arctan2(np.sin(gamma), np.cos(gamma))
    s = np.where(gamma >= 0.0, 1.0, -1.0)
    h = np.abs(gamma) - 0.5 * math.pi
    a_n, a_e = -s * l_e / r, s * l_n / r
    # inverse SNR g(r), eta = d ln g/dr, eta' (math.md 2.3)
    an = nm.absorption_db_per_m * DB_TO_NEPER_POWER
    rho0 = 10.0 ** (-nm.snr_ref_db / 10.0) * (r / nm.r_ref_m) ** 2 * np.exp(an * (r - nm.r_ref_m))
    A = 2.0 / r + an
    if nm.low_snr_correction:
        Mel = float(nm.elements)
        qq = 1.0 + rho0 / Mel
        B = (1.0 + 2.0 * rho0 / Mel) / qq
        g = rho0 * qq
        eta = A * B
        eta_p = -2.0 / (r * r) * B + A * A * rho0 / (Mel * qq * qq)
    else:
        g, eta, eta_p = rho0, A, -2.0 / (r * r)
    cos2 = np.cos(h) ** 2
    den = cos2 + nm.eps
    s2 = np.sin(2.0 * h)
    c = 1.0 / den
    tau = s2 / den
    tau_p = (2.0 * np.cos(2.0 * h) * den + s2 * s2) / (den * den)
    sigma_v = nm.kappa_rad2 * g * c
    sigma = nm.sigma0_rad2 + sigma_v
    rho = sigma_v / sigma
    inv_s = 1.0 / sigma
    w_n, w_e = eta * l_n + tau * a_n, eta * l_e + tau * a_e
    kh = -s / (r * r)
    h00 = 2.0 * kh * n_n * l_n
    h01 = kh * (n_n * l_e + l_n * n_e)
    h11 = 2.0 * kh * n_e * l_e
    rr = 1.0 - rho
    rho_psi = -rho * rr * s * tau
    zero = np.zeros_like(r)
    vi = st.variance_info
    if vi == "full":
        m_n, m_e = rho * w_n, rho * w_e
        er = eta / r

        def jm(li: np.ndarray, lj: np.ndarray, ni: np.ndarray, nj: np.ndarray, ai: np.ndarray, aj: np.ndarray,
               hij: np.ndarray, wi: np.ndarray, wj: np.ndarray) -> np.ndarray:
            return rho * (eta_p * li * lj + er * ni * nj + tau_p * ai * aj + tau * hij) + rho * rr * wi * wj

        J00 = jm(l_n, l_n, n_n, n_n, a_n, a_n, h00, w_n, w_n)
        J01 = jm(l_n, l_e, n_n, n_e, a_n, a_e, h01, w_n, w_e)
        J10 = jm(l_e, l_n, n_e, n_n, a_e, a_n, h01, w_e, w_n)
        J11 = jm(l_e, l_e, n_e, n_e, a_e, a_e, h11, w_e, w_e)
        m_psi = (rho_psi * w_n - s * rho * tau_p * a_n, rho_psi * w_e - s * rho * tau_p * a_e)
    elif vi == "radial":
        m_n, m_e = rho * eta * l_n, rho * eta * l_e
        er = eta / r
        k = eta * rho * rr
        J00 = rho * (eta_p * l_n * l_n + er * n_n * n_n) + k * l_n * w_n
        J01 = rho * (eta_p * l_n * l_e + er * n_n * n_e) + k * l_n * w_e
        J10 = rho * (eta_p * l_e * l_n + er * n_e * n_n) + k * l_e * w_n
        J11 = rho * (eta_p * l_e * l_e + er * n_e * n_e) + k * l_e * w_e
        m_psi = (rho_psi * eta * l_n, rho_psi * eta * l_e)
    else:
        m_n = m_e = J00 = J01 = J10 = J11 = zero
        m_psi = (zero, zero)
    U = (inv_s * a_n * a_n + 0.5 * m_n * m_n, inv_s * a_n * a_e + 0.5 * m_n * m_e,
         inv_s * a_e * a_e + 0.5 * m_e * m_e)
    return Terms(U, (a_n, a_e), (m_n, m_e), sigma,
                 (-rho * w_n, -rho * w_e, -rho * s * tau),
                 ((-h00, -h01), (-h01, -h11), (zero, zero)),
                 ((-J00, -J10), (-J01, -J11), m_psi))


def trace_with(M: tuple[np.ndarray, np.ndarray, np.ndarray], t: Terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tr(M dU_i/d theta) for theta = (north, east, heading); M = (m11, m12, m22) per pose."""
    m11, m12, m22 = M
    a_n, a_e = t.a
    Ma = (m11 * a_n + m12 * a_e, m12 * a_n + m22 * a_e)
    Mm = (m11 * t.m[0] + m12 * t.m[1], m12 * t.m[0] + m22 * t.m[1])
    aMa = a_n * Ma[0] + a_e * Ma[1]
    out = []
    for k in range(3):
        at, mt = t.a_th[k], t.m_th[k]
        out.append(-t.lns[k] / t.sigma * aMa + (2.0 / t.sigma) * (at[0] * Ma[0] + at[1] * Ma[1])
                   + mt[0] * Mm[0] + mt[1] * Mm[1])
    return out[0], out[1], out[2]
