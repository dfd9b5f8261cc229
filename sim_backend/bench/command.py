"""``cotrack bench SCENARIO --devices DIR [--pace K]``: the simulated world at K x real time
serving every device of every vehicle on its wire protocol (``sim_backend/bench/world.py``);
``DIR/bench.json`` lists the endpoints. ``--print-configs OUTDIR`` writes one vehicle config
per vehicle (``OUTDIR/v<ID>.yaml``, and the team key) pointing at them, and exits; each vehicle
then runs unchanged with ``cotrack run --config OUTDIR/v<ID>.yaml``, one process per vehicle.

The bench writes the world's truth to ``OUT/truth.jsonl`` (``--out``, default ``DIR/run``; the
printed configs put each vehicle's run directory at ``OUT/v<ID>``). When it stops (SIGTERM,
SIGINT or ``--duration`` simulated seconds) it merges the truth and the vehicles' logs into
``OUT/log.jsonl`` and scores it as a simulated mission (``OUT/metrics.json``).
"""

from __future__ import annotations

import math
import signal
import sys
from dataclasses import replace
from pathlib import Path
from types import FrameType

from sim_backend.bench.plan import Plan, load_plan, make_plan, write_configs, write_plan
from sim_backend.faults import FaultPlan
from sim_backend.metrics import acceptance
from sim_backend.scenario import Scenario, load_scenario
from vehicle.commands import config_error_exit, parser
from vehicle.config.schema import ConfigError


def _main(argv: list[str]) -> int:
    p = parser("bench", "Serve a scenario's devices on their wire protocols for cotrack run processes.")
    p.add_argument("scenario", help="a scenario file or a shipped scenario name")
    p.add_argument("--devices", required=True, type=Path, help="where the ptys and bench.json go")
    p.add_argument("--pace", type=float, default=1.0, help="simulated seconds per host second (1 on a real bench)")
    p.add_argument("--out", type=Path, help="the bench run directory (default DEVICES/run)")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many simulated seconds (0: never)")
    p.add_argument("--print-configs", type=Path, metavar="OUTDIR", help="write the vehicle configs and exit")
    p.add_argument("--base-port", type=int, default=5600, help="array ports: control base + 10 ID, data + 1 "
                                                                 "(0: free ports)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--faults", action="append", default=[], metavar="KIND.FIELD=VALUE,...|FILE.yaml",
                   help="emulator faults over the scenario's faults: section, as for cotrack sim (repeatable)")
    p.add_argument("--autopilot", default="twin", metavar="twin|ardusub:VEHICLE",
                   help="twin (default): every autopilot is the twin; ardusub:V: vehicle V flies on the real "
                        "ArduSub SITL (shared/sitl/ardusub) at speedup = pace")
    a = p.parse_args(argv)
    if not (math.isfinite(a.pace) and 0.01 <= a.pace <= 1000.0):
        return config_error_exit(ConfigError("--pace", "pace", "a number in [0.01, 1000]", a.pace))
    if not 0 <= a.base_port <= 65000:
        return config_error_exit(ConfigError("--base-port", "base_port", "a port in [0, 65000]", a.base_port))
    try:
        sc = load_scenario(a.scenario)
        plan_faults = sc.faults
        for spec in a.faults:
            plan_faults = FaultPlan.from_overrides(spec).over(plan_faults)
        sc = replace(sc, faults=plan_faults)
    except ConfigError as exc:
        return config_error_exit(exc)
    if a.seed is not None:
        sc = replace(sc, seed=a.seed)
    ardusub: int | None = None
    if a.autopilot != "twin":
        kind, _, vid = a.autopilot.partition(":")
        if kind != "ardusub" or not vid.isdigit() or int(vid) not in {v.id for v in sc.vehicles}:
            return config_error_exit(ConfigError("--autopilot", "autopilot",
                                                 f"twin or ardusub:ID with ID one of {[v.id for v in sc.vehicles]}",
                                                 a.autopilot))
        ardusub = int(vid)
    out = a.out or a.devices / "run"
    plan = load_plan(a.devices, sc, a.pace, ardusub)
    if plan is None:
        plan = make_plan(sc, a.devices, out, a.pace, a.base_port, ardusub_vehicle=ardusub)
        write_plan(plan, a.devices)
    if a.print_configs is not None:
        for path in write_configs(sc, plan, a.print_configs):
            print(path)
        return 0
    return serve(sc, plan, Path(plan.out_dir), a.devices, a.duration)


def serve(sc: Scenario, plan: Plan, out: Path, devices: Path, duration_s: float) -> int:
    from sim_backend.bench.following import command_following, table
    from sim_backend.bench.score import score
    from sim_backend.bench.world import Bench

    try:
        bench = Bench(sc, plan, out)
    except ConfigError as exc:
        return config_error_exit(exc)
    except OSError as exc:
        print(f"cotrack: error: bench: {exc.strerror or exc} ({getattr(exc, 'filename', '') or ''})", file=sys.stderr)
        return 2
    clock = bench.clock
    write_plan(plan, devices, {"serving": True, "truth": str(bench.truth_path),
                               "world_utc_offset_s": clock.utc_offset_s})
    for vid, devs in plan.vehicles.items():
        print(f"v{vid}: " + ", ".join(f"{k} {u}" for k, u in devs.items()), flush=True)
    stop: list[str] = []

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        bench.loop.run(lambda: bool(stop) or (duration_s > 0 and clock.real_now_s() >= duration_s))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        bench.close()
    end_s = clock.now_s()
    write_plan(plan, devices, {"serving": False, "truth": str(bench.truth_path),
                               "world_utc_offset_s": clock.utc_offset_s, "end_t_s": end_s,
                               "loop": vars(bench.loop.stats)})
    m = score(out, clock.utc_offset_s)
    fails = acceptance(m)
    print(f"bench {sc.name}: {end_s:.0f} s simulated at pace {plan.pace:g} (the world at most "
          f"{bench.loop.stats.max_lag_s:.1f} s behind the clock); separation "
          f"{m['separation_deg']:.1f} deg; source error "
          + ", ".join(f"v{k} {v:.1f} m" for k, v in m["source_error_m"].items())
          + f"; packets {m['packets_received']} received of {m['packets_sent']} sent; "
          + ("core acceptance: pass" if not fails else "core acceptance: " + "; ".join(fails)), flush=True)
    print(f"  wrote {out / 'log.jsonl'}, {out / 'metrics.json'} (cotrack metrics {out} scores it again)", flush=True)
    rows = {}
    for vid in plan.vehicles:
        run = out / f"v{vid}"
        if (run / "log.jsonl").is_file():
            kind = "ArduSub SITL" if plan.ardusub and plan.ardusub["vehicle"] == vid else "twin"
            rows[f"v{vid} {kind}"] = command_following(run)
    if rows:
        print("commands followed (sim_backend/bench/following.py):\n" + table(rows), flush=True)
    return 0
