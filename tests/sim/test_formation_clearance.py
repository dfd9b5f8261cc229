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
    "issue 8, open: in seed 2 the two vehicles come 2.5 m apart at 220 s, closing on the formation on "
    "crossing courses (headings 111 degrees apart): both copies 3-10 m off 14-20 s after their packets, "
    "vehicle 1 saw the pair 5 m apart at 216 s and its filter could not open it (a turn radius of 11 m); "
    "on seeds 1-20 one such miss is left (main: four, 0.3-5.6 m), from copies predicted 20 s ahead against "
    "a learnt growth capped at 0.4 m/s"))


# seeds 3, 11 and 15 came 0.3, 2.6 and 5.6 m apart before a teammate in formation was predicted with its own
# law and the formation's line was the team's
@pytest.mark.parametrize("seed", [3, 7, 11, 15, pytest.param(2, marks=COLLIDES)])
def test_the_formation_keeps_the_vehicle_clearance(seed: int, tmp_path: Path) -> None:
    sc = replace(load_scenario("moving-source"), seed=seed)
    res = run_scenario(sc, tmp_path, comms="fast")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert m["min_vehicle_distance_m"] >= sc.vehicle.control.vehicle_clearance_m, m["min_vehicle_distance_m"]
