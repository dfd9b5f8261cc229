"""The navigation filter's algebra, free of the bus: an extended Kalman filter on

    x = (north_m, east_m, current_north_mps, current_east_mps, sound_speed_mps)

in the local NED frame. Why an EKF: the motion is linear in x (dead reckoning adds a known
water-relative displacement and ``dt`` times the current), a GPS fix is linear, and the one
nonlinear measurement, a range, is smooth and nearly linear over the metres of uncertainty
it is applied at (range >> position std); the Jacobian is exact and cheap, a 5-state
filter at 2 Hz costs nothing, and the covariance it keeps is what the control's standoff
margin needs. A particle filter would buy robustness to multimodal fixes we do not have
(the gates below keep outliers out).

Prediction over ``dt`` with the water-relative displacement ``d`` (its covariance ``Q_d``):

    p += d + dt * c,   P = F P F^T + Q,   F = [[I, dt I, 0], [0, I, 0], [0, 0, 1]],

with the current a random walk of intensity ``q_c`` ((m/s)^2/s; the white-noise-acceleration
blocks ``q_c [[dt^3/3, dt^2/2], [dt^2/2, dt]]``) and the sound speed one of ``q_s``.

A measurement taken at an earlier time ``t_m`` (a GPS fix, a range at its time of arrival)
is placed there through the own dead reckoning since: ``p(t_m) = p - D - lag * c`` with
``D`` the water-relative displacement from ``t_m`` to the state time and ``lag`` that
interval, so its Jacobian on the current is ``-lag`` times the one on the position; the
noise of ``D`` is added to the measurement noise.

Updates are in Joseph form (valid for any gain). A frozen sound speed (``sound_speed:
fixed``) has zero variance, so no update ever moves it; its uncertainty then enters each
range's noise instead. :func:`split_ci_update` is the update for a measurement whose error
may be correlated with the own state in an unknown way (a range to a submerged teammate):
split covariance intersection (Julier and Uhlmann 2001; Li and Nashashibi 2013), with
the own covariance treated as fully dependent and the measurement's noise split into an
independent part (timing) and a dependent one (the sender's position):

    P_1 = P / w,   R_2 = R_ind + R_dep / (1 - w),   w in (0, 1) minimizing trace(P_post[pos]),

then the Kalman update of (x, P_1) with R_2. It is consistent whatever the correlation, and
never worse than no update (w -> 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle.navigation.bounded_min import minimize_bounded

N, E, CN, CE, CS = range(5)
DIM = 5
POS = slice(0, 2)
CUR = slice(2, 4)
_I = np.eye(DIM)


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """``nis``: the normalized innovation squared (against the independent-noise S), ``applied``
    whether the state changed, ``weight`` the split-CI weight w (1: a plain update)."""

    nis: float
    applied: bool
    weight: float = 1.0


class NavEkf:
    """State ``x`` (5,) and covariance ``P`` (5, 5), numpy float arrays."""

    def __init__(self, x0: np.ndarray, P0: np.ndarray) -> None:
        self.x = np.array(x0, dtype=float)
        self.P = np.array(P0, dtype=float)
        if self.x.shape != (DIM,) or self.P.shape != (DIM, DIM):
            raise ValueError(f"state must be ({DIM},) and covariance ({DIM}, {DIM}), "
                             f"got {self.x.shape}, {self.P.shape}")
        self._cached_key: tuple[float, float, float] | None = None
        self._F, self._Qc = _I, np.zeros((DIM, DIM))

    # ------------------------------------------------------------------ prediction
    def predict(self, dt: float, d_water: tuple[float, float], q_water: np.ndarray, q_current: float,
                q_sound_speed: float = 0.0) -> None:
        """Advance by ``dt`` s with the water-relative displacement ``d_water`` (m, N/E) whose
        covariance is ``q_water`` (2x2, m^2), current random-walk intensity ``q_current``
        ((m/s)^2/s) and sound-speed random-walk intensity ``q_sound_speed`` ((m/s)^2/s)."""
        x = self.x
        x[N] += d_water[0] + dt * x[CN]
        x[E] += d_water[1] + dt * x[CE]
        key = (dt, q_current, q_sound_speed if self.P[CS, CS] > 0.0 else 0.0)
        if key != self._cached_key:
            self._cached_key = key
            self._F, self._Qc = _transition(*key)
        F = self._F
        P = F @ self.P @ F.T + self._Qc
        P[POS, POS] += q_water
        self.P = P

    # ------------------------------------------------------------------ updates
    def innovation_variance(self, H: np.ndarray, R: np.ndarray) -> np.ndarray:
        return H @ self.P @ H.T + R

    def nis(self, nu: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        S = self.innovation_variance(H, R)
        return float(nu @ np.linalg.solve(S, nu))

    def update(self, nu: np.ndarray, H: np.ndarray, R: np.ndarray) -> UpdateResult:
        """The Kalman update for innovation ``nu`` (m,), Jacobian ``H`` (m, 5), noise ``R`` (m, m)."""
        nis = self.nis(nu, H, R)
        self.x, self.P = _kalman(self.x, self.P, nu, H, R)
        return UpdateResult(nis, True)

    def split_ci_update(self, nu: float, h: np.ndarray, r_ind: float, r_dep: float) -> UpdateResult:
        """A scalar measurement (innovation ``nu``, Jacobian row ``h``) whose noise is ``r_ind``
        (independent of the own state) plus ``r_dep`` (of unknown correlation with it)."""
        H = h.reshape(1, DIM)
        nis = self.nis(np.array([nu]), H, np.array([[r_ind + r_dep]]))
        if r_dep <= 0.0:
            self.x, self.P = _kalman(self.x, self.P, np.array([nu]), H, np.array([[r_ind]]))
            return UpdateResult(nis, True)
        w = split_ci_weight(self.P, h, r_ind, r_dep)
        if w >= 1.0:
            return UpdateResult(nis, False, 1.0)
        R2 = np.array([[r_ind + r_dep / (1.0 - w)]])
        self.x, self.P = _kalman(self.x, self.P / w, np.array([nu]), H, R2)
        return UpdateResult(nis, True, w)

    # ------------------------------------------------------------------ views
    def pos_cov(self) -> tuple[float, float, float]:
        P = self.P
        return float(P[N, N]), float(P[N, E]), float(P[E, E])

    def pos_std_major_m(self) -> float:
        return major_std(*self.pos_cov())

    def current_std_major_mps(self) -> float:
        P = self.P
        return major_std(float(P[CN, CN]), float(P[CN, CE]), float(P[CE, CE]))

    def finite(self) -> bool:
        return bool(np.isfinite(self.x).all() and np.isfinite(self.P).all())


def _transition(dt: float, q_current: float, q_sound_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """F and the process noise of the current and sound-speed random walks over ``dt``."""
    F = _I.copy()
    F[N, CN] = F[E, CE] = dt
    Q = np.zeros((DIM, DIM))
    for p, c in ((N, CN), (E, CE)):
        Q[p, p] = q_current * dt**3 / 3.0
        Q[p, c] = Q[c, p] = q_current * dt**2 / 2.0
        Q[c, c] = q_current * dt
    Q[CS, CS] = q_sound_speed * dt
    return F, Q


def _kalman(x: np.ndarray, P: np.ndarray, nu: np.ndarray, H: np.ndarray,
            R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P H^T S^-1 (S, P symmetric)
    A = _I - K @ H
    P_new = A @ P @ A.T + K @ R @ K.T
    return x + K @ nu, 0.5 * (P_new + P_new.T)


def split_ci_trace(w: float, P: np.ndarray, h: np.ndarray, r_ind: float, r_dep: float) -> float:
    """trace of the position block of the split-CI posterior for weight ``w`` in (0, 1)."""
    ph = P @ h
    s = float(h @ ph) / w + r_ind + r_dep / (1.0 - w)
    return float(np.trace(P[POS, POS])) / w - float(ph[POS] @ ph[POS]) / (w * w * s)


def split_ci_weight(P: np.ndarray, h: np.ndarray, r_ind: float, r_dep: float) -> float:
    """The weight w in (0, 1) that minimizes :func:`split_ci_trace` (1.0: no update helps)."""
    # the terms of split_ci_trace that do not depend on w, computed once (the same floats, so the
    # same trace to the bit): the minimizer's thirty evaluations are then plain-float arithmetic
    ph = P @ h
    hph, tr, pp = float(h @ ph), float(np.trace(P[POS, POS])), float(ph[POS] @ ph[POS])

    def trace(w: float) -> float:
        return tr / w - pp / (w * w * (hph / w + r_ind + r_dep / (1.0 - w)))

    w = float(minimize_bounded(trace, 1e-4, 1.0 - 1e-6, xatol=1e-5)[0])
    if not math.isfinite(w) or trace(w) >= tr:
        return 1.0
    return w


def major_std(var_a: float, cov: float, var_b: float) -> float:
    """Standard deviation along the major axis of a 2x2 covariance."""
    half_sum = 0.5 * (var_a + var_b)
    return math.sqrt(max(0.0, half_sum + math.sqrt(0.25 * (var_a - var_b) ** 2 + cov * cov)))


def past_position_jacobian(lag_s: float) -> np.ndarray:
    """d p(t_m) / d x for a measurement ``lag_s`` before the state time (2, 5)."""
    H = np.zeros((2, DIM))
    H[0, N] = H[1, E] = 1.0
    H[0, CN] = H[1, CE] = -lag_s
    return H


def range_model(x: np.ndarray, d_lag: tuple[float, float], lag_s: float, sender_n: float, sender_e: float,
                nominal_sound_speed_mps: float) -> tuple[float, np.ndarray]:
    """The predicted range and its Jacobian (5,) for an OWTT measured at ``lag_s`` before the
    state time, from a sender at (``sender_n``, ``sender_e``) when it sent.

    The measurement is ``z = c_nom * owtt`` (the range at the nominal sound speed); the model
    ``h = c_nom * rho / c_s`` with ``rho = |p(t_m) - p_sender|``, ``p(t_m) = p - D - lag c``."""
    pn = x[N] - d_lag[0] - lag_s * x[CN]
    pe = x[E] - d_lag[1] - lag_s * x[CE]
    dn, de = pn - sender_n, pe - sender_e
    rho = math.hypot(dn, de)
    scale = nominal_sound_speed_mps / x[CS]
    h = np.zeros(DIM)
    if rho > 0.0:
        un, ue = dn / rho, de / rho
        h[N], h[E] = scale * un, scale * ue
        h[CN], h[CE] = -lag_s * scale * un, -lag_s * scale * ue
    h[CS] = -scale * rho / x[CS]
    return scale * rho, h
