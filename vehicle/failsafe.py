"""Failsafes (issue 10): watch the vehicle's health and topics, and override the command the
mission and the controller give before it goes to the autopilot.

:meth:`Failsafe.filter` is called with every command the node computes (once per control
period). It evaluates the checks below, publishes ``failsafe`` events when a condition starts,
changes or clears, applies the most severe active action and then the actuator limits.

=================  =========================================================================
check              what happens (``failsafe:`` config keys)
=================  =========================================================================
stop               ``cotrack run`` got SIGTERM/SIGINT: ``service.stop_action``
abort              an ``abort`` message (the topside node): ``abort_action``, latched (a ground
                   station's abort, ``gcs_command``, ends the mission itself: ``vehicle/node.py``)
max_mission_time   mission time past ``max_mission_s``: surface
region             outside ``region_polygon_ne_m``: turn back toward it; more than
                   ``region_surface_m`` outside: surface
comms              no teammate packet for ``comms_t1_s``: carry on with the observer (logged);
                   ``comms_t2_s``: loiter at a safe standoff; ``comms_loiter_s`` more: surface
array_stale        tracking and the array driver not running (stale: no data; or reconnecting) for
                   ``array_stale_s``: hold course; ``array_hold_s`` more: loiter (no bearing alone
                   is no failure: the source may be out of range)
navigation         navigation std above ``nav_max_std_m``: surface for a GPS fix (until below
                   ``nav_recovered_std_m``), the controller's speed and turn kept
autopilot_lost     the autopilot driver not running for ``autopilot_lost_s``: logged (the
                   autopilot's own failsafe acts; the driver keeps reconnecting)
device_lost:NAME   a driver not connected for ``device_lost_s``: logged; that sensor's own
                   check above acts
limits             always: speed, yaw rate and depth limited in value and in rate
=================  =========================================================================

Severity: surface > zero_speed > loiter > hold_course > turn_back > surface_for_fix > log.
``surface_for_fix`` only sets the depth to 0, so it combines with any motion. A command's
absolute heading (``heading_rad``) passes through; holding course sets it to the heading when the
hold began, turning back to the heading toward the region, the other actions clear it (NaN: the
yaw rate rules). Frames: local NED, metres; headings clockwise from north, rad; a positive yaw
rate turns to starboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.geometry import wrap_2pi, wrap_pi
from vehicle.region import nearest_on_boundary, signed_distance
from vehicle.scheduler import Scheduler

SEVERITY = {"surface": 6, "zero_speed": 5, "loiter": 4, "hold_course": 3, "turn_back": 2,
            "surface_for_fix": 1, "log": 0}
TURN_GAIN = 0.5  # rad/s per rad of heading error when steering to a target heading
MISSION_GRACE_S = 60.0


NOT_DEVICES = frozenset({"navigation", "link", "log"})  # health records that are not a driver's


@dataclass(frozen=True)
class Condition:
    name: str
    action: str
    detail: str = ""


class Failsafe:
    def __init__(self, cfg: VehicleConfig, bus: Bus, scheduler: Scheduler) -> None:
        self.cfg = cfg
        self.fs = cfg.failsafe
        self.bus = bus
        self.poly: list[tuple[float, float]] = [(float(v[0]), float(v[1])) for v in self.fs.region_polygon_ne_m]
        self.active: dict[str, Condition] = {}
        self.start_s = bus.clock.now_s()
        self.last_packet_s: float | None = None
        self.track_since_s: float | None = None
        self.moving_since_s: float | None = None
        self.health: dict[str, tuple[str, float]] = {}
        self.left_run_s: dict[str, float] = {}  # component -> when it last left the run state
        self.abort: T.AbortRequest | None = None
        self.stop_action: str | None = None
        self.last_out: T.Command | None = None
        self.hold_heading_rad: float | None = None
        scheduler.on(T.PACKET_RX, self._on_packet)
        scheduler.on(T.HEALTH, self._on_health)
        scheduler.on(T.ABORT, self._on_abort)

    # ------------------------------------------------------------------ inputs
    def _on_packet(self, p: T.PacketReceived) -> None:
        if p.accepted:
            self.last_packet_s = p.t_s

    def _on_health(self, h: T.Health) -> None:
        """Per component: its state and since when it has been down (not ``run`` for the
        autopilot; in connect/configure/recover for the others), kept across a
        recover/configure cycle of failed reconnections. Only devices: the navigation filter's
        and the link's records say where their numbers come from, not that a device is lost
        (navigation has its own condition, on its std)."""
        if h.component in NOT_DEVICES:
            return
        if h.state == "run":
            self.left_run_s.pop(h.component, None)
        elif h.component not in self.left_run_s:
            self.left_run_s[h.component] = h.t_s
        old = self.health.get(h.component)
        up = ("run",) if h.component == "autopilot" else ("run", "stale", "ok")
        if h.state in up:
            self.health[h.component] = (h.state, h.t_s)
        elif old is None or old[0] in up:
            self.health[h.component] = (h.state, h.t_s)
        else:
            self.health[h.component] = (h.state, old[1])

    def _on_abort(self, a: T.AbortRequest) -> None:
        if self.abort is None:
            self.abort = a

    def request_stop(self, action: str) -> None:
        """The service is stopping: command ``action`` (``zero_speed`` or ``surface``) from now on."""
        self.stop_action = action

    # ------------------------------------------------------------------ checks
    def _conditions(self, now: float, phase: str, nav: T.NavState | None) -> dict[str, Condition]:
        fs, out = self.fs, {}
        if self.stop_action:
            out["stop"] = Condition("stop", self.stop_action, "service stopping")
        if self.abort is not None:
            out["abort"] = Condition("abort", fs.abort_action, f"from {self.abort.source}: {self.abort.reason}")
        limit = fs.max_mission_s or self.cfg.mission.max_duration_s + MISSION_GRACE_S
        if now >= limit:
            out["max_mission_time"] = Condition("max_mission_time", "surface", f"limit {limit:g} s")
        if self.poly and nav is not None:
            d = signed_distance(self.poly, nav.north_m, nav.east_m)
            if d > fs.region_surface_m:
                out["region"] = Condition("region", "surface", f"{d:.0f} m outside")
            elif d > 0.0 or ("region" in self.active and d > -fs.region_reentry_m):
                out["region"] = Condition("region", "turn_back", f"{d:.0f} m outside")
        moving = phase not in ("wait", "done")
        if moving and self.moving_since_s is None:
            self.moving_since_s = now
        if phase == "track" and self.track_since_s is None:
            self.track_since_s = now
        if len(self.cfg.team) > 1 and moving and self.moving_since_s is not None:
            ref = self.last_packet_s if self.last_packet_s is not None else self.moving_since_s
            silent = now - ref
            if fs.comms_t2_s and silent > fs.comms_t2_s + fs.comms_loiter_s:
                out["comms"] = Condition("comms", "surface", f"no teammate packet for {silent:.0f} s")
            elif fs.comms_t2_s and silent > fs.comms_t2_s:
                out["comms"] = Condition("comms", "loiter", f"no teammate packet for {silent:.0f} s")
            elif fs.comms_t1_s and silent > fs.comms_t1_s:
                out["comms"] = Condition("comms", "log", f"no teammate packet for {silent:.0f} s: observer only")
        left = self.left_run_s.get("array")
        if phase == "track" and fs.array_stale_s and left is not None:
            stale = now - max(left, self.track_since_s or left)
            state = self.health["array"][0]
            if stale > fs.array_stale_s + fs.array_hold_s:
                out["array_stale"] = Condition("array_stale", "loiter", f"array {state} for {stale:.0f} s")
            elif stale > fs.array_stale_s:
                out["array_stale"] = Condition("array_stale", "hold_course", f"array {state} for {stale:.0f} s")
        if fs.nav_max_std_m and nav is not None and moving:
            lim = fs.nav_recovered_std_m if "navigation" in self.active else fs.nav_max_std_m
            if nav.pos_std_m > lim:
                out["navigation"] = Condition("navigation", "surface_for_fix", f"position std {nav.pos_std_m:.1f} m")
        for comp, (state, since) in sorted(self.health.items()):
            down = now - since
            if comp == "autopilot":
                if state != "run" and down > fs.autopilot_lost_s:
                    out["autopilot_lost"] = Condition("autopilot_lost", "log", f"{state} for {down:.0f} s")
            elif state not in ("run", "stale", "ok") and down > fs.device_lost_s:
                out[f"device_lost:{comp}"] = Condition(f"device_lost:{comp}", "log", f"{state} for {down:.0f} s")
        return out

    def _publish_changes(self, now: float, conds: dict[str, Condition]) -> None:
        for name, c in conds.items():
            old = self.active.get(name)
            if old is None or old.action != c.action:
                self.bus.publish(T.FAILSAFE, T.FailsafeEvent(now, name, c.action, True, c.detail))
        for name, c in self.active.items():
            if name not in conds:
                self.bus.publish(T.FAILSAFE, T.FailsafeEvent(now, name, c.action, False, "cleared"))
        self.active = conds

    # ------------------------------------------------------------------ actions
    def _steer(self, target_rad: float, heading_rad: float) -> float:
        lim = self.cfg.control.yaw_rate_max_rad_s
        return max(-lim, min(lim, TURN_GAIN * wrap_pi(target_rad - heading_rad)))

    def _loiter(self, nav: T.NavState | None) -> tuple[float, float]:
        fs = self.fs
        est = self.bus.latest(T.SOURCE_ESTIMATE)
        if nav is not None and est is not None and fs.loiter_standoff_m > 0.0:
            dn, de = nav.north_m - est.north_m, nav.east_m - est.east_m
            if math.hypot(dn, de) < fs.loiter_standoff_m:  # open out from the source first
                return fs.loiter_speed_mps, self._steer(math.atan2(de, dn), nav.heading_rad)
        return fs.loiter_speed_mps, fs.loiter_speed_mps / fs.loiter_radius_m

    def _motion(self, action: str, cmd: T.Command, nav: T.NavState | None) -> tuple[float, float, float]:
        """(speed, yaw rate, absolute heading or NaN) for ``action``."""
        if action in ("surface", "zero_speed"):
            return 0.0, 0.0, math.nan
        if action == "loiter":
            return (*self._loiter(nav), math.nan)
        if action == "hold_course":
            if self.hold_heading_rad is None:
                self.hold_heading_rad = nav.heading_rad if nav is not None else math.nan
            return self.cfg.control.speed_nominal_mps, 0.0, self.hold_heading_rad
        if action == "turn_back" and nav is not None:
            d, pn, pe = nearest_on_boundary(self.poly, nav.north_m, nav.east_m)
            dn, de = pn - nav.north_m, pe - nav.east_m
            if d > 0.0 and signed_distance(self.poly, nav.north_m, nav.east_m) < 0.0:
                dn, de = -dn, -de  # inside, near the edge: head inward
            target = math.atan2(de, dn) if d > 0.0 else nav.heading_rad
            return self.fs.return_speed_mps, self._steer(target, nav.heading_rad), wrap_2pi(target)
        return cmd.speed_mps, cmd.yaw_rate_rad_s, cmd.heading_rad

    def filter(self, cmd: T.Command) -> T.Command:
        """The command to send: ``cmd`` overridden by the active failsafes, then limited."""
        now = cmd.t_s
        nav = self.bus.latest(T.NAV)
        conds = self._conditions(now, cmd.mode, nav)
        self._publish_changes(now, conds)
        acting = [c for c in conds.values() if c.action not in ("log", "surface_for_fix")]
        speed, yaw, depth, mode, heading = cmd.speed_mps, cmd.yaw_rate_rad_s, cmd.depth_m, cmd.mode, cmd.heading_rad
        urgent = False
        if not any(c.action == "hold_course" for c in acting):
            self.hold_heading_rad = None
        if acting:
            top = max(acting, key=lambda c: SEVERITY[c.action])
            urgent = top.action in ("surface", "zero_speed")
            speed, yaw, heading = self._motion(top.action, cmd, nav)
            mode = f"failsafe:{top.name}"
            if top.action == "surface":
                depth = 0.0
        if any(c.action == "surface_for_fix" for c in conds.values()):
            depth = 0.0
            if not acting:
                mode = "failsafe:navigation"
        out = self._limit(T.Command(now, speed, yaw, depth, mode, heading), urgent)
        self.last_out = out
        return out

    def _limit(self, c: T.Command, urgent: bool = False) -> T.Command:
        """Value limits, then rate limits from the last command sent (an ``urgent`` stop or
        surface goes to zero speed and turn at once: the autopilot brings the vehicle there)."""
        fs = self.fs
        speed = c.speed_mps if math.isfinite(c.speed_mps) else 0.0
        yaw = c.yaw_rate_rad_s if math.isfinite(c.yaw_rate_rad_s) else 0.0
        depth = c.depth_m if math.isfinite(c.depth_m) else 0.0
        speed = max(0.0, min(fs.speed_max_mps, speed))
        yaw = max(-fs.yaw_rate_max_rad_s, min(fs.yaw_rate_max_rad_s, yaw))
        depth = max(0.0, min(fs.depth_max_m, depth))
        prev = self.last_out
        p_speed, p_yaw, p_depth, p_t = (prev.speed_mps, prev.yaw_rate_rad_s, prev.depth_m, prev.t_s) if prev \
            else (0.0, 0.0, 0.0, self.start_s)
        dt = max(0.0, c.t_s - p_t)
        for rate, cur, old in ((fs.accel_max_mps2, "speed", p_speed), (fs.yaw_accel_max_rad_s2, "yaw", p_yaw),
                               (fs.depth_rate_max_mps, "depth", p_depth)):
            if rate <= 0.0 or (urgent and cur != "depth"):
                continue
            step = rate * dt
            if cur == "speed":
                speed = max(old - step, min(old + step, speed))
            elif cur == "yaw":
                yaw = max(old - step, min(old + step, yaw))
            else:
                depth = max(old - step, min(old + step, depth))
        heading = c.heading_rad if math.isfinite(c.heading_rad) else math.nan
        return T.Command(c.t_s, speed, yaw, depth, c.mode, heading)

    def summary(self) -> str:
        """``ok`` or the active conditions with their actions, for the service status line."""
        if not self.active:
            return "ok"
        return ", ".join(f"{c.name}={c.action}" for c in self.active.values())
