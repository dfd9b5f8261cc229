"""Unicycle vehicle model with first-order speed and yaw-rate response.

The same function moves the simulated vehicles (``sim_backend``) and the team
observer's copies of teammates (paper eq. 6): when the model is exact and nothing is
unmodelled, the copies are exact.

State ``(north_m, east_m, heading_rad, speed_mps, yaw_rate_rad_s)``; command
``(speed_mps, yaw_rate_rad_s)``. Speed and yaw rate approach the command exponentially
with time constants ``speed_tau_s`` and ``yaw_tau_s``; position integrates the
velocity through the water plus the water current (midpoint rule per substep).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle.geometry import wrap_pi

State = tuple[float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class Dynamics:
    speed_tau_s: float = 3.0
    yaw_tau_s: float = 1.5
    substep_s: float = 0.2


def step(state: State, speed_cmd: float, yaw_rate_cmd: float, dt: float, dyn: Dynamics,
         current_n: float = 0.0, current_e: float = 0.0) -> State:
    """Advance one substep of ``dt`` seconds with exact first-order responses."""
    n, e, psi, v, w = state
    av = math.exp(-dt / dyn.speed_tau_s)
    aw = math.exp(-dt / dyn.yaw_tau_s)
    v1 = speed_cmd + (v - speed_cmd) * av
    w1 = yaw_rate_cmd + (w - yaw_rate_cmd) * aw
    # integral of the yaw rate over the step (exact for the first-order response)
    dpsi = yaw_rate_cmd * dt + (w - yaw_rate_cmd) * dyn.yaw_tau_s * (1.0 - aw)
    ds = speed_cmd * dt + (v - speed_cmd) * dyn.speed_tau_s * (1.0 - av)
    psi_mid = psi + 0.5 * dpsi
    n1 = n + ds * math.cos(psi_mid) + current_n * dt
    e1 = e + ds * math.sin(psi_mid) + current_e * dt
    return (n1, e1, wrap_pi(psi + dpsi), v1, w1)


def propagate(state: State, speed_cmd: float, yaw_rate_cmd: float, duration_s: float, dyn: Dynamics,
              current_n: float = 0.0, current_e: float = 0.0) -> State:
    """Advance ``duration_s`` under a constant command in substeps of ``dyn.substep_s``."""
    if duration_s <= 0.0:
        return state
    k = max(1, round(duration_s / dyn.substep_s))
    dt = duration_s / k
    for _ in range(k):
        state = step(state, speed_cmd, yaw_rate_cmd, dt, dyn, current_n, current_e)
    return state
