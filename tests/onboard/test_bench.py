"""The hardware-in-loop bench (issue 10): ``cotrack bench claytor-lake --pace 10`` and two
``cotrack run`` processes on its devices. Checked from the vehicles' logs after SIGTERM:
bearings detected, packets both ways, ranges measured, the controller running, a clean exit,
no errors; a vehicle killed with SIGKILL and restarted resumes its mission. The whole mission at
pace 20, scored by the bench like a simulated one, is ``COTRACK_SLOW=1`` (about two minutes).

The vehicles' motion and their speed through the water come through the autopilot twin of
issue 9 (its driver registered in ``cotrack.drivers``); without it the vehicles have no
navigation solution, send no packets and do not move, and these tests are skipped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from proc import COTRACK, running, start, stop, wait_for

from vehicle.config.sections import specs
from vehicle.log import read_log

NAV = {"gps", "compass", "autopilot"}
needs_nav = pytest.mark.skipif(not NAV <= set(specs()),
                               reason="the bench closes the loop through the GPS, compass and autopilot twins "
                                      f"(issue 9); drivers registered: {sorted(specs())}")


def _bench(tmp: Path, pace: float, *extra: str) -> tuple[list[Path], list[str]]:
    devices = tmp / "dev"
    args = ["bench", "claytor-lake", "--devices", str(devices), "--pace", f"{pace:g}", "--base-port", "0", *extra]
    p = start([*args, "--print-configs", str(tmp / "cfg")], tmp / "configs.out")
    assert p.wait(60) == 0, (tmp / "configs.out").read_text()
    return sorted((tmp / "cfg").glob("v*.yaml")), args


def _records(run: Path, topic: str) -> list:  # type: ignore[type-arg]
    return [r for r in read_log(run / "log.jsonl") if r.topic == topic] if (run / "log.jsonl").exists() else []


def _last_t(run: Path) -> float:
    rec = _records(run, "command")
    return rec[-1].t_s if rec else -1.0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@needs_nav
def test_two_vehicles_on_the_bench_for_300_s_at_pace_10(tmp_path: Path) -> None:
    """Also: garbage among vehicle 1's array datagrams (the emulator's faults, as cotrack sim
    --faults) is counted, and a recorded bench run replays to the same decisions."""
    configs, args = _bench(tmp_path, 10.0)
    plan = json.loads((tmp_path / "dev" / "bench.json").read_text())
    assert set(plan["vehicles"]) == {"1", "2"} and plan["pace"] == 10.0
    assert {"modem", "gps", "compass", "autopilot", "array", "array_control"} <= set(plan["vehicles"]["1"])
    out = Path(plan["out_dir"])
    runs = [out / "v1", out / "v2"]
    bench = start([*args, "--faults", "vehicles.1.array.garbage_prob=0.05"], tmp_path / "bench.out")
    try:
        vehicles = [start(["run", "--config", str(c)], tmp_path / f"{c.stem}.out") for c in configs]
        with running(*vehicles):
            cpu0, t0 = [_cpu_s(v.pid) for v in vehicles], time.monotonic()
            wait_for(lambda: min(_last_t(r) for r in runs) >= 300.0, 120.0, "300 simulated seconds")
            cpu = [(_cpu_s(v.pid) - c) / (time.monotonic() - t0) for v, c in zip(vehicles, cpu0)]
            assert [stop(v, signal.SIGTERM) for v in vehicles] == [0, 0]
        assert stop(bench) == 0
    finally:
        stop(bench)
    print(f"vehicle CPU at pace 10: {', '.join(f'{100 * c:.1f} %' for c in cpu)} of one core")
    for run, other in zip(runs, (2, 1)):
        assert len(_records(run, "bearing")) >= 5  # (a vehicle that lost the source on a bad first bearing has few)
        rx = [r for r in _records(run, "packet_rx") if r.data["accepted"] and r.data["sender"] == other]
        assert len(rx) >= 3, f"{run.name} heard {other} {len(rx)} times"
        assert [r for r in _records(run, "range") if r.data["method"] == "owtt"]
        assert len(_records(run, "objective")) >= 50  # the controller ran
        assert any(r.data["mode"] == "track" for r in _records(run, "command"))
        assert not [e for e in _records(run, "event") if e.data["level"] == "error"]
        info = json.loads((run / "run.json").read_text())
        assert info["exit_status"] == 0 and info["stop_reason"] == "SIGTERM"
    bad = [max(dict(r.data["counters"]).get("bad_datagrams", 0) for r in _records(run, "health")
               if r.data["component"] == "array") for run in runs]
    assert bad[0] > 0 and bad[1] == 0
    assert (out / "truth.jsonl").stat().st_size > 0 and (out / "metrics.json").exists()
    res = subprocess.run([COTRACK, "replay", str(runs[0]), "--out", str(tmp_path / "replay")], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert json.loads((tmp_path / "replay" / "replay.json").read_text())["same_decisions"]


@needs_nav
def test_a_vehicle_killed_on_the_bench_restarts_and_resumes(tmp_path: Path) -> None:
    configs, args = _bench(tmp_path, 10.0)
    out = Path(json.loads((tmp_path / "dev" / "bench.json").read_text())["out_dir"])
    bench = start(args, tmp_path / "bench.out")
    v2 = v1b = None
    try:
        v1 = start(["run", "--config", str(configs[0])], tmp_path / "v1.out")
        v2 = start(["run", "--config", str(configs[1])], tmp_path / "v2.out")
        with running(v1, v2):
            wait_for(lambda: any(r.data["phase"] == "track" for r in _records(out / "v1", "mission")), 120.0,
                     "v1 tracking")
            time.sleep(1.0)  # a persisted state from the track phase (every 5 simulated s)
            assert stop(v1, signal.SIGKILL) == -signal.SIGKILL
            time.sleep(2.0)  # 20 simulated seconds down
            v1b = start(["run", "--config", str(configs[0]), "--run-dir", str(out / "v1b")], tmp_path / "v1b.out")
            with running(v1b):
                wait_for(lambda: _last_t(out / "v1b") >= 0 and len(_records(out / "v1b", "objective")) >= 10, 60.0,
                         "the restarted v1 controlling")
                assert stop(v1b) == 0
        assert stop(bench) == 0
    finally:
        stop(bench)
    info = json.loads((out / "v1b" / "run.json").read_text())
    assert info["resumed"] and info["t0_s"] > 0
    first = _records(out / "v1b", "mission")[0].data
    assert first["reason"] == "resumed" and first["phase"] == "track"
    assert all(r.data["phase"] == "track" for r in _records(out / "v1b", "mission"))


@needs_nav
@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("COTRACK_SLOW"), reason="the whole mission on the bench: COTRACK_SLOW=1")
def test_the_whole_claytor_lake_on_the_bench_at_pace_20_passes_the_core_acceptance(tmp_path: Path) -> None:
    """Pace 20 needs about a quarter of a core per vehicle and as much for the bench; on a machine
    short of that the vehicles run behind the clock (run.json ``loop.max_lag_s``, said in the
    failure) and their devices' times look that far ahead. ``COTRACK_BENCH_PACE`` sets another pace."""
    pace = float(os.environ.get("COTRACK_BENCH_PACE", "20"))
    configs, args = _bench(tmp_path, pace, "--duration", "1800")
    out = Path(json.loads((tmp_path / "dev" / "bench.json").read_text())["out_dir"])
    bench = start(args, tmp_path / "bench.out")
    try:
        vehicles = [start(["run", "--config", str(c)], tmp_path / f"{c.stem}.out") for c in configs]
        with running(*vehicles):
            assert bench.wait(400) == 0
            assert [stop(v) for v in vehicles] == [0, 0]
    finally:
        stop(bench)
    from sim_backend.bench.score import score
    from sim_backend.metrics import acceptance

    plan = json.loads((tmp_path / "dev" / "bench.json").read_text())
    m = score(out, plan["world_utc_offset_s"])
    print(json.dumps(m, indent=1))
    lag = {r.name: json.loads((r / "run.json").read_text())["loop"]["max_lag_s"] for r in (out / "v1", out / "v2")}
    lag["bench"] = plan["loop"]["max_lag_s"]
    assert acceptance(m) == [], f"at pace {pace:g}, the most each loop ran behind the clock: {lag} s"


@needs_nav
@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("COTRACK_SLOW"), reason="vehicle 1 on the real ArduSub: COTRACK_SLOW=1")
def test_vehicle_1_on_the_real_ardusub_at_pace_5_follows_its_commands(tmp_path: Path) -> None:
    from sim_backend.bench.following import command_following, table
    from sim_backend.devices.autopilot_mavlink.sitl import find_ardusub

    if find_ardusub() is None:
        pytest.skip("no ArduSub SITL (shared/sitl/ardusub or $COTRACK_ARDUSUB_DIR)")
    configs, args = _bench(tmp_path, 5.0, "--autopilot", "ardusub:1")
    out = Path(json.loads((tmp_path / "dev" / "bench.json").read_text())["out_dir"])
    runs = [out / "v1", out / "v2"]
    bench = start(args, tmp_path / "bench.out")
    try:
        vehicles = [start(["run", "--config", str(c)], tmp_path / f"{c.stem}.out") for c in configs]
        with running(*vehicles):
            wait_for(lambda: min(_last_t(r) for r in runs) >= 600.0, 300.0, "600 simulated seconds")
            assert [stop(v) for v in vehicles] == [0, 0]
        assert stop(bench) == 0
    finally:
        stop(bench)
    rows = {"v1 ArduSub SITL": command_following(runs[0]), "v2 twin": command_following(runs[1])}
    print("\n" + table(rows))
    ardusub = rows["v1 ArduSub SITL"]
    assert ardusub["heading_deg_per_period"]["n"] >= 300  # armed and in GUIDED for most of the run
    assert ardusub["heading_deg_per_period"]["rms"] < 2.0 and ardusub["depth_m"]["rms"] < 0.5
    assert abs(ardusub["speed_mps (cmd <= 1)"]["mean"]) < 0.1  # (above 1 m/s the simulated BlueROV2 saturates)
    for run, other in zip(runs, (2, 1)):
        assert len([r for r in _records(run, "packet_rx") if r.data["accepted"] and r.data["sender"] == other]) >= 5
        assert [r for r in _records(run, "range") if r.data["method"] == "owtt"]
        assert _records(run, "bearing") and _records(run, "objective")  # tracking (how well: see the report)
        assert not [e for e in _records(run, "event") if e.data["level"] == "error"]
