"""Lockstep simulated clock: time moves only when the runner sets it (design.md, Time)."""

from __future__ import annotations


class SimClock:
    def __init__(self, start_utc_s: float, t0_s: float = 0.0) -> None:
        self.start_utc_s = start_utc_s
        self._t = t0_s

    def now_s(self) -> float:
        return self._t

    def utc_s(self) -> float:
        return self.start_utc_s + self._t

    def set(self, t_s: float) -> None:
        if t_s < self._t:
            raise ValueError(f"SimClock cannot go back from {self._t} s to {t_s} s")
        self._t = t_s
