"""The MAVLink subset an ArduSub autopilot speaks, as typed events (pure: messages in, events
out, and the messages we send; no I/O, no clock). Framing is :mod:`drivers.mavlink.codec`.

Units are SI with the unit in the name; angles in radians; heading and yaw clockwise from north
in [0, 2 pi); NED velocities. ArduSub facts (``shared/reference/peers.md`` §3.3-3.4, ArduSub's
``GCS_MAVLink_Sub.cpp``, and measured against the ArduSub SITL, ``NOTES.md``):

* HEARTBEAT ``type`` 12 (submarine), ``autopilot`` 3 (ArduPilot), ``custom_mode`` one of
  :data:`SUB_MODES`, ``base_mode`` bit 128 = armed;
* GLOBAL_POSITION_INT ``relative_alt`` is -depth (mm), velocities cm/s, ``hdg`` cdeg (65535: unknown);
* SCALED_PRESSURE2 is the external (water) pressure sensor, hPa;
* commands go as COMMAND_LONG and are answered by COMMAND_ACK (:data:`RESULTS`);
* the setpoint cotrack sends is SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED, position +
  velocity + yaw, :data:`POSVEL_YAW_MASK`), honoured in GUIDED; ArduSub zeroes the velocity part
  3 s after the last one (``GUIDED_VEL_TIMEOUT_MS``) and then holds the position target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from drivers.autopilot_mavlink.modes import MODE_NAMES as MODE_NAMES
from drivers.autopilot_mavlink.modes import SUB_MODES as SUB_MODES
from drivers.autopilot_mavlink.setpoints import wrap_2pi
from drivers.mavlink.codec import Message

RESULTS: dict[int, str] = {0: "accepted", 1: "temporarily_rejected", 2: "denied", 3: "unsupported", 4: "failed",
                           5: "in_progress", 6: "cancelled", 7: "command_long_only", 8: "command_int_only"}
MAV_TYPE_GCS = mavlink2.MAV_TYPE_GCS
MAV_TYPE_SUBMARINE = mavlink2.MAV_TYPE_SUBMARINE
MAV_AUTOPILOT_INVALID = mavlink2.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED_FLAG = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM_MODE_FLAG = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
CMD_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
CMD_ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
ARM_FORCE_MAGIC = 21196.0  # param2 of COMPONENT_ARM_DISARM that skips the pre-arm checks
POSVEL_YAW_MASK = (mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
                   | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
STREAMS: dict[str, int] = {"ATTITUDE": 30, "GLOBAL_POSITION_INT": 33, "LOCAL_POSITION_NED": 32, "VFR_HUD": 74,
                           "GPS_RAW_INT": 24, "SCALED_PRESSURE2": 137, "SYSTEM_TIME": 2}
TWO_PI = 2.0 * math.pi


def mode_name(custom_mode: int) -> str:
    return MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")


def _heading(rad: float) -> float:
    return wrap_2pi(rad) if math.isfinite(rad) else math.nan


# ----------------------------------------------------------------------------- events
@dataclass(frozen=True, slots=True)
class Heartbeat:
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & ARMED_FLAG)

    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    @property
    def is_gcs(self) -> bool:
        return self.mav_type == MAV_TYPE_GCS or self.autopilot == MAV_AUTOPILOT_INVALID


@dataclass(frozen=True, slots=True)
class Attitude:
    time_boot_s: float
    roll_rad: float
    pitch_rad: float
    heading_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """``depth_m`` = -relative_alt; NaN lat/lon before the autopilot has a position (0, 0)."""

    time_boot_s: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    depth_m: float
    velocity_north_mps: float
    velocity_east_mps: float
    velocity_down_mps: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """Position about the autopilot's EKF origin, local NED."""

    time_boot_s: float
    north_m: float
    east_m: float
    down_m: float
    velocity_north_mps: float
    velocity_east_mps: float
    velocity_down_mps: float


@dataclass(frozen=True, slots=True)
class VfrHud:
    airspeed_mps: float
    ground_speed_mps: float
    heading_rad: float
    throttle_pct: int
    alt_m: float
    climb_mps: float


@dataclass(frozen=True, slots=True)
class GpsRaw:
    fix_type: int
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    hdop: float
    satellites: int
    ground_speed_mps: float
    course_rad: float


@dataclass(frozen=True, slots=True)
class ScaledPressure:
    """``sensor`` 2 is ArduSub's external (water) pressure sensor."""

    sensor: int
    time_boot_s: float
    pressure_hpa: float
    temperature_c: float


@dataclass(frozen=True, slots=True)
class SystemTime:
    utc_s: float
    time_boot_s: float


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int

    @property
    def result_name(self) -> str:
        return RESULTS.get(self.result, f"result_{self.result}")


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


Event = (Heartbeat | Attitude | GlobalPosition | LocalPosition | VfrHud | GpsRaw | ScaledPressure | SystemTime
         | CommandAck | StatusText)


def _latlon(lat_e7: int, lon_e7: int) -> tuple[float, float]:
    if (lat_e7 == 0 and lon_e7 == 0) or abs(lat_e7) > 900_000_000 or abs(lon_e7) > 1_800_000_000:
        return math.nan, math.nan
    return lat_e7 * 1e-7, lon_e7 * 1e-7


def from_message(msg: Message) -> Event | None:
    """The typed event of a message of the subset, ``None`` for any other message."""
    t = msg.get_type()
    m = msg
    if t == "HEARTBEAT":
        return Heartbeat(m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status)
    if t == "ATTITUDE":
        return Attitude(m.time_boot_ms * 1e-3, m.roll, m.pitch, _heading(m.yaw), m.rollspeed, m.pitchspeed,
                        m.yawspeed)
    if t == "GLOBAL_POSITION_INT":
        lat, lon = _latlon(m.lat, m.lon)
        hdg = math.radians(m.hdg * 0.01) if m.hdg != 65535 else math.nan
        return GlobalPosition(m.time_boot_ms * 1e-3, lat, lon, m.alt * 1e-3, -m.relative_alt * 1e-3,
                              m.vx * 0.01, m.vy * 0.01, m.vz * 0.01, _heading(hdg))
    if t == "LOCAL_POSITION_NED":
        return LocalPosition(m.time_boot_ms * 1e-3, m.x, m.y, m.z, m.vx, m.vy, m.vz)
    if t == "VFR_HUD":
        return VfrHud(m.airspeed, m.groundspeed, _heading(math.radians(m.heading)), m.throttle, m.alt, m.climb)
    if t == "GPS_RAW_INT":
        lat, lon = _latlon(m.lat, m.lon)
        return GpsRaw(m.fix_type, lat, lon, m.alt * 1e-3, m.eph * 0.01 if m.eph != 65535 else math.nan,
                      m.satellites_visible, m.vel * 0.01 if m.vel != 65535 else math.nan,
                      _heading(math.radians(m.cog * 0.01)) if m.cog != 65535 else math.nan)
    if t in ("SCALED_PRESSURE", "SCALED_PRESSURE2", "SCALED_PRESSURE3"):
        return ScaledPressure(int(t[-1]) if t[-1].isdigit() else 1, m.time_boot_ms * 1e-3, m.press_abs,
                              m.temperature * 0.01)
    if t == "SYSTEM_TIME":
        return SystemTime(m.time_unix_usec * 1e-6, m.time_boot_ms * 1e-3)
    if t == "COMMAND_ACK":
        return CommandAck(m.command, m.result)
    if t == "STATUSTEXT":
        text = m.text if isinstance(m.text, str) else bytes(m.text).decode("ascii", "replace")
        return StatusText(m.severity, text.rstrip("\x00"))
    return None


# ----------------------------------------------------------------------------- what we send
def gcs_heartbeat() -> Message:
    """The ground-control heartbeat ArduSub's GCS failsafe waits for (once a second)."""
    return mavlink2.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3)


def command_long(target: int, command: int, params: tuple[float, ...], confirmation: int = 0,
                 component: int = 1) -> Message:
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    return mavlink2.MAVLink_command_long_message(target, component, command, confirmation, *p)


def set_mode(target: int, custom_mode: int, confirmation: int = 0) -> Message:
    return command_long(target, CMD_SET_MODE, (float(CUSTOM_MODE_FLAG), float(custom_mode)), confirmation)


def arm(target: int, on: bool = True, force: bool = False, confirmation: int = 0) -> Message:
    return command_long(target, CMD_ARM, (1.0 if on else 0.0, ARM_FORCE_MAGIC if force else 0.0), confirmation)


def stop_data_streams(target: int) -> Message:
    """REQUEST_DATA_STREAM for all streams at rate 0, stop: ArduPilot's SRn stream groups off
    (messages asked for by SET_MESSAGE_INTERVAL keep their own intervals). Not acknowledged."""
    return mavlink2.MAVLink_request_data_stream_message(target, 1, mavlink2.MAV_DATA_STREAM_ALL, 0, 0)


def message_interval(target: int, message_id: int, rate_hz: float, confirmation: int = 0) -> Message:
    """SET_MESSAGE_INTERVAL: ``rate_hz`` 0 stops the message."""
    interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
    return command_long(target, CMD_SET_INTERVAL, (float(message_id), interval_us), confirmation)


def posvel_setpoint(target: int, time_boot_ms: int, north_m: float, east_m: float, down_m: float,
                    velocity_north_mps: float, velocity_east_mps: float, heading_rad: float) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED about the EKF origin: position, horizontal
    velocity (vz 0) and yaw (:data:`POSVEL_YAW_MASK`); ArduSub runs it as GUIDED PosVelAccel."""
    yaw = (heading_rad + math.pi) % TWO_PI - math.pi
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF, target, 1, mavlink2.MAV_FRAME_LOCAL_NED, POSVEL_YAW_MASK,
        north_m, east_m, down_m, velocity_north_mps, velocity_east_mps, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)
