"""Source motion models for the filter's predict step (paper: x[k+1] = f_s(x[k]) + v).

* ``RandomWalkSource``: a static source whose position may wander (a chase boat drifting
  in the wind); state (north_m, east_m); process noise ``q`` m^2/s per axis.
* ``ConstantVelocitySource``: state (north_m, east_m, v_north_mps, v_east_mps), white-noise
  acceleration of spectral density ``q`` m^2/s^3 per axis (math.md 6.2):
  ``F = [[I, T I], [0, I]]``, ``Q = q [[T^3/3 I, T^2/2 I], [T^2/2 I, T I]]``.

Both give ``predict`` (mean and covariance over ``dt_s``), ``propagate_mean`` (time
alignment of a teammate's estimate, eq. 5) and ``position_noise_m2`` (what the model adds
to the position variance per axis over ``dt_s`` when the velocity is known exactly).
Covariances are lists of lists (``smallmat``); ``predict`` never mutates its input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True, slots=True)
class RandomWalkSource:
    q_m2_per_s: float = 0.01
    dim: int = 2
    name: ClassVar[str] = "random_walk"

    def predict(self, x: list[float], P: list[list[float]], dt_s: float) -> tuple[list[float], list[list[float]]]:
        if dt_s <= 0.0:
            return x, P
        q = self.q_m2_per_s * dt_s
        if len(x) == 2:
            return list(x), [[P[0][0] + q, P[0][1]], [P[1][0], P[1][1] + q]]
        out = [list(row) for row in P]  # a wider state under this model: only the position moves
        out[0][0] += q
        out[1][1] += q
        return list(x), out

    def propagate_mean(self, x: list[float], dt_s: float) -> list[float]:
        """Time-align an estimate (fusion, eq. 5): a static source does not move."""
        return list(x)

    def position_noise_m2(self, dt_s: float) -> float:
        return self.q_m2_per_s * max(0.0, dt_s)


@dataclass(frozen=True, slots=True)
class ConstantVelocitySource:
    q_m2_per_s3: float = 1e-4
    dim: int = 4
    name: ClassVar[str] = "constant_velocity"

    def predict(self, x: list[float], P: list[list[float]], dt_s: float) -> tuple[list[float], list[list[float]]]:
        """``x+ = F x``, ``P+ = F P F^T + Q`` written out (F is the identity plus T in the
        position-velocity blocks; the result is exactly symmetric, from P's upper triangle)."""
        if dt_s <= 0.0:
            return x, P
        T = dt_s
        q = self.q_m2_per_s3
        q1, q2, q3 = q * T * T * T / 3.0, q * T * T / 2.0, q * T
        p00, p01, p02, p03 = P[0]
        p11, p12, p13 = P[1][1], P[1][2], P[1][3]
        p22, p23, p33 = P[2][2], P[2][3], P[3][3]
        n00 = p00 + 2.0 * T * p02 + T * T * p22 + q1
        n01 = p01 + T * (p03 + p12) + T * T * p23
        n02 = p02 + T * p22 + q2
        n03 = p03 + T * p23
        n11 = p11 + 2.0 * T * p13 + T * T * p33 + q1
        n12 = p12 + T * p23
        n13 = p13 + T * p33 + q2
        n22 = p22 + q3
        n33 = p33 + q3
        return ([x[0] + T * x[2], x[1] + T * x[3], x[2], x[3]],
                [[n00, n01, n02, n03], [n01, n11, n12, n13], [n02, n12, n22, p23], [n03, n13, p23, n33]])

    def propagate_mean(self, x: list[float], dt_s: float) -> list[float]:
        """Time-align an estimate: the position moves on with its velocity (a 2-state
        estimate, without velocity, stays where it is)."""
        if len(x) < 4:
            return list(x)
        return [x[0] + dt_s * x[2], x[1] + dt_s * x[3], x[2], x[3]]

    def position_noise_m2(self, dt_s: float) -> float:
        t = max(0.0, dt_s)
        return self.q_m2_per_s3 * t * t * t / 3.0


SourceModel = RandomWalkSource | ConstantVelocitySource
