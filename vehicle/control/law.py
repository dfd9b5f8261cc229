"""Control laws behind one interface: gradient descent on J now, receding horizon later.

``GradientLaw`` is the paper's ``u = -Gamma grad_q J`` (section "Gradient descent") mapped
onto a unicycle. With ``g_p`` the cost gradient with respect to a vehicle's position and
``g_psi`` with respect to its heading (math.md 3.1, ``vehicle.control.objective``):

    v     = clip(v_nom - Gamma_v g_p . e_a, v_min, v_max)
    G     = g_psi + L g_p . e_a'                            (d/dpsi of J(q + L e_a(psi), psi))
    L     = max(T_la v, f_la r)                             (lookahead distance, r: range to x_hat)
    omega = clip(-G / (kappa_psi tau_psi), -omega_max, omega_max)

``e_a = [cos psi, sin psi]``, ``e_a' = [-sin psi, cos psi]``. Speed descends the along-track
gradient; the heading descends ``G``, the heading derivative of the cost one lookahead step
ahead. The heading gain ``Gamma_psi = 1/(kappa_psi tau_psi)`` uses the curvature
``kappa_psi = dG/dpsi`` (a finite difference of G), so the heading closes the step
``-G/kappa_psi`` in ``tau_psi`` seconds whatever the size of the gradient: the standoff
term is steep near the standoff radius and J's own gradient is faint far away, and one
fixed Gamma would chatter in the first case and stall in the second. Where the cost is
not convex in heading (``kappa_psi <= 0``, e.g. heading straight away from the source)
the curvature is floored at half of what the lookahead term alone can contribute
(``L |g_p| / 2``) plus ``kappa_0`` times the vehicle's share of the information
``tr(U^-1 U_i)`` (a far vehicle that adds little information has a faint gradient and a
faint curvature alike; a fixed floor would leave it unsteered), which turns the vehicle
smoothly downhill; exactly on a
heading maximum (the source dead ahead or astern, where the gradient vanishes by
symmetry) the vehicle turns to starboard.

The standoff term of the cost starts ``standoff_margin_m`` outside the configured
standoff radius (plus a bounded multiple of the estimate's uncertainty) and is soft:
J's inward pull balances it a few metres inside where it starts, so the circle settles
near the standoff radius, while a soft spring keeps the radial loop well damped
(a stiff one makes the heading ring around the circle).

The law is centralized: it returns the command of every vehicle from the whole team's
state, which is what each vehicle evaluates on its own copies (paper eq. 6).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Protocol

from vehicle.config.vehicle_config import ControlConfig
from vehicle.control.objective import ObjectiveResult, ObjectiveSettings, evaluate, sensor_terms
from vehicle.dynamics import State
from vehicle.estimation.bearing_model import NoiseModel

CommandPair = tuple[float, float]  # (speed_mps, yaw_rate_rad_s)
HEADING_FD_RAD = 0.02
TIE_GRADIENT = 1e-9


class ControlLaw(Protocol):
    def commands(self, source_n: float, source_e: float, source_std_m: float, team: list[State],
                 keep_clear: tuple[tuple[float, float], ...] = ()) -> tuple[list[CommandPair], ObjectiveResult]:
        """Commands for every vehicle of ``team`` (in order) given the source estimate, the
        standard deviation of its largest axis, and other places the source may be."""
        ...


class GradientLaw:
    def __init__(self, cfg: ControlConfig, noise: NoiseModel) -> None:
        self.cfg = cfg
        self.objective = ObjectiveSettings(
            noise=noise, variance_info=cfg.variance_info,  # type: ignore[arg-type]
            prior_std_m=cfg.prior_std_m, standoff_m=cfg.standoff_m, standoff_weight=cfg.standoff_weight,
            circulation_weight=cfg.circulation_weight,
        )

    @staticmethod
    def _lookahead_derivative(g: tuple[float, float, float], psi: float, ahead_m: float) -> float:
        across = -g[0] * math.sin(psi) + g[1] * math.cos(psi)
        return g[2] + ahead_m * across

    def commands(self, source_n: float, source_e: float, source_std_m: float, team: list[State],
                 keep_clear: tuple[tuple[float, float], ...] = ()) -> tuple[list[CommandPair], ObjectiveResult]:
        c = self.cfg
        poses = [(s[0], s[1], s[2]) for s in team]
        # keep the standoff from the whole uncertain source area, not just its mean
        margin = c.standoff_margin_m + min(c.standoff_uncertainty_sigmas * source_std_m, c.standoff_uncertainty_max_m)
        objective = replace(self.objective, standoff_m=c.standoff_m + margin)
        terms = sensor_terms(source_n, source_e, poses, objective)
        res = evaluate(source_n, source_e, poses, objective, keep_clear, terms)
        out: list[CommandPair] = []
        for i, (s, g) in enumerate(zip(team, res.grads)):
            psi = s[2]
            v_la = max(s[3], c.speed_min_mps)
            along = g[0] * math.cos(psi) + g[1] * math.sin(psi)
            speed = min(c.speed_max_mps, max(c.speed_min_mps, c.speed_nominal_mps - c.speed_gain * along))
            # lookahead distance: T_la v, but at least a fraction of the range to the source,
            # so that far from the source (where J's gradient is faint) the vehicles still close in
            ahead = max(c.lookahead_s * v_la, c.lookahead_range_fraction * math.hypot(source_n - s[0], source_e - s[1]))
            G = self._lookahead_derivative(g, psi, ahead)
            shifted = list(poses)
            shifted[i] = (s[0], s[1], psi + HEADING_FD_RAD)
            shifted_terms = list(terms)  # only this vehicle's sensor terms change
            shifted_terms[i] = sensor_terms(source_n, source_e, [shifted[i]], objective)[0]
            g2 = evaluate(source_n, source_e, shifted, objective, keep_clear, shifted_terms).grads[i]
            curvature = (self._lookahead_derivative(g2, psi + HEADING_FD_RAD, ahead) - G) / HEADING_FD_RAD
            # floor: half the curvature the lookahead term alone can have, so a saddle or a
            # maximum in heading gives a bounded, smooth turn instead of a bang-bang one
            # the heading curvature of a vehicle that adds little information is small too:
            # scale the floor by its share, so that a far vehicle is still steered
            floor = 0.5 * ahead * math.hypot(g[0], g[1]) + c.min_heading_curvature * min(1.0, max(res.shares[i], 0.05))
            if curvature < 0.0 and abs(G) < TIE_GRADIENT:
                step = c.max_heading_step_rad  # exactly on a heading maximum (e.g. the array axis): go starboard
            else:
                step = -G / max(curvature, floor)
            step = max(-c.max_heading_step_rad, min(c.max_heading_step_rad, step))
            rate = max(-c.yaw_rate_max_rad_s, min(c.yaw_rate_max_rad_s, step / c.heading_time_constant_s))
            out.append((speed, rate))
        return out, res
