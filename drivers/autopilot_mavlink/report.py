"""The ``autopilot_state`` report built from the autopilot's latest messages (issue 9), and the
finiteness checks the driver applies to what it reads and sends. Pure functions: no I/O."""

from __future__ import annotations

import math

from drivers.autopilot_mavlink import protocol as p
from vehicle import topics as T
from vehicle.geo import to_ned

NAN = math.nan


def finite(*xs: float) -> bool:
    """True when every value is a finite float."""
    return all(math.isfinite(x) for x in xs)


def finite_command(cmd: T.Command) -> bool:
    """A command the driver may turn into a setpoint (heading may be NaN: hold the current one)."""
    return finite(cmd.speed_mps, cmd.yaw_rate_rad_s, cmd.depth_m) and not math.isinf(cmd.heading_rad)


def autopilot_state(now: float, link_ok: bool, hb: p.Heartbeat | None, att: p.Attitude | None,
                    g: p.GlobalPosition | None, gps: p.GpsRaw | None, pressure_hpa: float,
                    datum: tuple[float, float], boot_s: float) -> T.AutopilotState:
    """The state at ``now`` (s): NaN or empty for what the autopilot has not reported yet; the
    position also in local NED metres about ``datum`` (lat, lon in degrees)."""
    north = east = NAN
    if g is not None and math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg):
        north, east = to_ned(g.lat_deg, g.lon_deg, *datum)
    vn, ve = (g.velocity_north_mps, g.velocity_east_mps) if g is not None else (NAN, NAN)
    return T.AutopilotState(
        now, link_ok, bool(hb and hb.armed), hb.mode if hb else "", hb.system_status if hb else 0,
        att.roll_rad if att else NAN, att.pitch_rad if att else NAN, att.heading_rad if att else NAN,
        att.yaw_rate_rad_s if att else NAN, g.depth_m if g else NAN, pressure_hpa,
        g.lat_deg if g else NAN, g.lon_deg if g else NAN, north, east, vn, ve, math.hypot(vn, ve),
        gps.fix_type if gps else 0, gps.satellites if gps else 0, boot_s)
