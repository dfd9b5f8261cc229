"""``cotrack benchmark NAME``: print a benchmark table (speed and accuracy targets live
here, not in timed test assertions)."""

from __future__ import annotations

import importlib
import os
import sys

# Benchmarks measure one core (issue 11): BLAS on one thread, set before numpy loads it (the
# benchmark modules load it when run). A figure on a shared machine then means the same on any machine.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from vehicle.commands import Command, parser  # noqa: E402 (after the BLAS setting)

BENCHMARKS = {
    "sim-speed": ("sim_backend.benchmarks.sim_speed", "wall time and real-time factor of a mission; GEKF cost"),
    "estimator": ("sim_backend.benchmarks.estimator", "GEKF variants: RMSE, divergences, Cramer-Rao bound"),
    "beamformer": ("sim_backend.benchmarks.beamformer", "beamformers: RMSE / sqrt(CRB), processing cost"),
    "comms": ("sim_backend.benchmarks.comms", "mission metrics against packet loss and send interval"),
    "soak": ("sim_backend.benchmarks.soak", "an 8 h simulated mission: peak memory, its growth, log size per hour"),
    "onboard": ("sim_backend.benchmarks.onboard", "CPU of each cotrack run process on the bench at real time"),
    "nav": ("sim_backend.benchmarks.nav", "navigation error: dead reckoning, AUV ranging, topside; current, "
                                          "sound speed; surfacing defaults"),
    "nav-devices": ("sim_backend.benchmarks.nav_devices", "CPU cost of wire-level GPS and compass (--nav wire)"),
    "setpoints": ("sim_backend.benchmarks.setpoints",
                  "MAVLink setpoint forms on the ArduSub SITL: heading, speed and depth responses"),
    "rhc": ("sim_backend.benchmarks.rhc", "receding-horizon solve time (H = 30, N = 2, 4), SPG against L-BFGS-B; "
                                          "objective and GradientLaw cost against N"),
    "autopilot": ("sim_backend.benchmarks.autopilot",
                  "MAVLink autopilot path: CPU per simulated hour; twin vs ArduSub SITL step responses"),
    "log": ("sim_backend.benchmarks.log_codec", "the run log's encoders and decoders side by side (json, orjson)"),
    "scaling": ("sim_backend.benchmarks.scaling",
                "CPU per simulated hour at N = 2..8 vehicles, topic, modem, signal and wire levels"),
}


def _main(argv: list[str]) -> int:
    from sim_backend.runner import COMMS_LEVELS, FIDELITIES  # when run: cotrack --help stays light

    p = parser("benchmark", "Print a benchmark table.")
    p.add_argument("name", choices=sorted(BENCHMARKS), help="; ".join(f"{k}: {v[1]}" for k, v in BENCHMARKS.items()))
    p.add_argument("--scenario", default="claytor-lake", help="sim-speed, autopilot: the scenario to time")
    p.add_argument("--runs", type=int, default=100, help="estimator: Monte Carlo runs")
    p.add_argument("--trials", type=int, default=300, help="beamformer: Monte Carlo trials per cell")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float,
                   help="nav-devices (default 3600), scaling (default 600): simulated seconds per run")
    p.add_argument("--rounds", type=int, default=3, help="scaling: interleaved rounds (the best of them is kept)")
    p.add_argument("--levels", default="topic,modem,signal,wire", help="scaling: comma-separated simulation levels")
    p.add_argument("--sizes", default="2,3,4,6,8", help="scaling: comma-separated team sizes")
    p.add_argument("--hours", type=float, default=8.0, help="soak: simulated hours")
    p.add_argument("--pace", type=float, default=1.0, help="onboard: the bench's pace")
    p.add_argument("--seconds", type=float, default=60.0, help="onboard: host seconds measured")
    p.add_argument("--seeds", type=int, default=3, help="comms, nav: seeds per cell")
    p.add_argument("--sections", default="123", help="nav: which tables (1 submerged, 2 acceptance, 3 surfacing)")
    p.add_argument("--solves", type=int, default=30, help="rhc: warm solves per team size")
    p.add_argument("--fidelity", choices=sorted(FIDELITIES), default="bearing", help="sim-speed: array fidelity")
    p.add_argument("--no-sitl", action="store_true", help="autopilot: leave the ArduSub SITL out")
    p.add_argument("--comms", choices=sorted(COMMS_LEVELS),
                   help="comms level (default: fast for sim-speed, the core target; modem for comms)")
    a = p.parse_args(argv)
    mod = importlib.import_module(BENCHMARKS[a.name][0])
    if a.name == "sim-speed":
        table = mod.run(scenario=a.scenario, fidelity=a.fidelity, comms=a.comms or "fast")
    elif a.name == "nav-devices":
        table = mod.run(scenario=a.scenario, duration_s=a.duration or 3600.0, comms=a.comms or "modem")
    elif a.name == "log":
        table = mod.run()
    elif a.name == "scaling":
        try:
            sizes = tuple(int(x) for x in a.sizes.split(","))
        except ValueError:
            p.error(f"--sizes: expected team sizes such as 2,3,4,6,8, found {a.sizes!r}")
        levels = tuple(x for x in a.levels.split(",") if x)
        if not levels or not all(lv in mod.LEVELS for lv in levels):
            p.error(f"--levels: expected some of {','.join(mod.LEVELS)}, found {a.levels!r}")
        if not sizes or min(sizes) < 1 or max(sizes) > 31:
            p.error(f"--sizes: team sizes of 1 to 31, found {a.sizes!r}")
        table = mod.run(scenario=a.scenario, duration_s=a.duration or 600.0, rounds=a.rounds, levels=levels,
                        sizes=sizes)
    elif a.name == "comms":
        table = mod.run(seeds=a.seeds, comms=a.comms or "modem")
    elif a.name == "onboard":
        table = mod.run(scenario=a.scenario, pace=a.pace, seconds=a.seconds)
    elif a.name == "soak":
        table = mod.run(hours=a.hours, scenario=a.scenario, seed=a.seed, comms=a.comms or "modem")
    elif a.name == "nav":
        table = mod.run(seeds=a.seeds, sections=a.sections)
    elif a.name == "autopilot":
        table = mod.run(scenario=a.scenario, sitl=not a.no_sitl)
    elif a.name == "setpoints":
        table = mod.run()
    elif a.name == "rhc":
        table = mod.run(solves=a.solves, seed=a.seed)
    elif a.name == "estimator":
        table = mod.run(runs=a.runs, seed=a.seed)
    else:
        table = mod.run(trials=a.trials, seed=a.seed)
    sys.stdout.write(table if table.endswith("\n") else table + "\n")
    return 0


COMMAND = Command("benchmark", "print a benchmark table: " + ", ".join(sorted(BENCHMARKS)), _main)
