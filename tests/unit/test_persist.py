"""The persisted mission state (vehicle/onboard/persist.py): a snapshot survives JSON and a
fresh node, the file is replaced atomically, and a state of another vehicle, another mission or
too old is not resumed."""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.runner import Simulation
from sim_backend.scenario import load_scenario
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.log import LogWriter
from vehicle.node import VehicleNode
from vehicle.onboard import persist
from vehicle.scheduler import Scheduler


@pytest.fixture(scope="module")
def tracking() -> Simulation:
    """claytor-lake at topic level, run to 400 s: v1 tracking, with a copy of v2 and both hypotheses."""
    sim = Simulation(load_scenario("claytor-lake"), LogWriter(stream=io.StringIO()), comms="fast")
    while (t := min(s.next_deadline_s() for s in sim.order)) <= 400.0:
        sim.clock.set(t)
        for s in sim.order:
            s.run_due(t)
    sim.nodes[1].bus.publish(T.ABORT, T.AbortRequest(400.0, "topside", "test"))
    sim.scheds[1].run_due(400.0)
    return sim


def _fresh(sim: Simulation) -> VehicleNode:
    bus = Bus("v1", sim.clock)
    return VehicleNode(sim.vehicles[1].cfg, bus, Scheduler(bus, strict=True))


def test_a_snapshot_survives_json_and_a_fresh_node(tracking: Simulation) -> None:
    node = tracking.nodes[1]
    assert node.mission.phase == "track" and node.tracker.started and 2 in node.observer.copies
    state = json.loads(json.dumps(persist.snapshot(node)))
    fresh = _fresh(tracking)
    persist.restore(fresh, state)
    again = json.loads(json.dumps(persist.snapshot(fresh)))
    assert again == state
    assert fresh.mission.phase == "track" and fresh.mission.track_start_s == node.mission.track_start_s
    assert [h.x for h in fresh.tracker.hypotheses] == [h.x for h in node.tracker.hypotheses]
    assert fresh.tracker.best().P == node.tracker.best().P  # type: ignore[union-attr]
    assert fresh.observer.copies[2].state == node.observer.copies[2].state
    assert list(fresh.observer.copies[2].controls) == list(node.observer.copies[2].controls)
    assert fresh.nav.ekf is not None and node.nav.ekf is not None  # the navigation filter: state and covariance
    assert fresh.nav.ekf.x.tolist() == node.nav.ekf.x.tolist() and fresh.nav.ekf.P.tolist() == node.nav.ekf.P.tolist()
    assert fresh.nav.history.between(350.0, 400.0) == node.nav.history.between(350.0, 400.0)
    assert fresh.failsafe.active == node.failsafe.active and "device_lost:navigation" not in node.failsafe.active
    assert fresh.failsafe.abort == node.failsafe.abort and fresh.failsafe.abort is not None
    assert fresh.failsafe.stop_action is None  # a stop request belongs to the process that got it


def test_the_state_file_is_replaced_whole_and_checked_on_load(tracking: Simulation, tmp_path: Path) -> None:
    node = tracking.nodes[1]
    path = tmp_path / "state" / "state-v1.json"
    state = persist.snapshot(node)
    persist.save(path, state)
    persist.save(path, state)
    assert not list(path.parent.glob("*.tmp")) and json.loads(path.read_text()) == json.loads(json.dumps(state))
    cfg = node.cfg
    utc = state["utc_s"]
    ok, why = persist.load(path, cfg, utc + 10.0, 600.0)
    assert ok is not None and why.startswith("resumed from")
    assert persist.load(path, replace(cfg, id=2, team=[1, 2]), utc, 600.0)[0] is None
    other = replace(cfg, mission=replace(cfg.mission, transit_speed_mps=0.9))
    none, why = persist.load(path, other, utc, 600.0)
    assert none is None and "another mission" in why
    none, why = persist.load(path, cfg, utc + 700.0, 600.0)
    assert none is None and "old" in why
    assert persist.load(tmp_path / "missing.json", cfg, utc, 600.0) == (None, "no persisted state")
    path.write_text('{"version": 1, "vehicle_')  # torn by hand: never resumed, never a crash
    none, why = persist.load(path, cfg, utc, 600.0)
    assert none is None and "unreadable" in why
