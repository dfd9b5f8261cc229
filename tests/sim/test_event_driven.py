"""Event-driven emulation (issue 11): drivers and emulators polled only when input or a timer is
due give the same log, byte for byte, as polling them at every tick; the live metrics are the
numbers read back from the log (mission and navigation metrics)."""

from __future__ import annotations

import io
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from sim_backend.metrics import compute_metrics
from sim_backend.nav_metrics import compute_nav_metrics
from sim_backend.runner import Simulation, run_scenario
from sim_backend.scenario import load_scenario
from vehicle.log import LogWriter


def _run(skip: bool, duration_s: float, vehicles: int = 2, **levels: str) -> tuple[str, int]:
    sc = replace(load_scenario("claytor-lake"), duration_s=duration_s, seed=5)
    if vehicles != len(sc.vehicles):
        sc = sc.with_vehicles(vehicles)
        sc = replace(sc, vehicle=replace(sc.vehicle, team=[v.id for v in sc.vehicles]))
    buf = io.StringIO()
    log = LogWriter(stream=buf)
    sim = Simulation(sc, log, skip_idle_polls=skip, **levels)
    try:
        sim.run()
    finally:
        sim.close()
    log.close()
    return buf.getvalue(), sum(p.runs for s in sim.order for p in s.polls)


@pytest.mark.parametrize(("duration_s", "vehicles", "levels"), [
    (500.0, 3, {}),  # the modems
    (150.0, 2, {"nav": "wire", "autopilot": "mavlink"}),  # GPS, compass and the autopilot on the wire
])
def test_skipping_idle_polls_gives_the_same_log(duration_s: float, vehicles: int, levels: dict[str, str]) -> None:
    every_tick, polls_every_tick = _run(False, duration_s, vehicles, **levels)
    skipping, polls = _run(True, duration_s, vehicles, **levels)
    assert len(every_tick) > 200_000
    assert skipping == every_tick
    assert polls < polls_every_tick / 2


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(a == b)


def test_live_metrics_are_the_metrics_of_the_log(tmp_path: Path) -> None:
    sc = replace(load_scenario("claytor-lake"), duration_s=900.0, seed=3)
    res = run_scenario(sc, tmp_path / "run")
    assert res.log_path is not None
    live = res.metrics()
    read_back = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert _same(live, read_back), (live, read_back)
    assert live["packets_sent"] > 0 and math.isfinite(live["separation_rad"])
    current = (sc.current_north_mps, sc.current_east_mps)
    nav_live, nav_read = res.navigation(), compute_nav_metrics(res.log_path, current)
    assert _same(nav_live, nav_read), (nav_live, nav_read)
    assert sorted(nav_live) == [1, 2] and all(math.isfinite(v["rms_m"]) and v["counters"] for v in nav_live.values())
