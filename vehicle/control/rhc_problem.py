"""The receding-horizon problem (paper eqs. 7-8; math.md 5.1): the cost of a plan of H
steps for all N vehicles and its gradient, for the SPG solver (``vehicle.control.spg``).

Decision: per vehicle i and step j = 0..H-1 a speed ``v = v_min + (v_max - v_min) a`` and
a yaw rate ``omega = omega_max b``, with ``a`` in [0, 1], ``b`` in [-1, 1] (scaled, so one
step length suits both); the box is the projection's clip. Dynamics, unicycle in NED with
the water current c, from the present states s[0]:

    psi[j+1] = psi[j] + T omega[j],   p[j+1] = p[j] + T v[j] [cos psi[j], sin psi[j]] + T c

Cost ``V = sum_j L(s[j], u[j]) + Q(s[H])``, every stage term averaged over the horizon so
that the weights do not depend on H:

* estimation, ``information`` (math.md 5.1, the better-posed variant): the predicted
  posterior information ``I[j+1] = (I[j]^-1 + Q_s)^-1 + sum_i U_i(x[j+1]; s_i[j+1])``, I[0] = P^-1,
  cost ``c1 mean_j ln det I[j]^-1 + c2 ln det I[H]^-1``; the source moves with its estimated
  velocity, ``Q_s`` its random-walk noise per step;
* estimation, ``paper`` (eqs. 10-11): ``c1 mean_j det U^-1(s[j]) + c2 det U^-1(s[H])``,
  U = prior + sum_i U_i as in J (eq. 9), normalized by its value at s[0];
* circulation: ``k_i (1 - cos(psi_i - psi_f))`` with the field heading
  ``psi_f = phi + s (pi - 2 atan(R/r))`` (the closed form of ``vehicle.control.guidance``'s
  field; phi the vehicle's angular position about the source), ``k_i`` the vehicle's share
  of the information at s[0] times ``c_f`` (``vehicle.control.law``);
* formation (math.md 5.1, generalized to consecutive pairs): ``c_d ((d - d*)/d*)^2 +
  c_o (1 - (b.u)^2/|b|^2) + c_v |V - v_nom e|^2 / v_nom^2 + c_s (v - v_nom)^2``, b the baseline,
  u the source's direction of motion, V the team's mean velocity, e the perpendicular (math.md's
  ``c_v (1 - V.e/|V|)`` only asks for V's direction, which two vehicles on opposite headings
  swing round at almost no cost);
* always: the standoff ``c_s max(0, (R - r)/R)^2`` (R per vehicle and place, from the
  relative uncertainty), the clearance ``c_c max(0, (D - d)/D)^2`` per pair (D growing over
  the horizon with the copies' stds), and ``c_w (omega/omega_max)^2``.

The gradient is the adjoint of math.md 5.1 written as reverse cumulative sums: with g the
direct partials of V with respect to the states and controls,

    dV/dv[l] = g_v[l] + T (cos psi[l] S_N[l] + sin psi[l] S_E[l]),   S[l] = sum_{j > l} g_p[j]
    G_psi[l] = g_psi[l] + T v[l] (-sin psi[l] S_N[l] + cos psi[l] S_E[l])
    dV/domega[m] = g_omega[m] + T sum_{l > m} G_psi[l]

(``lambda[j]`` of the recursion is ``(S_N, S_E, sum_{l >= j} G_psi)``), and for the
predicted information the adjoint of I: ``Lambda_H = -c_H I[H]^-1``, ``Lambda_j = -c_j
I[j]^-1 + K_j Lambda_{j+1} K_j`` with ``K_j = (I[j]^-1 + Q_s)^-1 I[j]^-1 = 1 - Q_s (I[j]^-1 + Q_s)^-1``
(symmetric for ``Q_s = q 1``), so that
``dV/dtheta_i[j] = tr(Lambda_j dU_i(j)/dtheta)`` (math.md 5.1's ``-tr(W_l dU)`` when Q_s = 0).
Every term is O(N H) per evaluation except the clearance, O(N^2 H) in numpy (tiny N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vehicle.control import information_np as inp
from vehicle.control import rhc_information, rhc_tail
from vehicle.control.objective import ObjectiveSettings

Arr = np.ndarray


@dataclass
class Problem:
    T: float
    H: int
    q0: np.ndarray  # (N, 5): north, east, heading, speed, yaw rate
    src: np.ndarray  # (2,) source position now
    src_vel: np.ndarray  # (2,) its velocity
    P0: np.ndarray  # (2, 2) position covariance of the estimate
    settings: ObjectiveSettings
    v_min: float
    v_max: float
    w_max: float
    current: np.ndarray = field(default_factory=lambda: np.zeros(2))
    mode: str = "estimation"  # or "formation"
    estimation: str = "information"  # or "paper"
    q_s: float = 0.0  # random-walk variance per step, m^2
    c1: float = 1.0
    c2: float = 1.0
    circ: np.ndarray | None = None  # (N,) circulation weights k_i
    circ_radius: np.ndarray | None = None  # (N,) circle radius for the field
    sense: int = 1
    src_radius: np.ndarray | None = None  # (N,) standoff radius about the source, per vehicle
    places: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # more: (centre (2,), radius (N,))
    standoff_w: float = 20.0
    clear_D: np.ndarray | None = None  # (N, N, H) required distance per pair and step (j = 1..H)
    clear_w: float = 20.0
    turn_w: float = 0.02
    form_d: float = 20.0
    form_u: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0]))
    form_e: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))
    form_w: tuple[float, float, float, float] = (10.0, 5.0, 5.0, 0.1)  # c_d, c_o, c_v, c_s
    v_nom: float = 1.15
    tail_steps: int = 0  # the terminal tail (vehicle.control.rhc_tail): samples beyond the horizon
    tail_step_s: float = 10.0  # ... this far apart
    _j0: float | None = field(default=None, repr=False)
    _pairs: tuple[Arr, Arr, Arr, Arr, float] | None = field(default=None, repr=False)
    _path: tuple[Arr, Arr] | None = field(default=None, repr=False)
    _precond: Arr | None = field(default=None, repr=False)
    _est: tuple[Arr, Arr, Arr, Arr, Arr] | None = field(default=None, repr=False)

    @property
    def N(self) -> int:
        return int(self.q0.shape[0])

    def controls(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nh = self.N * self.H
        a, b = z[:nh].reshape(self.N, self.H), z[nh:].reshape(self.N, self.H)
        return self.v_min + (self.v_max - self.v_min) * a, self.w_max * b

    def scaled(self, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        span = max(self.v_max - self.v_min, 1e-9)
        a = np.clip((v - self.v_min) / span, 0.0, 1.0)
        b = np.clip(w / max(self.w_max, 1e-12), -1.0, 1.0)
        return np.concatenate([a.ravel(), b.ravel()])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        nh = self.N * self.H
        return (np.concatenate([np.zeros(nh), -np.ones(nh)]), np.ones(2 * nh))

    def preconditioner(self) -> np.ndarray:
        """A diagonal scaling of the decision (SPG solves in ``y = z / D``, its box scaled
        alike): a turn early in the plan moves every later state, so the cost is stiffer in
        it. ``D = 1/sqrt(H - j)`` for the turn rate of step j (1 for the last step), and
        ``1/sqrt(H)`` for every speed (a speed moves the later states along the track only).
        ``cotrack benchmark rhc``, 20 iterations: on the tail's cost (no field) 24 evaluations
        per warm solve against 29 unscaled at the same objective; with the field, 29 against 30
        at N = 2, and at N = 4 60 % of the solves meet the tolerance (in the scaled variables)
        within 7 iterations, at a larger gap to the best objective."""
        if self._precond is None:
            H = self.H
            d_w = 1.0 / np.sqrt(H - np.arange(H))
            self._precond = np.concatenate([np.full(self.N * H, 1.0 / math.sqrt(H)), np.tile(d_w, self.N)])
        return self._precond

    def rollout(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States (north, east, heading), each (N, H + 1), from the controls."""
        T = self.T
        psi = self.q0[:, 2:3] + T * np.concatenate([np.zeros((self.N, 1)), np.cumsum(w, axis=1)], axis=1)
        dn = T * v * np.cos(psi[:, :-1]) + T * self.current[0]
        de = T * v * np.sin(psi[:, :-1]) + T * self.current[1]
        zero = np.zeros((self.N, 1))
        qn = self.q0[:, 0:1] + np.concatenate([zero, np.cumsum(dn, axis=1)], axis=1)
        qe = self.q0[:, 1:2] + np.concatenate([zero, np.cumsum(de, axis=1)], axis=1)
        return qn, qe, psi

    def source_path(self) -> tuple[np.ndarray, np.ndarray]:
        if self._path is None:
            j = np.arange(self.H + 1) * self.T
            self._path = (self.src[0] + self.src_vel[0] * j, self.src[1] + self.src_vel[1] * j)
        return self._path

    # ------------------------------------------------------------------ cost and gradient
    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        v, w = self.controls(z)
        qn, qe, psi = self.rollout(v, w)
        N, H, T = self.N, self.H, self.T
        gN, gE, gP = np.zeros((3, N, H + 1))
        gv, gw = np.zeros((2, N, H))
        x_n, x_e = self.source_path()
        V = 0.0
        if self.mode == "estimation":
            V += self._estimation(qn, qe, psi, v, x_n, x_e, gN, gE, gP, gv)
            if self.circ is not None and self.circ_radius is not None:
                V += self._circulation(qn, qe, psi, x_n, x_e, gN, gE, gP)
        else:
            V += self._formation(qn, qe, psi, v, x_n, x_e, gN, gE, gP, gv)
        V += self._standoff(qn, qe, x_n, x_e, gN, gE)
        V += self._clearance(qn, qe, gN, gE)
        # turn rate
        b = w / self.w_max
        V += self.turn_w / H * float(np.sum(b * b))
        gw += self.turn_w / H * 2.0 * b / self.w_max
        # adjoint: reverse cumulative sums (see the module)
        SN = np.cumsum(gN[:, :0:-1], axis=1)[:, ::-1]  # SN[:, l] = sum_{j > l} gN[j], l = 0..H-1
        SE = np.cumsum(gE[:, :0:-1], axis=1)[:, ::-1]
        c, s = np.cos(psi[:, :-1]), np.sin(psi[:, :-1])
        dv = gv + T * (c * SN + s * SE)
        Gpsi = gP[:, :-1] + T * v * (-s * SN + c * SE)  # l = 0..H-1
        Gall = np.concatenate([Gpsi[:, 1:], gP[:, H:H + 1]], axis=1)  # l = 1..H
        dw = gw + T * np.cumsum(Gall[:, ::-1], axis=1)[:, ::-1]  # dw[m] = gw[m] + T sum_{l > m} G[l]
        grad = np.concatenate([(dv * (self.v_max - self.v_min)).ravel(), (dw * self.w_max).ravel()])
        return float(V), grad

    def _estimation_constants(self) -> tuple[Arr, Arr, Arr, Arr, Arr]:
        """Per state j = 0..M (M = H + tail steps): the weight of ln det I[j]^-1 (or of det
        U^-1), the step's length in plan steps, the scale of its U (its length for the
        information, 1 for the paper's instantaneous det U^-1), and the source there (1, M)."""
        if self._est is None:
            H, K, T = self.H, max(self.tail_steps, 0), self.T
            M = H + K
            stage = 1.0 / max(H - 1, 1)
            length = np.ones(M + 1)
            length[H + 1:] = self.tail_step_s / T
            weights = self.c1 * stage * length
            weights[0] = 0.0
            weights[H] = self.c2
            scale = length if self.estimation == "information" else np.ones(M + 1)
            t = np.concatenate([np.arange(1, H + 1) * T, H * T + self.tail_step_s * np.arange(1, K + 1)])
            cn, ce = self.src[0] + self.src_vel[0] * t, self.src[1] + self.src_vel[1] * t
            self._est = (weights, length, scale, cn[None, :], ce[None, :])
        return self._est

    def _tail(self, qn: Arr, qe: Arr, psi: Arr, v: Arr, x_n: Arr, x_e: Arr) -> rhc_tail.Tail | None:
        if self.tail_steps <= 0:
            return None
        H = self.H
        _w, _l, _s, cn, ce = self._estimation_constants()
        t = self.tail_step_s * np.arange(1, self.tail_steps + 1)
        return rhc_tail.extrapolate(qn[:, H], qe[:, H], psi[:, H], v[:, H - 1], float(x_n[H]), float(x_e[H]),
                                    cn[0, H:], ce[0, H:], t)

    def _estimation(self, qn: Arr, qe: Arr, psi: Arr, v: Arr, x_n: Arr, x_e: Arr, gN: Arr, gE: Arr,
                    gP: Arr, gv: Arr) -> float:
        st = self.settings
        H = self.H
        tail = self._tail(qn, qe, psi, v, x_n, x_e)
        weights, length, scale, cn, ce = self._estimation_constants()
        if tail is None:
            sn, se, sp = qn[:, 1:], qe[:, 1:], psi[:, 1:]
        else:
            sn, se = np.concatenate([qn[:, 1:], tail.n], axis=1), np.concatenate([qe[:, 1:], tail.e], axis=1)
            sp = np.concatenate([psi[:, 1:], tail.psi], axis=1)
        # the states the plan moves: j = 1..M (s[0] is fixed)
        t = inp.sensor_terms(cn, ce, sn, se, sp, st)
        info = self.estimation == "information"
        S11, S12, S22 = (scale * np.concatenate([[0.0], t.U[k].sum(axis=0)]) for k in range(3))  # per state
        V = 0.0
        if info:
            V, L11, L12, L22 = rhc_information.predicted(self.P0, S11, S12, S22, self.q_s * length, weights)
        else:
            prior = 1.0 / (st.prior_std_m * st.prior_std_m)
            u11, u12, u22 = prior + S11, S12, prior + S22
            det = np.maximum(u11 * u22 - u12 * u12, 1e-300)
            J = 1.0 / det
            J0 = self._paper_j0()
            Jn = J / J0
            Jn[0] = 0.0
            V += float(np.sum(weights[1:] * Jn[1:]))
            # d(J/J0)/dU = -(J/J0) W
            f = -weights * Jn
            L11, L12, L22 = f * u22 / det, -f * u12 / det, f * u11 / det
        tn, te, tp = inp.trace_with(((scale * L11)[None, 1:], (scale * L12)[None, 1:], (scale * L22)[None, 1:]), t)
        gN[:, 1:] += tn[:, :H]
        gE[:, 1:] += te[:, :H]
        gP[:, 1:] += tp[:, :H]
        if tail is not None:
            v_s, g_r = self._tail_standoff(tail, length[H + 1:])
            V += v_s
            bn, be, bp, bv = rhc_tail.backprop(tail, tn[:, H:], te[:, H:], tp[:, H:], g_r)
            gN[:, H] += bn
            gE[:, H] += be
            gP[:, H] += bp
            gv[:, H - 1] += bv
        return V

    def _tail_standoff(self, tail: rhc_tail.Tail, length: Arr) -> tuple[float, Arr | float]:
        """The standoff from the source over the tail (the tail holds the range: a plan must not
        end inside its circle to gather the information beyond it), and its gradient with
        respect to the tail's range (N,)."""
        if self.src_radius is None:
            return 0.0, 0.0
        R = self.src_radius
        d = np.maximum(0.0, (R - tail.r) / R)  # (N,)
        w = self.standoff_w / self.H * float(np.sum(length))
        return w * float(np.sum(d * d)), -w * 2.0 * d / R

    def _paper_j0(self) -> float:
        """det U^-1 at the present states (normalizes the paper's objective; computed once)."""
        if self._j0 is None:
            st = self.settings
            t = inp.sensor_terms(np.full(self.N, self.src[0]), np.full(self.N, self.src[1]), self.q0[:, 0],
                                 self.q0[:, 1], self.q0[:, 2], st)
            prior = 1.0 / (st.prior_std_m * st.prior_std_m)
            u11, u12, u22 = (prior + float(t.U[0].sum()), float(t.U[1].sum()), prior + float(t.U[2].sum()))
            self._j0 = 1.0 / max(u11 * u22 - u12 * u12, 1e-300)
        return self._j0

    def _circulation(self, qn: Arr, qe: Arr, psi: Arr, x_n: Arr, x_e: Arr, gN: Arr, gE: Arr, gP: Arr) -> float:
        assert self.circ is not None and self.circ_radius is not None
        dn, de = qn - x_n[None, :], qe - x_e[None, :]
        r = np.maximum(np.hypot(dn, de), 1e-6)
        R = self.circ_radius[:, None]
        phi = np.arctan2(de, dn)
        psi_f = phi + self.sense * (math.pi - 2.0 * np.arctan(R / r))
        d = psi - psi_f
        k = (self.circ[:, None] / self.H) * np.ones_like(r)
        k[:, 0] = 0.0
        V = float(np.sum(k * (1.0 - np.cos(d))))
        sd = k * np.sin(d)
        # d psi_f/dq = dphi/dq + s 2R/(r^2 + R^2) dr/dq; dphi/dq = (-de, dn)/r^2, dr/dq = (dn, de)/r
        beta_p = self.sense * 2.0 * R / (r * r + R * R)
        dpf_n = -de / (r * r) + beta_p * dn / r
        dpf_e = dn / (r * r) + beta_p * de / r
        gP += sd
        gN += -sd * dpf_n
        gE += -sd * dpf_e
        return V

    def _standoff(self, qn: Arr, qe: Arr, x_n: Arr, x_e: Arr, gN: Arr, gE: Arr) -> float:
        V = 0.0
        H = self.H
        todo = [(np.stack([x_n, x_e]), self.src_radius)] if self.src_radius is not None else []
        for centre, radius in [*todo, *self.places]:
            if centre.ndim == 2:
                cn, ce = centre[0], centre[1]
            else:
                cn, ce = np.full(H + 1, centre[0]), np.full(H + 1, centre[1])
            dn, de = cn[None, :] - qn, ce[None, :] - qe
            r = np.maximum(np.hypot(dn, de), 1e-6)
            R = radius[:, None]
            d = np.maximum(0.0, (R - r) / R)
            d[:, 0] = 0.0
            V += self.standoff_w / H * float(np.sum(d * d))
            k = self.standoff_w / H * 2.0 * d / R
            gN += k * dn / r
            gE += k * de / r
        return V

    def _clearance(self, qn: Arr, qe: Arr, gN: Arr, gE: Arr) -> float:
        if self.clear_D is None or self.N < 2:
            return 0.0
        H = self.H
        if self._pairs is None:
            i, k = np.triu_indices(self.N, 1)
            B = np.zeros((self.N, len(i)))
            B[i, np.arange(len(i))] = 1.0
            B[k, np.arange(len(i))] = -1.0
            self._pairs = (i, k, B, self.clear_D[i, k, :], float(self.clear_D[i, k, :].max()))
        i, k, B, D, d_max = self._pairs
        dn = qn[i, 1:] - qn[k, 1:]  # (pairs, H): i minus k
        de = qe[i, 1:] - qe[k, 1:]
        d = np.maximum(np.hypot(dn, de), 1e-6)
        if float(d.min()) >= d_max:  # nobody near anybody over the horizon
            return 0.0
        x = np.maximum(0.0, (D - d) / D)
        V = self.clear_w / H * float(np.sum(x * x))
        c = self.clear_w / H * 2.0 * x / D  # d/d(d) of the cost is -c
        fn, fe = -c * dn / d, -c * de / d  # gradient with respect to q_i of the (i, k) term; -that for q_k
        # scatter to the vehicles (einsum, not a BLAS product: tiny, and no BLAS threads)
        gN[:, 1:] += np.einsum("np,ph->nh", B, fn)
        gE[:, 1:] += np.einsum("np,ph->nh", B, fe)
        return V

    def _formation(self, qn: Arr, qe: Arr, psi: Arr, v: Arr, x_n: Arr, x_e: Arr, gN: Arr, gE: Arr, gP: Arr,
                   gv: Arr) -> float:
        c_d, c_o, c_v, c_s = self.form_w
        H, N = self.H, self.N
        V = 0.0
        u, e = self.form_u, self.form_e
        # consecutive pairs, states j = 1..H
        if N >= 2:
            bn = qn[1:, 1:] - qn[:-1, 1:]
            be = qe[1:, 1:] - qe[:-1, 1:]
            d = np.maximum(np.hypot(bn, be), 1e-6)
            x = (d - self.form_d) / self.form_d
            V += c_d / H * float(np.sum(x * x))
            kd = c_d / H * 2.0 * x / self.form_d  # dV/dd
            bu = bn * u[0] + be * u[1]
            cos2 = bu * bu / (d * d)
            V += c_o / H * float(np.sum(1.0 - cos2))
            # d(-cos2)/db = -(2 bu u/d^2 - 2 bu^2 b/d^4)
            ko = c_o / H
            on = -ko * (2.0 * bu * u[0] / (d * d) - 2.0 * bu * bu * bn / d ** 4)
            oe = -ko * (2.0 * bu * u[1] / (d * d) - 2.0 * bu * bu * be / d ** 4)
            fn = kd * bn / d + on  # dV/d(baseline); baseline = q[i+1] - q[i]
            fe = kd * be / d + oe
            gN[1:, 1:] += fn
            gN[:-1, 1:] -= fn
            gE[1:, 1:] += fe
            gE[:-1, 1:] -= fe
        # mean velocity (steps j = 0..H-1) against v_nom e: the vector, not only its direction (two
        # vehicles on opposite headings make a short mean velocity whose direction costs almost
        # nothing to swing round: the pair circled each other at the full turn rate)
        c, s = np.cos(psi[:, :-1]), np.sin(psi[:, :-1])
        Vn, Ve = (v * c).mean(axis=0), (v * s).mean(axis=0)
        rn, re = Vn - self.v_nom * e[0], Ve - self.v_nom * e[1]
        k2 = c_v / (H * self.v_nom * self.v_nom)
        V += k2 * float(np.sum(rn * rn + re * re))
        dVn, dVe = 2.0 * k2 * rn, 2.0 * k2 * re
        gv += (dVn[None, :] * c + dVe[None, :] * s) / N
        gP[:, :-1] += (dVn[None, :] * (-v * s) + dVe[None, :] * (v * c)) / N
        V += c_s / H * float(np.sum((v - self.v_nom) ** 2))
        gv += c_s / H * 2.0 * (v - self.v_nom)
        return V
