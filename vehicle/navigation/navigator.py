"""Own-ship navigation on the bus: the EKF of ``ekf.py`` fed by the ``compass`` and ``speed``
topics (dead reckoning), ``gps`` fixes and ``owtt`` ranges, published on ``nav``.

Dead reckoning (every ``period_s``): the water-relative displacement over ``dt`` is
``v dt (cos psi, sin psi)`` at the mean speed and the mid heading of the interval. Its
error: speed and heading errors of std ``speed_std_mps`` / ``heading_std_rad`` that stay
correlated for ``dr_error_time_s`` (a first-order Gauss-Markov error integrates to a
variance growing at ``sigma^2 dt (2 tau + dt)``), along and across the track. Without compass
or speed (the topside node, or a sensor that stopped for more than ``STALE_S``) nothing
moves the vehicle through the water, and the "current" states carry all its motion.

GPS: a fix is an update of the position at the fix's time (``hdop * gps_uere_m`` per axis),
gated by chi-square (2 dof, ``gps_gate_probability``); after ``gps_reset_after`` gated fixes
in a row the filter was wrong, not the GPS, and the position is reset to the fix.

Ranges (``vehicle/comms/ranging.py``): the travel time at the nominal sound speed against
the distance from the own position at the time of arrival to the sender's at the time it
sent. The sender's reported position std is added to the range noise. A sender that knows
its position from GPS (a topside node, a teammate at the surface) is independent of the own
errors: a plain update. A submerged teammate's error is not (a current common to both,
ranges exchanged before): split covariance intersection (``ekf.split_ci_update``), unless
``teammate_fusion: independent``. Gated by chi-square (1 dof). A range between two submerged
vehicles observes only their relative position: a current common to both, and the drift it
causes, shifts them alike and no such range can see it; only GPS (own or the sender's,
topside or surfaced) can.

Everything refused is counted by reason (``counters``; ``MeasurementRejected`` with reason
``nav_<reason>``, and a ``Health`` record every ``HEALTH_PERIOD_S``); nothing raises.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable

import numpy as np

from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.comms.ranging import ClockErrorModel
from vehicle.comms.state_packet import FLAG_AT_SURFACE, FLAG_TOPSIDE
from vehicle.config.vehicle_config import NavigationConfig
from vehicle.geo import to_ned
from vehicle.geometry import is_finite, wrap_pi
from vehicle.navigation.chi2 import chi2_quantile
from vehicle.navigation.ekf import CN, CS, DIM, POS, NavEkf, major_std, past_position_jacobian, range_model
from vehicle.navigation.history import Displacement, DrHistory

STALE_S = 2.0  # a compass or speed reading older than this is not used
GPS_SOURCE_S = 2.0  # "gps" while the last fix is this recent
RANGE_SOURCE_S = 30.0
HEALTH_PERIOD_S = 10.0
MAX_HDOP = 20.0
UNKNOWN_HDOP = 2.0
MAX_POSITION_M = 1e6  # a local position farther from the datum than this is not one
SOUND_SPEED_BOUNDS_MPS = (1300.0, 1700.0)
SOUND_SPEED_CHANGE_MPS_PER_H = 2.0  # random walk of the estimated sound speed (temperature)
MIN_RANGE_GEOMETRY_M = 1.0
RESURFACE_GAP_S = 60.0  # a fix after this long without one ends a dive ...
RESURFACE_WINDOW_S = 30.0  # ... and the fixes of this long after it correct its drift


class Navigator:
    """``team``: the ids a range may come from; ``dead_reckoning``: False for a node without
    compass and speed (topside)."""

    def __init__(self, bus: Bus, cfg: NavigationConfig, datum: tuple[float, float], own_id: int,
                 team: Iterable[int], nominal_sound_speed_mps: float, dead_reckoning: bool = True) -> None:
        self.bus = bus
        self.cfg = cfg
        self.datum = datum
        self.own_id = own_id
        self.team = frozenset(team)
        self.c_nom = nominal_sound_speed_mps
        self.dead_reckoning = dead_reckoning
        self.ekf: NavEkf | None = None
        self.history = DrHistory(cfg.history_s)
        self.t_s: float | None = None
        self.heading = 0.0
        self.speed = 0.0
        self.yaw_rate = 0.0
        self.have_inputs = False
        self.counters: Counter[str] = Counter()
        self.gps_gated_streak = 0
        self.last_gps_t_s = -math.inf
        self.last_range_t_s = -math.inf
        self.last_health_t_s = -math.inf
        self.last_gps_std_m = math.nan
        self.correction_n = self.correction_e = 0.0  # position moved by resurfacing, since take_correction()
        self.resurfaced_t_s = -math.inf
        self.gps_gate = chi2_quantile(cfg.gps_gate_probability, 2)
        self.range_gate = chi2_quantile(cfg.range_gate_probability, 1)
        self.timing_var_s2 = ClockErrorModel().timing_variance_s2()
        self.q_current = cfg.current_change_mps_per_h**2 / 3600.0
        self.q_sound_speed = SOUND_SPEED_CHANGE_MPS_PER_H**2 / 3600.0

    # ------------------------------------------------------------------ bookkeeping
    def _reject(self, t_s: float, reason: str, value: float = 0.0) -> None:
        self.counters[reason] += 1
        value = value if math.isfinite(value) else 0.0
        self.bus.publish(T.REJECTED, T.MeasurementRejected(t_s, f"nav_{reason}", value))

    @property
    def initialized(self) -> bool:
        return self.ekf is not None

    def _init(self, t_s: float, n: float, e: float, var_m2: float) -> None:
        c = self.cfg
        cs_var = c.sound_speed_std_mps**2 if c.sound_speed == "estimated" else 0.0
        x0 = np.array([n, e, 0.0, 0.0, self.c_nom])
        P0 = np.diag([var_m2, var_m2, c.current_prior_std_mps**2, c.current_prior_std_mps**2, cs_var])
        self.ekf = NavEkf(x0, P0)
        self.t_s = t_s
        self.history.reset(t_s)
        self.counters["initialized"] += 1

    def _displacement(self, t_m: float) -> tuple[Displacement, float] | None:
        if self.t_s is None:
            return None
        d = self.history.between(t_m, self.t_s)
        return None if d is None else (d, self.t_s - t_m)

    def take_correction(self) -> tuple[float, float]:
        """How far the fixes of a resurfacing moved the position since the last call (m, N/E):
        the drift accumulated under water, which anything estimated in the navigation frame
        meanwhile (the source) is off by as well. Only the fixes of the first
        ``RESURFACE_WINDOW_S`` after ``RESURFACE_GAP_S`` or more without one count: the small
        corrections of continuous fixes and of ranges are noise, not drift, and moving the
        source estimate with them would only add that noise to it."""
        out = (self.correction_n, self.correction_e)
        self.correction_n = self.correction_e = 0.0
        return out

    def _guard(self, ekf: NavEkf, x: np.ndarray, P: np.ndarray, t_s: float) -> None:
        """Undo an update that left the state non-finite; keep the bounds on current and sound
        speed; add what the update moved the position by to the correction."""
        if not ekf.finite():
            ekf.x, ekf.P = x, P
            self._reject(t_s, "numerical")
            return
        if t_s - self.resurfaced_t_s <= RESURFACE_WINDOW_S:
            self.correction_n += float(ekf.x[0] - x[0])
            self.correction_e += float(ekf.x[1] - x[1])
        cur = float(np.hypot(ekf.x[CN], ekf.x[CN + 1]))
        if cur > self.cfg.max_current_mps:
            ekf.x[CN:CN + 2] *= self.cfg.max_current_mps / cur
            self.counters["current_clamped"] += 1
        lo, hi = SOUND_SPEED_BOUNDS_MPS
        if not lo <= ekf.x[CS] <= hi:
            ekf.x[CS] = min(max(ekf.x[CS], lo), hi)
            self.counters["sound_speed_clamped"] += 1

    # ------------------------------------------------------------------ GPS
    def on_gps(self, fix: T.GpsFix) -> None:
        """A fix: its local position (``north_m``/``east_m`` when the driver gives them, else
        from lat/lon about the datum) with std ``hdop * gps_uere_m`` per axis (an unknown HDOP
        counts as ``UNKNOWN_HDOP``)."""
        if not fix.valid:  # no fix (under water), or one the driver refused: counted, not reported each time
            self.counters["gps_not_valid"] += 1
            return
        if fix.north_m is not None and fix.east_m is not None:
            n, e = float(fix.north_m), float(fix.east_m)
        elif is_finite(fix.lat_deg, fix.lon_deg) and abs(fix.lat_deg) <= 90.0 and abs(fix.lon_deg) <= 180.0:
            n, e = to_ned(fix.lat_deg, fix.lon_deg, *self.datum)
        else:
            return self._reject(fix.t_s, "gps_bad_value")
        if not is_finite(fix.t_s, n, e) or abs(n) > MAX_POSITION_M or abs(e) > MAX_POSITION_M:
            return self._reject(fix.t_s, "gps_bad_value")
        hdop = fix.hdop
        if not math.isfinite(hdop):
            hdop = UNKNOWN_HDOP
            self.counters["gps_no_hdop"] += 1
        if not 0.0 < hdop <= MAX_HDOP:
            return self._reject(fix.t_s, "gps_hdop", hdop)
        std = max(hdop, 0.5) * self.cfg.gps_uere_m
        if self.ekf is None:
            self._init(fix.t_s, n, e, std * std)
            self.last_gps_t_s = fix.t_s
            self.last_gps_std_m = std
            return
        placed = self._displacement(fix.t_s)
        if placed is None or abs(placed[1]) > self.cfg.history_s:
            return self._reject(fix.t_s, "gps_stale")
        d, lag = placed
        ekf = self.ekf
        H = past_position_jacobian(lag)
        pred = H @ ekf.x - np.array([d.d_north_m, d.d_east_m])
        nu = np.array([n, e]) - pred
        R = np.array([[std * std + d.q_nn, d.q_ne], [d.q_ne, std * std + d.q_ee]])
        nis = ekf.nis(nu, H, R)
        if not nis <= self.gps_gate:
            self.gps_gated_streak += 1
            if self.gps_gated_streak < self.cfg.gps_reset_after:
                return self._reject(fix.t_s, "gps_gated", nis)
            # the filter, not the GPS, is wrong: take the fix (the position's covariance widened to cover it)
            self.counters["gps_reset"] += 1
            ekf.P[POS, POS] += np.outer(nu, nu) + R
        self.gps_gated_streak = 0
        if fix.t_s - self.last_gps_t_s >= RESURFACE_GAP_S:
            self.resurfaced_t_s = fix.t_s
        x, P = ekf.x.copy(), ekf.P.copy()
        ekf.update(nu, H, R)
        self._guard(ekf, x, P, fix.t_s)
        self.counters["gps_used"] += 1
        self.last_gps_t_s = fix.t_s
        self.last_gps_std_m = std

    # ------------------------------------------------------------------ ranges
    def on_range(self, r: T.Range) -> None:
        if not self.cfg.use_ranges:
            self.counters["range_unused"] += 1
            return
        if r.method != "owtt":
            return self._reject(r.t_s, "range_method")
        if not is_finite(r.t_s, r.owtt_s, r.sender_north_m, r.sender_east_m, r.sender_pos_std_m):
            return self._reject(r.t_s, "range_bad_value")
        if not math.isfinite(r.tx_t_s):
            return self._reject(r.t_s, "range_time_unknown")
        if r.vehicle_id == self.own_id:
            return self._reject(r.t_s, "range_self", r.vehicle_id)
        if r.vehicle_id not in self.team:
            return self._reject(r.t_s, "range_unknown_sender", r.vehicle_id)
        z = self.c_nom * r.owtt_s
        if not 0.0 < z <= self.cfg.max_range_m:
            return self._reject(r.t_s, "range_absurd", z)
        if not 0.0 < r.sender_pos_std_m <= self.cfg.max_sender_std_m:
            return self._reject(r.t_s, "range_sender_uncertain", r.sender_pos_std_m)
        ekf = self.ekf
        if ekf is None:
            return self._reject(r.t_s, "range_no_fix")
        far = self.cfg.max_range_m + 3.0 * (ekf.pos_std_major_m() + r.sender_pos_std_m)
        if math.hypot(r.sender_north_m - ekf.x[0], r.sender_east_m - ekf.x[1]) > far:
            return self._reject(r.t_s, "range_sender_position", r.sender_north_m)
        placed = self._displacement(r.t_s)
        if placed is None or abs(placed[1]) > self.cfg.history_s:
            return self._reject(r.t_s, "range_stale")
        d, lag = placed
        pred, h = range_model(ekf.x, (d.d_north_m, d.d_east_m), lag, r.sender_north_m, r.sender_east_m, self.c_nom)
        scale = self.c_nom / ekf.x[CS]
        if pred < MIN_RANGE_GEOMETRY_M * scale:
            return self._reject(r.t_s, "range_geometry", pred)
        nu = z - pred
        # independent noise: timing, the own dead reckoning since the arrival, a frozen sound speed
        u = h[:2] / scale
        r_ind = self.c_nom**2 * self.timing_var_s2 + scale**2 * (u[0] ** 2 * d.q_nn + 2 * u[0] * u[1] * d.q_ne
                                                                    + u[1] ** 2 * d.q_ee)
        if ekf.P[CS, CS] == 0.0:
            r_ind += (h[CS] * self.cfg.sound_speed_std_mps) ** 2
        r_dep = (scale * r.sender_pos_std_m) ** 2
        independent = bool(r.sender_flags & (FLAG_TOPSIDE | FLAG_AT_SURFACE)) \
            or self.cfg.teammate_fusion == "independent"
        H = h.reshape(1, DIM)
        nis = ekf.nis(np.array([nu]), H, np.array([[r_ind + r_dep]]))
        if not nis <= self.range_gate:
            return self._reject(r.t_s, "range_gated", nis)
        x, P = ekf.x.copy(), ekf.P.copy()
        if independent:
            ekf.update(np.array([nu]), H, np.array([[r_ind + r_dep]]))
        else:
            ekf.split_ci_update(nu, h, r_ind, r_dep)
        self._guard(ekf, x, P, r.t_s)
        kind = "topside" if r.sender_flags & FLAG_TOPSIDE else ("surfaced" if independent else "teammate")
        self.counters[f"range_used_{kind}"] += 1
        self.last_range_t_s = r.t_s

    # ------------------------------------------------------------------ dead reckoning
    def _inputs(self, now: float) -> tuple[float, float] | None:
        compass = self.bus.latest(T.COMPASS)
        speed = self.bus.latest(T.SPEED)
        if compass is None or speed is None:
            return None
        if not is_finite(compass.heading_rad, speed.speed_mps) or not 0.0 <= speed.speed_mps < 20.0:
            self.counters["dr_bad_value"] += 1
            return None
        if now - compass.t_s > STALE_S or now - speed.t_s > STALE_S:
            self.counters["dr_stale"] += 1
            return None
        return compass.heading_rad, speed.speed_mps

    def _water_step(self, dt: float, heading: float, speed: float) -> tuple[float, float, np.ndarray]:
        dpsi = wrap_pi(heading - self.heading)
        self.yaw_rate = dpsi / dt
        psi = self.heading + 0.5 * dpsi
        v = 0.5 * (self.speed + speed)
        c, s = math.cos(psi), math.sin(psi)
        c_ = self.cfg
        grow = dt * (2.0 * c_.dr_error_time_s + dt)
        along = c_.speed_std_mps**2 * grow
        cross = (v * c_.heading_std_rad) ** 2 * grow
        Q = np.array([[c * c * along + s * s * cross, c * s * (along - cross)],
                      [c * s * (along - cross), s * s * along + c * c * cross]])
        return v * dt * c, v * dt * s, Q

    def step(self) -> None:
        """Predict to now from the latest compass and speed, and publish ``nav``."""
        now = self.bus.clock.now_s()
        inputs = self._inputs(now) if self.dead_reckoning else None
        if inputs is not None and not self.have_inputs:  # nothing to average the first reading with
            self.heading, self.speed = inputs
            self.have_inputs = True
        ekf = self.ekf
        if ekf is not None and self.t_s is not None and now > self.t_s:
            dt = now - self.t_s
            if inputs is not None:
                dn, de, Q = self._water_step(dt, *inputs)
            else:
                dn, de, Q = 0.0, 0.0, np.zeros((2, 2))
                self.yaw_rate = 0.0
            ekf.predict(dt, (dn, de), Q, self.q_current, self.q_sound_speed)
            self.history.append(now, dn, de, (float(Q[0, 0]), float(Q[0, 1]), float(Q[1, 1])))
            self.t_s = now
        if inputs is not None:
            self.heading, self.speed = inputs
        if ekf is None:
            return
        self.publish(now)

    def publish(self, now: float) -> None:
        ekf = self.ekf
        assert ekf is not None
        source = "gps" if now - self.last_gps_t_s < GPS_SOURCE_S else (
            "range" if now - self.last_range_t_s < RANGE_SOURCE_S else "dr")
        x = ekf.x.tolist()
        P = ekf.P.tolist()
        cs_std = math.sqrt(P[CS][CS]) if P[CS][CS] > 0.0 else self.cfg.sound_speed_std_mps
        self.bus.publish(T.NAV, T.NavState(
            now, x[0], x[1], self.heading, self.speed, self.yaw_rate, major_std(P[0][0], P[0][1], P[1][1]),
            x[CN], x[CN + 1], source, (P[0][0], P[0][1], P[1][1]),
            major_std(P[CN][CN], P[CN][CN + 1], P[CN + 1][CN + 1]), x[CS], cs_std))
        if now - self.last_health_t_s >= HEALTH_PERIOD_S:
            self.last_health_t_s = now
            self.bus.publish(T.HEALTH, T.Health(now, "navigation", source, tuple(sorted(self.counters.items()))))
