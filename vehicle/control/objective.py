"""The team objective ``ln J = -ln det U`` (paper eq. 9) and its analytic gradient (math.md 3.1).

``U = P_prior^-1 + sum_i U_i`` is the Fisher information about the source position from one
bearing of every sensor, ``U_i = a a^T/sigma + 1/2 m m^T`` with ``a = grad_x h`` and the
variance-information vector ``m`` chosen by ``variance_info`` (math.md 3.3):

* ``full``: ``m = grad_x ln sigma`` (the paper's U, eq. 4e); its angular part is fictitious;
* ``radial`` (default): only the range part of ``grad ln sigma`` is kept, ``m = rho eta l``;
* ``none``: ``m = 0``.

``rho = sigma_v/sigma`` accounts for the floor ``sigma0`` in ``sigma = sigma0 + sigma_v``.
J alone pulls the vehicles onto the source (math.md 3.2), so the cost also has an explicit
standoff term ``c_s sum_i max(0, (R - r_i)/R)^2``.

J is the same for a vehicle circling clockwise or counter-clockwise (broadside either way).
Two vehicles circling in opposite directions cannot hold a separation: they pass each
other and the separation cycles. An optional circulation term
``c_c sum_i (1 - sin gamma_i)^2/4`` (``gamma`` the relative bearing of the source, positive to
starboard) makes every vehicle keep the source on its starboard side, i.e. all circle
clockwise. It is flat to second order at the starboard broadside (it adds no stiffness
there, so it does not slow a far vehicle's approach) and has curvature ``-c_c`` at the
port broadside, which is no longer a minimum once ``c_c`` exceeds J's heading curvature.
``c_c = 0`` is the paper's cost.

The gradient is with respect to every vehicle's north, east and heading, so the same
function serves the centralized law each vehicle evaluates on its copies (paper eq. 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from vehicle.estimation.bearing_model import NoiseModel, angular_factor, geometry

VarianceInfo = Literal["full", "radial", "none"]


@dataclass(frozen=True, slots=True)
class ObjectiveSettings:
    noise: NoiseModel = NoiseModel()
    variance_info: VarianceInfo = "radial"
    prior_std_m: float = 50.0
    standoff_m: float = 50.0
    standoff_weight: float = 20.0
    circulation_weight: float = 0.0


@dataclass(frozen=True, slots=True)
class ObjectiveResult:
    ln_j: float
    standoff_cost: float
    circulation_cost: float
    grads: list[tuple[float, float, float]]  # per vehicle: d(cost)/d(north, east, heading)
    shares: list[float]  # per vehicle: tr(U^-1 U_i), its share of the information

    @property
    def cost(self) -> float:
        return self.ln_j + self.standoff_cost + self.circulation_cost


def _sensor_terms(x_n: float, x_e: float, q_n: float, q_e: float, psi: float, st: ObjectiveSettings):
    """U_i and, for theta in (q_n, q_e, psi): (ln sigma)_theta, a_theta and m_theta."""
    nm = st.noise
    geo = geometry(x_n, x_e, q_n, q_e, psi, True)
    r, s = geo.r, geo.s
    l_n, l_e = geo.l_n, geo.l_e
    n_n, n_e = -l_e, l_n
    a_n, a_e = geo.a_n, geo.a_e
    g, eta, eta_p = nm.inverse_snr(r)
    c, tau, tau_p = angular_factor(geo.h, nm.eps)
    sigma_v = nm.kappa_rad2 * g * c
    sigma = nm.sigma0_rad2 + sigma_v
    rho = sigma_v / sigma
    # w = grad_x ln sigma_v = eta l + tau a
    w_n = eta * l_n + tau * a_n
    w_e = eta * l_e + tau * a_e
    # Hess_x h = -s (n l^T + l n^T)/r^2
    kh = -s / (r * r)
    Hh = ((2.0 * kh * n_n * l_n, kh * (n_n * l_e + l_n * n_e)), (kh * (n_n * l_e + l_n * n_e), 2.0 * kh * n_e * l_e))
    rr = 1.0 - rho
    vi = st.variance_info
    if vi == "full":
        m_n, m_e = rho * w_n, rho * w_e
        # J_m = rho (eta' l l^T + (eta/r) n n^T + tau' a a^T + tau Hess h) + rho (1 - rho) w w^T
        def jm(i: int, j: int) -> float:
            li = (l_n, l_e)
            ni = (n_n, n_e)
            ai = (a_n, a_e)
            wi = (w_n, w_e)
            H = eta_p * li[i] * li[j] + (eta / r) * ni[i] * ni[j] + tau_p * ai[i] * ai[j] + tau * Hh[i][j]
            return rho * H + rho * rr * wi[i] * wi[j]
        Jm = ((jm(0, 0), jm(0, 1)), (jm(1, 0), jm(1, 1)))
        rho_psi = -rho * rr * s * tau
        mpsi = (rho_psi * w_n + rho * (-s * tau_p) * a_n, rho_psi * w_e + rho * (-s * tau_p) * a_e)
    elif vi == "radial":
        m_n, m_e = rho * eta * l_n, rho * eta * l_e
        # J_m = rho (eta' l l^T + (eta/r) n n^T) + eta l (rho (1 - rho) w)^T
        base = ((eta_p * l_n * l_n + (eta / r) * n_n * n_n, eta_p * l_n * l_e + (eta / r) * n_n * n_e),
                (eta_p * l_e * l_n + (eta / r) * n_e * n_n, eta_p * l_e * l_e + (eta / r) * n_e * n_e))
        lv = (l_n, l_e)
        wv = (w_n, w_e)
        Jm = tuple(tuple(rho * base[i][j] + eta * lv[i] * rho * rr * wv[j] for j in range(2)) for i in range(2))  # type: ignore[assignment]
        rho_psi = -rho * rr * s * tau
        mpsi = (rho_psi * eta * l_n, rho_psi * eta * l_e)
    else:
        m_n = m_e = 0.0
        Jm = ((0.0, 0.0), (0.0, 0.0))
        mpsi = (0.0, 0.0)
    inv_s = 1.0 / sigma
    U = (inv_s * a_n * a_n + 0.5 * m_n * m_n, inv_s * a_n * a_e + 0.5 * m_n * m_e, inv_s * a_e * a_e + 0.5 * m_e * m_e)
    # theta = q_k: (ln sigma)_theta = -rho w_k ; a_theta = -Hess_x h e_k ; m_theta = -J_m e_k
    derivs = []
    for k in range(2):
        lns = -rho * (w_n if k == 0 else w_e)
        at = (-Hh[0][k], -Hh[1][k])
        mt = (-Jm[0][k], -Jm[1][k])
        derivs.append((lns, at, mt))
    derivs.append((-rho * s * tau, (0.0, 0.0), mpsi))
    return U, (a_n, a_e), (m_n, m_e), sigma, derivs, r


def sensor_terms(x_n: float, x_e: float, poses: list[tuple[float, float, float]], st: ObjectiveSettings) -> list:
    """Each pose's U_i and derivative pieces, for ``evaluate(..., terms=)``: a caller that
    changes one pose recomputes only that pose's terms."""
    return [_sensor_terms(x_n, x_e, q_n, q_e, psi, st) for q_n, q_e, psi in poses]


def evaluate(x_n: float, x_e: float, poses: list[tuple[float, float, float]], st: ObjectiveSettings,
             keep_clear: tuple[tuple[float, float], ...] = (), terms: list | None = None) -> ObjectiveResult:
    """ln J, the standoff cost and d(cost)/d(north, east, heading) of every pose (math.md 3.1).
    ``keep_clear``: further points the standoff term keeps the vehicles away from (where the
    source may also be, e.g. the mirror image while the array's side is unresolved).
    ``terms``: ``sensor_terms(x_n, x_e, poses, st)``, if the caller has them already."""
    p = 1.0 / (st.prior_std_m * st.prior_std_m)
    u11, u12, u22 = p, 0.0, p
    if terms is None:
        terms = sensor_terms(x_n, x_e, poses, st)
    for t in terms:
        U = t[0]
        u11 += U[0]
        u12 += U[1]
        u22 += U[2]
    det = u11 * u22 - u12 * u12
    if not det > 0.0:
        det = 1e-300
    # W = U^{-1}
    w11, w12, w22 = u22 / det, -u12 / det, u11 / det
    ln_j = -math.log(det)
    R = st.standoff_m
    standoff = 0.0
    circulation = 0.0
    cc = 0.25 * st.circulation_weight
    grads: list[tuple[float, float, float]] = []
    for (_U, a, m, sigma, derivs, r), (q_n, q_e, psi) in zip(terms, poses):
        aWa = a[0] * (w11 * a[0] + w12 * a[1]) + a[1] * (w12 * a[0] + w22 * a[1])
        Wa = (w11 * a[0] + w12 * a[1], w12 * a[0] + w22 * a[1])
        Wm = (w11 * m[0] + w12 * m[1], w12 * m[0] + w22 * m[1])
        g = []
        for lns, at, mt in derivs:
            # tr(U^-1 dU_i) = -(ln sigma)_theta/sigma a^T W a + (2/sigma) a_theta^T W a + m_theta^T W m
            tr = -lns / sigma * aWa + (2.0 / sigma) * (at[0] * Wa[0] + at[1] * Wa[1]) + (mt[0] * Wm[0] + mt[1] * Wm[1])
            g.append(-tr)
        for c_n, c_e in ((x_n, x_e), *keep_clear):
            rc = r if (c_n, c_e) == (x_n, x_e) else max(math.hypot(c_n - q_n, c_e - q_e), 1e-6)
            if rc < R:
                d = (R - rc) / R
                standoff += st.standoff_weight * d * d
                k = 2.0 * st.standoff_weight * d / R  # gradient 2 c_s (R - r)/R^2 * l, l from q to the centre
                g[0] += k * (c_n - q_n) / rc
                g[1] += k * (c_e - q_e) / rc
        if cc > 0.0:
            l_n, l_e = (x_n - q_n) / r, (x_e - q_e) / r
            gamma = math.atan2(l_e, l_n) - psi
            one_minus = 1.0 - math.sin(gamma)
            circulation += cc * one_minus * one_minus
            cg = 2.0 * cc * one_minus * math.cos(gamma)  # -d(cost)/d(gamma)
            # d gamma/d q = -n/r with n = [-l_E, l_N]; d gamma/d psi = -1
            g[0] += cg * (-l_e) / r
            g[1] += cg * l_n / r
            g[2] += cg
        grads.append((g[0], g[1], g[2]))
    shares = [w11 * t[0][0] + 2.0 * w12 * t[0][1] + w22 * t[0][2] for t in terms]
    return ObjectiveResult(ln_j, standoff, circulation, grads, shares)


def information(x_n: float, x_e: float, poses: list[tuple[float, float, float]], st: ObjectiveSettings,
                with_prior: bool = True) -> tuple[float, float, float]:
    """The summed information U as (u_NN, u_NE, u_EE): for bounds and tests."""
    p = 1.0 / (st.prior_std_m * st.prior_std_m) if with_prior else 0.0
    u = [p, 0.0, p]
    for q_n, q_e, psi in poses:
        U = _sensor_terms(x_n, x_e, q_n, q_e, psi, st)[0]
        u[0] += U[0]
        u[1] += U[1]
        u[2] += U[2]
    return u[0], u[1], u[2]
