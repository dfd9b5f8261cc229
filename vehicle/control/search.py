"""Search when nobody in the team has a detection: expanding squares about the search
datum, every square shared out between the vehicles, inside the operating region.

The datum is the operating region's centre (where the operator expects the source). The
squares have half-widths ``(r + 1/2) S`` for r = 0, 1, 2, ... (``S = search_spacing_m``):
consecutive squares are S apart, so with S below twice the detection range every point
within the largest square passes within S/2 of a leg. Each square's perimeter is cut into
N equal stretches and vehicle k of N (its rank in the sorted team) flies stretch k of every
square, clockwise seen from above, then moves out to the same stretch of the next square:
the team sweeps the squares nearest the datum first, all together. Past ``radius_m`` it
starts again from the first square. Every vehicle computes its own legs from the config
alone: no packets are needed to share the pattern out.
"""

from __future__ import annotations

import math

ARRIVED_M = 25.0


def square_point(c_n: float, c_e: float, half_m: float, u: float) -> tuple[float, float]:
    """The point at fraction ``u`` in [0, 1) along the perimeter of the square of
    half-width ``half_m`` about c, clockwise from its north-west corner."""
    side = 2.0 * half_m
    s = (u % 1.0) * 4.0 * side
    k, rest = int(s // side), s % side
    if k == 0:
        return (c_n + half_m, c_e - half_m + rest)  # north side, west to east
    if k == 1:
        return (c_n + half_m - rest, c_e + half_m)  # east side, north to south
    if k == 2:
        return (c_n - half_m, c_e + half_m - rest)  # south side, east to west
    return (c_n - half_m + rest, c_e - half_m)  # west side, south to north


def stretch(c_n: float, c_e: float, half_m: float, index: int, count: int) -> list[tuple[float, float]]:
    """Waypoints of stretch ``index`` of ``count`` of the square: its start, every corner
    inside it, its end."""
    u0, u1 = index / count, (index + 1) / count
    pts = [square_point(c_n, c_e, half_m, u0)]
    for corner in (0.25, 0.5, 0.75, 1.0):
        if u0 + 1e-9 < corner < u1 - 1e-9:
            pts.append(square_point(c_n, c_e, half_m, corner))
    pts.append(square_point(c_n, c_e, half_m, u1 - 1e-9))
    return pts


class SearchPattern:
    def __init__(self, c_n: float, c_e: float, spacing_m: float, radius_m: float, index: int, count: int) -> None:
        self.c_n, self.c_e = c_n, c_e
        self.spacing_m = spacing_m
        self.radius_m = max(radius_m, 0.5 * spacing_m)
        self.index = index
        self.count = max(1, count)
        self.ring = 0
        self.legs: list[tuple[float, float]] = []
        self.squares_flown = 0

    def _next_square(self) -> None:
        half = (self.ring + 0.5) * self.spacing_m
        if half > self.radius_m:
            self.ring = 0
            half = 0.5 * self.spacing_m
        self.legs = stretch(self.c_n, self.c_e, half, self.index, self.count)
        self.ring += 1
        self.squares_flown += 1

    def target(self, n: float, e: float) -> tuple[float, float]:
        """The point to steer for from (n, e); moves on when within ``ARRIVED_M`` of it (at
        most a few waypoints per call, so a square smaller than that ends)."""
        t = (self.c_n, self.c_e)
        for _ in range(8):
            if not self.legs:
                self._next_square()
            t = self.legs[0]
            if math.hypot(t[0] - n, t[1] - e) > ARRIVED_M:
                return t
            self.legs.pop(0)
        return t
