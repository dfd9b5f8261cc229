"""``cotrack benchmark sim-speed``: how fast a whole simulated mission runs, and where the
time goes (design.md, Time and Tests; the GEKF of math.md 1.4, the objective of math.md 3.1).

Measured, all with ``HostStopwatch`` (host-domain wall time, never mission time):

* the whole mission ``run_scenario(load_scenario(name), out_dir=None)`` (the log goes to an
  in-memory stream), best of ``repeats``; the real-time factor is simulated / wall seconds;
* per call, best of three batches: one GEKF predict + update (robust, measured SNR; the
  same figure as ``benchmarks.estimator``), one ``objective.evaluate`` and one
  ``GradientLaw.commands`` for 2 vehicles with the scenario's vehicle config, and one
  ``Bus.publish`` of a bearing with a ``LogWriter`` on ``io.StringIO`` (trivial clock).

The breakdown multiplies each per-call cost by a call count from the finished run:
publications are counted exactly by the buses; GEKF updates are bounded by two per
bearing the trackers processed (two mirror hypotheses until the side is resolved), control
calls by one ``commands`` per vehicle per control period (each ``commands`` also runs
``1 + vehicles`` objective evaluations, so those are inside its figure). The estimated shares are
therefore upper bounds; "other" is what remains (world physics, scheduler, navigation,
observer copies, comms).

``fidelity="signal"`` runs the mission with the towed-array emulators and the real array
driver (``sim_backend/devices/hydrophone_array``); the table then adds the per-datagram cost
of the emulator (synthesis, int16 encoding, send) and of the driver chain (decode,
reassembly, detector and beamformer), each timed alone on the mission's data format, and
their share of the mission. Its target is ``TARGET_REALTIME_SIGNAL``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hal.linux.clock import HostStopwatch
from sim_backend.benchmarks.estimator import time_predict_update_us
from sim_backend.runner import run_scenario
from sim_backend.scenario import Scenario, load_scenario
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.law import GradientLaw
from vehicle.control.objective import evaluate
from vehicle.dynamics import State
from vehicle.log import LogWriter

TARGET_REALTIME = 1000.0
TARGET_REALTIME_SIGNAL = 50.0
TARGET_UPDATE_US = 20.0
CALLS = 5000


class _ZeroClock:
    """A trivial ``Clock`` for the bus benchmark."""

    def now_s(self) -> float:
        return 0.0

    def utc_s(self) -> float:
        return 0.0


def _per_call_us(fn: Callable[[], object], calls: int) -> float:
    """Best of three batches of ``calls`` calls, microseconds per call."""
    n = max(1, calls)
    watch = HostStopwatch()
    best = math.inf
    for _ in range(3):
        watch.restart()
        for _ in range(n):
            fn()
        best = min(best, watch.elapsed_s())
    return 1e6 * best / n


def _team() -> tuple[float, float, list[State]]:
    """A source estimate and two vehicles near the standoff circle, about pi/2 apart."""
    return 300.0, 120.0, [(240.0, 100.0, 1.2, 1.1, 0.01), (310.0, 180.0, 2.8, 1.1, -0.01)]


def _members(team: list[State]) -> list[Member]:
    return [Member(k + 1, s, 3.0) for k, s in enumerate(team)]


def component_costs_us(scenario: Scenario, calls: int = CALLS) -> dict[str, float]:
    cfg = scenario.vehicle_config(scenario.vehicles[0])
    law = GradientLaw(cfg.control, cfg.array.noise_model())
    x_n, x_e, team = _team()
    poses = [(s[0], s[1], s[2]) for s in team]
    belief = SourceBelief(x_n, x_e, (25.0, 0.0, 25.0))
    members = _members(team)
    st = law.objective
    bus = Bus("bench", _ZeroClock(), LogWriter(stream=io.StringIO()))
    msg = T.Bearing(0.0, 0.3, 1e-3, -5.0, cfg.array.design_freq_hz, 1.2, False)
    gekf_us, _ekf_us = time_predict_update_us(4 * calls)
    return {
        "gekf": gekf_us,
        "evaluate": _per_call_us(lambda: evaluate(x_n, x_e, poses, st), calls),
        "commands": _per_call_us(lambda: law.commands(0.0, belief, members), calls),
        "publish": _per_call_us(lambda: bus.publish(T.BEARING, msg), 4 * calls),
    }


def signal_costs_us(scenario: Scenario, datagrams: int = 400) -> dict[str, float]:
    """Per datagram, us: the emulator (synthesize + encode + send) and the driver chain
    (decode + reassembly + pipeline) at the driver's default data format, best of three."""
    from drivers.hydrophone_array.config import ArrayDriverConfig
    from drivers.hydrophone_array.protocol import decode_datagram
    from drivers.hydrophone_array.reassembly import Reassembler
    from sim_backend.clock import SimClock
    from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, Truth
    from sim_backend.devices.hydrophone_array.sim_setup import emulator_config
    from sim_backend.streams import DatagramNet
    from vehicle.acoustics.pipeline import BearingPipeline

    array, drv = scenario.vehicle.array, ArrayDriverConfig()
    net = DatagramNet()
    sink = net.bind("sink", ("10.0.0.1", 5601))
    sink.maxlen = datagrams + 1
    clock = SimClock(scenario.start_utc_s)
    emu = ArrayEmulator(emulator_config(array, 0.0), net.bind("array", ("10.0.0.2", 5601)), clock,
                        np.random.default_rng(1), lambda r: -10.0 - 20.0 * math.log10(r / 100.0),
                        dest=("10.0.0.1", 5601), streaming=True)
    emu.observe(Truth(0.0, 0.0, 0.0, 0.0, 60.0, 30.0))
    dt = emu.block / emu.rate_hz
    watch = HostStopwatch()
    best = {"emulate": math.inf, "driver": math.inf}
    for _ in range(3):
        sink.queue.clear()
        watch.restart()
        for _ in range(datagrams):
            clock.set(clock.now_s() + dt)
            emu.step(clock.now_s())
        best["emulate"] = min(best["emulate"], watch.elapsed_s())
        raw = [d for d, _ in sink.queue]
        reasm, pipe = Reassembler(drv.block_samples), BearingPipeline(drv.pipeline(array))
        watch.restart()
        for d in raw:
            for b in reasm.feed(decode_datagram(d)):
                pipe.process(b.iq, b.rate_hz, b.lo_hz, b.t_s)
        best["driver"] = min(best["driver"], watch.elapsed_s())
    return {k: 1e6 * v / datagrams for k, v in best.items()}


def run(scenario: str = "claytor-lake", repeats: int = 3, duration_s: float | None = None,
        calls: int = CALLS, fidelity: str = "bearing", comms: str = "fast") -> str:
    """The sim-speed table as one printable string. ``duration_s`` shortens the mission;
    ``fidelity`` is the array's (``bearing`` or ``signal``) and ``comms`` the modem level
    (``fast`` or ``modem``), see ``sim_backend.runner``."""
    sc = load_scenario(scenario)
    if duration_s is not None:
        sc = replace(sc, duration_s=duration_s)
    watch = HostStopwatch()
    best = math.inf
    result = None
    for _ in range(max(1, repeats)):
        watch.restart()
        result = run_scenario(sc, out_dir=None, fidelity=fidelity, comms=comms)
        best = min(best, watch.elapsed_s())
    assert result is not None
    rtf = sc.duration_s / best
    costs = component_costs_us(sc, calls)
    bearings = sum(n.tracker.updates + n.tracker.rejected for n in result.nodes.values())
    publishes = result.world.bus.published + sum(b.bus.published for b in result.world.bodies)
    period = sc.vehicle.control.period_s
    n_veh = len(sc.vehicles)
    control_calls = int(n_veh * sc.duration_s / period)
    breakdown = [
        ("GEKF predict + update (robust)", costs["gekf"], 2 * bearings, "<= 2 per tracked bearing"),
        ("GradientLaw.commands, 2 vehicles", costs["commands"], control_calls, "<= 1 per vehicle per period"),
        ("bus publish + log write", costs["publish"], publishes, "counted by the buses"),
    ]
    target = TARGET_REALTIME_SIGNAL if fidelity == "signal" else TARGET_REALTIME
    if fidelity == "signal":
        sig = signal_costs_us(sc)
        drivers = [v.drivers["array"] for v in result.sim.vehicles.values() if "array" in v.drivers]
        n_dgram = sum(d.counters["datagrams_rx"] for d in drivers)
        breakdown += [("array emulators (synth + encode)", sig["emulate"], n_dgram, "datagrams received"),
                      ("array drivers (decode .. beamform)", sig["driver"], n_dgram, "datagrams received")]
    lines = [
        f"sim speed: scenario {sc.name!r}, {n_veh} vehicles, {sc.duration_s:.0f} s simulated, "
        f"array fidelity {fidelity!r}, comms {comms!r}, best of {max(1, repeats)} runs "
        "(HostStopwatch; log to io.StringIO)",
        f"{'quantity':<40}{'value':>14}",
        f"{'wall time of the mission':<40}{best:>12.3f} s",
        f"{'simulated duration':<40}{sc.duration_s:>12.0f} s",
        f"{'real-time factor':<40}{rtf:>12.0f} x",
        f"target >= {target:.0f} x real time: {'met' if rtf >= target else 'NOT met'}",
        "",
        "cost per call (best of 3 batches)",
        f"{'component':<40}{'us/call':>10}",
        f"{'GEKF predict + update (robust)':<40}{costs['gekf']:>10.1f}",
        f"{'objective evaluate, 2 vehicles':<40}{costs['evaluate']:>10.1f}",
        f"{'GradientLaw.commands, 2 vehicles':<40}{costs['commands']:>10.1f}",
        f"{'bus publish + log write (StringIO)':<40}{costs['publish']:>10.1f}",
        f"target GEKF predict + update <= {TARGET_UPDATE_US:.0f} us: "
        f"{'met' if costs['gekf'] <= TARGET_UPDATE_US else 'NOT met'}",
        "",
        "breakdown estimate of the mission wall time (per-call cost x calls in the run)",
        f"{'component':<36}{'calls':>9}{'est. s':>9}{'share':>8}  count",
    ]
    total = 0.0
    for label, us, calls, how in breakdown:
        est = us * calls * 1e-6
        total += est
        lines.append(f"{label:<36}{calls:>9}{est:>9.3f}{100.0 * est / best:>7.0f}%  {how}")
    other = best - total
    lines.append(f"{'other (world, scheduler, nav, ...)':<36}{'':>9}{other:>9.3f}{100.0 * other / best:>7.0f}%"
                 "  remainder")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
