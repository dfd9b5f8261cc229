"""Surfacing for navigation (``vehicle/mission.py``, ``NavSurfacing``): the start at the
surface, the trigger on the navigation std, its hysteresis and its timeout."""

from __future__ import annotations

from dataclasses import replace

from vehicle.config.vehicle_config import MissionConfig
from vehicle.mission import Mission, NavSurfacing

CFG = replace(MissionConfig(), surface_every_s=0.0, surface_start_s=100.0, surface_nav_std_m=10.0,
              surface_gps_s=10.0, surface_timeout_s=60.0)


def _feed(s: NavSurfacing, t0: float, t1: float, std: float, gps: bool) -> list[tuple[float, bool]]:
    changes = []
    t = t0
    while t <= t1:
        if s.update(t, std, gps):
            changes.append((t, s.surfacing))
        t += 1.0
    return changes


def test_the_start_is_spent_at_the_surface() -> None:
    s = NavSurfacing(CFG)
    assert _feed(s, 0.0, 99.0, 1.0, True) == [(0.0, True)] and s.surfacing  # up from the first update
    assert _feed(s, 100.0, 105.0, 1.0, False) == [(100.0, False)] and s.reason == "navigation_start_done"


def test_surfaces_when_the_std_passes_the_limit_and_dives_when_it_is_halved() -> None:
    s = NavSurfacing(CFG)
    _feed(s, 0.0, 100.0, 1.0, True)
    assert _feed(s, 101.0, 200.0, 9.9, False) == []
    assert _feed(s, 201.0, 201.0, 10.1, False) == [(201.0, True)] and s.reason == "navigation_surface"
    # on the way up: no GPS yet, the std still above half the limit
    assert _feed(s, 202.0, 215.0, 12.0, False) == []
    # fixes: the std falls below 5 m at once, but the vehicle stays up for surface_gps_s of them
    assert _feed(s, 216.0, 240.0, 2.0, True) == [(225.0, False)]  # 10 s of fixes: 216..225
    assert s.reason == "navigation_fixed" and s.surfacings == 1


def test_no_fix_gives_up_and_waits_as_long_before_trying_again() -> None:
    s = NavSurfacing(CFG)
    _feed(s, 0.0, 100.0, 1.0, True)
    assert _feed(s, 101.0, 101.0, 20.0, False) == [(101.0, True)]
    assert _feed(s, 102.0, 170.0, 20.0, False) == [(162.0, False)] and s.reason == "navigation_no_fix"
    assert _feed(s, 171.0, 222.0, 20.0, False) == [(222.0, True)]  # retry after surface_timeout_s


def test_the_mission_depth_follows_it() -> None:
    m = Mission(CFG)
    m.update(0.0, True, False, 0.0, 0.0)
    m.update_navigation(0.0, 1.0, True)
    assert m.phase == "transit" and m.depth_m(0.0) == 0.0
    m.update_navigation(150.0, 1.0, False)
    assert m.depth_m(150.0) == CFG.operating_depth_m
    assert m.update_navigation(151.0, 50.0, False)
    assert m.depth_m(151.0) == 0.0


def test_a_zero_limit_never_surfaces() -> None:
    s = NavSurfacing(replace(CFG, surface_nav_std_m=0.0, surface_start_s=0.0))
    assert _feed(s, 0.0, 500.0, 1e6, False) == [] and not s.surfacing
