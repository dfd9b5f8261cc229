"""Lockstep runner (design.md, Time): the world and every simulated device are stepped to
the next deadline before the vehicle tasks due at that time run. Time advances only
here; a 30-minute mission takes seconds and the same seed gives the same log."""

from __future__ import annotations

import io
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hal.linux.clock import HostStopwatch
from hal.rng import RngFactory
from sim_backend.clock import SimClock
from sim_backend.scenario import Scenario
from sim_backend.world.world import World
from vehicle.bus import Bus
from vehicle.log import LogWriter
from vehicle.node import VehicleNode
from vehicle.scheduler import Scheduler

LOG_NAME = "log.jsonl"


@dataclass
class RunResult:
    scenario: Scenario
    out_dir: Path | None
    log_path: Path | None
    wall_s: float
    world: World
    nodes: dict[int, VehicleNode]


class Simulation:
    def __init__(self, scenario: Scenario, log: LogWriter | None) -> None:
        self.sc = scenario
        self.clock = SimClock(scenario.start_utc_s)
        self.log = log
        rng = RngFactory(scenario.seed)
        self.world_bus = Bus("world", self.clock, log)
        self.world_sched = Scheduler(self.world_bus, strict=True)
        self.buses = {v.id: Bus(f"v{v.id}", self.clock, log) for v in scenario.vehicles}
        self.scheds = {vid: Scheduler(bus, strict=True) for vid, bus in self.buses.items()}
        self.world = World(scenario, self.world_bus, self.buses, rng)
        ws = self.world_sched
        ws.every(scenario.world_step_s, self.world.physics, "physics", phase_s=scenario.world_step_s)
        ws.every(1.0 / scenario.sensors.rate_hz, self.world.nav_sensors, "nav_sensors")
        ws.every(1.0, self.world.gps, "gps")
        ws.every(1.0 / scenario.acoustics.bearing_rate_hz, self.world.bearings, "array", phase_s=0.5)
        ws.every(1.0, self.world.truth, "truth")
        self.nodes = {v.id: VehicleNode(scenario.vehicle_config(v), self.buses[v.id], self.scheds[v.id])
                      for v in scenario.vehicles}
        self.order: list[Scheduler] = [ws, *self.scheds.values()]

    def run(self, progress: Callable[[float], None] | None = None) -> None:
        end = self.sc.duration_s
        order = self.order
        clock = self.clock
        next_report = 60.0
        while True:
            t = min(s.next_deadline_s() for s in order)
            if t > end + 1e-9:
                break
            clock.set(t)
            for s in order:
                s.run_due(t)
            if self.log is not None:
                self.log.flush()
            if progress is not None and t >= next_report:
                progress(t)
                next_report += 60.0


def run_scenario(scenario: Scenario, out_dir: Path | None, quiet: bool = True) -> RunResult:
    """Run one mission; with ``out_dir`` the log is written to ``out_dir/log.jsonl``."""
    log_path = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        log_path = out_dir / LOG_NAME
        if log_path.exists():
            log_path.unlink()
        log = LogWriter(log_path)
    else:
        log = LogWriter(stream=io.StringIO())
    sim = Simulation(scenario, log)
    watch = HostStopwatch()

    tty = sys.stderr.isatty()
    marks = [0.25, 0.5, 0.75]

    def progress(t: float) -> None:
        """A progress line: rewritten in place on a terminal, a few plain lines otherwise."""
        if quiet:
            return
        frac = t / scenario.duration_s
        line = f"{scenario.name}: t = {t:6.0f} s of {scenario.duration_s:.0f} s ({100 * frac:3.0f} %)"
        if tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif marks and frac >= marks[0]:
            marks.pop(0)
            print(line, file=sys.stderr, flush=True)

    sim.run(progress)
    wall = watch.elapsed_s()
    if not quiet and tty:
        print(file=sys.stderr)
    log.close()
    return RunResult(scenario, out_dir, log_path, wall, sim.world, sim.nodes)
