"""The gradient law: the paper's ``u = -Gamma grad_q J`` (section "Gradient descent")
mapped onto a unicycle, on a cost that also keeps the standoff, the vehicle clearance and
the team's sense of rotation. It is centralized: every vehicle's command from the whole
team's state, which is what each vehicle evaluates on its own copies (paper eq. 6).

For vehicle i with heading psi, ``e_a = [cos psi, sin psi]``, ``e_a' = [-sin psi, cos psi]``
and ``g_p``, ``g_psi`` the gradient of the cost C_i with respect to its position and heading:

    v     = clip(v_nom - Gamma_v g_p . e_a, v_min, v_max)
    G     = g_psi + L g_p . e_a'                            (d/dpsi of C(q + L e_a(psi), psi))
    L     = max(T_la v, f_la r)                             (lookahead distance, r: range to x_hat)
    omega = clip(-G / (kappa_psi tau_psi), -omega_max, omega_max)

Speed descends the along-track gradient (and, far outside the circle and heading along the
circulation field, ramps up to ``v_max`` to close in); the heading descends G, the heading derivative of
the cost one lookahead step ahead, as a Newton step with the curvature
``kappa_psi = C_psipsi - L g_p . e_a`` (analytic; the small change of the positional
gradient with the heading is left out), closed in ``tau_psi`` seconds. Where the cost is not
convex in heading the curvature is floored at half of what the lookahead term and the
circulation term can contribute, which turns the vehicle smoothly downhill; exactly on a
heading maximum the vehicle turns to starboard.

The cost C_i, all terms dimensionless:

* ``ln J`` (paper eq. 9, ``vehicle.control.objective``), one information sum for the team:
  each vehicle's gradient and curvature cost O(1), the law O(N) per vehicle;
* the soft standoff ``c_s max(0, (R_c - r)/R_c)^2`` around the estimate and every other
  place the source may be, ``R_c`` the circling radius from the relative uncertainty
  (``vehicle.control.safety.circle_radius_m``);
* the soft clearance ``c_c max(0, (D' - d_ij)/D')^2`` to every teammate, ``D'`` the required
  clearance plus half the margin;
* circulation: ``c_f s_i (1 - cos(psi - psi_f))`` with ``psi_f`` the heading of the
  circulation field (``vehicle.control.guidance``) and ``s_i = tr(U^-1 U_i)`` the vehicle's
  share of the information. ``c_f`` is not tuned to a geometry: J's heading curvature at
  broadside is at most ``2 rho/(1 + eps) <= 2/(1 + eps)`` per unit share (math.md 3.1 with
  ``c''(0) = 2/(1 + eps)^2``), and ``c_f`` is twice that, so circling with the source to port
  (``psi - psi_f = pi``, curvature ``-c_f s_i``) is never a minimum, at any range or noise.

The safety filter (``vehicle.control.safety``) then enforces the hard margins.
"""

from __future__ import annotations

import math

from vehicle.config.control_config import ControlConfig
from vehicle.control.guidance import field_heading
from vehicle.control.interface import CommandPair, LawOutput, Member, SourceBelief
from vehicle.control.objective import Information, ObjectiveSettings, sensor_terms, standoff
from vehicle.control.safety import circle_radius_m, required_clearance_m
from vehicle.estimation.bearing_model import NoiseModel

TIE_GRADIENT = 1e-9
APPROACH_FROM_M = 40.0  # beyond the circle by this much, the speed ramps up to v_max ...
APPROACH_RAMP_M = 80.0  # ... over this distance (heading along the field)


def circulation_weight(noise: NoiseModel) -> float:
    """``c_f = 2 * 2/(1 + eps)``: twice the largest heading curvature of ln J per unit share."""
    return 4.0 / (1.0 + noise.eps)


class GradientLaw:
    def __init__(self, cfg: ControlConfig, noise: NoiseModel) -> None:
        self.cfg = cfg
        self.objective = ObjectiveSettings(
            noise=noise, variance_info=cfg.variance_info,  # type: ignore[arg-type]
            prior_std_m=cfg.prior_std_m, standoff_m=cfg.standoff_m, standoff_weight=cfg.standoff_weight,
        )
        self.c_f = circulation_weight(noise) if cfg.circulation == "field" else 0.0
        self.sense = 1 if cfg.rotation == "clockwise" else -1

    def commands(self, t_s: float, source: SourceBelief, team: list[Member]) -> LawOutput:
        return self._commands(source, team, range(len(team)))

    def command_of(self, t_s: float, source: SourceBelief, team: list[Member], i: int) -> CommandPair:
        """Vehicle ``i``'s command alone (O(N)): how this vehicle predicts a teammate's command
        from the teammate's own source estimate (the one its packets carry)."""
        return self._commands(source, team, (i,)).commands[0]

    def _commands(self, source: SourceBelief, team: list[Member], which: range | tuple[int, ...]) -> LawOutput:
        c = self.cfg
        x_n, x_e = source.north_m, source.east_m
        poses = [(m.state[0], m.state[1], m.state[2]) for m in team]
        terms = sensor_terms(x_n, x_e, poses, self.objective)
        info = Information(terms, c.prior_std_m)
        places: list[tuple[float, float, tuple[float, float, float] | None]] = [(x_n, x_e, None)]
        places += [(p[0], p[1], p[2]) for p in source.keep_clear[:source.plan_clear]]
        out = []
        standoff_total = 0.0
        gsq = 0.0
        for i in which:
            m, t = team[i], terms[i]
            q_n, q_e, psi, v_now, _w = m.state
            g_n, g_e, g_psi = info.grad(t)
            curv = info.heading_curvature(t)
            share = info.share(t)
            # soft standoff around every place the source may be
            for p_n, p_e, cov in places:
                R = circle_radius_m(c, source, m, cov, p_n, p_e)
                s_c, s_n, s_e = standoff(q_n, q_e, p_n, p_e, R, c.standoff_weight)
                standoff_total += s_c
                g_n += s_n
                g_e += s_e
            # soft clearance to every teammate (half the margin beyond the required clearance)
            for j, o in enumerate(team):
                if j == i:
                    continue
                D = required_clearance_m(c, m.clearance_std_m(), o.clearance_std_m()) + 0.5 * c.standoff_margin_m
                _c, d_n, d_e = standoff(q_n, q_e, o.state[0], o.state[1], D, c.clearance_weight)
                g_n += d_n
                g_e += d_e
            # circulation: follow the field around the soft standoff circle
            R_circle = circle_radius_m(c, source, m)
            psi_f = field_heading(q_n, q_e, x_n, x_e, R_circle, max(v_now, c.speed_min_mps),
                                  source.velocity_north_mps, source.velocity_east_mps, self.sense)
            k_f = self.c_f * max(share, 1e-3)
            d = psi - psi_f
            g_psi += k_f * math.sin(d)
            curv += k_f * math.cos(d)
            gsq += g_n * g_n + g_e * g_e + g_psi * g_psi
            cp, sp = math.cos(psi), math.sin(psi)
            along = g_n * cp + g_e * sp
            across = -g_n * sp + g_e * cp
            speed = c.speed_nominal_mps - c.speed_gain * along
            # far outside the circle and heading along the field: close in at full speed
            r_now = math.hypot(x_n - q_n, x_e - q_e)
            ramp = min(1.0, max(0.0, (r_now - R_circle - APPROACH_FROM_M) / APPROACH_RAMP_M)) * max(0.0, math.cos(d))
            speed += ramp * (c.speed_max_mps - c.speed_nominal_mps)
            speed = min(c.speed_max_mps, max(c.speed_min_mps, speed))
            v_la = max(v_now, c.speed_min_mps)
            ahead = max(c.lookahead_s * v_la, c.lookahead_range_fraction * math.hypot(x_n - q_n, x_e - q_e))
            G = g_psi + ahead * across
            kappa = curv - ahead * along
            floor = (0.5 * ahead * math.hypot(g_n, g_e) + 0.5 * k_f
                     + c.min_heading_curvature * min(1.0, max(share, 0.05)))
            if kappa < 0.0 and abs(G) < TIE_GRADIENT:
                step = c.max_heading_step_rad  # exactly on a heading maximum: go starboard
            else:
                step = -G / max(kappa, floor)
            step = max(-c.max_heading_step_rad, min(c.max_heading_step_rad, step))
            rate = max(-c.yaw_rate_max_rad_s, min(c.yaw_rate_max_rad_s, step / c.heading_time_constant_s))
            out.append((speed, rate))
        return LawOutput(out, info.ln_j, standoff_total, math.sqrt(gsq))
