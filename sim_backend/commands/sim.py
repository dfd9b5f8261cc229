"""``cotrack sim``: run a simulated team mission in lockstep and write its run directory:
``scenario.yaml`` (the resolved scenario) and ``run.json`` (the command line) first, ``log.jsonl`` (every bus message),
``metrics.json`` and the figures (``sim_backend/run_dir.py``).

Exit status: 0 done; 2 nothing was run (a bad scenario or option, an ``--out`` that cannot be
written); 1 the run started and its output failed (a full disk stops the run cleanly, the log
readable up to its last complete record). Every error is one line on stderr."""

from __future__ import annotations

import argparse
import gc
import math
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from sim_backend import run_dir
from sim_backend.commands import SIM
from sim_backend.family import family_mission, is_family
from sim_backend.faults import FaultPlan
from sim_backend.nav_metrics import summary_of
from sim_backend.overrides import apply_all, parse_pair
from sim_backend.run_dir import OutputError
from sim_backend.runner import AUTOPILOT_LEVELS, COMMS_LEVELS, FIDELITIES, NAV_LEVELS, run_scenario
from sim_backend.scenario import Scenario, load_scenario
from sim_backend.telemetry import SelectionError, TelemetryPlan
from vehicle.commands import config_error_exit, parser
from vehicle.config.schema import ConfigError, load_mapping, to_plain


def _main(argv: list[str]) -> int:
    p = parser("sim", "Run a simulated team mission (lockstep simulated time).")
    p.add_argument("scenario", help="a scenario file, a shipped scenario name (cotrack scenario --list), or "
                                    "family:random (a mission of the random family, drawn from --seed)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--vehicles", type=int, help="team size (extra vehicles start 10 m abeam of the last)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--out", type=Path, help="run directory (default: runs/NAME-sSEED)")
    p.add_argument("--comms", choices=sorted(COMMS_LEVELS), default="modem",
                   help="modem (default): emulated Micromodems on the wire, with OWTT ranging; "
                        "fast: state packets at topic level (Monte Carlo)")
    p.add_argument("--fidelity", choices=sorted(FIDELITIES), default="bearing",
                   help="bearing: measurement-level array; signal: raw samples through the real driver")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario value by its dotted key, e.g. vehicle.control.law=rhc (repeatable)")
    p.add_argument("--nav", choices=sorted(NAV_LEVELS), default="wire",
                   help="wire (default): emulated receivers through the real GPS and compass drivers (NMEA); "
                        "topic: GPS and compass from the world (half the CPU: Monte Carlo)")
    p.add_argument("--autopilot", choices=sorted(AUTOPILOT_LEVELS), default="mavlink",
                   help="mavlink (default): a twin ArduSub autopilot per vehicle behind the real MAVLink driver; "
                        "topic: the command drives the vehicle model directly (Monte Carlo)")
    p.add_argument("--faults", action="append", default=[], metavar="KIND.FIELD=VALUE,...|FILE.yaml",
                   help="emulator faults over the scenario's faults: section, e.g. array.dropout_prob=0.15,"
                        "vehicles.2.array.silent=true, or a YAML file with a faults: section (repeatable)")
    p.add_argument("--telemetry", metavar="URI",
                   help="ground-station telemetry (MAVLink 2) on a real UDP socket: udp://HOST:PORT sends to a "
                        "ground station listening there (QGC, mavproxy.py --master=udpin:HOST:PORT), "
                        "udpin://HOST:PORT listens for one; with --out, DIR/telemetry.tlog records it")
    p.add_argument("--telemetry-vehicle", metavar="ID", type=int, action="append", default=[],
                   help="only this vehicle gets telemetry (repeatable; default: every vehicle, each its own "
                        "MAVLink system id = vehicle id)")
    p.add_argument("--pace", metavar="K", type=float,
                   help="run no faster than K times real time (a wall-clock throttle; --pace 1 streams live)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    a = p.parse_args(argv)
    try:
        if is_family(a.scenario):
            try:
                sc = family_mission(a.scenario, a.seed if a.seed is not None else 1)
            except ValueError as exc:
                raise ConfigError(a.scenario, "", "a known mission family", str(exc)) from None
        else:
            sc = load_scenario(a.scenario)
        sc = apply_all(sc, [parse_pair(x) for x in a.set])
        if a.vehicles is not None:
            if not 1 <= a.vehicles <= 31:
                raise ConfigError("--vehicles", "vehicles", "a team of 1 to 31", a.vehicles)
            sc = sc.with_vehicles(a.vehicles)
            sc = replace(sc, vehicle=replace(sc.vehicle, team=[v.id for v in sc.vehicles]))
        fault_plan = sc.faults
        for spec in a.faults:
            fault_plan = FaultPlan.from_overrides(spec).over(fault_plan)
        sc = replace(sc, faults=fault_plan)  # checked with the rest below (vehicle ids)
    except ConfigError as exc:
        return config_error_exit(exc)
    if a.seed is not None:
        sc = replace(sc, seed=a.seed)
    if a.duration is not None:
        if not a.duration > 0:
            err = ConfigError("--duration", "duration_s", "a positive number of seconds", a.duration)
            return config_error_exit(err)
        sc = replace(sc, duration_s=a.duration)
    try:  # the options are checked against the schema too, and scenario.yaml must load back
        sc = load_mapping(Scenario, to_plain(sc), f"{a.scenario} with the command-line options")
    except ConfigError as exc:
        return config_error_exit(exc)
    if a.pace is not None and not (a.pace > 0 and math.isfinite(a.pace)):
        return config_error_exit(ConfigError("--pace", "pace", "a positive number (times real time)", a.pace))
    plan = None
    if a.telemetry is not None:
        from drivers.gcs_mavlink.link import endpoint_uri  # only with --telemetry: start-up stays light

        try:
            endpoint_uri(a.telemetry)
        except ValueError as exc:
            return config_error_exit(ConfigError("--telemetry", "telemetry", str(exc), a.telemetry))
        plan = TelemetryPlan(a.telemetry, tuple(a.telemetry_vehicle))
        try:
            plan.selected([v.id for v in sc.vehicles])
        except SelectionError as exc:
            return config_error_exit(ConfigError("--telemetry-vehicle", "telemetry", exc.expected, exc.found))
    elif a.telemetry_vehicle:
        return config_error_exit(ConfigError("--telemetry-vehicle", "telemetry", "--telemetry URI as well",
                                             a.telemetry_vehicle))
    a.telemetry_plan = plan
    out = a.out or Path("runs") / f"{sc.name.replace(':', '-')}-s{sc.seed}"
    try:
        return _run(sc, out, a, argv)
    except OutputError as exc:
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except ConfigError as exc:  # e.g. a fault for a device not emulated at the chosen levels
        return config_error_exit(exc)


def _run(sc: Scenario, out: Path, a: argparse.Namespace, argv: list[str]) -> int:
    run_dir.prepare(out)
    run_dir.write_scenario(out, sc, "cotrack sim " + shlex.join(argv))
    run_dir.write_run_info(out, argv, a.comms, a.fidelity, a.nav, a.autopilot, telemetry=a.telemetry or "")
    try:
        res = run_scenario(sc, out, quiet=a.quiet, comms=a.comms, fidelity=a.fidelity, nav=a.nav,
                           autopilot=a.autopilot, telemetry=a.telemetry_plan, pace=a.pace)
    except ConfigError as exc:
        return config_error_exit(exc)
    except ModuleNotFoundError as exc:
        print(f"cotrack: error: --comms {a.comms} / --fidelity {a.fidelity} not available in this build: {exc}",
              file=sys.stderr)
        return 2
    assert res.log_path is not None
    if res.log_error is not None:
        when = f"at t = {res.stopped_at_s:.1f} s" if res.stopped_at_s is not None else "at its end"
        writer = res.sim.log
        kept = f"{writer.records} records" if writer is not None else "what was written"
        raise OutputError(res.log_path, f"the log failed {when} and the run stopped",
                          f"{res.log_error}; the log holds {kept} up to then, readable "
                          f"('cotrack metrics {out}' scores it once there is room)", run_dir.EXIT_RUNTIME)
    m = res.metrics()  # kept as the log was written: the numbers 'cotrack metrics' reads from it
    nav = summary_of(res.navigation())  # as navigation_summary(log) would read it back
    metrics = {"scenario": sc.name, "seed": sc.seed, "comms": a.comms, "fidelity": a.fidelity, "nav": a.nav,
               "autopilot": a.autopilot,
               "duration_s": sc.duration_s, "wall_s": res.wall_s,
               "realtime_factor": sc.duration_s / res.wall_s if res.wall_s > 0 else None, "complete": True, **m,
               "navigation": nav}
    run_dir.write_metrics(out, metrics)
    wall_s, log_path = res.wall_s, res.log_path
    del res
    figures: list[Path] = []
    if not a.no_plots:
        gc.collect()  # the mission's objects go before matplotlib comes (peak memory)
        try:
            from sim_backend.plots import draw_run

            figures = draw_run(out)
            if sc.vehicle.control.law == "rhc":  # the paper's Figs. 8-9
                from sim_backend.formation_plots import draw_formation_run

                figures += draw_formation_run(out)
        except RuntimeError as exc:  # matplotlib missing: the run itself is complete
            print(f"cotrack: figures skipped: {exc}", file=sys.stderr)
        except OSError as exc:
            raise OutputError(out, "cannot write the figures", exc.strerror or str(exc), run_dir.EXIT_RUNTIME) from None
    print(f"{sc.name} seed {sc.seed}: {sc.duration_s:.0f} s simulated in {wall_s:.2f} s "
          f"({metrics['realtime_factor']:.0f} x real time)")
    for line in run_dir.describe(m):
        print(line)
    print("  navigation error " + ", ".join(f"v{k} rms {d['rms_m']:.1f} m, final {d['final_m']:.1f} m"
                                             for k, d in nav.items()))
    print(f"  wrote {out / run_dir.SCENARIO_NAME}, {log_path}, {out / run_dir.METRICS_NAME}"
          + "".join(f", {f}" for f in figures))
    return 0


COMMAND = SIM  # declared in sim_backend/commands/__init__.py (the entry point), this module imported when it runs
