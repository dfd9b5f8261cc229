"""Source motion models for the filter's predict step (paper: x[k+1] = f_s(x[k]) + v).

``RandomWalkSource``: a static source whose position may wander (a chase boat drifting in
the wind), state (north_m, east_m), process noise ``q`` m^2/s per axis. A
constant-velocity model (state dimension 4) plugs in behind the same interface.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RandomWalkSource:
    q_m2_per_s: float = 0.01
    dim: int = 2

    def predict(self, x: list[float], P: list[list[float]], dt_s: float) -> tuple[list[float], list[list[float]]]:
        if dt_s <= 0.0:
            return x, P
        q = self.q_m2_per_s * dt_s
        return list(x), [[P[0][0] + q, P[0][1]], [P[1][0], P[1][1] + q]]

    def propagate_mean(self, x: list[float], dt_s: float) -> list[float]:
        """Time-align an estimate (fusion, eq. 5): a static source does not move."""
        return list(x)
