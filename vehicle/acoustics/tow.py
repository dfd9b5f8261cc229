"""Where a towed array is, and which way it points.

A straight tow on a cable of length ``L`` trails the vehicle; in a steady turn of rate
``omega`` at speed ``v`` (radius ``R = v/omega``) the array's front element runs on a circle
of radius ``sqrt(R^2 - L^2)``, with the cable tangent to it (the steady tractrix). Its axis
then lags the vehicle heading by ``asin(L/R) = asin(L omega/v)``, and the front element sits
``L`` behind the vehicle along that axis. On a 55 m circle with a 3 m tow the lag is 3 deg:
a systematic bearing error if the vehicle heading were taken for the array's.
"""

from __future__ import annotations

import math

from vehicle.geometry import wrap_pi

MIN_SPEED_MPS = 0.1


def array_heading(heading_rad: float, yaw_rate_rad_s: float, speed_mps: float, tow_length_m: float) -> float:
    """The towed array's axis heading (rad, clockwise from north)."""
    if tow_length_m <= 0.0 or speed_mps < MIN_SPEED_MPS or not math.isfinite(yaw_rate_rad_s):
        return heading_rad
    x = max(-1.0, min(1.0, tow_length_m * yaw_rate_rad_s / speed_mps))
    return wrap_pi(heading_rad - math.asin(x))


def array_position(north_m: float, east_m: float, array_heading_rad: float, tow_length_m: float) -> tuple[float, float]:
    """The front element's position: the tow length back from the vehicle along the array axis."""
    return (north_m - tow_length_m * math.cos(array_heading_rad),
            east_m - tow_length_m * math.sin(array_heading_rad))
