"""The receding horizon's terminal tail: where each vehicle goes after the plan ends, so that
the estimation cost can see beyond the horizon (``rhc.tail_s``; ``vehicle.control.rhc_problem``).

A plan of H = 30 steps of 1 s cannot show why two vehicles circling a source in opposite
senses should not: their separation is right now, and a turn round at 6 deg/s takes the
whole horizon (it only costs, through the endfire headings). Beyond the horizon the two
senses differ: opposite senses sweep the separation through 0 and pi at ``2 v / r``
(about 2 deg/s at 68 m), one sense holds it. The tail is the terminal cost that tells them
apart: from the plan's last state each vehicle holds its range ``r``, its heading relative
to the line of sight ``beta = psi - phi`` and its last speed ``v`` about the (moving)
source, so that it goes round at ``Omega = v sin(beta) / r``:

    phi(t) = phi_H + Omega t,  p(t) = x(t) + r [cos phi(t), sin phi(t)],  psi(t) = phi(t) + beta

(NED, metres, heading clockwise from north; phi the vehicle's angular position about the
source). The poses at the tail's sample times enter the predicted information like the
plan's own (their U weighted by the sample's length); ``backprop`` carries the cost's
gradient at those poses back to the plan's last state and speed (chain rule, exact: the
tests check it against finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Arr = np.ndarray


@dataclass
class Tail:
    """Poses (N, K) and what ``backprop`` needs."""

    n: Arr
    e: Arr
    psi: Arr
    r: Arr  # (N,)
    dn: Arr  # (N,) terminal position minus the source's, north
    de: Arr
    beta: Arr  # (N,)
    v: Arr  # (N,)
    omega: Arr  # (N,) rad/s about the source
    phi: Arr  # (N, K)
    cos_phi: Arr  # (N, K)
    sin_phi: Arr
    t: Arr  # (K,) s after the plan's end


def extrapolate(n: Arr, e: Arr, psi: Arr, v: Arr, c_n: float, c_e: float, path_n: Arr, path_e: Arr,
                t: Arr) -> Tail:
    """From the terminal states (N,) and the last speeds (N,), the source at the plan's end
    (c_n, c_e) and at the tail's times ``t`` (path_n, path_e: (K,)): the tail's poses."""
    dn, de = n - c_n, e - c_e
    r = np.maximum(np.hypot(dn, de), 1e-6)
    phi0 = np.arctan2(de, dn)
    beta = psi - phi0
    omega = v * np.sin(beta) / r
    phi = phi0[:, None] + omega[:, None] * t[None, :]
    c, s = np.cos(phi), np.sin(phi)
    pn = path_n[None, :] + r[:, None] * c
    pe = path_e[None, :] + r[:, None] * s
    return Tail(pn, pe, phi + beta[:, None], r, dn, de, beta, v, omega, phi, c, s, t)


def backprop(tl: Tail, g_n: Arr, g_e: Arr, g_psi: Arr, g_r: Arr | float = 0.0) -> tuple[Arr, Arr, Arr, Arr]:
    """The gradient with respect to the tail's poses (N, K each), plus ``g_r`` (N,) with
    respect to the tail's range itself, as gradients with respect to the terminal north,
    east, heading and the last speed (N,) each."""
    c, s = tl.cos_phi, tl.sin_phi
    r = tl.r
    d_ph = r[:, None] * (-g_n * s + g_e * c) + g_psi  # dV/dphi(t)
    d_r = np.sum(g_n * c + g_e * s, axis=1) + g_r
    d_phi0 = np.sum(d_ph, axis=1)
    d_om = d_ph @ tl.t
    d_beta = np.sum(g_psi, axis=1) + d_om * tl.v * np.cos(tl.beta) / r
    d_r = d_r - d_om * tl.omega / r
    d_v = d_om * np.sin(tl.beta) / r
    d_phi = d_phi0 - d_beta  # beta = psi - phi0
    r2 = r * r
    return (d_r * tl.dn / r - d_phi * tl.de / r2, d_r * tl.de / r + d_phi * tl.dn / r2, d_beta, d_v)
