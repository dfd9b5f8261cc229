"""One vehicle's flight software on its bus: navigation, tracker, fusion, observer,
control, mission and the team link, as scheduler tasks (design.md, The vehicle process).

Data flow per control period (math.md 4.2): bearings update the GEKF as they arrive;
then packets received this period correct the teammate copies and are fused into the
source estimate (eq. 5); the centralized law is evaluated on [own state, copies] with
the own estimate; the own command goes to the autopilot and every copy is moved with
the command computed for it (eq. 6).
"""

from __future__ import annotations

import math

from vehicle import topics as T
from vehicle.acoustics.tow import array_position
from vehicle.bus import Bus
from vehicle.comms import state_packet as sp
from vehicle.comms.auth import PacketAuth, load_key
from vehicle.comms.link import Link
from vehicle.comms.ranging import OwttRanging
from vehicle.comms.schedule import TdmaSchedule
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.control.law import ControlLaw, GradientLaw
from vehicle.dynamics import Dynamics, State
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.model_selection import make_tracker
from vehicle.failsafe import Failsafe
from vehicle.geometry import is_finite, wrap_pi
from vehicle.mission import Mission
from vehicle.navigation.navigator import Navigator
from vehicle.observer import TeamObserver
from vehicle.scheduler import Scheduler

TRANSIT_HEADING_GAIN = 0.3  # rad/s per rad of heading error while in transit


class VehicleNode:
    def __init__(self, cfg: VehicleConfig, bus: Bus, scheduler: Scheduler, law: ControlLaw | None = None) -> None:
        self.cfg = cfg
        self.bus = bus
        self.sched = scheduler
        self.noise = cfg.array.noise_model()
        self.dyn = Dynamics(cfg.dynamics.speed_tau_s, cfg.dynamics.yaw_tau_s, cfg.dynamics.substep_s)
        self.nav = Navigator(bus, cfg.navigation, (cfg.datum_lat_deg, cfg.datum_lon_deg), cfg.id, cfg.team,
                             cfg.comms.sound_speed_mps)
        self.tracker = make_tracker(cfg.tracker, self.noise, cfg.array.max_abs_bearing_rad)
        self.law: ControlLaw = law or GradientLaw(cfg.control, self.noise)
        self.observer = TeamObserver(cfg.observer, self.dyn)
        self.mission = Mission(cfg.mission)
        self.failsafe = Failsafe(cfg, bus, scheduler)
        schedule = TdmaSchedule(cfg.comms.interval_s, tuple(cfg.team), cfg.id)
        auth = None  # fail closed: without comms.authenticate: false, no key is a start-up error
        if cfg.comms.authenticate:
            auth = PacketAuth(load_key(cfg.comms.key_file), cfg.comms.team_id, cfg.comms.replay_window_s)
        self.link = Link(bus, schedule, cfg.comms.max_packet_age_s, auth=auth,
                         ranging=OwttRanging(bus, schedule, cfg.comms.sound_speed_mps))
        self.teammate_tracking: dict[int, bool] = {}
        self.last_cmd = (0.0, 0.0)
        self.fusion_events = 0
        self.rejected: dict[str, int] = {}

        scheduler.on(T.GPS, self.nav.on_gps)
        scheduler.on(T.BEARING, self.on_bearing)
        scheduler.on(T.MODEM_RX, self.link.on_frame)
        scheduler.on(T.RANGE, self.nav.on_range)
        scheduler.on(T.GCS_COMMAND, self.on_gcs_command)
        scheduler.every(cfg.navigation.period_s, self.nav.step, "navigation")
        scheduler.every(cfg.control.period_s, self.control_step, "control", phase_s=cfg.control.period_s)
        clock = bus.clock
        first = self.link.schedule.next_send_utc(clock.utc_s() + 1e-6)
        scheduler.every(cfg.comms.interval_s, self.send_state, "tdma", phase_s=first - clock.utc_s())

    # ------------------------------------------------------------------ bearings
    def _reject(self, t_s: float, reason: str, value: float) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.bus.publish(T.REJECTED, T.MeasurementRejected(t_s, reason, value))

    def on_bearing(self, b: T.Bearing) -> None:
        nav = self.bus.latest(T.NAV)
        if nav is None:
            return self._reject(b.t_s, "no_navigation", b.h_rad)
        if not is_finite(b.h_rad, b.sigma_rad2, b.snr_db, b.array_heading_rad) or abs(b.h_rad) > 0.5 * math.pi + 1e-9:
            return self._reject(b.t_s, "bad_value", b.h_rad if math.isfinite(b.h_rad) else 0.0)
        if b.turning:
            return self._reject(b.t_s, "turning", b.h_rad)
        if abs(b.h_rad) > self.cfg.array.max_abs_bearing_rad:
            return self._reject(b.t_s, "near_endfire", b.h_rad)
        if self.mission.phase in ("wait", "done"):
            return
        g = 10.0 ** (-b.snr_db / 10.0)
        # array position: the nav solution propagated to the bearing time, then the tow
        # length back along the array axis (vehicle/acoustics/tow.py; the sensor reports
        # that axis, which lags the vehicle heading in a turn)
        dt = b.t_s - nav.t_s
        q_n, q_e = array_position(nav.north_m + dt * nav.speed_mps * math.cos(nav.heading_rad),
                                  nav.east_m + dt * nav.speed_mps * math.sin(nav.heading_rad),
                                  b.array_heading_rad, self.cfg.array.tow_length_m)
        if not self.tracker.started:
            self.tracker.start(b.t_s, b.h_rad, q_n, q_e, b.array_heading_rad, g_measured=g)
            return
        reason = self.tracker.update(b.t_s, b.h_rad, g, q_n, q_e, b.array_heading_rad, nav.pos_std_m)
        if reason == "restart":
            self.bus.publish(T.SIDE_RESOLVED, T.SideResolved(b.t_s, 0, "restart", 0.0))
            return
        if reason != "ok":
            return self._reject(b.t_s, reason, b.h_rad)
        if self.tracker.try_resolve_by_turns():
            self.bus.publish(T.SIDE_RESOLVED, T.SideResolved(b.t_s, self.tracker.resolved_side,
                                                             self.tracker.resolved_how, abs(self.tracker.llr())))

    # ------------------------------------------------------------------ ground station
    def on_gcs_command(self, cmd: T.GcsCommand) -> None:
        """A ground station's mission start or abort (the telemetry driver acknowledged it). An
        abort ends the mission at once: the phase change and a stop-and-surface command are
        published now, not at the next control step."""
        now = self.bus.clock.now_s()
        if cmd.kind == "mission_start":
            self.mission.start()
        elif cmd.kind == "abort" and self.mission.abort():
            self.bus.publish(T.MISSION, T.MissionState(now, self.mission.phase, self.mission.reason))
            self.last_cmd = (0.0, 0.0)
            self.bus.publish(T.COMMAND, T.Command(now, 0.0, 0.0, self.mission.depth_m(now), self.mission.phase))

    # ------------------------------------------------------------------ comms
    def send_state(self) -> None:
        nav = self.bus.latest(T.NAV)
        if nav is None:
            return
        clock = self.bus.clock
        flags = 0
        best = self.tracker.best()
        src = (0.0, 0.0)
        vel = (0.0, 0.0)
        cov = (1e6, 0.0, 1e6)
        if best is not None:
            flags |= sp.FLAG_ESTIMATE_VALID
            src = (best.x[0], best.x[1])
            cov = (best.P[0][0], best.P[0][1], best.P[1][1])
            if len(best.x) >= 4:  # a constant-velocity estimate (clamped to the packet's +-1.27 m/s)
                flags |= sp.FLAG_VELOCITY_VALID
                vel = (best.x[2], best.x[3])
            if self.tracker.resolved_side:
                flags |= sp.FLAG_SIDE_RESOLVED
        if self.mission.phase == "track":
            flags |= sp.FLAG_TRACKING
        if nav.source == "gps":
            flags |= sp.FLAG_AT_SURFACE
        stamp = clock.utc_s() - (clock.now_s() - nav.t_s)
        self.link.send(sp.StatePacket(
            self.cfg.id, stamp, nav.north_m, nav.east_m, nav.heading_rad, nav.speed_mps, nav.yaw_rate_rad_s,
            src[0], src[1], vel[0], vel[1], cov, flags, nav.pos_std_m))

    def _absorb_packets(self, now: float) -> list[TeammateEstimate]:
        estimates = []
        for rx in self.link.take():
            p = rx.packet
            if p.flags & sp.FLAG_TOPSIDE:
                continue  # the support boat: its ranges are the navigation's; it is no teammate to steer
            reported: State = (p.north_m, p.east_m, p.heading_rad, p.speed_mps, p.yaw_rate_rad_s)
            j = p.sender_id
            if j not in self.observer.copies:
                self.observer.init_copy(j, reported, rx.stamp_s)
            self.observer.correct(j, reported, rx.stamp_s, now)
            self.teammate_tracking[j] = bool(p.flags & sp.FLAG_TRACKING)
            if p.flags & sp.FLAG_ESTIMATE_VALID:
                vn, cne, ve = p.source_cov
                x = [p.source_north_m, p.source_east_m]
                if p.flags & sp.FLAG_VELOCITY_VALID:
                    x += [p.source_vel_north_mps, p.source_vel_east_mps]
                # stamped: the tracker time-aligns it with its source model (fusion.align)
                estimates.append(TeammateEstimate(j, x, [[vn, cne], [cne, ve]],
                                                  bool(p.flags & sp.FLAG_SIDE_RESOLVED), rx.stamp_s))
        return estimates

    # ------------------------------------------------------------------ control
    def control_step(self) -> None:
        now = self.bus.clock.now_s()
        nav = self.bus.latest(T.NAV)
        dn, de = self.nav.take_correction()
        if self.tracker.started and (dn or de):
            self.tracker.shift_frame(dn, de)  # the source was placed from positions off by as much
        estimates = self._absorb_packets(now)
        if self.tracker.started and estimates:
            self.tracker.predict(now)
            out = self.tracker.fuse(estimates)
            if out.resolved_by is not None or out.adopted_from:
                llr = self.tracker.llr()
                self.bus.publish(T.SIDE_RESOLVED, T.SideResolved(now, self.tracker.resolved_side,
                                                                 self.tracker.resolved_how,
                                                                 llr if math.isfinite(llr) else 0.0))
            if out.senders:
                self.fusion_events += 1
            self.bus.publish(T.FUSION, T.FusionEvent(now, out.senders, out.rejected, out.shift_m, out.adopted_from))
        n = nav.north_m if nav else 0.0
        e = nav.east_m if nav else 0.0
        if self.mission.update(now, nav is not None, self.tracker.started, n, e):
            self.bus.publish(T.MISSION, T.MissionState(now, self.mission.phase, self.mission.reason))
            if self.mission.phase == "track":
                for j in self.observer.copies:
                    self.teammate_tracking.setdefault(j, True)
        # after the phase: the start at the surface begins with the step that leaves wait
        if nav is not None and self.mission.update_navigation(now, nav.pos_std_m, nav.source == "gps"):
            self.bus.publish(T.MISSION, T.MissionState(now, self.mission.phase, self.mission.nav_surfacing.reason))
        phase = self.mission.phase
        best = self.tracker.best()
        cmds: dict[int, tuple[float, float]] = {}
        if nav is not None and phase == "track" and best is not None:
            own: State = (nav.north_m, nav.east_m, nav.heading_rad, nav.speed_mps, nav.yaw_rate_rad_s)
            ids = [self.cfg.id] + [j for j in sorted(self.observer.copies)]
            team = [own] + [self.observer.copies[j].state for j in ids[1:]]
            # while the side is unresolved, keep clear of the mirror image too: the source may be there
            mirror = self.tracker.other()
            clear = ((mirror.x[0], mirror.x[1]),) if mirror is not None and not self.tracker.resolved_side else ()
            law_cmds, res = self.law.commands(best.x[0], best.x[1], _largest_std(best.P), team, clear)
            cmds = dict(zip(ids, law_cmds))
            gnorm = math.sqrt(sum(g[0] ** 2 + g[1] ** 2 + g[2] ** 2 for g in res.grads))
            self.bus.publish(T.OBJECTIVE, T.ObjectiveValue(now, res.ln_j, res.standoff_cost, gnorm))
        own_cmd = cmds.get(self.cfg.id)
        if own_cmd is None:
            if phase == "transit" and nav is not None:
                err = wrap_pi(self.cfg.mission.transit_heading_rad - nav.heading_rad)
                lim = self.cfg.control.yaw_rate_max_rad_s
                own_cmd = (self.cfg.mission.transit_speed_mps, max(-lim, min(lim, TRANSIT_HEADING_GAIN * err)))
            else:
                own_cmd = (0.0, 0.0)
        self.last_cmd = own_cmd
        self.bus.publish(T.COMMAND, self.failsafe.filter(T.Command(now, own_cmd[0], own_cmd[1],
                                                                   self.mission.depth_m(now), phase)))
        T_s = self.cfg.control.period_s
        for j, copy in self.observer.copies.items():
            cmd = cmds.get(j) if self.teammate_tracking.get(j, False) else None
            if cmd is None:  # dead reckoning at the reported speed and turn rate
                cmd = (copy.state[3], copy.state[4])
            self.observer.advance(j, cmd[0], cmd[1], now, T_s)
            s = copy.state
            self.bus.publish(T.TEAMMATE, T.TeammateCopy(now, j, s[0], s[1], s[2], s[3],
                                                        now - (copy.last_packet_t_s or now)))
        if best is not None:
            P = best.P
            self.bus.publish(T.SOURCE_ESTIMATE, T.SourceEstimate(
                now, best.x[0], best.x[1], tuple(best.x), tuple(v for row in P for v in row),
                self.tracker.resolved_side, len(self.tracker.hypotheses), self.tracker.updates, self.tracker.rejected))


def _largest_std(P: list[list[float]]) -> float:
    """Standard deviation along the major axis of the position block of P."""
    a, b, d = P[0][0], P[0][1], P[1][1]
    return math.sqrt(max(0.0, 0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + b * b)))
