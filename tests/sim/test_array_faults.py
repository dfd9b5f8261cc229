"""The fault matrix of issue 7, item 9: claytor-lake at ``--fidelity signal`` with the towed
array's stream faulted as measured there (15 % datagram loss, 10 s gaps with probability 0.01
per datagram, 5 % reordering, 5 % duplicates, 5 % CRC errors, 10 % garbage), set through the
scenario's ``faults:`` section. Seeds 1-5 must pass the core acceptance (read from the log);
bearings per vehicle were 94-130 before the chain kept what arrived, of about 1700 unfaulted."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from sim_backend.faults import FaultPlan
from sim_backend.metrics import acceptance, compute_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario

ITEM_9 = ("array.dropout_prob=0.15,array.gap_prob=0.01,array.gap_datagrams=40,array.reorder_prob=0.05,"
          "array.duplicate_prob=0.05,array.crc_error_prob=0.05,array.garbage_prob=0.1")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_claytor_lake_survives_the_item_9_array_faults(seed: int, tmp_path: Path) -> None:
    sc = replace(load_scenario("claytor-lake"), seed=seed, faults=FaultPlan.from_overrides(ITEM_9))
    res = run_scenario(sc, tmp_path, fidelity="signal")
    assert res.log_path is not None
    m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
    assert acceptance(m) == [], m
    emulators = res.sim.attachments["hydrophone_array"]
    for vid, veh in res.sim.vehicles.items():
        c = veh.drivers["array"].sync_counters()
        injected = emulators[vid].injector.counts
        assert all(injected[k] > 0 for k in ("dropped", "gaps", "reordered", "duplicated", "crc_errors", "garbage"))
        assert c["driver_exception"] == 0 and c["reasm_bridged_gaps"] > 100 and c["datagram_crc"] > 0, (vid, c)
        assert c["bearings"] > 500, (vid, c["bearings"])  # 94-130 before (issue 7); 755-1255 measured
