"""Settings of the MAVLink autopilot driver (:mod:`.driver`): the ``drivers.autopilot`` section of
the vehicle config (registered through ``vehicle.config.sections``; the device URI is
``devices.autopilot``).

All durations are **sim-domain** seconds (the mission clock, design.md Time): against a real
autopilot that is host time, against the twin simulated time. The stream rates are what the
driver asks the autopilot for (SET_MESSAGE_INTERVAL); they are kept low because every message
costs CPU in the lockstep simulator (``cotrack benchmark autopilot``). ``NOTES.md`` says why the
setpoint is what it is and how the defaults were measured against the ArduSub SITL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.autopilot_mavlink.modes import SUB_MODES
from vehicle.config.schema import param
from vehicle.config.sections import DriverSpec

DEG = math.pi / 180.0


@dataclass(frozen=True)
class AutopilotDriverConfig:
    system_id: int = param(255, lo=1, hi=255,
                           help="our MAVLink system id: ArduSub takes the GCS failsafe heartbeat and MANUAL_CONTROL "
                                "only from its MAV_GCS_SYSID (SYSID_MYGCS), 255 by default")
    component_id: int = param(190, lo=1, hi=255, help="our MAVLink component id (190: a ground station)")
    target_system: int = param(1, lo=0, hi=255, help="the autopilot's system id (0: the first autopilot heard)")
    mode: str = param("GUIDED", choices=("", *SUB_MODES),
                      help="flight mode to set; GUIDED follows cotrack's setpoints; empty: leave the mode alone")
    arm: bool = param(True, help="arm once connected and in the mode")
    rearm: bool = param(True, help="arm again when a failsafe or a reboot disarmed the vehicle")
    heartbeat_period_s: float = param(1.0, unit="s", lo=0.05, hi=5.0,
                                      help="our ground-control heartbeat period (ArduSub disarms after FS_GCS_TIMEOUT, "
                                           "5 s, without one), also the autopilot's expected heartbeat period")
    link_loss_heartbeats: int = param(3, lo=1, hi=100, help="missed autopilot heartbeats that mean the link is lost")
    setpoint_period_s: float = param(1.0, unit="s", lo=0.05, hi=2.5,
                                     help="setpoint period (ArduSub zeroes the GUIDED velocity 3 s after the last one)")
    command_timeout_s: float = param(1.5, unit="s", lo=0.1, hi=60.0, help="wait for a COMMAND_ACK")
    command_retries: int = param(3, lo=0, hi=100, help="re-sends of an unanswered command before it is given up")
    reject_retry_s: float = param(2.0, unit="s", lo=0.1, hi=600.0,
                                  help="a refused mode change or arming is asked again after this (GUIDED waits for "
                                       "the autopilot's position estimate)")
    send_setpoints: bool = param(True, help="turn the command topic into setpoints (off: report only)")
    stale_command_s: float = param(5.0, unit="s", lo=0.5, hi=600.0,
                                   help="a command older than this is not followed: stop, hold heading and depth")
    heading_lead_max_rad: float = param(45.0 * DEG, unit="rad", lo=0.01, hi=math.pi,
                                        help="the integrated yaw-rate heading setpoint stays this close to the heading")
    leash_m: float = param(0.5, unit="m", lo=0.1, hi=100.0,
                           help="the position setpoint (advanced at the commanded velocity) stays within this of "
                                "the autopilot's position")
    current_compensation: bool = param(True, help="add the navigation's current estimate to the velocity setpoint, "
                                                  "so the commanded speed is through the water")
    heading_source: bool = param(True, help="publish the autopilot's heading on the compass topic")
    speed_source: bool = param(True, help="publish its speed through the water (ground velocity less the "
                                          "navigation's current, along the heading) on the speed topic")
    depth_source: bool = param(True, help="publish its depth on the depth topic")
    set_stream_rates: bool = param(True, help="ask for the rates below (SET_MESSAGE_INTERVAL); off: take what comes")
    quiet_other_streams: bool = param(True, help="first turn ArduPilot's stream groups off (REQUEST_DATA_STREAM), "
                                                 "so only those messages come (a slow serial link keeps up)")
    attitude_hz: float = param(2.0, unit="Hz", lo=0.0, hi=50.0, help="ATTITUDE rate asked for")
    position_hz: float = param(1.0, unit="Hz", lo=0.0, hi=50.0,
                               help="GLOBAL_POSITION_INT and LOCAL_POSITION_NED rate asked for")
    vfr_hud_hz: float = param(0.2, unit="Hz", lo=0.0, hi=50.0, help="VFR_HUD rate asked for")
    gps_hz: float = param(0.2, unit="Hz", lo=0.0, hi=50.0, help="GPS_RAW_INT rate asked for")
    pressure_hz: float = param(0.2, unit="Hz", lo=0.0, hi=50.0, help="SCALED_PRESSURE2 (depth sensor) rate asked for")
    system_time_hz: float = param(0.1, unit="Hz", lo=0.0, hi=50.0, help="SYSTEM_TIME rate asked for")
    reboot_time_jump_s: float = param(2.0, unit="s", lo=0.1, hi=3600.0,
                                      help="the autopilot's boot time going back by more than this is a reboot")
    poll_period_s: float = param(0.2, unit="s", lo=0.005, hi=1.0, help="driver poll period")
    backoff_initial_s: float = param(1.0, unit="s", lo=0.01, hi=600.0, help="first reconnect delay")
    backoff_max_s: float = param(10.0, unit="s", lo=0.01, hi=3600.0, help="longest reconnect delay")
    health_period_s: float = param(10.0, unit="s", lo=0.1, hi=3600.0, help="health topic period")

    def validate(self) -> tuple[str, str, object] | None:
        if self.backoff_initial_s > self.backoff_max_s:
            return ("backoff_initial_s", f"at most backoff_max_s = {self.backoff_max_s}", self.backoff_initial_s)
        if self.system_id == self.target_system:
            return ("system_id", f"different from target_system = {self.target_system}", self.system_id)
        return None

    def stream_rates(self) -> dict[str, float]:
        """MAVLink message name -> rate (Hz) to ask for."""
        return {"ATTITUDE": self.attitude_hz, "GLOBAL_POSITION_INT": self.position_hz,
                "LOCAL_POSITION_NED": self.position_hz, "VFR_HUD": self.vfr_hud_hz, "GPS_RAW_INT": self.gps_hz,
                "SCALED_PRESSURE2": self.pressure_hz, "SYSTEM_TIME": self.system_time_hz}


SPEC = DriverSpec("autopilot", AutopilotDriverConfig, "drivers.autopilot_mavlink.driver",
                  "MAVLink autopilot driver (ArduSub; drivers/autopilot_mavlink/NOTES.md)")
