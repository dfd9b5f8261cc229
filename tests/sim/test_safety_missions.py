"""Safety in whole missions (issue 7 item 10, issue 8 clearance): the standoff holds in a
0.35 m/s current, where dead reckoning drifts 100 m before the first GPS fix; the vehicle
clearance holds at 50 % packet loss, all vehicles at one depth. Read from the logs."""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.metrics import compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario
from vehicle.log import read_log


def _worst_navigation_error_m(log: Path) -> float:
    truth: dict[int, dict[float, tuple[float, float]]] = defaultdict(dict)
    worst = 0.0
    for rec in read_log(log):
        d = rec.data
        if rec.node == "world" and rec.topic == "vehicle_truth":
            truth[d["vehicle_id"]][round(rec.t_s, 3)] = (d["north_m"], d["east_m"])
        elif rec.topic == "nav":
            p = truth[int(rec.node[1:])].get(round(rec.t_s, 3))
            if p is not None:
                worst = max(worst, math.hypot(d["north_m"] - p[0], d["east_m"] - p[1]))
    return worst


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_standoff_holds_in_a_strong_current(seed: int, tmp_path: Path) -> None:
    """0.35 m/s current, the navigation estimating it only from its GPS fixes every 300 s: no
    start at the surface, no surfacing on the navigation's std and no navigation failsafe (the
    defaults would keep the error at a few metres), so its true error reaches 80+ m before
    the first fix. The estimate and the copies move with the frame when the fix arrives, and
    a vehicle that cannot be sure it is outside slows and turns away."""
    sc = load_scenario("claytor-lake")
    v = sc.vehicle
    v = replace(v, mission=replace(v.mission, surface_start_s=0.0, surface_nav_std_m=0.0),
                failsafe=replace(v.failsafe, nav_max_std_m=0.0))
    sc = replace(sc, seed=seed, current_north_mps=0.25, current_east_mps=-0.25, vehicle=v)
    res = run_scenario(sc, tmp_path, comms="fast")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert _worst_navigation_error_m(res.log_path) >= 80.0  # the condition of the test holds
    assert m["min_standoff_m"] >= sc.vehicle.control.standoff_m - 5.0
    assert m["min_vehicle_distance_m"] >= sc.vehicle.control.vehicle_clearance_m
    frames = sum(n.pilot.counters.get("frame_jumps", 0) for n in res.nodes.values())
    assert frames >= 2 * 5  # every fix after a dive moved the frame (surfacing every 300 s, 2 vehicles)


@pytest.mark.parametrize(("name", "seed"), [("claytor-lake", 1), ("claytor-lake", 2), ("triad", 1), ("triad", 2)])
def test_clearance_holds_at_half_packet_loss(name: str, seed: int, tmp_path: Path) -> None:
    sc = load_scenario(name)
    sc = replace(sc, seed=seed, comms=replace(sc.comms, loss=0.5))
    assert len({sc.vehicle.mission.operating_depth_m}) == 1  # one depth for the whole team
    res = run_scenario(sc, tmp_path, comms="fast")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert m["min_vehicle_distance_m"] >= sc.vehicle.control.vehicle_clearance_m
    assert m["min_standoff_m"] >= sc.vehicle.control.standoff_m - 5.0
