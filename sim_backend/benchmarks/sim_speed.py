"""``cotrack benchmark sim-speed``: how fast a whole simulated mission runs, and where the
time goes (design.md, Time and Tests; the GEKF of math.md 1.4, the objective of math.md 3.1).

Measured with :mod:`sim_backend.benchmarks.timing` (CPU and wall time, host domain, best of
interleaved rounds, never mission time):

* the whole mission ``run_scenario(load_scenario(name), out_dir=None)`` (the log goes to an
  in-memory stream) and, in the same rounds, the reference mission: the scenario at topic
  level (``--comms fast``, bearing fidelity); the real-time factor is simulated seconds over CPU
  seconds (and over wall seconds), the cost also as a ratio to the reference's;
* per call, best of three batches of CPU time: one GEKF predict + update (robust, measured
  SNR; the same figure as ``benchmarks.estimator``) and, in the same run, the plain-float
  2-state EKF it is stated against, one ``objective.evaluate`` and one ``GradientLaw.commands``
  for 2 vehicles with the scenario's vehicle config, and one ``Bus.publish`` of a bearing with
  a ``LogWriter`` on ``io.StringIO`` (trivial clock); each also as a ratio to the plain EKF.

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
from sim_backend.benchmarks import scaling
from sim_backend.benchmarks.estimator import time_predict_update_us
from sim_backend.benchmarks.timing import best_of, header, repeat
from sim_backend.runner import run_scenario
from sim_backend.scenario import Scenario, load_scenario
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.law import GradientLaw
from vehicle.control.objective import evaluate
from vehicle.dynamics import State
from vehicle.log import LogWriter

TARGET_REALTIME = 2500.0  # CPU time, 2 AUVs (issue 11)
TARGET_REALTIME_SIGNAL = 400.0
TARGET_UPDATE_US = 5.0  # issue 11
CALLS = 5000


class _ZeroClock:
    """A trivial ``Clock`` for the bus benchmark."""

    def now_s(self) -> float:
        return 0.0

    def utc_s(self) -> float:
        return 0.0


def _per_call_us(fn: Callable[[], object], calls: int) -> float:
    """Best of three batches of ``calls`` calls, CPU microseconds per call."""
    n = max(1, calls)
    return best_of({"batch": repeat(fn, n)}, 3, {"batch": n})["batch"].cpu_us_per_call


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
    """Per datagram, CPU us: the emulator (synthesize + encode + send) and the driver chain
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
    cpu = HostStopwatch.process_cpu_s
    best = {"emulate": math.inf, "driver": math.inf}
    for _ in range(3):
        sink.queue.clear()
        t0 = cpu()
        for _ in range(datagrams):
            clock.set(clock.now_s() + dt)
            emu.step(clock.now_s())
        best["emulate"] = min(best["emulate"], cpu() - t0)
        raw = [d for d, _ in sink.queue]
        reasm, pipe = Reassembler(drv.block_samples), BearingPipeline(drv.pipeline(array))
        t0 = cpu()
        for d in raw:
            for b in reasm.feed(decode_datagram(d)):
                pipe.process(b.iq, b.rate_hz, b.lo_hz, b.t_s)
        best["driver"] = min(best["driver"], cpu() - t0)
    return {k: 1e6 * v / datagrams for k, v in best.items()}


def run(scenario: str = "claytor-lake", repeats: int = 3, duration_s: float | None = None,
        calls: int = CALLS, fidelity: str = "bearing", comms: str = "fast") -> str:
    """The sim-speed table as one printable string. ``duration_s`` shortens the mission;
    ``fidelity`` is the array's (``bearing`` or ``signal``) and ``comms`` the modem level
    (``fast`` or ``modem``), see ``sim_backend.runner``."""
    sc = load_scenario(scenario)
    if duration_s is not None:
        sc = replace(sc, duration_s=duration_s)
    rounds = max(1, repeats)
    cases = {"mission": lambda: run_scenario(sc, out_dir=None, fidelity=fidelity, comms=comms)}
    if (fidelity, comms) != ("bearing", "fast"):  # the reference: the same mission at topic level
        cases["reference"] = lambda: run_scenario(sc, out_dir=None, fidelity="bearing", comms="fast")
    timed = best_of(cases, rounds)
    mission = timed["mission"]
    reference = timed.get("reference", mission)
    result = mission.result
    best = mission.wall_s
    rtf = sc.duration_s / best
    rtf_cpu = sc.duration_s / mission.cpu_s
    _gekf_us, ekf_us = time_predict_update_us(4 * calls)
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
        header(f"sim speed: scenario {sc.name!r}, {n_veh} vehicles, {sc.duration_s:.0f} s simulated, "
               f"array fidelity {fidelity!r}, comms {comms!r}; log to io.StringIO", rounds),
        f"{'quantity':<40}{'value':>14}",
        f"{'CPU time of the mission':<40}{mission.cpu_s:>12.3f} s",
        f"{'wall time of the mission':<40}{best:>12.3f} s",
        f"{'simulated duration':<40}{sc.duration_s:>12.0f} s",
        f"{'real-time factor (CPU time)':<40}{rtf_cpu:>12.0f} x",
        f"{'real-time factor (wall time)':<40}{rtf:>12.0f} x",
        f"{'CPU against the topic-level mission':<40}{mission.cpu_s / reference.cpu_s:>12.2f} x",
        f"{'CPU per simulated s, in plain-EKF steps':<40}{1e6 * mission.cpu_s / sc.duration_s / ekf_us:>12.0f}",
        f"target >= {target:.0f} x real time (CPU time): {'met' if rtf_cpu >= target else 'NOT met'}",
        "",
        "CPU cost per call (best of 3 batches), and as a ratio to the plain-float 2-state EKF",
        f"{'component':<40}{'us/call':>10}{'x EKF':>8}",
        f"{'plain-float 2-state EKF (reference)':<40}{ekf_us:>10.2f}{1.0:>8.2f}",
        f"{'GEKF predict + update (robust)':<40}{costs['gekf']:>10.1f}{costs['gekf'] / ekf_us:>8.2f}",
        f"{'objective evaluate, 2 vehicles':<40}{costs['evaluate']:>10.1f}{costs['evaluate'] / ekf_us:>8.2f}",
        f"{'GradientLaw.commands, 2 vehicles':<40}{costs['commands']:>10.1f}{costs['commands'] / ekf_us:>8.2f}",
        f"{'bus publish + log write (StringIO)':<40}{costs['publish']:>10.1f}{costs['publish'] / ekf_us:>8.2f}",
        f"target GEKF predict + update <= {TARGET_UPDATE_US:.0f} us: "
        f"{'met' if costs['gekf'] <= TARGET_UPDATE_US else 'NOT met'}",
        "",
        "breakdown estimate of the mission CPU time (per-call cost x calls in the run)",
        f"{'component':<36}{'calls':>9}{'est. s':>9}{'share':>8}  count",
    ]
    total = 0.0
    for label, us, calls, how in breakdown:
        est = us * calls * 1e-6
        total += est
        lines.append(f"{label:<36}{calls:>9}{est:>9.3f}{100.0 * est / mission.cpu_s:>7.0f}%  {how}")
    other = mission.cpu_s - total
    lines.append(f"{'other (world, scheduler, nav, ...)':<36}{'':>9}{other:>9.3f}"
                 f"{100.0 * other / mission.cpu_s:>7.0f}%  remainder")
    lines += ["", "where the CPU goes, measured: one instrumented run of the mission (benchmarks.ledger, "
              "each part's own CPU; wrappers add about 1 us a call)", f"{'part':<36}{'CPU s':>9}{'share':>8}"]
    spent, split = scaling.breakdown(sc, scaling.Level("mission", comms=comms, fidelity=fidelity))
    for part, cpu_s in split.items():
        lines.append(f"{part:<36}{cpu_s:>9.3f}{100.0 * cpu_s / spent:>7.0f}%")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
