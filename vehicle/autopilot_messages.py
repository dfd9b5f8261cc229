"""The messages of the autopilot link (``drivers/autopilot_mavlink``); their topics are in
:mod:`vehicle.topics`, which re-exports them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class AutopilotState:
    """What the autopilot (MAVLink) reports, as the driver last heard it. ``link_ok``: its
    heartbeats arrive; ``mode`` its flight mode name (ArduSub's, e.g. ``GUIDED``);
    ``system_status`` MAVLink MAV_STATE (3 standby, 4 active, 5 critical: a failsafe). Attitude
    in rad (heading clockwise from north); ``depth_m`` positive down (the autopilot's own, from
    its pressure sensor); ``pressure_hpa`` its external pressure sensor (NaN if not sent);
    lat/lon (NaN before it has a position) and north/east about the vehicle's datum; ground
    velocity NED; ``boot_time_s`` the autopilot's time since boot (its own clock). ``gps_fix_type``
    as GPS_RAW_INT (0-1: none, 3: 3D)."""

    t_s: float
    link_ok: bool
    armed: bool
    mode: str
    system_status: int
    roll_rad: float
    pitch_rad: float
    heading_rad: float
    yaw_rate_rad_s: float
    depth_m: float
    pressure_hpa: float
    lat_deg: float
    lon_deg: float
    north_m: float
    east_m: float
    velocity_north_mps: float
    velocity_east_mps: float
    ground_speed_mps: float
    gps_fix_type: int
    gps_satellites: int
    boot_time_s: float


@dataclass(frozen=True, slots=True)
class AutopilotEvent:
    """Something the autopilot link did or said: ``kind`` is ``link_lost``, ``link_ok``,
    ``reboot``, ``mode``, ``armed``, ``disarmed``, ``ack`` (``text`` = command and result),
    ``statustext`` (``text``, with ``severity`` 0-7), ``rejected`` (a command it refused)."""

    t_s: float
    kind: str
    text: str
    severity: int
