"""The own dead reckoning of the last ``history_s`` seconds, to place a late measurement at
its time (``vehicle/navigation/ekf.py``: ``p(t_m) = p - D - lag * c``).

Each filter prediction appends the cumulative water-relative displacement (m, N/E) and the
cumulative covariance of its errors (m^2) at the state time; :meth:`DrHistory.between`
interpolates both linearly at ``t_m`` and returns what accumulated from ``t_m`` to a later
time. A ``t_m`` after the newest entry is extrapolated at the newest water velocity (a
measurement made between the last prediction and now).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Displacement:
    d_north_m: float
    d_east_m: float
    q_nn: float
    q_ne: float
    q_ee: float


class DrHistory:
    def __init__(self, history_s: float) -> None:
        self.history_s = history_s
        # (t_s, cum_n, cum_e, cum_qnn, cum_qne, cum_qee)
        self._rows: deque[tuple[float, float, float, float, float, float]] = deque()
        self.velocity_n = 0.0
        self.velocity_e = 0.0

    def state(self) -> dict[str, object]:
        """What a restarted process needs to place ranges through the last minutes (persisted state)."""
        return {"rows": [list(r) for r in self._rows], "velocity": [self.velocity_n, self.velocity_e]}

    def restore(self, state: dict[str, object]) -> None:
        """Put back :meth:`state`; rows that are not six finite numbers in time order are dropped."""
        rows: list[tuple[float, float, float, float, float, float]] = []
        given = state.get("rows")
        for r in given if isinstance(given, list) else []:
            if (isinstance(r, list) and len(r) == 6 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in r)
                    and (not rows or r[0] >= rows[-1][0])):
                rows.append(tuple(float(v) for v in r))  # type: ignore[arg-type]
        self._rows = deque(rows)
        vel = state.get("velocity")
        if isinstance(vel, list) and len(vel) == 2 and all(isinstance(v, (int, float)) for v in vel):
            self.velocity_n, self.velocity_e = float(vel[0]), float(vel[1])

    def reset(self, t_s: float) -> None:
        self._rows.clear()
        self._rows.append((t_s, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.velocity_n = self.velocity_e = 0.0

    def append(self, t_s: float, d_n: float, d_e: float, q: tuple[float, float, float]) -> None:
        """A prediction that ended at ``t_s`` moved the vehicle by (``d_n``, ``d_e``) through the water."""
        if not self._rows:
            self.reset(t_s)
            return
        t0, n, e, qnn, qne, qee = self._rows[-1]
        if t_s > t0:
            self.velocity_n, self.velocity_e = d_n / (t_s - t0), d_e / (t_s - t0)
        self._rows.append((t_s, n + d_n, e + d_e, qnn + q[0], qne + q[1], qee + q[2]))
        while len(self._rows) > 2 and self._rows[1][0] < t_s - self.history_s:
            self._rows.popleft()

    def _at(self, t_s: float) -> tuple[float, float, float, float, float, float] | None:
        rows = self._rows
        if not rows or t_s < rows[0][0] - 1e-9:
            return None
        last = rows[-1]
        if t_s >= last[0]:
            dt = t_s - last[0]
            return (t_s, last[1] + dt * self.velocity_n, last[2] + dt * self.velocity_e, last[3], last[4], last[5])
        lo, hi = 0, len(rows) - 1  # rows[lo][0] <= t_s < rows[hi][0]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if rows[mid][0] <= t_s:
                lo = mid
            else:
                hi = mid
        a, b = rows[lo], rows[hi]
        f = (t_s - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
        return tuple(a[i] + f * (b[i] - a[i]) for i in range(6))  # type: ignore[return-value]

    def between(self, t_from_s: float, t_to_s: float) -> Displacement | None:
        """What the dead reckoning moved from ``t_from_s`` to ``t_to_s`` (negative if reversed),
        or ``None`` if ``t_from_s`` is older than the history kept."""
        a, b = self._at(t_from_s), self._at(t_to_s)
        if a is None or b is None:
            return None
        return Displacement(b[1] - a[1], b[2] - a[2], abs(b[3] - a[3]), b[4] - a[4], abs(b[5] - a[5]))
