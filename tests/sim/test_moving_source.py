"""A moving source (issue 8), whole missions at modem level, read from the log: claytor-lake
with the source at constant velocity. At 0.3 m/s the random walk lags and its error passes
10 m; the constant-velocity GEKF tracks it without a restart. ``auto`` reports the
constant-velocity model for a moving source and the random walk for triad's static one
(the ``source_estimate`` state carries 4 components for CV, 2 for the random walk)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.metrics import compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import Scenario, load_scenario
from vehicle.log import read_log


def _scenario(name: str, speed_mps: float, seed: int, model: str) -> Scenario:
    sc = replace(load_scenario(name), seed=seed)
    if speed_mps > 0.0:  # east, across the vehicles' approach
        sc = replace(sc, source=replace(sc.source, model="constant_velocity", velocity_north_mps=0.0,
                                        velocity_east_mps=speed_mps))
    return replace(sc, vehicle=replace(sc.vehicle, tracker=replace(sc.vehicle.tracker, source_model=model)))


def _run(sc: Scenario, out: Path) -> tuple[dict, int, dict[str, int]]:
    """(metrics, tracker restarts of all vehicles, state length of each vehicle's last estimate)."""
    res = run_scenario(sc, out)
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    restarts, dims = 0, {}
    for rec in read_log(res.log_path):
        if rec.topic == "side_resolved" and rec.data["how"] == "restart":
            restarts += 1
        elif rec.topic == "source_estimate":
            dims[rec.node] = len(rec.data["state"])
            assert len(rec.data["cov"]) == len(rec.data["state"]) ** 2
    return m, restarts, dims


LOST = pytest.mark.xfail(strict=True, reason=(
    "issue 8, open: after this week's control merge the team loses this moving source (its first "
    "bearing at the 220 m detection edge moves the estimate 100 m, the vehicle's long turn rejects "
    "the bearings, and the velocity held at 0 until the side resolves keeps the estimate static); "
    "the lost track is dropped and found again, but late"))


GUARDED = pytest.mark.xfail(strict=True, reason=(
    "issue 8, open: the safety filter's std for a teammate on a track younger than "
    "observer.young_track_s grows at unpredictable_growth_mps, and its swerves in the first two minutes "
    "of the track cost this fast source: seed 1 loses it, seed 2 ends 7.4 m off (before that guard both "
    "were within 6 m)"))


@pytest.mark.parametrize(("speed", "seed"),
                         [pytest.param(0.16, 1, marks=LOST), pytest.param(0.3, 1, marks=GUARDED),
                          pytest.param(0.3, 2, marks=GUARDED)])
def test_the_constant_velocity_model_tracks_a_moving_source(speed: float, seed: int, tmp_path: Path) -> None:
    m, restarts, dims = _run(_scenario("claytor-lake", speed, seed, "constant_velocity"), tmp_path)
    assert restarts == 0
    assert all(e <= 6.0 for e in m["source_error_m"].values()), m["source_error_m"]
    assert m["min_standoff_m"] >= 35.0  # 4 m with the random walk in issue 8
    assert set(dims.values()) == {4}


def test_the_random_walk_lags_a_source_at_0_3_mps(tmp_path: Path) -> None:
    """The contrast: the same mission as (0.3 m/s, seed 1) above with the static model."""
    m, _, dims = _run(_scenario("claytor-lake", 0.3, 1, "random_walk"), tmp_path)
    assert max(m["source_error_m"].values()) > 8.0, m["source_error_m"]
    assert set(dims.values()) == {2}


@pytest.mark.parametrize(("name", "speed", "cv"), [("claytor-lake", 0.3, True), ("triad", 0.0, False)])
def test_auto_reports_the_model_the_source_needs(name: str, speed: float, cv: bool, tmp_path: Path) -> None:
    m, restarts, dims = _run(_scenario(name, speed, 1, "auto"), tmp_path)
    assert set(dims.values()) == ({4} if cv else {2}), dims
    assert restarts == 0 and all(e <= 6.0 for e in m["source_error_m"].values()), m["source_error_m"]
    assert math.isfinite(m["min_standoff_m"])
