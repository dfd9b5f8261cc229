"""Search pattern (vehicle/control/search.py) and mission phases (vehicle/mission.py):
squares shared out between the vehicles, inside the region, covering it; transit gives way
to search; a teammate's resolved track recruits a vehicle (join); join goes stale."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vehicle.config.vehicle_config import MissionConfig
from vehicle.control.search import SearchPattern, square_point, stretch
from vehicle.mission import Mission


def test_square_perimeter_runs_clockwise_from_the_north_west_corner() -> None:
    assert square_point(0.0, 0.0, 100.0, 0.0) == pytest.approx((100.0, -100.0))
    assert square_point(0.0, 0.0, 100.0, 0.25) == pytest.approx((100.0, 100.0))  # north-east
    assert square_point(0.0, 0.0, 100.0, 0.5) == pytest.approx((-100.0, 100.0))  # south-east
    assert square_point(0.0, 0.0, 100.0, 0.75) == pytest.approx((-100.0, -100.0))
    np.testing.assert_allclose(stretch(0.0, 0.0, 100.0, 1, 2), [(-100.0, 100.0), (-100.0, -100.0), (100.0, -100.0)],
                               atol=1e-3)  # the second half: south-east, south-west, back to the start


def _fly(pattern: SearchPattern, start: tuple[float, float], steps: int, speed: float = 1.5) -> np.ndarray:
    n, e = start
    out = []
    for _ in range(steps):
        t = pattern.target(n, e)
        d = math.hypot(t[0] - n, t[1] - e)
        n, e = n + speed * (t[0] - n) / d, e + speed * (t[1] - e) / d
        out.append((n, e))
    return np.array(out)


@pytest.mark.parametrize("count", [1, 2, 3, 4])
def test_the_team_covers_the_squares_near_the_datum_first(count: int) -> None:
    """Every point of the largest square flown (half-width 450 m for S = 300 m within 600 m)
    passes within S/2 of some vehicle's track, the first square (half-width S/2) being swept
    by all vehicles together."""
    S, R = 300.0, 600.0
    tracks = [_fly(SearchPattern(100.0, -50.0, S, R, k, count), (900.0, 900.0), 8000 // count + 1500)
              for k in range(count)]
    pts = np.concatenate(tracks)
    h = 1.5 * S
    grid = np.array([(100.0 + x, -50.0 + y) for x in np.linspace(-h, h, 25) for y in np.linspace(-h, h, 25)])
    d = np.min(np.hypot(grid[:, None, 0] - pts[None, :, 0], grid[:, None, 1] - pts[None, :, 1]), axis=1)
    assert np.max(d) <= 0.5 * S + 30.0  # the corners' arrival tolerance
    # nobody leaves the searched area (plus the approach from outside)
    inner = np.concatenate([t[len(t) // 3:] for t in tracks])
    assert np.max(np.abs(inner - np.array([100.0, -50.0]))) <= R + 1.0
    # the first square is shared: each vehicle's first legs are on the innermost square
    for k in range(count):
        p = SearchPattern(100.0, -50.0, S, R, k, count)
        first = p.target(900.0, 900.0)
        assert max(abs(first[0] - 100.0), abs(first[1] + 50.0)) == pytest.approx(0.5 * S)


def _mission(**kw) -> Mission:
    cfg = replace(MissionConfig(), transit_heading_rad=0.0, region_center_n_m=1000.0, region_center_e_m=0.0,
                  region_radius_m=2000.0, **kw)
    return Mission(cfg, [1, 2], 1)


def test_phases_transit_search_join_track() -> None:
    m = _mission(transit_max_s=300.0)
    assert m.update(0.0, True, False, 0.0, 0.0) and m.phase == "transit"
    # transit toward the datum: goes on while closing
    for t in range(1, 200):
        m.update(float(t), True, False, 1.2 * t, 0.0)
    assert m.phase == "transit"
    # passes the datum and runs away from it: search once farther than the first square
    for t in range(200, 1200):
        m.update(float(t), True, False, 1.2 * t, 0.0)
        if m.phase == "search":
            break
    assert m.phase == "search" and m.reason == "no_detection"
    assert m.update(1300.0, True, False, 0.0, 0.0, teammate_track=True) and m.phase == "join"
    assert m.update(1400.0, True, True, 0.0, 0.0) and (m.phase, m.reason) == ("track", "first_usable_bearing")
    assert m.track_start_s == 1400.0


def test_transit_max_and_a_stale_join() -> None:
    m = _mission(transit_max_s=60.0, join_stale_s=100.0)
    m.update(0.0, True, False, 0.0, 0.0)
    m.update(59.0, True, False, 59.0, 0.0)
    assert m.phase == "transit"
    m.update(61.0, True, False, 61.0, 0.0)
    assert m.phase == "search"
    m.update(70.0, True, False, 61.0, 0.0, teammate_track=True)
    assert m.phase == "join"
    m.update(160.0, True, False, 61.0, 0.0)
    assert m.phase == "join"
    m.update(171.0, True, False, 61.0, 0.0)
    assert (m.phase, m.reason) == ("search", "teammate_track_stale")
    assert m.update(175.0, True, False, 5000.0, 0.0) and (m.phase, m.reason) == ("done", "left_operating_region")


def test_transit_holds_until_every_teammate_has_been_heard() -> None:
    """A first bearing (or the end of the transit) does not end transit while a teammate has
    not been heard from, unless team_wait_s has passed."""
    m = _mission(transit_max_s=60.0, team_wait_s=100.0)
    m.update(0.0, True, False, 0.0, 0.0, team_heard=False)
    assert not m.update(10.0, True, True, 12.0, 0.0, team_heard=False) and m.phase == "transit"
    assert not m.update(70.0, True, False, 84.0, 0.0, team_heard=False) and m.phase == "transit"
    assert m.update(71.0, True, True, 85.0, 0.0, team_heard=True) and m.phase == "track"
    late = _mission(team_wait_s=100.0)
    late.update(0.0, True, False, 0.0, 0.0, team_heard=False)
    late.update(99.0, True, True, 0.0, 0.0, team_heard=False)
    assert late.phase == "transit"
    assert late.update(101.0, True, True, 0.0, 0.0, team_heard=False) and late.phase == "track"


def test_a_lost_track_searches_again_or_joins_a_teammate() -> None:
    """The tracker drops a track with no own bearing for ``tracker.lost_after_s`` (the node's
    ``_check_lost``): tracking with no estimate, the mission searches; with a teammate's
    resolved track it joins (measured: a moving source left two vehicles circling an empty
    spot for 1400 s)."""
    m = Mission(MissionConfig(), [1, 2], 1)
    m.update(0.0, True, False, 0.0, 0.0)
    assert m.update(10.0, True, True, 0.0, 0.0) and m.phase == "track"
    assert m.update(20.0, True, False, 0.0, 0.0) and (m.phase, m.reason) == ("search", "track_lost")
    assert m.update(30.0, True, True, 0.0, 0.0) and m.phase == "track"
    assert m.update(40.0, True, False, 0.0, 0.0, True) and (m.phase, m.reason) == ("join", "teammate_track")
