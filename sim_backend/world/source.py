"""Truth models of the acoustic source: static, drifting inside a circle, constant velocity
(which may turn once, at a steady rate: ``turn_at_s``, ``turn_rad``, ``turn_duration_s``)."""

from __future__ import annotations

import math

from hal.rng import Rng
from sim_backend.scenario import SourceSpec

DRIFT_CORRELATION_S = 120.0


class SourceTruthModel:
    def __init__(self, spec: SourceSpec, rng: Rng) -> None:
        self.spec = spec
        self.rng = rng
        self.n0, self.e0 = spec.north_m, spec.east_m
        self.n, self.e = spec.north_m, spec.east_m
        if spec.model == "constant_velocity":
            self.vn, self.ve = spec.velocity_north_mps, spec.velocity_east_mps
        else:
            self.vn = self.ve = 0.0
        self.t_s = 0.0

    def step(self, dt: float) -> None:
        s = self.spec
        if s.model == "drift":
            # velocity: Ornstein-Uhlenbeck with rms drift_speed, pulled back inside the circle
            a = math.exp(-dt / DRIFT_CORRELATION_S)
            k = s.drift_speed_mps * math.sqrt(1.0 - a * a)
            self.vn = a * self.vn + k * self.rng.normal()
            self.ve = a * self.ve + k * self.rng.normal()
            dn, de = self.n - self.n0, self.e - self.e0
            d = math.hypot(dn, de)
            if d > 0.8 * s.drift_radius_m and (self.vn * dn + self.ve * de) > 0.0:
                # steer the drift back toward the centre (the boat's anchor line, the skipper)
                inward = (self.vn * dn + self.ve * de) / d
                self.vn -= 2.0 * inward * dn / d
                self.ve -= 2.0 * inward * de / d
        if s.model == "constant_velocity" and s.turn_at_s > 0.0:
            # the part of this step inside the turn, at the steady rate turn_rad / turn_duration_s
            inside = min(self.t_s + dt, s.turn_at_s + s.turn_duration_s) - max(self.t_s, s.turn_at_s)
            if inside > 0.0:
                a = s.turn_rad / s.turn_duration_s * inside
                c, sn = math.cos(a), math.sin(a)
                self.vn, self.ve = c * self.vn - sn * self.ve, sn * self.vn + c * self.ve
        if s.model != "static":
            self.n += self.vn * dt
            self.e += self.ve * dt
        self.t_s += dt
