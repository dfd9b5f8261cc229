"""claytor-lake at ``--fidelity signal``: emulator -> TWA1 datagrams -> driver -> detector ->
beamformer -> bearing -> GEKF, the whole 1800 s mission for seeds 1-5, passes the core
acceptance (``sim_backend.metrics.acceptance``, read from the log). About 6 s wall per seed."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from drivers.base import DriverState
from sim_backend.metrics import acceptance, compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario
from vehicle.log import read_log

MIRROR_START = pytest.mark.xfail(strict=True, reason=(
    "issue 8, open: v2's first bearings put its estimate on the mirror side (410 m off); it circles it "
    "out of hearing until v1, tracking within 3 m since 300 s, resolves its side by its own turns at "
    "633 s and v2 adopts it: 927-934 bearings (the acceptance passes). Seed 4 did the same (886) while the "
    "safety filter's not-closing tolerance ratcheted; which seed shows it moves with the first minutes' paths"))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [pytest.param(1, marks=MIRROR_START), 2, 3, 4, 5])
def test_claytor_lake_at_signal_fidelity(seed: int, tmp_path: Path) -> None:
    sc = replace(load_scenario("claytor-lake"), seed=seed)
    res = run_scenario(sc, tmp_path, fidelity="signal")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert acceptance(m) == [], m
    for vid, veh in res.sim.vehicles.items():
        drv = veh.drivers["array"]
        c = drv.sync_counters()
        assert drv.state is DriverState.RUN and c["control_connects"] == 1, (vid, c)
        assert c["bad_datagrams"] == 0 and c["reasm_gaps"] == 0 and c["bearings"] > 1000, (vid, c)
    sources = {r.node for r in read_log(res.log_path) if r.topic == "bearing"}
    assert sources == {"v1", "v2"}  # every bearing came through a driver, none from the world


def test_signal_fidelity_is_deterministic(tmp_path: Path) -> None:
    """The same seed gives the same log byte for byte (design.md, Time), emulators included."""
    sc = replace(load_scenario("claytor-lake"), seed=2, duration_s=200.0)
    logs = []
    for name in ("a", "b"):
        res = run_scenario(sc, tmp_path / name, fidelity="signal")
        assert res.log_path is not None
        logs.append(res.log_path.read_bytes())
    assert logs[0] == logs[1] and b'"bearing"' in logs[0]
