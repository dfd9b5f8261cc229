"""Fusing a teammate's source estimate into the own one (paper eq. 5, and consistent rules).

Every vehicle keeps fusing its teammates' estimates into its own, and they into theirs, so
after the first exchange the estimates share information: their cross-correlation is
unknown and not zero. The rules (``tracker.fusion``):

* ``ci`` (default): covariance intersection (Julier and Uhlmann 1997). In information form,
  for the own estimate ``(x, P)`` of the n-state and a teammate's ``(y, R)`` of its first
  m <= n components (``H = [I_m 0]``: a teammate without velocity gives the position only),

      P_f^-1     = w P^-1 + (1 - w) H^T R^-1 H
      P_f^-1 x_f = w P^-1 x + (1 - w) H^T R^-1 y,       w in [0, 1],

  which is consistent (``P_f`` bounds the true error covariance) for EVERY cross-covariance
  between the two errors. ``w`` minimizes ``det P_f`` (default) or ``tr P_f``: both are
  convex in ``w`` (``-ln det`` and ``tr`` of the inverse of a matrix affine in ``w``), so
  the minimum is where the derivative crosses zero, found by ``scipy.optimize.brentq``
  (closed form for ``det`` with two full 2x2 estimates: ``det`` of a 2x2 matrix affine in
  ``w`` is a quadratic in ``w``), or at an end of [0, 1]. With P = I and R = 25 I the own
  estimate already dominates in every direction, ``w = 1`` and the estimate does not move.
* ``paper``: eq. 5 as printed, the plain mean of the estimates; P is left as it is.
* ``information``: the information sum (``w = 1`` on both terms), optimal for independent
  estimates only; with correlated ones it counts shared information twice and becomes
  overconfident. Kept for comparison (``cotrack benchmark estimator``).

Units: metres and m/s as in the state; covariances as lists of lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from vehicle.estimation import smallmat as sm
from vehicle.estimation.source_model import SourceModel

Rule = Literal["ci", "paper", "information"]
Criterion = Literal["det", "trace"]
RULES: tuple[Rule, ...] = ("ci", "paper", "information")
Array = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TeammateEstimate:
    """A teammate's estimate as its packet carries it: ``x`` the position (north_m, east_m),
    followed by its velocity (m/s) when the sender's model has one; ``P`` the 2x2 position
    covariance, m^2; ``stamp_s`` the own mission time it refers to (None: now)."""

    sender: int
    x: list[float]
    P: list[list[float]]
    side_resolved: bool
    stamp_s: float | None = None


def align(est: TeammateEstimate, source: SourceModel, now_s: float | None,
          own_P: list[list[float]] | None = None) -> TeammateEstimate:
    """The teammate's estimate moved to ``now_s`` with the source model (the time alignment
    of eq. 5): the position on by its velocity when it has one; the covariance grown by
    the model's process noise and, with a velocity, by ``dt^2`` times the velocity
    covariance, which the packet does not carry: the own one (``own_P[2:4, 2:4]``) stands in."""
    dt = 0.0 if est.stamp_s is None or now_s is None else max(0.0, now_s - est.stamp_s)
    if dt == 0.0:
        return est
    x = list(est.x)
    grow = source.position_noise_m2(dt)
    P = [[est.P[0][0] + grow, est.P[0][1]], [est.P[1][0], est.P[1][1] + grow]]
    if len(x) >= 4:
        x[0] += dt * x[2]
        x[1] += dt * x[3]
        if own_P is not None and len(own_P) >= 4:
            for i in range(2):
                for j in range(2):
                    P[i][j] += dt * dt * own_P[2 + i][2 + j]
    return TeammateEstimate(est.sender, x, P, est.side_resolved, now_s)


@dataclass(frozen=True, slots=True)
class Fused:
    x: list[float]
    P: list[list[float]]
    omega: float  # weight of the own estimate (CI); 1.0 for the information sum, nan for the mean


def _spd_inverse(P: Array) -> Array:
    """Inverse of a symmetric positive definite matrix by Cholesky (raises LinAlgError if not PD)."""
    L = np.linalg.cholesky(0.5 * (P + P.T))
    Li = np.linalg.inv(L)
    return Li.T @ Li


def _embed(R_inv: Array, y: Array, n: int) -> tuple[Array, Array]:
    """H^T R^-1 H and H^T R^-1 y for H = [I_m 0] (m = len(y))."""
    m = len(y)
    Yb = np.zeros((n, n))
    Yb[:m, :m] = R_inv
    ib = np.zeros(n)
    ib[:m] = R_inv @ y
    return Yb, ib


def _result(Y: Array, i_vec: Array, omega: float) -> Fused:
    P = _spd_inverse(Y)
    P = 0.5 * (P + P.T)
    return Fused([float(v) for v in P @ i_vec], [[float(v) for v in row] for row in P], omega)


def optimal_omega(Ya: Array, Yb: Array, criterion: Criterion = "det") -> float:
    """The CI weight in [0, 1] minimizing det or trace of ``(w Ya + (1 - w) Yb)^-1``."""
    D = Ya - Yb
    n = Ya.shape[0]
    if criterion == "det" and n == 2 and np.linalg.matrix_rank(Yb) == 2:
        # det(Yb + w D) = c0 + c1 w + c2 w^2: maximize on [0, 1]
        c1 = Yb[0, 0] * D[1, 1] + Yb[1, 1] * D[0, 0] - 2.0 * Yb[0, 1] * D[0, 1]
        c2 = D[0, 0] * D[1, 1] - D[0, 1] ** 2
        cands = [0.0, 1.0]
        if c2 < 0.0:
            cands.append(min(1.0, max(0.0, -c1 / (2.0 * c2))))
        return max(cands, key=lambda w: c1 * w + c2 * w * w)

    def slope(w: float) -> float:
        """d/dw of the criterion's objective, increasing in w (convex objective)."""
        M_inv = _spd_inverse(w * Ya + (1.0 - w) * Yb)
        if criterion == "det":  # objective -ln det(M): derivative -tr(M^-1 D)
            return -float(np.trace(M_inv @ D))
        return -float(np.trace(M_inv @ D @ M_inv))  # objective tr(M^-1)

    if slope(1.0) <= 0.0:
        return 1.0
    lo = 0.0
    try:
        s_lo = slope(lo)
    except np.linalg.LinAlgError:  # Yb singular (a partial estimate): the optimum is inside (0, 1]
        lo, s_lo = 1e-9, -math.inf
        try:
            s_lo = slope(lo)
        except np.linalg.LinAlgError:
            s_lo = -math.inf
    if s_lo >= 0.0:
        return lo
    from scipy.optimize import brentq  # imported on first use: start-up stays light

    return float(brentq(slope, lo, 1.0, xtol=1e-12, rtol=1e-10, maxiter=200))


def covariance_intersection(x: list[float], P: list[list[float]], y: list[float], R: list[list[float]],
                            criterion: Criterion = "det") -> Fused:
    """CI of the own ``(x, P)`` (n-state) with a teammate's ``(y, R)`` of the first m components.
    Raises ``numpy.linalg.LinAlgError`` if P or R is not positive definite."""
    n = len(x)
    xa, Pa = np.asarray(x, float), np.asarray(P, float)
    Ya = _spd_inverse(Pa)
    Yb, ib = _embed(_spd_inverse(np.asarray(R, float)), np.asarray(y, float), n)
    w = optimal_omega(Ya, Yb, criterion)
    return _result(w * Ya + (1.0 - w) * Yb, w * (Ya @ xa) + (1.0 - w) * ib, w)


def information_sum(x: list[float], P: list[list[float]], y: list[float], R: list[list[float]]) -> Fused:
    """``P_f^-1 = P^-1 + H^T R^-1 H`` (independent estimates only: double counts otherwise)."""
    xa = np.asarray(x, float)
    Ya = _spd_inverse(np.asarray(P, float))
    Yb, ib = _embed(_spd_inverse(np.asarray(R, float)), np.asarray(y, float), len(x))
    return _result(Ya + Yb, Ya @ xa + ib, 1.0)


def mean(x: list[float], P: list[list[float]], ys: list[list[float]]) -> Fused:
    """Paper eq. 5: each component is the mean over the estimates that carry it; P unchanged."""
    out = []
    for i, xi in enumerate(x):
        vals = [xi] + [y[i] for y in ys if len(y) > i]
        out.append(sum(vals) / len(vals))
    return Fused(out, [list(row) for row in P], math.nan)


def distance(x: list[float], P: list[list[float]], est: TeammateEstimate) -> float:
    """Mahalanobis distance between the positions of an own estimate and a teammate's (the gate)."""
    return position_distance(x, P, est.x, est.P)


def position_distance(xa: list[float], Pa: list[list[float]], xb: list[float], Pb: list[list[float]]) -> float:
    """Mahalanobis distance between two position estimates, under the sum of their covariances."""
    d = [xb[0] - xa[0], xb[1] - xa[1]]
    S = [[Pa[0][0] + Pb[0][0], Pa[0][1] + Pb[0][1]], [Pa[1][0] + Pb[1][0], Pa[1][1] + Pb[1][1]]]
    L = sm.cholesky(sm.repair_spd(S))
    if L is None:
        return math.inf
    y = sm.chol_solve(L, d)
    return math.sqrt(max(0.0, d[0] * y[0] + d[1] * y[1]))


def combine(rule: Rule, x: list[float], P: list[list[float]], used: list[TeammateEstimate],
            criterion: Criterion = "det") -> tuple[list[float], list[list[float]]]:
    """The own estimate with every (gated, aligned) teammate estimate by ``rule``: the mean of
    all at once, or CI / the information sum one teammate at a time (each CI step is
    consistent whatever the correlation), on the position (module docstring)."""
    if rule == "paper":
        f = mean(x, P, [e.x for e in used])
        return f.x, f.P
    for est in used:
        try:
            if rule == "ci":
                f = covariance_intersection(x, P, est.x[:2], est.P, criterion)
            else:
                f = information_sum(x, P, est.x[:2], est.P)
        except np.linalg.LinAlgError:
            continue  # a covariance that is not positive definite (cannot come from a packet): skip it
        x, P = f.x, f.P
    return x, P


def adopted(x: list[float], P: list[list[float]], est: TeammateEstimate) -> tuple[list[float], list[list[float]]]:
    """Re-acquisition: the teammate's position with twice its covariance, its velocity if it
    sent one (else the own), the own velocity covariance, no position-velocity correlation."""
    n = len(x)
    m = min(n, len(est.x))
    x_new = list(est.x[:m]) + x[m:]
    P_new = [[(2.0 * est.P[i][j] if i < 2 and j < 2 else P[i][j] if i >= 2 and j >= 2 else 0.0)
              for j in range(n)] for i in range(n)]
    return x_new, P_new
