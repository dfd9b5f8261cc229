"""The steady-turn towed-array model against the tractrix geometry it stands for."""

from __future__ import annotations

import math

import pytest

from vehicle.acoustics.tow import array_heading, array_position


def test_straight_tow_trails_along_the_heading() -> None:
    assert array_heading(0.7, 0.0, 1.2, 3.0) == pytest.approx(0.7)
    assert array_position(10.0, 5.0, 0.0, 3.0) == pytest.approx((7.0, 5.0))
    assert array_heading(0.7, 0.05, 1.2, 0.0) == 0.7  # no tow: the vehicle's heading


def test_steady_turn_puts_the_array_on_the_inner_circle_tangent_to_the_cable() -> None:
    R, L, v = 55.0, 3.0, 1.2
    w = v / R  # clockwise circle about the origin, vehicle at angle 0.4 rad
    phi = 0.4
    q = (R * math.cos(phi), R * math.sin(phi))
    psi = phi + math.pi / 2  # moving clockwise (NED: heading = bearing from centre + 90 deg)
    psi_a = array_heading(psi, w, v, L)
    assert psi - psi_a == pytest.approx(math.asin(L / R))
    a = array_position(*q, psi_a, L)
    assert math.hypot(*a) == pytest.approx(math.sqrt(R * R - L * L), rel=1e-9)  # the inner circle
    # the cable (array -> vehicle) is perpendicular to the radius at the array: tangent there
    cable = (q[0] - a[0], q[1] - a[1])
    assert cable[0] * a[0] + cable[1] * a[1] == pytest.approx(0.0, abs=1e-9)
