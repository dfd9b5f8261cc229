"""The twin autopilot's MAVLink side: one ArduSub-like system on a HAL byte stream, stepped in
lockstep (sim time from the injected clock).

It answers what cotrack's driver (and a ground station) sends: HEARTBEAT (the GCS failsafe:
armed and no heartbeat from ``gcs_system_id`` for ``gcs_failsafe_s`` -> disarm, "MYGCS: 255,
heartbeat lost", system status CRITICAL until heartbeats return: "GCS Failsafe Cleared");
COMMAND_LONG / COMMAND_INT DO_SET_MODE, COMPONENT_ARM_DISARM, SET_MESSAGE_INTERVAL,
REQUEST_MESSAGE, each answered by COMMAND_ACK (anything else: UNSUPPORTED); SET_MODE;
SET_POSITION_TARGET_LOCAL_NED (GUIDED; frames LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED,
BODY_OFFSET_NED, BODY_FRD) and SET_POSITION_TARGET_GLOBAL_INT (GUIDED; depth only in ALT_HOLD),
with ArduSub's type-mask rules (an acceleration makes it ignore the setpoint). GUIDED is refused
before ``position_ready_s`` of boot time and arming before ``arm_ready_s``, as the SITL refuses
them until its EKF is ready. It streams HEARTBEAT and the messages of :mod:`.telemetry` at their
intervals, and injects the faults of :class:`~sim_backend.devices.autopilot_mavlink.AutopilotFaults`.

:meth:`AutopilotTwin.command` is the body's control input: (surge m/s, yaw rate rad/s, depth m),
from :mod:`.guidance` in GUIDED, holding heading and depth in ALT_HOLD/POSHOLD/STABILIZE, rising
to the surface in SURFACE and when disarmed (a positively buoyant vehicle), drifting in
MANUAL/ACRO (no MANUAL_CONTROL here).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from drivers.autopilot_mavlink.protocol import MODE_NAMES, STREAMS, SUB_MODES
from drivers.mavlink.codec import BadFrame, MavlinkCodec
from hal.clock import Clock
from hal.hal import DeviceError
from hal.rng import Rng
from hal.streams import ByteStream
from sim_backend.devices.autopilot_mavlink import AutopilotFaults, TwinSettings
from sim_backend.devices.autopilot_mavlink.guidance import Guidance, Target
from sim_backend.devices.autopilot_mavlink.telemetry import Origin, Telemetry, Truth
from vehicle.geo import to_ned

M = mavlink2
TWO_PI = 2.0 * math.pi
GUIDED, ALT_HOLD, SURFACE = SUB_MODES["GUIDED"], SUB_MODES["ALT_HOLD"], SUB_MODES["SURFACE"]
HOLD_MODES = frozenset((SUB_MODES["STABILIZE"], ALT_HOLD, SUB_MODES["POSHOLD"]))
BODY_FRAMES = frozenset((M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD))
LOCAL_FRAMES = frozenset((M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)) | BODY_FRAMES
ACCEPTED, FAILED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED, M.MAV_RESULT_UNSUPPORTED


class AutopilotTwin:
    """See the module docstring. ``truth()`` is the body as the twin's estimator sees it."""

    def __init__(self, clock: Clock, rng: Rng, truth: Callable[[], Truth], datum: tuple[float, float],
                 settings: TwinSettings | None = None, faults: AutopilotFaults | None = None) -> None:
        self.clock, self.rng, self.truth, self.datum = clock, rng, truth, datum
        self.settings = s = settings or TwinSettings()
        self.faults = faults or AutopilotFaults()
        self.codec = MavlinkCodec(s.system_id, s.component_id)
        self._stranger = MavlinkCodec(self.faults.wrong_system_id, 1)
        self.telemetry = Telemetry(datum, s.gps_max_depth_m)
        self.guidance = Guidance(s.gains)
        self.stream: ByteStream | None = None
        self.join_writes = True  # the frames of one step in one write (standalone on UDP: one each)
        self.counters: Counter[str] = Counter()
        self._out: deque[tuple[float, bytes]] = deque()
        self._frames = 0
        self._next_garbage_s = 0.0
        self._boot(clock.now_s())

    # ------------------------------------------------------------------ lifecycle
    def attach(self, stream: ByteStream | None) -> None:
        self.stream = stream
        self.codec.reset()

    def _boot(self, at_s: float) -> None:
        s = self.settings
        self.boot_at_s = at_s
        self.mode = SUB_MODES[s.boot_mode]
        self.armed = False
        self.failsafe = False
        self.gcs_seen_s: float | None = None
        self.intervals: dict[int, float] = {mid: 1.0 / hz for name, hz in s.default_rates_hz.items()
                                            if hz > 0 and (mid := STREAMS.get(name)) is not None}
        self._due: dict[int, float] = {mid: at_s for mid in self.intervals}
        self._next_heartbeat_s = at_s
        t = self.truth()
        self.origin = Origin(t.north_m, t.east_m, s.origin_depth_m)
        self.hold_heading_rad, self.hold_depth_m = t.heading_rad, t.depth_m
        self.guidance.target = None

    def reboot(self, silence_s: float | None = None) -> None:
        """Restart now: silent for ``silence_s`` (default ``faults.reboot_silence_s``), then boot."""
        self.counters["reboots"] += 1
        self._out.clear()
        self._boot(self.clock.now_s() + (self.faults.reboot_silence_s if silence_s is None else silence_s))

    def boot_s(self, now: float) -> float:
        return now - self.boot_at_s

    # ------------------------------------------------------------------ step
    def step(self) -> None:
        now = self.clock.now_s()
        f = self.faults
        if now >= f.reboot_at_s:
            f.reboot_at_s = math.inf
            self.reboot()
        if now < self.boot_at_s:
            self._drain_input()
            return
        if f.deaf:
            self._drain_input()
        else:
            self._read(now)
        self._check_failsafe(now)
        self._emit_due(now)
        if f.garbage_every_s > 0 and now >= self._next_garbage_s:
            self._next_garbage_s = now + f.garbage_every_s
            self._queue(now, self.rng.bytes(f.garbage_bytes))
        self._flush(now)

    def _drain_input(self) -> None:
        if self.stream is not None:
            try:
                self.stream.read(65536)
            except DeviceError:
                self.stream = None

    def _read(self, now: float) -> None:
        if self.stream is None:
            return
        try:
            data = self.stream.read(65536)
        except DeviceError:
            self.stream = None
            return
        for msg in self.codec.decode(data) if data else ():
            if isinstance(msg, BadFrame):
                self.counters[f"bad_{msg.reason}"] += 1
                continue
            self.counters[f"rx_{msg.get_type()}"] += 1
            self._handle(msg, now)

    # ------------------------------------------------------------------ output
    def send(self, msg: mavlink2.MAVLink_message, now: float | None = None) -> None:
        """Queue one message (with the faults' damage) for the link."""
        f = self.faults
        now = self.clock.now_s() if now is None else now
        if f.silent:
            return
        frame = self.codec.encode(msg)
        self._frames += 1
        if f.crc_garbage_every and self._frames % f.crc_garbage_every == 0:
            frame = frame[:-1] + bytes([frame[-1] ^ 0x5A])
            self.counters["crc_garbage"] += 1
        self._queue(now, frame)
        if f.wrong_system_every and self._frames % f.wrong_system_every == 0:
            self._queue(now, self._stranger.encode(msg))
        if f.unknown_every and self._frames % f.unknown_every == 0:
            payload = self.rng.bytes(8)
            self._queue(now, bytes([0xFD, len(payload), 0, 0, self._frames & 0xFF, self.settings.system_id, 1,
                                    0x39, 0x30, 0x00]) + payload + self.rng.bytes(2))

    def _queue(self, now: float, data: bytes) -> None:
        self._out.append((now + self.faults.latency_s, data))

    def _flush(self, now: float) -> None:
        """Write the frames due by ``now``: in one write (``join_writes``: an in-memory cable, whose
        reader takes them together either way), or one write per frame (a datagram each on UDP)."""
        due: list[bytes] = []
        while self._out and self._out[0][0] <= now + 1e-9:
            due.append(self._out.popleft()[1])
        if not due or self.stream is None:
            return
        try:
            if self.join_writes:
                self.stream.write(b"".join(due))
            else:
                for data in due:
                    self.stream.write(data)
        except DeviceError:
            self.stream = None

    def text(self, severity: int, text: str) -> None:
        self.send(M.MAVLink_statustext_message(severity, text.encode("ascii")[:50]))

    def _heartbeat(self) -> mavlink2.MAVLink_message:
        base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self.mode in (GUIDED, SUB_MODES["AUTO"], SUB_MODES["POSHOLD"], SUB_MODES["CIRCLE"]):
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_CRITICAL if self.failsafe else M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                                           status, 3)

    def _emit_due(self, now: float) -> None:
        s = self.settings
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = max(self._next_heartbeat_s + 1.0 / s.heartbeat_hz, now)
            if not self.faults.heartbeat_loss:
                self.send(self._heartbeat(), now)
        due = [mid for mid, t in self._due.items() if now >= t - 1e-9]
        if not due:
            return
        truth, boot, utc = self.estimate(), self.boot_s(now), self.clock.utc_s()
        for mid in due:
            self._due[mid] = max(self._due[mid] + self.intervals[mid], now)
            self.send(self.telemetry.builders[mid](truth, self.origin, boot, utc), now)

    def estimate(self) -> Truth:
        """The body as the twin's estimator reports it: truth plus the settings' errors."""
        t, s, r = self.truth(), self.settings, self.rng
        if not (s.heading_std_rad or s.heading_bias_rad or s.velocity_std_mps):
            return t
        heading = (t.heading_rad + s.heading_bias_rad + r.normal(0.0, s.heading_std_rad)) % TWO_PI
        sv = s.velocity_std_mps
        return Truth(t.north_m, t.east_m, heading, t.speed_mps, t.yaw_rate_rad_s, t.depth_m,
                     t.velocity_north_mps + r.normal(0.0, sv), t.velocity_east_mps + r.normal(0.0, sv),
                     t.velocity_down_mps)

    # ------------------------------------------------------------------ input
    def _handle(self, msg: mavlink2.MAVLink_message, now: float) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.get_srcSystem() == self.settings.gcs_system_id:
                self.gcs_seen_s = now
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system in (0, self.settings.system_id):
                result = self._command(msg.command, (msg.param1, msg.param2), now)
                self.send(M.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()), now)
        elif t == "SET_MODE":
            if msg.target_system == self.settings.system_id:
                ok = self.set_mode(msg.custom_mode, now)
                self.send(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, ACCEPTED if ok else FAILED), now)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            self._local_target(msg, now)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            self._global_target(msg, now)
        else:
            self.counters["ignored_messages"] += 1

    def _command(self, command: int, params: tuple[float, float], now: float) -> int:
        p1, p2 = params
        if command == M.MAV_CMD_DO_SET_MODE:
            return ACCEPTED if int(p1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and self.set_mode(int(p2), now) else FAILED
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return ACCEPTED if self.set_armed(p1 > 0.5, now, force=abs(p2 - 21196.0) < 0.5) else FAILED
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval_us = int(p1), p2
            if mid not in self.telemetry.builders:
                return FAILED
            if interval_us < 0:
                self.intervals.pop(mid, None)
                self._due.pop(mid, None)
            else:
                default = self.settings.default_rates_hz.get(mavlink2.mavlink_map[mid].msgname, 1.0)
                self.intervals[mid] = interval_us * 1e-6 if interval_us > 0 else 1.0 / max(default, 1e-3)
                self._due[mid] = now
            return ACCEPTED
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p1)
            if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
                self.send(self._heartbeat(), now)
            elif mid in self.telemetry.builders:
                self.send(self.telemetry.builders[mid](self.truth(), self.origin, self.boot_s(now),
                                                       self.clock.utc_s()), now)
            else:
                return FAILED
            return ACCEPTED
        return UNSUPPORTED

    def set_mode(self, mode: int, now: float) -> bool:
        if mode not in MODE_NAMES:
            return False
        if mode == GUIDED and self.boot_s(now) < self.settings.position_ready_s:
            self.text(M.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return False
        if mode != self.mode:
            t = self.truth()
            self.mode = mode
            self.hold_heading_rad, self.hold_depth_m = t.heading_rad, t.depth_m
            if mode == GUIDED:
                self.guidance.hold(now, t.north_m - self.origin.north_m, t.east_m - self.origin.east_m,
                                   t.depth_m - self.origin.depth_m, t.heading_rad)
        return True

    def set_armed(self, armed: bool, now: float, force: bool = False) -> bool:
        if armed and not self.armed:
            if self.boot_s(now) < self.settings.arm_ready_s and not force:
                self.text(M.MAV_SEVERITY_CRITICAL, "PreArm: waiting for EKF")
                return False
            t = self.truth()
            self.hold_heading_rad, self.hold_depth_m = t.heading_rad, t.depth_m
            if self.mode == GUIDED:
                self.guidance.hold(now, t.north_m - self.origin.north_m, t.east_m - self.origin.east_m,
                                   t.depth_m - self.origin.depth_m, t.heading_rad)
            self.text(M.MAV_SEVERITY_INFO, "Arming motors")
        elif not armed and self.armed:
            self.text(M.MAV_SEVERITY_INFO, "Disarming motors")
        self.armed = armed
        return True

    def _check_failsafe(self, now: float) -> None:
        s, seen = self.settings, self.gcs_seen_s
        if seen is None:
            return  # never had a GCS: no failsafe (as ArduSub)
        if now - seen < s.gcs_failsafe_s:
            if self.failsafe:
                self.failsafe = False
                self.text(M.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")
            return
        if not self.failsafe and self.armed:
            self.failsafe = True
            self.counters["gcs_failsafe"] += 1
            self.text(M.MAV_SEVERITY_WARNING, f"MYGCS: {s.gcs_system_id}, heartbeat lost")
            self.set_armed(False, now)

    def _local_target(self, m: mavlink2.MAVLink_message, now: float) -> None:
        if self.mode != GUIDED or m.coordinate_frame not in LOCAL_FRAMES:
            self.counters["setpoints_ignored"] += 1
            return
        mask, t = m.type_mask, self.truth()
        pos_ign, vel_ign, acc_ign = mask & 0b111, mask & 0b111000, mask & 0b111000000
        if not acc_ign or (pos_ign and vel_ign):
            self.counters["setpoints_ignored"] += 1
            return
        frame, psi = m.coordinate_frame, t.heading_rad
        x, y, vx, vy = m.x, m.y, m.vx, m.vy
        if frame in BODY_FRAMES:
            c, s = math.cos(psi), math.sin(psi)
            x, y, vx, vy = c * x - s * y, s * x + c * y, c * vx - s * vy, s * vx + c * vy
        o = self.origin
        here_n, here_e, here_d = t.north_m - o.north_m, t.east_m - o.east_m, t.depth_m - o.depth_m
        if frame != M.MAV_FRAME_LOCAL_NED:  # offsets from where the vehicle is
            x, y, z = x + here_n, y + here_e, m.z + here_d
        else:
            z = m.z
        yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else m.yaw
        if yaw is not None and frame == M.MAV_FRAME_BODY_OFFSET_NED:
            yaw = psi + yaw
        rate = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else m.yaw_rate
        if yaw is not None and rate is not None:
            rate = None  # ArduSub: the rate is then only the slew limit
        pos = None if pos_ign else (x, y, z)
        v = (0.0, 0.0, 0.0) if vel_ign else (vx, vy, m.vz)
        self.counters["setpoints"] += 1
        self.guidance.set_target(Target(now, pos[0] if pos else None, pos[1] if pos else None, pos[2] if pos else None,
                                        v[0], v[1], v[2], None if yaw is None else yaw % (2 * math.pi), rate), psi)

    def _global_target(self, m: mavlink2.MAVLink_message, now: float) -> None:
        mask = m.type_mask
        if self.mode == ALT_HOLD and not mask & M.POSITION_TARGET_TYPEMASK_Z_IGNORE:
            self.hold_depth_m = -m.alt
            self.counters["setpoints"] += 1
            return
        pos_ign, vel_ign, acc_ign = mask & 0b111, mask & 0b111000, mask & 0b111000000
        if self.mode != GUIDED or not acc_ign or (pos_ign and vel_ign):
            self.counters["setpoints_ignored"] += 1
            return
        n = e = d = None
        if not pos_ign:
            n, e = to_ned(m.lat_int * 1e-7, m.lon_int * 1e-7, *self.datum)
            n, e, d = n - self.origin.north_m, e - self.origin.east_m, -m.alt - self.origin.depth_m
        v = (0.0, 0.0, 0.0) if vel_ign else (m.vx, m.vy, m.vz)
        self.counters["setpoints"] += 1
        self.guidance.set_target(Target(now, n, e, d, v[0], v[1], v[2], None, None), self.truth().heading_rad)

    # ------------------------------------------------------------------ the body's input
    def command(self) -> tuple[float, float, float]:
        """(surge m/s, yaw rate rad/s, depth m) for the body now (see the module docstring)."""
        now = self.clock.now_s()
        t = self.truth()
        if now < self.boot_at_s or not self.armed or self.mode == SURFACE:
            hold = self.guidance.heading_rate(self.hold_heading_rad, t.heading_rad, t.yaw_rate_rad_s)
            return 0.0, hold if self.armed else 0.0, 0.0
        if self.mode == GUIDED:
            o = self.origin
            surge, rate, down = self.guidance.command(now, t.north_m - o.north_m, t.east_m - o.east_m,
                                                      t.depth_m - o.depth_m, t.heading_rad, t.yaw_rate_rad_s)
            return surge, rate, max(0.0, down + o.depth_m)
        if self.mode in HOLD_MODES:
            return 0.0, self.guidance.heading_rate(self.hold_heading_rad, t.heading_rad, t.yaw_rate_rad_s), \
                self.hold_depth_m
        return 0.0, 0.0, t.depth_m

