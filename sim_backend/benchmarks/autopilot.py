"""``cotrack benchmark autopilot``: what the MAVLink autopilot path costs in the lockstep simulator,
and how the twin's responses compare with the real ArduSub's (issue 9).

1. **Cost**: the scenario run with ``--autopilot topic`` and with ``--autopilot mavlink``,
   alternately, best of ``repeats`` each, process CPU seconds (``HostStopwatch.process_cpu_s``,
   host domain; the log to an in-memory stream). The difference per simulated hour per vehicle is
   the MAVLink path: twin (state streams, guidance), pymavlink encode and decode both ways, the
   driver, and the topics and raw-byte records it publishes. Also the messages per second per
   vehicle at the driver's default stream rates, and pymavlink's encode / decode cost per message
   alone (best of three batches).
2. **Responses**: the steps of :mod:`sim_backend.devices.autopilot_mavlink.steps` (90 deg heading
   step, 1 m/s speed step, 1 -> 3 m depth step) on the twin and, when the binary is there, on the
   ArduSub SITL (speedup 5, a fresh directory), in the autopilot's seconds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

from drivers.autopilot_mavlink.config import AutopilotDriverConfig
from drivers.mavlink.codec import MavlinkCodec
from hal.linux.clock import HostStopwatch
from sim_backend.benchmarks.timing import best_of, header, ratio
from sim_backend.devices.autopilot_mavlink.benches import Bench, TwinBench, bench_config, sitl_bench
from sim_backend.devices.autopilot_mavlink.sitl import find_ardusub
from sim_backend.devices.autopilot_mavlink.steps import StepResponse, connect, depth_step, heading_step, speed_step
from sim_backend.devices.autopilot_mavlink.telemetry import Origin, Telemetry, Truth
from sim_backend.runner import RunResult, run_scenario
from sim_backend.scenario import Scenario, load_scenario

TARGET_REALTIME = 1000.0




def message_costs_us(n: int = 3000) -> tuple[float, float]:
    """pymavlink encode and decode per message (us), on the mix the twin streams."""
    tel = Telemetry((37.0, -80.0))
    truth = Truth(10.0, 20.0, 1.0, 1.1, 0.01, 2.0, 0.6, 0.9, 0.0)
    msgs = [b(truth, Origin(0.0, 0.0, 0.16), 100.0, 1.6e9) for b in tel.builders.values()]
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    frames = [tx.encode(m) for m in msgs]

    def encode() -> None:
        for k in range(n):
            tx.encode(msgs[k % len(msgs)])

    def decode() -> None:
        for k in range(n):
            rx.decode(frames[k % len(frames)])

    t = best_of({"encode": encode, "decode": decode}, 3, {"encode": n, "decode": n})
    return t["encode"].cpu_us_per_call, t["decode"].cpu_us_per_call


def cost_table(sc: Scenario, repeats: int) -> list[str]:
    rounds = max(1, repeats)
    t = best_of({level: functools.partial(run_scenario, sc, None, autopilot=level) for level in ("topic", "mavlink")},
                rounds)
    best = {k: v.cpu_s for k, v in t.items()}
    wall = {k: v.wall_s for k, v in t.items()}
    last: RunResult = t["mavlink"].result
    n_veh, hours = len(sc.vehicles), sc.duration_s / 3600.0
    twins = last.sim.attachments["autopilot"].values()
    drivers = [v.drivers["autopilot"] for v in last.sim.vehicles.values()]
    up = sum(tw.codec.counters["messages_out"] for tw in twins)
    down = sum(d.endpoint.codec.counters["messages_out"] for d in drivers)
    per_s = (up + down) / (n_veh * sc.duration_s)
    extra_per_h = (best["mavlink"] - best["topic"]) / (n_veh * hours)
    enc, dec = message_costs_us()
    rates = AutopilotDriverConfig().stream_rates()
    rtf = {k: sc.duration_s / v for k, v in best.items()}
    return [
        header(f"MAVLink autopilot cost: scenario {sc.name!r}, {n_veh} vehicles, {sc.duration_s:.0f} s simulated; "
               "log to io.StringIO; the reference is the topic-level autopilot", rounds),
        "  driver stream rates (Hz): " + ", ".join(f"{k} {v:g}" for k, v in rates.items() if v > 0)
        + ", HEARTBEAT 1 (both ways), setpoint 1",
        f"{'quantity':<52}{'topic':>10}{'mavlink':>10}",
        f"{'CPU time of the mission, s':<52}{best['topic']:>10.2f}{best['mavlink']:>10.2f}",
        f"{'wall time of the mission, s':<52}{wall['topic']:>10.2f}{wall['mavlink']:>10.2f}",
        f"{'real-time factor (CPU time)':<52}{rtf['topic']:>9.0f}x{rtf['mavlink']:>9.0f}x",
        f"{'CPU against the topic-level autopilot':<52}{1.0:>10.2f}{ratio(t['mavlink'], t['topic']):>10.2f}",
        f"{'MAVLink messages per vehicle per simulated s':<52}{'':>10}{per_s:>10.1f}",
        f"{'  twin -> driver / driver -> twin, whole run':<52}{'':>10}{f'{up}/{down}':>10}",
        f"MAVLink path: {extra_per_h:.2f} CPU s per simulated hour per vehicle "
        f"({1e6 * extra_per_h / 3600.0 / max(per_s, 1e-9):.0f} us per message, all included)",
        f"pymavlink alone: encode {enc:.1f} us, decode {dec:.1f} us per message (CPU)",
        f"target >= {TARGET_REALTIME:.0f} x real time (CPU time) with --autopilot mavlink: "
        f"{'met' if rtf['mavlink'] >= TARGET_REALTIME else 'NOT met'}",
    ]


def _responses(bench: Bench) -> dict[str, StepResponse] | str:
    watch = HostStopwatch()
    if not connect(bench, 150.0):
        return f"did not connect: {dict(bench.driver.counters)}"
    t_connect = watch.elapsed_s()
    out = {"heading": heading_step(bench), "speed": speed_step(bench), "depth": depth_step(bench)}
    bench.samples.clear()
    out["wall"] = StepResponse("wall_s", t_connect, 0.0, watch.elapsed_s(), 0.0)
    return out


def _fmt(x: float | None, spec: str) -> str:
    return "never" if x is None or not math.isfinite(x) else format(x, spec)


def response_table(sitl: bool = True) -> list[str]:
    cols: dict[str, dict[str, StepResponse] | str] = {}
    twin = TwinBench(bench_config())
    cols["twin"] = _responses(twin)
    twin.close()
    directory = find_ardusub() if sitl else None
    if directory is None:
        cols["ArduSub SITL"] = "not run: shared/sitl/ardusub/ardusub not found" if sitl else "not run (--no-sitl)"
    else:
        bench = sitl_bench(directory, 5.0, bench_config())
        try:
            cols["ArduSub SITL"] = _responses(bench)
        finally:
            bench.close()
    rows = [("heading 90 deg: time to within 5 deg, s", "heading", "settle_s", ".1f"),
            ("heading: overshoot, deg", "heading", "overshoot", ".1f"),
            ("heading: error after 15 s, deg", "heading", "final_error", "+.2f"),
            ("speed 0 -> 1 m/s: time to within 0.1 m/s, s", "speed", "settle_s", ".1f"),
            ("speed: overshoot, m/s", "speed", "overshoot", ".3f"),
            ("speed: mean error over 15-20 s, m/s", "speed", "final_error", "+.3f"),
            ("depth 1 -> 3 m: time to within 0.5 m, s", "depth", "settle_s", ".1f"),
            ("depth: overshoot, m", "depth", "overshoot", ".2f"),
            ("depth: mean error over 35-40 s, m", "depth", "final_error", "+.3f"),
            ("host wall time: to armed in GUIDED, s", "wall", "settle_s", ".1f"),
            ("host wall time: whole run, s", "wall", "final_error", ".1f")]
    names = list(cols)
    lines = ["", "step responses through cotrack's driver (autopilot seconds; driver streams ATTITUDE 5 Hz, "
             "positions 2 Hz)", f"{'response':<48}" + "".join(f"{n:>16}" for n in names)]
    for label, key, attr, spec in rows:
        cells = []
        for n in names:
            c = cols[n]
            cells.append("-" if isinstance(c, str) else _fmt(getattr(c[key], attr), spec))
        lines.append(f"{label:<48}" + "".join(f"{x:>16}" for x in cells))
    lines += [f"  {n}: {c}" for n, c in cols.items() if isinstance(c, str)]
    return lines


def run(scenario: str = "claytor-lake", repeats: int = 2, sitl: bool = True, duration_s: float | None = None) -> str:
    """Both tables as one printable string; ``duration_s`` shortens the mission."""
    sc = load_scenario(scenario)
    if duration_s is not None:
        sc = replace(sc, duration_s=duration_s)
    return "\n".join(cost_table(sc, repeats) + response_table(sitl)) + "\n"
