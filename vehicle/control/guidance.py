"""Guidance geometry shared by the laws and the mission: the circulation vector field and
steering to a point.

**Circulation field** (a Lyapunov guidance vector field, Lawrence; Frew, Lawrence and
Morris, "Coordinated standoff tracking of moving targets using Lyapunov guidance vector
fields", JGCD 31(2), 2008). With ``u = (q - x)/r`` the unit vector from the source to the
vehicle, ``t`` the clockwise tangent (viewed from above, north up: the source on the
starboard side) and ``R`` the circle's radius:

    f(q) = -((r^2 - R^2) u - 2 r R t) / (r^2 + R^2),        |f| = 1

``f`` points straight in far away, straight out near the source, and along the clockwise
tangent on the circle; ``V(q) = (r^2 - R^2)^2`` decreases along it from every start except
the source itself, so every vehicle that follows it joins the circle, clockwise. Both laws
use it to fix the team's sense of rotation: J (paper eq. 9) does not care in which sense a
vehicle circles, and two vehicles circling in opposite senses cannot hold a separation. A
moving source: the desired velocity over ground is ``v f + w`` (w the source velocity).

``sense = -1`` gives the counter-clockwise field (the source to port).
"""

from __future__ import annotations

import math

from vehicle.geometry import wrap_pi


def circulation_field(q_n: float, q_e: float, x_n: float, x_e: float, radius_m: float,
                      sense: int = 1) -> tuple[float, float]:
    """Unit vector (north, east) of the circulation field at q around x (see the module)."""
    d_n, d_e = q_n - x_n, q_e - x_e
    r = math.hypot(d_n, d_e)
    if r < 1e-9:
        return 1.0, 0.0
    u_n, u_e = d_n / r, d_e / r
    t_n, t_e = -sense * u_e, sense * u_n  # clockwise tangent for sense = +1: at north (u = [1, 0]) it points east
    R = max(radius_m, 1e-6)
    k = 1.0 / (r * r + R * R)
    a = (r * r - R * R) * k
    b = 2.0 * r * R * k
    return -a * u_n + b * t_n, -a * u_e + b * t_e


def field_heading(q_n: float, q_e: float, x_n: float, x_e: float, radius_m: float, speed_mps: float,
                  w_n: float = 0.0, w_e: float = 0.0, sense: int = 1) -> float:
    """Heading (rad) of the desired velocity over ground ``speed f + w`` (w: source velocity)."""
    f_n, f_e = circulation_field(q_n, q_e, x_n, x_e, radius_m, sense)
    v_n, v_e = speed_mps * f_n + w_n, speed_mps * f_e + w_e
    if math.hypot(v_n, v_e) < 1e-9:
        return math.atan2(f_e, f_n)
    return math.atan2(v_e, v_n)


def steer_to(q_n: float, q_e: float, psi: float, to_n: float, to_e: float, gain_per_s: float,
             yaw_rate_max: float) -> float:
    """Yaw rate (rad/s) that turns toward the point ``to``: proportional, clipped."""
    err = wrap_pi(math.atan2(to_e - q_e, to_n - q_n) - psi)
    return max(-yaw_rate_max, min(yaw_rate_max, gain_per_s * err))
