"""MAVLink autopilot driver (ArduSub): an explicit state machine over a HAL byte stream or
datagram endpoint (design.md, Devices; issue 9). Framing is :mod:`drivers.mavlink` (pymavlink's
parser and encoder, no ``mavutil``); the ArduSub vocabulary is :mod:`.protocol`; setpoints are
shaped by :mod:`.setpoints`; commands and their COMMAND_ACKs by :mod:`.commands`. Time is the
injected clock only.

States (``DriverState``), advanced by ``poll()`` every ``poll_period_s``:

* ``connect``: open ``devices.autopilot`` (:class:`~drivers.mavlink.endpoint.MavlinkEndpoint`);
  from then on a ground-control HEARTBEAT goes out every ``heartbeat_period_s``.
* ``configure``: once an autopilot HEARTBEAT is heard (system ``target_system``, or the first
  one when 0): SET_MESSAGE_INTERVAL for each stream of the config, then the flight mode
  (DO_SET_MODE until the heartbeat shows it) and, with ``arm``, arming (COMPONENT_ARM_DISARM
  until the heartbeat's armed flag is set); refusals are retried every ``reject_retry_s``.
* ``run``: every ``setpoint_period_s`` the latest ``command`` becomes a posvel + yaw setpoint
  (GUIDED only; a command older than ``stale_command_s`` stops the vehicle and holds its heading
  and depth). A mode change or a disarm the driver did not ask for is reported and, with
  ``rearm``, undone (back to ``configure``).
* ``stale``: no autopilot heartbeat for ``link_loss_heartbeats`` x ``heartbeat_period_s``: the
  link is reported lost (``autopilot_event`` ``link_lost``, ``autopilot_state.link_ok`` false);
  our heartbeats continue; the next autopilot heartbeat reports ``link_ok`` and leads back to
  ``run`` (or ``configure`` when mode or arming were lost, or the autopilot rebooted).
* ``recover``: the device failed (a TCP peer that went away, an unplugged port): closed and
  reopened after a back-off (doubling from ``backoff_initial_s`` to ``backoff_max_s``).

A reboot (the autopilot's boot time going back by more than ``reboot_time_jump_s``) is counted
and reported, and the driver configures the autopilot again. Published: ``autopilot_state`` (on
every GLOBAL_POSITION_INT and on link, mode and arming changes), ``autopilot_event``, and, as
configured, ``compass`` (ATTITUDE yaw), ``speed`` (ground velocity less the navigation's current
estimate, along the heading: through the water) and ``depth`` (GLOBAL_POSITION_INT relative_alt).

Bad input never raises: frames the parser rejects are counted by reason (``bad_crc``,
``bad_prefix``, ...) and their bytes published on ``raw`` as ``rejected:<reason>``; unknown
message ids (``unknown_messages``), messages from another system id (``wrong_system``), other
ground stations (``other_gcs``) and non-finite values (``bad_values``) are counted and skipped.
Every chunk read and frame written goes to ``raw`` (``rx``/``tx``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from drivers.autopilot_mavlink import protocol as p
from drivers.autopilot_mavlink.commands import CommandQueue, Outcome, Step
from drivers.autopilot_mavlink.config import AutopilotDriverConfig
from drivers.autopilot_mavlink.report import autopilot_state, finite, finite_command
from drivers.autopilot_mavlink.setpoints import Measured, SetpointShaper
from drivers.base import DriverBase, DriverState
from drivers.mavlink.codec import MavlinkCodec, Message
from drivers.mavlink.endpoint import MavlinkEndpoint
from hal.hal import DeviceError, Hal
from vehicle import topics as T
from vehicle.bus import Bus

NAN = math.nan
_TIMED = (p.Attitude, p.SystemTime, p.GlobalPosition, p.LocalPosition)  # stamped with the autopilot's boot time


class AutopilotDriver(DriverBase):
    """See the module docstring. ``datum``: (lat, lon) of the local NED frame, deg."""

    def __init__(self, bus: Bus, hal: Hal, uri: str, cfg: AutopilotDriverConfig | None = None,
                 datum: tuple[float, float] = (0.0, 0.0), name: str = "autopilot") -> None:
        super().__init__(name, bus)
        self.cfg = c = cfg or AutopilotDriverConfig()
        self.uri, self.datum = uri, datum
        self.poll_period_s = c.poll_period_s
        self.endpoint = MavlinkEndpoint(hal.devices, uri, MavlinkCodec(c.system_id, c.component_id), self.log_raw)
        self.endpoint.hold_writes = True  # a poll's frames in one write and one raw record
        self.target = c.target_system
        self.mode_id = p.SUB_MODES.get(c.mode)  # None: leave the mode alone
        self.commands = CommandQueue(c.command_timeout_s, c.command_retries, c.reject_retry_s)
        self.shaper = SetpointShaper(c.heading_lead_max_rad, c.leash_m)
        self.heartbeat: p.Heartbeat | None = None
        self.attitude: p.Attitude | None = None
        self.gpos: p.GlobalPosition | None = None
        self.lpos: p.LocalPosition | None = None
        self._lpos_at_s = 0.0
        self.gps: p.GpsRaw | None = None
        self.pressure_hpa = NAN
        self.boot_time_s = NAN  # the autopilot's clock, and when we last read it
        self._boot_seen_at_s = 0.0
        self.link_ok = False
        self._rebooted = False
        now = bus.clock.now_s()
        self.last_heartbeat_s = self._next_gcs_hb_s = self._next_setpoint_s = now
        self._next_health_s = now + c.health_period_s
        self._backoff_s, self._reopen_at_s = c.backoff_initial_s, now

    # ------------------------------------------------------------------ poll
    def poll(self) -> None:
        now = self.bus.clock.now_s()
        try:
            if not self.endpoint.is_open:
                if self.state is DriverState.CONNECT or now >= self._reopen_at_s:
                    self._open(now)
            if self.endpoint.is_open:
                for msg in self.endpoint.receive():
                    self._on_message(msg, now)
                self._advance(now)
                self.endpoint.flush()  # what the poll sent, in one write
        except DeviceError as exc:
            self._recover(now, f"device: {exc}")
        if now >= self._next_health_s:
            self.publish_health()

    def close(self) -> None:
        self.endpoint.close()

    def next_poll_s(self) -> float:
        """The timers :meth:`poll` checks (``drivers.base``): our heartbeat, the link-loss time,
        the command queue, the setpoint period, health; the autopilot's frames wake it besides."""
        c = self.cfg
        if not self.endpoint.is_open:
            return -math.inf if self.state is DriverState.CONNECT else min(self._reopen_at_s, self._next_health_s)
        if not self.links_notify or not self.endpoint.read_all:
            return -math.inf
        due = min(self._next_health_s, self._next_gcs_hb_s)
        if self.link_ok:
            due = min(due, self.last_heartbeat_s + c.link_loss_heartbeats * c.heartbeat_period_s)
        if self.state is DriverState.CONFIGURE and self.heartbeat is not None:
            if not self.commands:
                return -math.inf
            due = min(due, self.commands.next_due_s())
        elif self.state is DriverState.RUN:
            due = min(due, self._next_setpoint_s)
        return due

    def filenos(self) -> list[int]:
        """The link's descriptor while it is open, for the Linux loop's ``selectors`` wait."""
        fd = self.endpoint.fileno()
        return [] if fd is None else [fd]

    def publish_health(self) -> None:
        self._next_health_s = self.bus.clock.now_s() + self.cfg.health_period_s
        for src in (self.endpoint.codec.counters, self.commands.counters):
            for k, v in src.items():
                self.counters[k] = v
        super().publish_health()

    def _open(self, now: float) -> None:
        try:
            self.endpoint.open()
        except DeviceError:
            self.count("open_failed")
            self._schedule_reopen(now)
            return self.set_state(DriverState.RECOVER, "cannot open")
        self.count("opened")
        self.watch(self.endpoint.device)
        self.last_heartbeat_s, self._next_gcs_hb_s = now, now
        self.heartbeat = None
        self._start_configure()

    def _schedule_reopen(self, now: float) -> None:
        self._reopen_at_s = now + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, self.cfg.backoff_max_s)

    def _recover(self, now: float, reason: str) -> None:
        self.count("recover")
        self.endpoint.close()
        self.commands.clear()
        self.shaper.reset()
        if self.link_ok:
            self._set_link(False, now, reason)
        self._schedule_reopen(now)
        self.set_state(DriverState.RECOVER, reason)

    def _send(self, msg: Message) -> None:
        self.endpoint.send(msg)

    # ------------------------------------------------------------------ state machine
    def _advance(self, now: float) -> None:
        c = self.cfg
        if now >= self._next_gcs_hb_s:
            self._next_gcs_hb_s = now + c.heartbeat_period_s
            self._send(p.gcs_heartbeat())
        if self.link_ok and now - self.last_heartbeat_s > c.link_loss_heartbeats * c.heartbeat_period_s:
            self._set_link(False, now, f"no heartbeat for {now - self.last_heartbeat_s:.1f} s")
            self.commands.clear()
            self.shaper.reset()
            self.set_state(DriverState.STALE, "link lost")
        if self.state is DriverState.CONFIGURE and self.heartbeat is not None:
            for out in self.commands.service(now, self._send):
                self._on_outcome(out, now)
            if not self.commands:
                self._backoff_s = c.backoff_initial_s
                self.set_state(DriverState.RUN, "configured")
        if self.state is DriverState.RUN:
            hb = self.heartbeat
            if hb is not None and c.rearm and self._lost_setup(hb):
                self.count("reassert")
                self._start_configure(streams=False)
            elif now >= self._next_setpoint_s:
                self._next_setpoint_s = now + c.setpoint_period_s
                self._send_setpoint(now)

    def _start_configure(self, streams: bool = True) -> None:
        """The configuration plan: stream rates (unless only mode or arming were lost), mode, arming."""
        c, q = self.cfg, self.commands
        q.clear()
        self.shaper.reset()
        if streams and c.set_stream_rates:
            if c.quiet_other_streams:
                q.add(Step("quiet_streams", -1, lambda _conf: p.stop_data_streams(self.target)))
            for name, rate in c.stream_rates().items():
                q.add(Step(f"interval_{name}", p.CMD_SET_INTERVAL, self._interval_builder(p.STREAMS[name], rate)))
        mode_id = self.mode_id
        if mode_id is not None:
            q.add(Step(f"mode_{c.mode}", p.CMD_SET_MODE, lambda conf: p.set_mode(self.target, mode_id, conf),
                       done=self._in_mode, persistent=True))
        if c.arm:
            q.add(Step("arm", p.CMD_ARM, lambda conf: p.arm(self.target, True, confirmation=conf),
                       done=self._armed, persistent=True))
        self.set_state(DriverState.CONFIGURE, "configure")

    def _interval_builder(self, message_id: int, rate_hz: float) -> Callable[[int], Message]:
        return lambda conf: p.message_interval(self.target, message_id, rate_hz, conf)

    def _lost_setup(self, hb: p.Heartbeat) -> bool:
        """The mode or the arming the driver set up is gone."""
        return (self.mode_id is not None and hb.custom_mode != self.mode_id) or (self.cfg.arm and not hb.armed)

    def _in_mode(self) -> bool:
        return self.heartbeat is not None and self.heartbeat.custom_mode == self.mode_id

    def _armed(self) -> bool:
        return self.heartbeat is not None and self.heartbeat.armed

    def _on_outcome(self, out: Outcome, now: float) -> None:
        if out.kind == "rejected":
            self._event(now, "rejected", f"{out.step}: {p.RESULTS.get(out.result, out.result)}", 4)
        elif out.kind == "give_up":
            self._event(now, "rejected", f"{out.step}: no answer", 4)

    # ------------------------------------------------------------------ setpoints
    def _send_setpoint(self, now: float) -> None:
        if self.cfg.mode != "GUIDED" or not self.cfg.send_setpoints:
            return  # other modes fly themselves: the driver only reports and keeps the link
        att, lpos, gpos = self.attitude, self.lpos, self.gpos
        if att is None or lpos is None or gpos is None or not math.isfinite(att.heading_rad):
            return self.count("setpoint_no_state")
        age = min(max(0.0, now - self._lpos_at_s), 2.0)  # the last report, carried forward to now
        meas = Measured(att.heading_rad, lpos.north_m + lpos.velocity_north_mps * age,
                        lpos.east_m + lpos.velocity_east_mps * age, lpos.down_m, gpos.depth_m)
        cmd = self.bus.latest(T.COMMAND)
        if cmd is None or now - cmd.t_s > self.cfg.stale_command_s or not finite_command(cmd):
            self.count("setpoint_hold")
            held = self.shaper.heading_sp_rad if self.shaper.started else att.heading_rad
            depth = cmd.depth_m if cmd is not None and math.isfinite(cmd.depth_m) else gpos.depth_m
            speed, rate, heading = 0.0, 0.0, held
        else:
            speed, rate, heading, depth = cmd.speed_mps, cmd.yaw_rate_rad_s, cmd.heading_rad, cmd.depth_m
        cn = ce = 0.0
        nav = self.bus.latest(T.NAV)
        if self.cfg.current_compensation and nav is not None and finite(nav.current_north_mps, nav.current_east_mps):
            cn, ce = nav.current_north_mps, nav.current_east_mps
        sp = self.shaper.update(now, speed, rate, heading, depth, meas, cn, ce)
        self.count("setpoints")
        self._send(p.posvel_setpoint(self.target, int(1000.0 * self._boot_now(now)), sp.north_m, sp.east_m,
                                     sp.down_m, sp.velocity_north_mps, sp.velocity_east_mps, sp.heading_rad))

    def _boot_now(self, now: float) -> float:
        return 0.0 if math.isnan(self.boot_time_s) else self.boot_time_s + (now - self._boot_seen_at_s)

    # ------------------------------------------------------------------ input
    def _on_message(self, msg: Message, now: float) -> None:
        t = msg.get_type()
        if t.startswith("UNKNOWN_"):
            return  # counted by the codec
        src = msg.get_srcSystem()
        if t == "HEARTBEAT":
            hb = p.from_message(msg)
            assert isinstance(hb, p.Heartbeat)
            if hb.is_gcs:
                return self.count("other_gcs")
            if self.target == 0:
                self.target = src
        elif self.target == 0:
            return self.count("before_heartbeat")
        if src != self.target:
            return self.count("wrong_system")
        ev = p.from_message(msg)
        if ev is None:
            return self.count("ignored_messages")
        if isinstance(ev, _TIMED) and not self._check_boot_time(ev.time_boot_s, now):
            return
        self._dispatch(ev, now)

    def _check_boot_time(self, boot_s: float, now: float) -> bool:
        """Track the autopilot's clock; a jump back (it is monotonic there) is a reboot."""
        if not math.isfinite(boot_s):
            self.count("bad_values")
            return False
        last = self.boot_time_s
        if not math.isnan(last) and boot_s < last - self.cfg.reboot_time_jump_s:
            self.count("autopilot_reboots")
            self._event(now, "reboot", f"boot time back from {last:.1f} s to {boot_s:.1f} s", 2)
            self._rebooted = True
            self.boot_time_s = -math.inf
            if self.state in (DriverState.RUN, DriverState.CONFIGURE):
                self._start_configure()
        if math.isnan(self.boot_time_s) or boot_s >= self.boot_time_s:
            self.boot_time_s, self._boot_seen_at_s = boot_s, now
        return True

    def _dispatch(self, ev: p.Event, now: float) -> None:
        c = self.cfg
        if isinstance(ev, p.Heartbeat):
            self._on_heartbeat(ev, now)
        elif isinstance(ev, p.Attitude):
            self.attitude = ev
            if c.heading_source and math.isfinite(ev.heading_rad):
                self.bus.publish(T.COMPASS, T.CompassReading(now, ev.heading_rad))
        elif isinstance(ev, p.GlobalPosition):
            self._on_position(ev, now)
        elif isinstance(ev, p.LocalPosition):
            if finite(ev.north_m, ev.east_m, ev.down_m, ev.velocity_north_mps, ev.velocity_east_mps):
                self.lpos, self._lpos_at_s = ev, now
            else:
                self.count("bad_values")
        elif isinstance(ev, p.GpsRaw):
            self.gps = ev
        elif isinstance(ev, p.ScaledPressure):
            if ev.sensor == 2:
                self.pressure_hpa = ev.pressure_hpa
        elif isinstance(ev, p.CommandAck):
            self.count(f"ack_{p.RESULTS.get(ev.result, ev.result)}")
            self._event(now, "ack", f"{ev.command}: {ev.result_name}", 6)
            out = self.commands.on_ack(ev, now)
            if out is not None:
                self._on_outcome(out, now)
        elif isinstance(ev, p.StatusText):
            self._event(now, "statustext", ev.text, ev.severity)

    def _on_heartbeat(self, hb: p.Heartbeat, now: float) -> None:
        old, self.heartbeat = self.heartbeat, hb
        self.last_heartbeat_s = now
        self.count("heartbeats")
        changed = old is None or (old.custom_mode, old.armed) != (hb.custom_mode, hb.armed)
        if old is None or old.custom_mode != hb.custom_mode:
            self._event(now, "mode", hb.mode, 6)
        if old is None or old.armed != hb.armed:
            self._event(now, "armed" if hb.armed else "disarmed", hb.mode, 6)
        if changed and self.link_ok:
            self.publish_state(now)
        if not self.link_ok:
            self._set_link(True, now, "heartbeat")
            if self.state is DriverState.STALE:
                if self._rebooted or self._lost_setup(hb):
                    self._start_configure(streams=self._rebooted)
                else:
                    self.set_state(DriverState.RUN, "heard again")
        self._rebooted = False

    def _on_position(self, ev: p.GlobalPosition, now: float) -> None:
        c = self.cfg
        if not finite(ev.depth_m, ev.velocity_north_mps, ev.velocity_east_mps):
            return self.count("bad_values")
        self.gpos = ev
        if c.depth_source:
            self.bus.publish(T.DEPTH, T.DepthReading(now, ev.depth_m))
        att = self.attitude
        if c.speed_source and att is not None and math.isfinite(att.heading_rad):
            nav = self.bus.latest(T.NAV)
            cn, ce = (nav.current_north_mps, nav.current_east_mps) if nav is not None else (0.0, 0.0)
            h = att.heading_rad
            speed = (ev.velocity_north_mps - cn) * math.cos(h) + (ev.velocity_east_mps - ce) * math.sin(h)
            if math.isfinite(speed):
                self.bus.publish(T.SPEED, T.SpeedReading(now, speed))
        self.publish_state(now)

    # ------------------------------------------------------------------ output
    def _set_link(self, ok: bool, now: float, why: str) -> None:
        self.link_ok = ok
        self.count("link_ok" if ok else "link_lost")
        self._event(now, "link_ok" if ok else "link_lost", why, 6 if ok else 3)
        self.publish_state(now)

    def _event(self, now: float, kind: str, text: str, severity: int) -> None:
        self.bus.publish(T.AUTOPILOT_EVENT, T.AutopilotEvent(now, kind, text, severity))

    def publish_state(self, now: float) -> None:
        self.bus.publish(T.AUTOPILOT_STATE, autopilot_state(
            now, self.link_ok, self.heartbeat, self.attitude, self.gpos, self.gps, self.pressure_hpa,
            self.datum, self._boot_now(now)))


def create(cfg: Any, hal: Hal, bus: Bus) -> AutopilotDriver:
    """For ``vehicle/main.py``: the autopilot at ``cfg.devices.autopilot`` with the vehicle config's
    ``drivers.autopilot`` section, positions about the vehicle's datum."""
    settings = cfg.drivers.section("autopilot", AutopilotDriverConfig)
    return AutopilotDriver(bus, hal, cfg.devices.autopilot, settings, (cfg.datum_lat_deg, cfg.datum_lon_deg))
