"""``cotrack benchmark nav-devices``: what wire-level GPS and compass cost a simulation (issue 9).

Runs the scenario (claytor-lake) for ``duration_s`` simulated seconds at ``--nav topic`` (the world
publishes ``gps`` and ``compass``) and at ``--nav wire`` (emulated receivers writing NMEA through
the real drivers), in interleaved rounds (:mod:`.timing`: best CPU and best wall of ``repeats``
rounds), the log to an in-memory stream, and prints the CPU and wall seconds per simulated hour
for each, their difference and ratio (topic level is the reference), and what the wire-level
drivers decoded (fixes, headings, rejected lines) and how far the vehicles' GPS fixes were from
the truth.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

from sim_backend.benchmarks.timing import best_of, header, ratio
from sim_backend.runner import RunResult, run_scenario
from sim_backend.scenario import load_scenario


def _once(scenario: str, duration_s: float, nav: str, comms: str) -> RunResult:
    return run_scenario(replace(load_scenario(scenario), duration_s=duration_s), None, comms=comms, nav=nav)


def _driver_summary(res: RunResult) -> str:
    lines = []
    for vid, veh in sorted(res.sim.vehicles.items()):
        gps, compass = veh.drivers.get("gps"), veh.drivers.get("compass")
        if gps is None or compass is None:
            continue
        g, c = gps.counters, compass.counters
        rejected = g["rejected"] + c["rejected"]
        err = math.nan
        if gps.last_fix is not None and gps.last_fix.valid and gps.last_fix.north_m is not None:
            body = next(b for b in res.world.bodies if b.spec.id == vid)
            err = math.hypot(gps.last_fix.north_m - body.state[0], (gps.last_fix.east_m or 0.0) - body.state[1])
        lines.append(f"| v{vid} | {g['fixes_valid']} | {sum(v for k, v in g.items() if k.startswith('fixes_'))} "
                     f"| {c['headings']} | {rejected} | {gps.state.value} / {compass.state.value} | {err:.2f} |")
    return "\n".join(["| vehicle | valid fixes | fixes | headings | rejected lines | states | last fix error m |",
                      "|---|---|---|---|---|---|---|", *lines])


def run(scenario: str = "claytor-lake", duration_s: float = 3600.0, repeats: int = 2, comms: str = "modem") -> str:
    t = best_of({nav: functools.partial(_once, scenario, duration_s, nav, comms) for nav in ("topic", "wire")},
                repeats)
    per_h = {k: v.cpu_s * 3600.0 / duration_s for k, v in t.items()}
    wall_h = {k: v.wall_s * 3600.0 / duration_s for k, v in t.items()}
    n_veh = len(t["wire"].result.sim.vehicles)
    out = [header(f"{scenario}, {duration_s:.0f} simulated s, --comms {comms}", repeats),
           "", "| --nav | CPU s per simulated hour | wall s per simulated hour | real-time factor (CPU) | "
               "CPU against topic |", "|---|---|---|---|---|"]
    for nav in ("topic", "wire"):
        out.append(f"| {nav} | {per_h[nav]:.2f} | {wall_h[nav]:.2f} | {3600.0 / per_h[nav]:.0f} | "
                   f"{ratio(t[nav], t['topic']):.2f} |")
    extra = per_h["wire"] - per_h["topic"]
    out += ["", f"wire - topic: {extra:+.2f} CPU s per simulated hour, {extra / n_veh:+.2f} per vehicle "
                f"(x {per_h['wire'] / per_h['topic']:.2f})", ""]
    out.append(_driver_summary(t["wire"].result))
    return "\n".join(out) + "\n"
