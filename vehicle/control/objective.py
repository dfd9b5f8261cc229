"""The team objective ``ln J = -ln det U`` (paper eq. 9), its analytic gradient (math.md 3.1)
and its heading curvature, kept as a sum so that one vehicle's terms cost O(1).

``U = P_prior^-1 + sum_i U_i`` is the Fisher information about the source position from one
bearing of every sensor, ``U_i = a a^T/sigma + 1/2 m m^T`` with ``a = grad_x h`` and the
variance-information vector ``m`` chosen by ``variance_info`` (math.md 3.3):

* ``full``: ``m = grad_x ln sigma`` (the paper's U, eq. 4e); its angular part is fictitious;
* ``radial`` (default): only the range part of ``grad ln sigma`` is kept, ``m = rho eta l``;
* ``none``: ``m = 0``.

``rho = sigma_v/sigma`` accounts for the floor ``sigma0`` in ``sigma = sigma0 + sigma_v``.

:class:`Information` holds every sensor's terms and the sum; ``W = U^-1`` is computed once,
then each vehicle's gradient ``d ln J/d theta = -tr(W dU_i/d theta)`` and heading curvature

    d2 ln J/dpsi2 = -tr(W U_i,psipsi) + tr(W U_i,psi W U_i,psi)

are O(1) each (``U_i,psi`` and ``U_i,psipsi`` analytic: ``psi`` enters through ``h`` only,
``dh/dpsi = -s``). A caller that changes one pose swaps that sensor's terms in O(1)
(:meth:`Information.replaced`).

J alone pulls the vehicles onto the source (math.md 3.2), so the cost also has a standoff
term ``c_s max(0, (R - r)/R)^2`` per vehicle and per place the source may be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from vehicle.estimation.bearing_model import NoiseModel, angular_factor, geometry

VarianceInfo = Literal["full", "radial", "none"]
Vec = tuple[float, float]


@dataclass(frozen=True, slots=True)
class ObjectiveSettings:
    noise: NoiseModel = NoiseModel()
    variance_info: VarianceInfo = "radial"
    prior_std_m: float = 50.0
    standoff_m: float = 50.0
    standoff_weight: float = 20.0


class SensorTerms(NamedTuple):
    """One sensor's information ``U`` (u_NN, u_NE, u_EE) and the pieces of its derivatives."""

    U: tuple[float, float, float]
    a: Vec
    m: Vec
    sigma: float
    derivs: tuple[tuple[float, Vec, Vec], ...]  # theta = q_n, q_e, psi: ((ln sigma)_theta, a_theta, m_theta)
    r: float
    inv_s_psi: float  # (1/sigma)_psi
    inv_s_psipsi: float  # (1/sigma)_psipsi
    m_psipsi: Vec


def _tau_pp(h: float, eps: float) -> float:
    """d2 tau/dh2 for tau = -D'/D, D = cos^2 h + eps (math.md 2.4)."""
    D = math.cos(h) ** 2 + eps
    D1 = -math.sin(2.0 * h)
    D2 = -2.0 * math.cos(2.0 * h)
    D3 = 4.0 * math.sin(2.0 * h)
    return -D3 / D + 3.0 * D1 * D2 / (D * D) - 2.0 * D1 ** 3 / (D * D * D)


def one_sensor(x_n: float, x_e: float, q_n: float, q_e: float, psi: float, st: ObjectiveSettings) -> SensorTerms:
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
    inv_s = 1.0 / sigma
    # heading: sigma_psi = -s sigma_v tau, sigma_psipsi = sigma_v (tau^2 + tau')
    s_psi = -s * sigma_v * tau
    s_pp = sigma_v * (tau * tau + tau_p)
    inv_s_psi = -s_psi * inv_s * inv_s
    inv_s_pp = -s_pp * inv_s * inv_s + 2.0 * s_psi * s_psi * inv_s ** 3
    sig0 = nm.sigma0_rad2
    rho_psi = sig0 * s_psi * inv_s * inv_s
    rho_pp = sig0 * (s_pp * inv_s * inv_s - 2.0 * s_psi * s_psi * inv_s ** 3)
    # w = grad_x ln sigma_v = eta l + tau a
    w_n = eta * l_n + tau * a_n
    w_e = eta * l_e + tau * a_e
    # Hess_x h = -s (n l^T + l n^T)/r^2
    kh = -s / (r * r)
    h00 = 2.0 * kh * n_n * l_n
    h01 = kh * (n_n * l_e + l_n * n_e)
    h11 = 2.0 * kh * n_e * l_e
    rr = 1.0 - rho
    vi = st.variance_info
    ln_, le_, nn_, ne_ = l_n, l_e, n_n, n_e
    if vi == "full":
        m_n, m_e = rho * w_n, rho * w_e
        # J_m = rho (eta' l l^T + (eta/r) n n^T + tau' a a^T + tau Hess h) + rho (1 - rho) w w^T
        er = eta / r

        def jm(li: float, lj: float, ni: float, nj: float, ai: float, aj: float, hij: float,
               wi: float, wj: float) -> float:
            return rho * (eta_p * li * lj + er * ni * nj + tau_p * ai * aj + tau * hij) + rho * rr * wi * wj

        J00 = jm(ln_, ln_, nn_, nn_, a_n, a_n, h00, w_n, w_n)
        J01 = jm(ln_, le_, nn_, ne_, a_n, a_e, h01, w_n, w_e)
        J10 = jm(le_, ln_, ne_, nn_, a_e, a_n, h01, w_e, w_n)
        J11 = jm(le_, le_, ne_, ne_, a_e, a_e, h11, w_e, w_e)
        # m = rho w, w_psi = -s tau' a: m_psi = rho_psi w - s rho tau' a, and m_psipsi
        m_psi = (rho_psi * w_n - s * rho * tau_p * a_n, rho_psi * w_e - s * rho * tau_p * a_e)
        tpp = _tau_pp(geo.h, nm.eps)
        k_a = -2.0 * s * rho_psi * tau_p + rho * tpp
        m_pp = (rho_pp * w_n + k_a * a_n, rho_pp * w_e + k_a * a_e)
    elif vi == "radial":
        m_n, m_e = rho * eta * l_n, rho * eta * l_e
        # J_m = rho (eta' l l^T + (eta/r) n n^T) + eta l (rho (1 - rho) w)^T
        er = eta / r
        k = eta * rho * rr
        J00 = rho * (eta_p * ln_ * ln_ + er * nn_ * nn_) + k * ln_ * w_n
        J01 = rho * (eta_p * ln_ * le_ + er * nn_ * ne_) + k * ln_ * w_e
        J10 = rho * (eta_p * le_ * ln_ + er * ne_ * nn_) + k * le_ * w_n
        J11 = rho * (eta_p * le_ * le_ + er * ne_ * ne_) + k * le_ * w_e
        m_psi = (rho_psi * eta * l_n, rho_psi * eta * l_e)
        m_pp = (rho_pp * eta * l_n, rho_pp * eta * l_e)
    else:
        m_n = m_e = 0.0
        J00 = J01 = J10 = J11 = 0.0
        m_psi = m_pp = (0.0, 0.0)
    U = (inv_s * a_n * a_n + 0.5 * m_n * m_n, inv_s * a_n * a_e + 0.5 * m_n * m_e,
         inv_s * a_e * a_e + 0.5 * m_e * m_e)
    # theta = q_k: (ln sigma)_theta = -rho w_k ; a_theta = -Hess_x h e_k ; m_theta = -J_m e_k
    derivs = ((-rho * w_n, (-h00, -h01), (-J00, -J10)),
              (-rho * w_e, (-h01, -h11), (-J01, -J11)),
              (-rho * s * tau, (0.0, 0.0), m_psi))
    return SensorTerms(U, (a_n, a_e), (m_n, m_e), sigma, derivs, r, inv_s_psi, inv_s_pp, m_pp)


def sensor_terms(x_n: float, x_e: float, poses: list[tuple[float, float, float]],
                 st: ObjectiveSettings) -> list[SensorTerms]:
    """Each pose's terms: a caller that changes one pose recomputes only that pose's."""
    return [one_sensor(x_n, x_e, q_n, q_e, psi, st) for q_n, q_e, psi in poses]


class Information:
    """``U = prior + sum_i U_i`` and ``W = U^-1``; per-sensor gradient and curvature in O(1)."""

    __slots__ = ("det", "ln_j", "prior", "terms", "u11", "u12", "u22", "w11", "w12", "w22")

    def __init__(self, terms: list[SensorTerms], prior_std_m: float,
                 sums: tuple[float, float, float] | None = None) -> None:
        self.terms = terms
        self.prior = 1.0 / (prior_std_m * prior_std_m)
        if sums is None:
            u11, u12, u22 = self.prior, 0.0, self.prior
            for t in terms:
                U = t.U
                u11 += U[0]
                u12 += U[1]
                u22 += U[2]
        else:
            u11, u12, u22 = sums
        self.u11, self.u12, self.u22 = u11, u12, u22
        det = u11 * u22 - u12 * u12
        if not det > 0.0:
            det = 1e-300
        self.det = det
        self.w11, self.w12, self.w22 = u22 / det, -u12 / det, u11 / det
        self.ln_j = -math.log(det)

    def replaced(self, i: int, t: SensorTerms) -> Information:
        """The same sum with sensor ``i``'s terms swapped for ``t`` (O(1))."""
        old = self.terms[i].U
        terms = list(self.terms)
        terms[i] = t
        sums = (self.u11 - old[0] + t.U[0], self.u12 - old[1] + t.U[1], self.u22 - old[2] + t.U[2])
        out = Information.__new__(Information)
        Information.__init__(out, terms, 1.0, sums)
        out.prior = self.prior
        return out

    def _wv(self, v: Vec) -> Vec:
        return (self.w11 * v[0] + self.w12 * v[1], self.w12 * v[0] + self.w22 * v[1])

    def grad(self, t: SensorTerms) -> tuple[float, float, float]:
        """d ln J/d(q_n, q_e, psi) of the sensor with terms ``t`` (math.md 3.1, cheap form):
        tr(W dU_i) = -(ln sigma)_theta/sigma a^T W a + (2/sigma) a_theta^T W a + m_theta^T W m."""
        a, m, sigma = t.a, t.m, t.sigma
        Wa = self._wv(a)
        Wm = self._wv(m)
        aWa = a[0] * Wa[0] + a[1] * Wa[1]
        out = []
        for lns, at, mt in t.derivs:
            tr = -lns / sigma * aWa + (2.0 / sigma) * (at[0] * Wa[0] + at[1] * Wa[1]) + mt[0] * Wm[0] + mt[1] * Wm[1]
            out.append(-tr)
        return out[0], out[1], out[2]

    def heading_curvature(self, t: SensorTerms) -> float:
        """d2 ln J/dpsi2 of the sensor with terms ``t``: -tr(W U_pp) + tr((W U_p)^2)."""
        a, m = t.a, t.m
        mp = t.derivs[2][2]
        mpp = t.m_psipsi
        isp, ispp = t.inv_s_psi, t.inv_s_psipsi
        # U_p = isp a a^T + 1/2 (mp m^T + m mp^T); U_pp = ispp a a^T + 1/2 (mpp m^T + 2 mp mp^T + m mpp^T)
        Up = (isp * a[0] * a[0] + mp[0] * m[0], isp * a[0] * a[1] + 0.5 * (mp[0] * m[1] + m[0] * mp[1]),
              isp * a[1] * a[1] + mp[1] * m[1])
        Upp = (ispp * a[0] * a[0] + mpp[0] * m[0] + mp[0] * mp[0],
               ispp * a[0] * a[1] + 0.5 * (mpp[0] * m[1] + m[0] * mpp[1]) + mp[0] * mp[1],
               ispp * a[1] * a[1] + mpp[1] * m[1] + mp[1] * mp[1])
        w11, w12, w22 = self.w11, self.w12, self.w22
        tr_pp = w11 * Upp[0] + 2.0 * w12 * Upp[1] + w22 * Upp[2]
        # M = W U_p (2x2), tr(M M)
        m00 = w11 * Up[0] + w12 * Up[1]
        m01 = w11 * Up[1] + w12 * Up[2]
        m10 = w12 * Up[0] + w22 * Up[1]
        m11 = w12 * Up[1] + w22 * Up[2]
        return -tr_pp + m00 * m00 + 2.0 * m01 * m10 + m11 * m11

    def share(self, t: SensorTerms) -> float:
        """tr(U^-1 U_i): the sensor's share of the information (the shares sum to < 2)."""
        U = t.U
        return self.w11 * U[0] + 2.0 * self.w12 * U[1] + self.w22 * U[2]


def standoff(q_n: float, q_e: float, c_n: float, c_e: float, radius_m: float,
             weight: float) -> tuple[float, float, float]:
    """``c_s max(0, (R - r)/R)^2`` around the point c, and its gradient in (q_n, q_e)."""
    rc = max(math.hypot(c_n - q_n, c_e - q_e), 1e-6)
    if rc >= radius_m or radius_m <= 0.0:
        return 0.0, 0.0, 0.0
    d = (radius_m - rc) / radius_m
    k = 2.0 * weight * d / radius_m  # gradient 2 c_s (R - r)/R^2 * l, l from q to the centre
    return weight * d * d, k * (c_n - q_n) / rc, k * (c_e - q_e) / rc


@dataclass(frozen=True, slots=True)
class ObjectiveResult:
    ln_j: float
    standoff_cost: float
    grads: list[tuple[float, float, float]]  # per vehicle: d(cost)/d(north, east, heading)
    shares: list[float]  # per vehicle: tr(U^-1 U_i), its share of the information

    @property
    def cost(self) -> float:
        return self.ln_j + self.standoff_cost


def evaluate(x_n: float, x_e: float, poses: list[tuple[float, float, float]], st: ObjectiveSettings,
             keep_clear: tuple[tuple[float, float], ...] = (),
             terms: list[SensorTerms] | None = None) -> ObjectiveResult:
    """ln J, the standoff cost and d(cost)/d(north, east, heading) of every pose (math.md 3.1).
    ``keep_clear``: further points the standoff term keeps the vehicles away from (where the
    source may also be, e.g. the mirror image while the array's side is unresolved)."""
    info = Information(terms if terms is not None else sensor_terms(x_n, x_e, poses, st), st.prior_std_m)
    total = 0.0
    grads = []
    for t, (q_n, q_e, _psi) in zip(info.terms, poses):
        g_n, g_e, g_psi = info.grad(t)
        for c_n, c_e in ((x_n, x_e), *keep_clear):
            c, d_n, d_e = standoff(q_n, q_e, c_n, c_e, st.standoff_m, st.standoff_weight)
            total += c
            g_n += d_n
            g_e += d_e
        grads.append((g_n, g_e, g_psi))
    return ObjectiveResult(info.ln_j, total, grads, [info.share(t) for t in info.terms])


def information(x_n: float, x_e: float, poses: list[tuple[float, float, float]], st: ObjectiveSettings,
                with_prior: bool = True) -> tuple[float, float, float]:
    """The summed information U as (u_NN, u_NE, u_EE): for bounds and tests."""
    p = 1.0 / (st.prior_std_m * st.prior_std_m) if with_prior else 0.0
    u = [p, 0.0, p]
    for q_n, q_e, psi in poses:
        U = one_sensor(x_n, x_e, q_n, q_e, psi, st).U
        u[0] += U[0]
        u[1] += U[1]
        u[2] += U[2]
    return u[0], u[1], u[2]
