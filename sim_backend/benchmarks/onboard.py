"""``cotrack benchmark onboard``: the CPU a vehicle's ``cotrack run`` process takes at real time
on the bench (issue 10; target: under 2 % of one core).

It starts ``cotrack bench SCENARIO --pace PACE`` and one ``cotrack run`` per vehicle on it, lets
them run ``seconds`` host seconds once every vehicle's devices are up, and reads each process's
user + system CPU time from ``/proc/<pid>/stat`` over that window. At ``--pace K`` a vehicle does
K seconds of mission work per host second: its CPU divided by K is the real-time figure (the
table shows both). Every process it starts is stopped by its PID (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from hal.linux.clock import HostStopwatch, MonotonicClock
from vehicle.log import read_log

COTRACK = str(Path(sys.executable).with_name("cotrack"))


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def _running(run: Path, devices: set[str]) -> bool:
    """Every device driver of the vehicle in its ``run`` state (the other health records, the
    log's and the navigation's, say other things: ``ok``, ``gps``, ``dr``, ``range``)."""
    log = run / "log.jsonl"
    if not log.exists():
        return False
    states = {r.data["component"]: r.data["state"] for r in read_log(log) if r.topic == "health"}
    return devices <= set(states) and all(states[d] == "run" for d in devices)


def run(scenario: str = "claytor-lake", pace: float = 1.0, seconds: float = 60.0) -> str:
    host = MonotonicClock()
    with tempfile.TemporaryDirectory(prefix="cotrack-onboard-") as tmp:
        dev, cfg = Path(tmp) / "dev", Path(tmp) / "cfg"
        base = [COTRACK, "bench", scenario, "--devices", str(dev), "--pace", f"{pace:g}", "--base-port", "0"]
        subprocess.run([*base, "--print-configs", str(cfg)], check=True, capture_output=True)
        plan = json.loads((dev / "bench.json").read_text())
        out = Path(plan["out_dir"])
        # the drivers: one per device, the array's data and control ports being one driver
        drivers = {vid: {k for k in devs if k != "array_control"} for vid, devs in plan["vehicles"].items()}
        procs: list[subprocess.Popen[bytes]] = []
        try:
            procs.append(subprocess.Popen(base, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            configs = sorted(cfg.glob("v*.yaml"))
            vehicles = [subprocess.Popen([COTRACK, "run", "--config", str(c)], stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL) for c in configs]
            procs += vehicles
            deadline = host.now_s() + 60.0
            while not all(_running(out / c.stem, drivers[c.stem.removeprefix("v")]) for c in configs):
                if host.now_s() > deadline:
                    raise RuntimeError("the vehicles' devices did not all come up within 60 s")
                host.sleep(0.5)
            cpu0 = [_cpu_s(v.pid) for v in vehicles]
            bench0 = _cpu_s(procs[0].pid)
            watch = HostStopwatch()
            host.sleep(seconds)
            wall = watch.elapsed_s()
            cpu = [_cpu_s(v.pid) - c for v, c in zip(vehicles, cpu0)]
            bench_cpu = _cpu_s(procs[0].pid) - bench0
            phases = [[r.data["phase"] for r in read_log(out / c.stem / "log.jsonl") if r.topic == "mission"]
                      for c in configs]
        finally:
            for p in reversed(procs):
                _stop(p)
    rows = [f"cotrack benchmark onboard: {scenario} on the bench at pace {pace:g}, {wall:.0f} s of host time",
            "", f"{'process':<10} {'CPU s':>7} {'% of a core':>12} {'% at real time':>15}  mission phases"]
    for c, used, ph in zip(configs, cpu, phases):
        rows.append(f"{c.stem:<10} {used:7.2f} {100 * used / wall:12.2f} {100 * used / wall / pace:15.2f}  "
                    f"{' -> '.join(dict.fromkeys(ph)) or 'none'}")
    rows.append(f"{'bench':<10} {bench_cpu:7.2f} {100 * bench_cpu / wall:12.2f} {'':>15}  (the world and every twin)")
    rows += ["", "target: a vehicle under 2 % of one core at real time"]
    return "\n".join(rows) + "\n"
