"""Angles and the local frame (math.md 0): NED, [north, east], heading clockwise from north."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def wrap_2pi(a: float) -> float:
    """Wrap an angle into [0, 2 pi)."""
    a = math.fmod(a, TWO_PI)
    return a + TWO_PI if a < 0.0 else a


def is_finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
