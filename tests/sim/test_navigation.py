"""Navigation in whole missions (modem level, lockstep), pass/fail read from the log: the
current estimate in issue 9's 0.35 m/s current, the filter's own 3-sigma, and a topside
node on the acoustic channel."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim_backend.metrics import compute_metrics
from sim_backend.nav_metrics import compute_nav_metrics, current_convergence
from sim_backend.runner import run_scenario
from sim_backend.scenario import Scenario, TopsideSpec, load_scenario
from vehicle.config.vehicle_config import MissionConfig
from vehicle.log import read_log

STRONG = (0.0, 0.35)


def _vehicle_defaults(sc: Scenario) -> Scenario:
    """The scenario's own surfacing (every 300 s) replaced by the vehicle config's defaults."""
    d = MissionConfig()
    mission = replace(sc.vehicle.mission, surface_every_s=d.surface_every_s, surface_for_s=d.surface_for_s)
    return replace(sc, vehicle=replace(sc.vehicle, mission=mission))


def test_strong_current_is_learnt_and_the_error_stays_inside_three_sigma(tmp_path: Path) -> None:
    sc = _vehicle_defaults(replace(load_scenario("claytor-lake"), duration_s=900.0, seed=2,
                                   current_north_mps=STRONG[0], current_east_mps=STRONG[1]))
    res = run_scenario(sc, tmp_path)
    assert res.log_path is not None
    nav = compute_nav_metrics(res.log_path, STRONG)
    assert sorted(nav) == [1, 2]
    for vid, m in nav.items():
        rows = np.asarray(current_convergence(res.log_path, vid, STRONG))
        after_start = rows[rows[:, 0] >= sc.vehicle.mission.surface_start_s + 5.0]
        # converged after the start at the surface, and it stays so
        assert after_start[0, 1] < 0.05 and after_start[:, 1].max() < 0.05, vid
        assert m["current_error_mps"] < 0.02 and m["current_error_mps"] < 3.0 * m["current_std_mps"], vid
        # the position error never leaves the filter's own 3-sigma ellipse
        assert m["within_3sigma"] == 1.0, vid
        assert m["rms_m"] < 5.0 and m["surfacings"] >= 1, vid


def test_topside_node_broadcasts_its_position_and_the_auvs_range_on_it(tmp_path: Path) -> None:
    topside = TopsideSpec(id=9, north_m=150.0, east_m=-150.0, drift_north_mps=0.03, drift_east_mps=0.02)
    sc = replace(load_scenario("claytor-lake"), duration_s=400.0, seed=3, topside=topside)
    res = run_scenario(sc, tmp_path)
    assert res.log_path is not None and res.sim.topside is not None
    assert sorted(res.nodes) == [1, 2]  # the topside is no AUV
    sent: dict[str, int] = {}
    topside_ranges = []
    topside_topics = set()
    for rec in read_log(res.log_path):
        if rec.topic == "modem_tx":
            sent[rec.node] = sent.get(rec.node, 0) + 1
        if rec.node == "v9":
            topside_topics.add(rec.topic)
        if rec.topic == "range" and rec.data["vehicle_id"] == 9:
            topside_ranges.append(rec.data)
    # one packet per TDMA cycle from the start (20 s for three slots), no controller, no array
    assert sent["v9"] >= 400.0 / 20.0 - 2
    assert not topside_topics & {"command", "source_estimate", "bearing", "mission"}
    assert len(topside_ranges) >= 10
    for r in topside_ranges:
        # the position it reported, moved on to when it sent, against its truth (1.5 m GPS)
        true_n = topside.north_m + topside.drift_north_mps * r["tx_t_s"]
        true_e = topside.east_m + topside.drift_east_mps * r["tx_t_s"]
        assert math.hypot(r["sender_north_m"] - true_n, r["sender_east_m"] - true_e) < 5.0
        assert 0.25 <= r["sender_pos_std_m"] <= 3.0
    for node in res.nodes.values():
        assert 9 not in node.observer.copies  # never steered as a teammate
        assert node.nav.counters["range_used_topside"] >= 5
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert m["vehicles"] == [1, 2]
    assert 0.55 <= m["packet_delivery_ratio"] <= 0.9  # between the AUVs only


def test_topside_node_with_wire_level_gps(tmp_path: Path) -> None:
    """``--nav wire``: the topside's fixes come through the real GPS driver from its own twin."""
    topside = TopsideSpec(id=9, north_m=150.0, east_m=-150.0, drift_east_mps=0.05, gps_std_m=1.0)
    sc = replace(load_scenario("claytor-lake"), duration_s=200.0, seed=4, topside=topside)
    res = run_scenario(sc, tmp_path, nav="wire")
    assert res.sim.topside is not None and "gps" in res.sim.vehicles[9].drivers
    assert res.sim.topside.nav.counters["gps_used"] >= 150
    assert all(node.nav.counters["range_used_topside"] >= 2 for node in res.nodes.values())
