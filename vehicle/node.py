"""One vehicle's flight software on its bus: navigation, tracker, fusion, observer,
control, mission and the team link, as scheduler tasks (design.md, The vehicle process).

Data flow per control period (math.md 4.2): bearings update the GEKF as they arrive;
then packets received this period correct the teammate copies and are fused into the
source estimate (eq. 5); the control half (``vehicle.pilot``: mission phase, the
centralized law on [own state, copies], the safety filter) gives the own command, which
goes to the autopilot, and every copy is moved with the command computed for it (eq. 6).
OWTT ranges (the ``range`` topic) go to the navigation filter (``vehicle.navigation``); a
resurfacing's correction of the drift moves the source estimate and the copies with it.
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
from vehicle.control.interface import ControlLaw
from vehicle.dynamics import Dynamics, State
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.model_selection import make_tracker
from vehicle.failsafe import Failsafe
from vehicle.geometry import is_finite
from vehicle.navigation.navigator import Navigator
from vehicle.observer import TeamObserver
from vehicle.pilot import Pilot
from vehicle.scheduler import Scheduler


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
        self.observer = TeamObserver(cfg.observer, self.dyn)
        self.failsafe = Failsafe(cfg, bus, scheduler)
        self.pilot = Pilot(cfg, bus, self.tracker, self.observer, law, command_filter=self.failsafe.filter)
        self.law: ControlLaw = self.pilot.law
        self.mission = self.pilot.mission
        schedule = TdmaSchedule(cfg.comms.interval_s, tuple(cfg.team), cfg.id)
        auth = None  # fail closed: without comms.authenticate: false, no key is a start-up error
        if cfg.comms.authenticate:
            auth = PacketAuth(load_key(cfg.comms.key_file), cfg.comms.team_id, cfg.comms.replay_window_s)
        self.link = Link(bus, schedule, cfg.comms.max_packet_age_s, auth=auth,
                         ranging=OwttRanging(bus, schedule, cfg.comms.sound_speed_mps))
        self.teammate_tracking = self.pilot.teammate_tracking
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
            self.tracker.start(b.t_s, b.h_rad, q_n, q_e, b.array_heading_rad, self.pilot.range_hint_m(q_n, q_e),
                               g_measured=g)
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
            self.pilot.last_cmd = (0.0, 0.0)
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
        if self.mission.phase in ("track", "join"):  # the law runs: its copies predict it
            flags |= sp.FLAG_TRACKING
        if nav.source == "gps":
            flags |= sp.FLAG_AT_SURFACE
        stamp = clock.utc_s() - (clock.now_s() - nav.t_s)
        sent = None
        if best is not None:
            sent = TeammateEstimate(self.cfg.id, [*src, *vel] if flags & sp.FLAG_VELOCITY_VALID else list(src),
                                    [[cov[0], cov[1]], [cov[1], cov[2]]], bool(self.tracker.resolved_side), nav.t_s)
        self.pilot.note_sent(clock.now_s(), (nav.north_m, nav.east_m, nav.heading_rad, nav.speed_mps,
                                             nav.yaw_rate_rad_s), bool(flags & sp.FLAG_TRACKING), sent)
        self.link.send(sp.StatePacket(
            self.cfg.id, stamp, nav.north_m, nav.east_m, nav.heading_rad, nav.speed_mps, nav.yaw_rate_rad_s,
            src[0], src[1], vel[0], vel[1], cov, flags, nav.pos_std_m))

    def _absorb_packets(self, now: float) -> list[TeammateEstimate]:
        estimates = []
        nav = self.bus.latest(T.NAV)
        cur = (nav.current_north_mps, nav.current_east_mps) if nav is not None else (0.0, 0.0)
        for rx in self.link.take():
            p = rx.packet
            if p.flags & sp.FLAG_TOPSIDE:
                continue  # the support boat: its ranges are the navigation's; it is no teammate to steer
            reported: State = (p.north_m, p.east_m, p.heading_rad, p.speed_mps, p.yaw_rate_rad_s)
            j = p.sender_id
            if j not in self.observer.copies:
                self.observer.init_copy(j, reported, rx.stamp_s)
            self.observer.correct(j, reported, rx.stamp_s, now, *cur)
            self.teammate_tracking[j] = bool(p.flags & sp.FLAG_TRACKING)
            self.observer.note_tracking(j, bool(p.flags & sp.FLAG_TRACKING), rx.stamp_s)
            if p.flags & sp.FLAG_ESTIMATE_VALID:
                vn, cne, ve = p.source_cov
                x = [p.source_north_m, p.source_east_m]
                if p.flags & sp.FLAG_VELOCITY_VALID:
                    x += [p.source_vel_north_mps, p.source_vel_east_mps]
                # stamped: the tracker time-aligns it with its source model (fusion.align)
                estimates.append(TeammateEstimate(j, x, [[vn, cne], [cne, ve]],
                                                  bool(p.flags & sp.FLAG_SIDE_RESOLVED), rx.stamp_s))
        # one estimate per teammate, its newest: packets queued while this process was down (or a
        # burst) are the same teammate's belief, and fusing each would count it several times
        newest: dict[int, TeammateEstimate] = {}
        for est in estimates:
            old = newest.get(est.sender)
            if old is None or (est.stamp_s or 0.0) >= (old.stamp_s or 0.0):
                newest[est.sender] = est
        return list(newest.values())

    # ------------------------------------------------------------------ control
    def _check_lost(self, now: float) -> None:
        """Tracking with no usable own bearing for ``tracker.lost_after_s`` while the array runs
        (a dead array is the failsafes' business): the source has left the picture the estimate
        holds. Dropping it sends the mission to join or search (``vehicle.mission``)."""
        lost_s = self.cfg.tracker.lost_after_s
        last = self.tracker.last_bearing_t_s
        if (lost_s <= 0.0 or self.mission.phase != "track" or not self.tracker.started or last is None
                or now - last <= lost_s or "array_stale" in self.failsafe.active):
            return
        self.tracker.drop()
        self.bus.publish(T.SIDE_RESOLVED, T.SideResolved(now, 0, "lost", 0.0))

    def control_step(self) -> None:
        now = self.bus.clock.now_s()
        nav = self.bus.latest(T.NAV)
        dn, de = self.nav.take_correction()
        if dn or de:  # a resurfacing corrected the drift: what was placed from the drifted positions moves
            self.pilot.reframe(now, dn, de)
        estimates = self._absorb_packets(now)
        self._check_lost(now)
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
        self.pilot.step(now, nav, estimates)
        best = self.tracker.best()
        if best is not None:
            P = best.P
            self.bus.publish(T.SOURCE_ESTIMATE, T.SourceEstimate(
                now, best.x[0], best.x[1], tuple(best.x), tuple(v for row in P for v in row),
                self.tracker.resolved_side, len(self.tracker.hypotheses), self.tracker.updates, self.tracker.rejected))

