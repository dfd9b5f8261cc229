"""Every bus topic, in one module (design.md, The vehicle process).

Messages are frozen dataclasses with SI units in the field names. Frames: local NED
about the configured datum, metres; headings clockwise from north, radians. ``t_s`` is
the time of validity on the mission clock (``Clock.now_s``). Topics ending in
``_truth`` are published by ``sim_backend`` alone; vehicle code never reads them.

A topic is either ``latest`` (readers see the newest value) or ``queue`` (bounded,
every message matters: modem frames, commands).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Generic, Literal, TypeVar

# the autopilot link's messages (vehicle/autopilot_messages.py), re-exported
from vehicle.autopilot_messages import AutopilotEvent as AutopilotEvent
from vehicle.autopilot_messages import AutopilotState as AutopilotState

# the acoustic link's messages (vehicle/comms_messages.py), re-exported
from vehicle.comms_messages import ModemFrame as ModemFrame
from vehicle.comms_messages import PacketReceived as PacketReceived
from vehicle.comms_messages import Range as Range
from vehicle.comms_messages import RawBytes as RawBytes

# the messages of the onboard process and its failsafes (vehicle/service_messages.py), re-exported
from vehicle.service_messages import AbortRequest as AbortRequest
from vehicle.service_messages import ClockInfo as ClockInfo
from vehicle.service_messages import FailsafeEvent as FailsafeEvent
from vehicle.service_messages import ServiceEvent as ServiceEvent

M = TypeVar("M")


@dataclass(frozen=True)
class Topic(Generic[M]):
    name: str
    type: type[M]
    kind: Literal["latest", "queue"] = "latest"
    maxlen: int = 64

    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self.type))  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- sensors
@dataclass(frozen=True, slots=True)
class CompassReading:
    """True heading, rad, clockwise from north, at mission time ``t_s`` (when it arrived). From a
    magnetic sentence (HDG, HDM), ``magnetic_rad`` is the magnetic heading it came from and
    ``variation_rad`` the variation applied (east positive; true = magnetic + variation).
    ``source`` names the sentence or report (``HDT``, ``HDG``, ``HDM``, ``THS``, ``ATT``)."""

    t_s: float
    heading_rad: float
    magnetic_rad: float | None = None
    variation_rad: float | None = None
    source: str = ""


@dataclass(frozen=True, slots=True)
class SpeedReading:
    """Speed through the water (propeller model or log), m/s."""

    t_s: float
    speed_mps: float


@dataclass(frozen=True, slots=True)
class GpsFix:
    """A GPS position (WGS-84 deg) and the same point in the local NED frame about the configured
    datum (m). ``t_s``: mission time the fix arrived; ``utc_s``: the receiver's UTC of the fix.
    ``valid`` is false for no fix, an estimated, manual or simulated position, or a jump from the
    last fix the vehicle cannot have made (``reason``). Without a position ``lat_deg``/``lon_deg``
    are NaN and ``north_m``/``east_m`` None; ``hdop`` is NaN when unknown. ``fix_quality`` as in
    GGA (0 none, 1 GPS, 2 DGPS, 3 PPS, 4 RTK fixed, 5 RTK float, 6 estimated, 7 manual, 8
    simulated); ``satellites`` used, -1 unknown; speed (m/s) and course (rad, clockwise from north)
    over ground when known. ``source``: the sentence or report (``GGA``, ``RMC``, ``GLL``, ``TPV``)."""

    t_s: float
    lat_deg: float
    lon_deg: float
    hdop: float
    valid: bool
    north_m: float | None = None
    east_m: float | None = None
    fix_quality: int = 1
    satellites: int = -1
    utc_s: float | None = None
    speed_mps: float | None = None
    course_rad: float | None = None
    source: str = ""
    reason: str = ""


@dataclass(frozen=True, slots=True)
class GpsTime:
    """UTC from the GPS receiver (RMC, ZDA, gpsd TPV) with the host's clocks when it arrived
    (``t_s`` mission time, ``host_utc_s`` the host's UTC then): what the modem clock or the host
    clock can be set from. ``valid``: the receiver had a fix then (a receiver without one may send
    a free-running or wrong date)."""

    t_s: float
    utc_s: float
    host_utc_s: float
    source: str
    valid: bool


@dataclass(frozen=True, slots=True)
class DepthReading:
    t_s: float
    depth_m: float


@dataclass(frozen=True, slots=True)
class Bearing:
    """One beamformer output in the paper's convention (math.md 2.1, ambiguous model):
    ``h_rad`` in [-pi/2, pi/2], 0 at broadside, -pi/2 at bow endfire, sign ambiguous
    across the array axis. ``sigma_rad2`` is the variance reported by the sensor (from
    its measured SNR, math.md 2.5a); ``snr_db`` per element per snapshot."""

    t_s: float
    h_rad: float
    sigma_rad2: float
    snr_db: float
    freq_hz: float
    array_heading_rad: float
    turning: bool


# ----------------------------------------------------------------------------- navigation
@dataclass(frozen=True, slots=True)
class NavState:
    """The vehicle's own navigation solution (``vehicle/navigation/``). ``source`` says what
    corrected it last: ``gps`` (a fix within the last 2 s: at the surface), ``range`` (an OWTT
    range within the last 30 s), else ``dr``. ``pos_std_m`` is the standard deviation along
    the major axis of the position covariance ``pos_cov_m2`` = (var_N, cov_NE, var_E) in m^2
    (conservative in every direction); ``current_std_mps`` the same for the water current.
    ``sound_speed_mps`` is the sound speed the ranges use, with its std."""

    t_s: float
    north_m: float
    east_m: float
    heading_rad: float
    speed_mps: float
    yaw_rate_rad_s: float
    pos_std_m: float
    current_north_mps: float
    current_east_mps: float
    source: str
    pos_cov_m2: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    current_std_mps: float = math.nan
    sound_speed_mps: float = math.nan
    sound_speed_std_mps: float = math.nan


# ----------------------------------------------------------------------------- estimation
@dataclass(frozen=True, slots=True)
class SourceEstimate:
    """The fused source estimate of one vehicle. ``state`` starts with (north_m, east_m);
    ``cov`` is the row-major covariance of ``state``. ``side`` is +1/-1 once the
    port/starboard ambiguity is resolved (the side, relative to the array at the first
    bearing, that won), 0 while two mirror hypotheses are alive."""

    t_s: float
    north_m: float
    east_m: float
    state: tuple[float, ...]
    cov: tuple[float, ...]
    side: int
    hypotheses: int
    updates: int
    rejected: int


@dataclass(frozen=True, slots=True)
class SideResolved:
    t_s: float
    side: int
    how: str
    log_likelihood_ratio: float


@dataclass(frozen=True, slots=True)
class FusionEvent:
    """Paper eq. 5: estimates from teammates averaged into the own estimate this period."""

    t_s: float
    senders: tuple[int, ...]
    rejected: tuple[int, ...]
    shift_m: float
    adopted_from: int  # a teammate whose estimate replaced the own (re-acquisition), 0 if none


@dataclass(frozen=True, slots=True)
class MeasurementRejected:
    t_s: float
    reason: str
    value: float


# ----------------------------------------------------------------------------- team observer
@dataclass(frozen=True, slots=True)
class TeammateCopy:
    """Vehicle ``observer_id``'s copy of teammate ``vehicle_id`` (paper eq. 6)."""

    t_s: float
    vehicle_id: int
    north_m: float
    east_m: float
    heading_rad: float
    speed_mps: float
    age_s: float


# ----------------------------------------------------------------------------- control, mission
@dataclass(frozen=True, slots=True)
class Command:
    """Speed (through the water) and heading-rate setpoint for the autopilot, plus the depth
    setpoint. ``heading_rad``, when finite, is an absolute heading setpoint that replaces the
    integrated yaw rate (a transit leg, a heading step); NaN (the default): follow the yaw rate."""

    t_s: float
    speed_mps: float
    yaw_rate_rad_s: float
    depth_m: float
    mode: str
    heading_rad: float = math.nan


@dataclass(frozen=True, slots=True)
class ObjectiveValue:
    t_s: float
    ln_j: float
    standoff_cost: float
    grad_norm: float


@dataclass(frozen=True, slots=True)
class ControlMode:
    """The law's objective: ``estimation`` (J, paper eq. 9 / eqs. 10-11) or ``formation``
    (the receding-horizon law after its switch, math.md 5.1); ``reason`` says why."""

    t_s: float
    law: str
    mode: str
    reason: str


@dataclass(frozen=True, slots=True)
class MissionState:
    t_s: float
    phase: str
    reason: str


@dataclass(frozen=True, slots=True)
class GcsCommand:
    """A mission command from a ground station, as the telemetry link accepted it (and
    acknowledged it with MAV_RESULT_ACCEPTED). ``kind``: ``mission_start`` (MAV_CMD_MISSION_START:
    leave ``wait`` when ``mission.wait_for_start`` holds the vehicle there) or ``abort``
    (MAV_CMD_NAV_RETURN_TO_LAUNCH: end the mission, stop and surface). ``sender``: who sent it
    (``mavlink:SYSTEM/COMPONENT``); ``link``: the driver that received it; ``signed``: it carried a
    valid MAVLink 2 signature (always, when the link has a signing key)."""

    t_s: float
    kind: str
    sender: str
    link: str
    signed: bool


# ----------------------------------------------------------------------------- comms: vehicle/comms_messages.py
@dataclass(frozen=True, slots=True)
class Health:
    t_s: float
    component: str
    state: str
    counters: tuple[tuple[str, int], ...]


@dataclass(frozen=True, slots=True)
class DriverException:
    """An exception a driver's ``poll`` raised and its guard absorbed (``drivers/base.py``):
    published once per distinct ``site`` (exception type, innermost file and line), then
    only counted (``driver_exception`` in the health counters)."""

    t_s: float
    component: str
    site: str
    error: str
    traceback: str


# ----------------------------------------------------------------------------- truth (sim_backend only)
@dataclass(frozen=True, slots=True)
class VehicleTruth:
    t_s: float
    vehicle_id: int
    north_m: float
    east_m: float
    heading_rad: float
    speed_mps: float
    depth_m: float


@dataclass(frozen=True, slots=True)
class SourceTruth:
    t_s: float
    north_m: float
    east_m: float
    velocity_north_mps: float
    velocity_east_mps: float


COMPASS = Topic("compass", CompassReading)
SPEED = Topic("speed", SpeedReading)
GPS = Topic("gps", GpsFix)
GPS_TIME = Topic("gps_time", GpsTime)
DEPTH = Topic("depth", DepthReading)
BEARING = Topic("bearing", Bearing, "queue", 32)
NAV = Topic("nav", NavState)
SOURCE_ESTIMATE = Topic("source_estimate", SourceEstimate)
SIDE_RESOLVED = Topic("side_resolved", SideResolved, "queue", 8)
FUSION = Topic("fusion", FusionEvent, "queue", 16)
REJECTED = Topic("measurement_rejected", MeasurementRejected, "queue", 64)
TEAMMATE = Topic("teammate", TeammateCopy)
COMMAND = Topic("command", Command)
OBJECTIVE = Topic("objective", ObjectiveValue)
MISSION = Topic("mission", MissionState)
CONTROL_MODE = Topic("control_mode", ControlMode)
GCS_COMMAND = Topic("gcs_command", GcsCommand, "queue", 8)
AUTOPILOT_STATE = Topic("autopilot_state", AutopilotState)
AUTOPILOT_EVENT = Topic("autopilot_event", AutopilotEvent, "queue", 64)
MODEM_TX = Topic("modem_tx", ModemFrame, "queue", 16)
MODEM_RX = Topic("modem_rx", ModemFrame, "queue", 16)
PACKET_RX = Topic("packet_rx", PacketReceived, "queue", 16)
HEALTH = Topic("health", Health)
RAW = Topic("raw", RawBytes, "queue", 256)
DRIVER_EXCEPTION = Topic("driver_exception", DriverException, "queue", 16)
RANGE = Topic("range", Range, "queue", 32)
FAILSAFE = Topic("failsafe", FailsafeEvent, "queue", 32)
ABORT = Topic("abort", AbortRequest, "queue", 8)
EVENT = Topic("event", ServiceEvent, "queue", 64)
CLOCK = Topic("clock", ClockInfo)
VEHICLE_TRUTH = Topic("vehicle_truth", VehicleTruth)
SOURCE_TRUTH = Topic("source_truth", SourceTruth)

ALL_TOPICS: dict[str, Topic[Any]] = {
    t.name: t
    for t in (
        COMPASS, SPEED, GPS, GPS_TIME, DEPTH, BEARING, NAV, SOURCE_ESTIMATE, SIDE_RESOLVED, FUSION, REJECTED,
        TEAMMATE, COMMAND, OBJECTIVE, MISSION, CONTROL_MODE, MODEM_TX, MODEM_RX, PACKET_RX, HEALTH, RAW,
        DRIVER_EXCEPTION, RANGE, FAILSAFE, ABORT, EVENT, CLOCK, VEHICLE_TRUTH, SOURCE_TRUTH, AUTOPILOT_STATE,
        AUTOPILOT_EVENT, GCS_COMMAND,
    )
}
