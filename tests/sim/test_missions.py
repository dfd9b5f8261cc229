"""Whole missions in lockstep simulated time; pass/fail is read from the log
(the core issue's acceptance: claytor-lake and triad, seeds 1-5, 20 s packets, 30 % loss),
with the emulated modems on the wire (the default) and, for two seeds, at topic level."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.metrics import acceptance, compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario


def _run(name: str, seed: int, out: Path, comms: str = "modem") -> dict:
    sc = replace(load_scenario(name), seed=seed)
    assert sc.comms.interval_s == 20.0 and sc.comms.loss == pytest.approx(0.3)
    res = run_scenario(sc, out, comms=comms)
    assert res.log_path is not None
    return compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)


@pytest.mark.parametrize(("seed", "comms"), [(1, "modem"), (2, "modem"), (3, "modem"), (4, "modem"), (5, "modem"),
                                             (1, "fast"), (2, "fast")])
def test_claytor_lake_reproduces_the_field_result(seed: int, comms: str, tmp_path: Path) -> None:
    m = _run("claytor-lake", seed, tmp_path, comms)
    assert acceptance(m) == []
    assert m["packets_sent"] >= 170  # one packet per vehicle per 20 s over 1800 s
    assert 0.55 <= m["packet_delivery_ratio"] <= 0.85  # about 30 % lost
    assert all(n > 0 for n in m["fusion_events"].values())


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_triad_spreads_three_lines_of_sight(seed: int, tmp_path: Path) -> None:
    m = _run("triad", seed, tmp_path)
    assert acceptance(m, min_separation_rad=math.radians(40.0), target_separation_rad=None) == []
    assert 0.55 <= m["packet_delivery_ratio"] <= 0.85
