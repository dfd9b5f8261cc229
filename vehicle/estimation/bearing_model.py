"""Bearing measurement model of a towed ULA and its state-dependent noise (math.md 2; paper eqs. 1-3).

Conventions (math.md 0): 2-vectors are [north, east]; ``Delta = x - q`` from the array
at ``q`` to the source at ``x``; ``l = Delta/r`` the line of sight; ``n = [-l_E, l_N]``.

* Ambiguous model (what a straight ULA measures): ``h = |wrap(beta - psi)| - pi/2``
  in [-pi/2, pi/2], 0 at broadside, -pi/2 at bow endfire (math.md 2.1).
* Signed model (side known): ``h = wrap(gamma - pi/2)``.
* ``grad_x h = s n / r`` with ``s = sign(sin gamma)`` (ambiguous) or +1 (signed);
  ``grad_q h = -grad_x h``; ``dh/dpsi = -s``.
* Noise variance (paper eq. 3 with a floor and a regularized endfire, math.md 2.4-2.5):
  ``sigma = sigma0 + kappa g c(h)``, ``c(h) = 1/(cos^2 h + eps)``, ``g`` the inverse SNR
  per element per snapshot: either measured (reported by the beamformer) or modelled
  from range, ``g(r) = rho(r) (1 + rho/M)``, ``rho(r) = rho_ref (r/r_ref)^2 exp(alpha_n (r - r_ref))``.

Everything is plain float arithmetic: it runs in the filter and the controller at every
step, where numpy on 2-vectors is several times slower than scalars.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from vehicle.geometry import wrap_pi

HALF_PI = 0.5 * math.pi
DB_TO_NEPER_POWER = math.log(10.0) / 10.0


@dataclass(frozen=True, slots=True)
class NoiseModel:
    """Parameters of ``sigma = sigma0 + kappa g(r) c(h)`` (math.md 2.3-2.5)."""

    sigma0_rad2: float = (1.0 * math.pi / 180.0) ** 2
    kappa_rad2: float = 1.206e-3 / 32.0  # 6/(K M (M^2-1) pi^2): M = 8, d = lambda/2, K = 32
    eps: float = 0.03
    snr_ref_db: float = 0.0  # SNR per element per snapshot at r_ref_m
    r_ref_m: float = 100.0
    absorption_db_per_m: float = 0.0
    elements: int = 8
    low_snr_correction: bool = True

    def rho(self, r_m: float) -> float:
        """Inverse SNR before the low-SNR correction, rho(r) (math.md 2.3)."""
        an = self.absorption_db_per_m * DB_TO_NEPER_POWER
        return 10.0 ** (-self.snr_ref_db / 10.0) * (r_m / self.r_ref_m) ** 2 * math.exp(an * (r_m - self.r_ref_m))

    def inverse_snr(self, r_m: float) -> tuple[float, float, float]:
        """``(g, eta, eta')`` at range r: g(r), eta = d ln g/dr, and d eta/dr (math.md 2.3)."""
        rho = self.rho(r_m)
        an = self.absorption_db_per_m * DB_TO_NEPER_POWER
        A = 2.0 / r_m + an
        if not self.low_snr_correction:
            return rho, A, -2.0 / (r_m * r_m)
        M = float(self.elements)
        q = 1.0 + rho / M
        B = (1.0 + 2.0 * rho / M) / q
        g = rho * q
        eta = A * B
        eta_p = -2.0 / (r_m * r_m) * B + A * A * rho / (M * q * q)
        return g, eta, eta_p

    def snr_db(self, r_m: float) -> float:
        """Modelled SNR per element, dB (the inverse of rho, without the low-SNR correction)."""
        return -10.0 * math.log10(self.rho(r_m))


class Geometry(NamedTuple):
    """Bearing geometry of one sensor. ``a_n, a_e`` = grad_x h."""

    h: float
    s: float
    r: float
    l_n: float
    l_e: float
    a_n: float
    a_e: float
    gamma: float


def geometry(x_n: float, x_e: float, q_n: float, q_e: float, psi: float, ambiguous: bool = True) -> Geometry:
    """h and grad_x h for a source at x seen from an array at q with heading psi (math.md 2.1)."""
    d_n = x_n - q_n
    d_e = x_e - q_e
    r = math.hypot(d_n, d_e)
    if r < 1e-6:
        r = 1e-6
    l_n = d_n / r
    l_e = d_e / r
    gamma = wrap_pi(math.atan2(d_e, d_n) - psi)
    if ambiguous:
        s = 1.0 if gamma >= 0.0 else -1.0
        h = abs(gamma) - HALF_PI
    else:
        s = 1.0
        h = wrap_pi(gamma - HALF_PI)
    return Geometry(h, s, r, l_n, l_e, -s * l_e / r, s * l_n / r, gamma)


def angular_factor(h: float, eps: float) -> tuple[float, float, float]:
    """``(c, tau, tau')``: c(h) = 1/(cos^2 h + eps), tau = d ln c/dh, tau' = d tau/dh (math.md 2.4)."""
    cos2 = math.cos(h) ** 2
    den = cos2 + eps
    s2 = math.sin(2.0 * h)
    tau = s2 / den
    tau_p = (2.0 * math.cos(2.0 * h) * den + s2 * s2) / (den * den)
    return 1.0 / den, tau, tau_p


def variance(model: NoiseModel, h: float, g: float) -> tuple[float, float, float, float]:
    """``(sigma, sigma_v, tau, tau')`` with sigma_v = kappa g c(h) the variable part (paper eq. 3)."""
    c, tau, tau_p = angular_factor(h, model.eps)
    sigma_v = model.kappa_rad2 * g * c
    return model.sigma0_rad2 + sigma_v, sigma_v, tau, tau_p


def simulate_inverse_snr(model: NoiseModel, r_m: float) -> float:
    """The inverse SNR the world uses to draw bearing noise at range r (same law as the filter's)."""
    return model.inverse_snr(r_m)[0]


def true_bearing_sigma(model: NoiseModel, geo: Geometry) -> float:
    """sigma at the true geometry with the range law, for the simulated sensor."""
    g = model.inverse_snr(geo.r)[0]
    return variance(model, geo.h, g)[0]
