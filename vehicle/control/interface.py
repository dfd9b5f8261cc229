"""What every control law takes and returns (``control.law: gradient | rhc``).

A law is centralized (paper eq. 6): it returns the command of every vehicle of the team,
the own vehicle first, from this vehicle's picture of the team (own navigation, observer
copies) and of the source. Frames: local NED, metres; headings clockwise from north, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from vehicle.dynamics import State

CommandPair = tuple[float, float]  # (speed_mps, yaw_rate_rad_s)


@dataclass(frozen=True, slots=True)
class SourceBelief:
    """The source estimate the law plans on: position (m), velocity (m/s, 0 if the model
    has none), and the position covariance (m^2) as (p_NN, p_NE, p_EE). ``keep_clear``:
    other places the source may be (the tracker's mirror hypothesis, which it may still
    switch to), each with its own position covariance and whether the standoff around it
    grows with the uncertainty (else it is the bare ``standoff_m``); the safety filter keeps
    the standoff from all of them, the laws plan around the first ``plan_clear`` of them
    too (the mirror while the side is unresolved)."""

    north_m: float
    east_m: float
    cov: tuple[float, float, float]
    velocity_north_mps: float = 0.0
    velocity_east_mps: float = 0.0
    keep_clear: tuple[tuple[float, float, tuple[float, float, float], bool], ...] = ()
    plan_clear: int = 0

    def std_along_m(self, q_n: float, q_e: float, cov: tuple[float, float, float] | None = None,
                    c_n: float | None = None, c_e: float | None = None) -> float:
        """Standard deviation of the range from (q_n, q_e): the covariance along the line of sight."""
        p = self.cov if cov is None else cov
        cn = self.north_m if c_n is None else c_n
        ce = self.east_m if c_e is None else c_e
        d_n, d_e = cn - q_n, ce - q_e
        r = math.hypot(d_n, d_e)
        if r < 1e-9:
            return math.sqrt(max(0.0, 0.5 * (p[0] + p[2]) + math.sqrt(0.25 * (p[0] - p[2]) ** 2 + p[1] ** 2)))
        l_n, l_e = d_n / r, d_e / r
        return math.sqrt(max(0.0, l_n * l_n * p[0] + 2.0 * l_n * l_e * p[1] + l_e * l_e * p[2]))


@dataclass(frozen=True, slots=True)
class Member:
    """One vehicle as the law sees it: its state; ``pos_std_m``, the std (m, per axis) of its
    own navigation, which it uses for its own standoff (for a teammate, taken as this
    vehicle's own); and ``copy_std_m``, how far this vehicle's copy of it may be off (0 for
    the own vehicle; a copy's std grown since its last packet), growing at
    ``copy_growth_mps``. Clearances use all of them."""

    vehicle_id: int
    state: State
    pos_std_m: float
    copy_std_m: float = 0.0
    copy_growth_mps: float = 0.0

    def clearance_std_m(self, t_s: float = 0.0) -> float:
        """std of this vehicle's true position relative to the plan, ``t_s`` ahead."""
        c = self.copy_std_m + self.copy_growth_mps * t_s
        return math.sqrt(self.pos_std_m * self.pos_std_m + c * c)


@dataclass
class LawOutput:
    commands: list[CommandPair]
    ln_j: float
    standoff_cost: float
    grad_norm: float
    events: dict[str, int] = field(default_factory=dict)  # e.g. {"rhc_not_converged": 1}
    mode: str = "estimation"  # the objective: estimation, or formation (the RHC after its switch)


class ControlLaw(Protocol):
    def commands(self, t_s: float, source: SourceBelief, team: list[Member]) -> LawOutput:
        """Commands for every vehicle of ``team`` (in order), own vehicle first."""
        ...
