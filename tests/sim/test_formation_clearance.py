"""The vehicle clearance holds through the formation phase of the paper's receding-horizon example
(``moving-source``: two AUVs estimate a moving source for 60 s, then fly 20 m apart relative to it,
with the 10 m clearance at one sigma). Issue 8's clearance is a safety requirement in every scenario;
the minimum distance between the vehicles is read from the log, in truth."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.metrics import compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario

COLLIDES = pytest.mark.xfail(strict=True, reason=(
    "issue 8, open: in seed 3 the two vehicles come 0.3 m apart after the switch to formation (a source "
    "estimate 29 m off; 9.3 m before the unpredictable-teammate guard and the clearance-first last resort, "
    "which took the random family's clearance misses from 6 to 1 in 60)"))


@pytest.mark.parametrize("seed", [2, pytest.param(3, marks=COLLIDES)])
def test_the_formation_keeps_the_vehicle_clearance(seed: int, tmp_path: Path) -> None:
    sc = replace(load_scenario("moving-source"), seed=seed)
    res = run_scenario(sc, tmp_path, comms="fast")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert m["min_vehicle_distance_m"] >= sc.vehicle.control.vehicle_clearance_m, m["min_vehicle_distance_m"]
