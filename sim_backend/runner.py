"""Lockstep runner (design.md, Time): the world and every simulated device are stepped to
the next deadline before the vehicle tasks due at that time run. Time advances only
here; a 30-minute mission takes seconds and the same seed gives the same log."""

from __future__ import annotations

import hashlib
import importlib
import io
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hal.hal import Hal
from hal.linux.clock import HostStopwatch
from hal.linux.devices import LinuxDevices
from hal.linux.pacer import Pacer
from hal.rng import RngFactory
from sim_backend import run_dir
from sim_backend.clock import SimClock
from sim_backend.lockstep import cycle_time, run_cycle
from sim_backend.metrics import LiveMetrics
from sim_backend.scenario import Scenario
from sim_backend.streams import SimDevices
from sim_backend.telemetry import TelemetryPlan
from sim_backend.telemetry import tlog_path as telemetry_tlog_path
from sim_backend.world.world import World
from vehicle.bus import Bus
from vehicle.config.schema import ConfigError
from vehicle.log import LogWriter
from vehicle.main import build_vehicle
from vehicle.node import VehicleNode
from vehicle.scheduler import Scheduler
from vehicle.topside import TopsideNode

LOG_NAME = run_dir.LOG_NAME


@dataclass
class RunResult:
    scenario: Scenario
    out_dir: Path | None
    log_path: Path | None
    wall_s: float
    world: World
    nodes: dict[int, VehicleNode]
    sim: Simulation
    log_error: str | None = None  # the log failed (a full disk): the run stopped at stopped_at_s
    stopped_at_s: float | None = None
    live: LiveMetrics | None = None  # the metrics' records, kept as the log was written

    def metrics(self) -> dict[str, Any]:
        """The run's metrics (``sim_backend.metrics``) from what was logged, without reading the log."""
        assert self.live is not None
        sc = self.scenario
        return self.live.metrics(sc.duration_s, sc.vehicle.control.standoff_m)

    def navigation(self) -> dict[int, dict[str, Any]]:
        """The run's navigation metrics (``sim_backend.nav_metrics``) from what was logged."""
        assert self.live is not None
        sc = self.scenario
        return self.live.navigation((sc.current_north_mps, sc.current_east_mps))


# Device levels beyond the topic-level defaults: each is a sim_backend module whose
# ``attach(sim)`` creates the emulators (as world tasks), registers their sim:// streams
# and returns the device URIs each vehicle's config gets: {vehicle_id: {kind: uri}}.
COMMS_LEVELS = {"fast": None, "modem": "sim_backend.devices.micromodem.sim_setup"}
FIDELITIES = {"bearing": None, "signal": "sim_backend.devices.hydrophone_array.sim_setup"}
NAV_LEVELS: dict[str, tuple[str, ...]] = {
    "topic": (),
    "wire": ("sim_backend.devices.gps_nmea.sim_setup", "sim_backend.devices.compass_nmea.sim_setup"),
}
"""``--nav``: GPS fixes and compass headings from the world (topic) or through emulated receivers
and the real GPS and compass drivers (wire); speed through the water stays at topic level."""
# The autopilot: ``topic`` (the world applies the command topic to the unicycle) or ``mavlink``
# (a twin ArduSub per vehicle drives the body; the real MAVLink driver sends it setpoints).
AUTOPILOT_LEVELS = {"topic": None, "mavlink": "sim_backend.devices.autopilot_mavlink.sim_setup"}


def level_modules(comms: str, fidelity: str, nav: str, autopilot: str) -> list[str]:
    """The ``attach`` modules of the chosen simulation levels (ValueError for an unknown one)."""
    for level, table in ((comms, COMMS_LEVELS), (fidelity, FIDELITIES), (nav, NAV_LEVELS),
                         (autopilot, AUTOPILOT_LEVELS)):
        if level not in table:
            raise ValueError(f"unknown simulation level {level!r}; have {sorted(table)}")
    mods = (COMMS_LEVELS[comms], FIDELITIES[fidelity], *NAV_LEVELS[nav], AUTOPILOT_LEVELS[autopilot])
    return [m for m in mods if m is not None]


class Simulation:
    def __init__(self, scenario: Scenario, log: LogWriter | None, comms: str = "modem",
                 fidelity: str = "bearing", nav: str = "topic", autopilot: str = "topic",
                 telemetry: TelemetryPlan | None = None, skip_idle_polls: bool = True) -> None:
        """``telemetry``: real ground-station telemetry for some vehicles (``sim_backend/telemetry.py``);
        ``skip_idle_polls=False``: drivers and emulators polled at every tick (``vehicle/scheduler.py``:
        the same log, more work; the reference of the tests)."""
        self.sc = scenario
        self.comms = comms
        self.fidelity = fidelity
        self.nav = nav
        self.autopilot = autopilot
        self.clock = SimClock(scenario.start_utc_s)
        self.log = log
        rng = RngFactory(scenario.seed)
        team = [v.id for v in scenario.vehicles]
        with_telemetry = telemetry.selected(team) if telemetry is not None else []
        telemetry_in_config = any(scenario.vehicle_config(v).devices.telemetry for v in scenario.vehicles)
        # a ground station is on the host: its socket is a real one (hal.linux), read in lockstep
        self.devices = SimDevices(LinuxDevices() if with_telemetry or telemetry_in_config else None)
        self.hal = Hal(self.clock, rng, self.devices)
        self.world_bus = Bus("world", self.clock, log)
        self.world_sched = Scheduler(self.world_bus, strict=True, skip_idle_polls=skip_idle_polls)
        self.buses = {vid: Bus(f"v{vid}", self.clock, log) for vid in scenario.team}
        self.scheds = {vid: Scheduler(bus, strict=True, skip_idle_polls=skip_idle_polls)
                       for vid, bus in self.buses.items()}
        self.world = World(scenario, self.world_bus, self.buses, rng)
        self.world.topic_comms = comms == "fast"
        self.world.topic_bearings = fidelity == "bearing"
        ws = self.world_sched
        ws.every(scenario.world_step_s, self.world.physics, "physics", phase_s=scenario.world_step_s)
        ws.every(1.0 / scenario.sensors.rate_hz, self.world.nav_sensors, "nav_sensors")
        ws.every(1.0, self.world.gps, "gps")
        ws.every(1.0 / scenario.acoustics.bearing_rate_hz, self.world.bearings, "array", phase_s=0.5)
        ws.every(1.0, self.world.truth, "truth")
        self.attachments: dict[str, Any] = {}  # what attach() modules keep (emulators, channels)
        self.faulted_kinds: set[str] = set()  # device kinds whose twin asked for its faults
        self._tmp = tempfile.TemporaryDirectory(prefix="cotrack-sim-")
        auth = scenario.vehicle.comms.authenticate
        key_file = (scenario.vehicle.comms.key_file or self._team_key_file()) if auth else ""
        overrides: dict[int, dict[str, str]] = {vid: {} for vid in scenario.team}
        for module in level_modules(comms, fidelity, nav, autopilot):
            for vid, devs in importlib.import_module(module).attach(self).items():
                overrides[vid].update(devs)
        unused = sorted(scenario.faults.kinds() - self.faulted_kinds)
        if unused:
            raise ConfigError(scenario.name, f"faults.{unused[0]}", f"a device kind emulated at this level "
                              f"(--comms {comms}, --fidelity {fidelity}, --nav {nav}, --autopilot {autopilot}: "
                              f"{sorted(self.faulted_kinds) or 'none'})", unused[0])
        self.vehicles = {}
        configs = [scenario.vehicle_config(v) for v in scenario.vehicles]
        if scenario.topside.id:
            configs.append(scenario.topside_config())
        for cfg in configs:
            cfg = replace(cfg, comms=replace(cfg.comms, key_file=key_file))
            if overrides[cfg.id]:
                cfg = replace(cfg, devices=replace(cfg.devices, **overrides[cfg.id]))  # type: ignore[arg-type]
            if telemetry is not None and cfg.id in with_telemetry:
                cfg = telemetry.configure(cfg)
            self.vehicles[cfg.id] = build_vehicle(cfg, self.hal, self.buses[cfg.id], self.scheds[cfg.id], scenario.name)
        self.nodes: dict[int, VehicleNode] = {vid: veh.node for vid, veh in self.vehicles.items()
                                              if isinstance(veh.node, VehicleNode)}
        self.topside: TopsideNode | None = next((veh.node for veh in self.vehicles.values()
                                                 if isinstance(veh.node, TopsideNode)), None)
        self.order: list[Scheduler] = [ws, *self.scheds.values()]
        self.stopped_at_s: float | None = None  # set when the log failed and the run stopped

    def faults(self, kind: str, vehicle_id: int) -> Any:
        """For a twin's ``attach``: the scenario's fault settings of ``kind`` for one vehicle
        (``sim_backend/faults.py``); the kind counts as emulated."""
        self.faulted_kinds.add(kind)
        return self.sc.faults.for_vehicle(kind, vehicle_id)

    def _team_key_file(self) -> str:
        """The team's shared key for the simulated mission: deterministic from the scenario's
        name and seed (the same seed gives the same log), written as a real vehicle reads it."""
        path = Path(self._tmp.name) / "team.key"
        path.write_text(hashlib.sha256(f"cotrack team key: {self.sc.name}: {self.sc.seed}".encode()).hexdigest())
        path.chmod(0o600)
        return str(path)

    def close(self) -> None:
        """Close what drivers opened on the host (telemetry sockets, tlogs)."""
        for veh in self.vehicles.values():
            for driver in veh.drivers.values():
                close = getattr(driver, "close", None)
                if close is not None:
                    close()
        self.devices.close_host_devices()

    def run(self, progress: Callable[[float], None] | None = None, pacer: Pacer | None = None,
            until_s: float | None = None) -> None:
        """Step to the end of the scenario (or to ``until_s``; a later call goes on from there);
        ``pacer`` holds it to its pace (``--pace``: a real ground station watching), the lockstep
        itself is unchanged."""
        end = self.sc.duration_s if until_s is None else min(until_s, self.sc.duration_s)
        order = self.order
        clock = self.clock
        next_report = 60.0
        while True:
            t = cycle_time(order)
            if t > end + 1e-9:
                break
            if pacer is not None:
                pacer.wait_until(t)
            clock.set(t)
            run_cycle(order, t)
            if self.log is not None and not self.log.flush():
                self.stopped_at_s = t  # the disk is full (or failing): stop, the log ends whole
                break
            if progress is not None and t >= next_report:
                progress(t)
                next_report += 60.0


def run_scenario(scenario: Scenario, out_dir: Path | None, quiet: bool = True, comms: str = "modem",
                 fidelity: str = "bearing", nav: str = "topic", autopilot: str = "topic",
                 telemetry: TelemetryPlan | None = None, pace: float | None = None) -> RunResult:
    """Run one mission; with ``out_dir`` the log is written to ``out_dir/log.jsonl``.

    ``run_dir.OutputError`` (status 2) if the directory or the log cannot be set up. A log that
    fails during the run (a full disk) stops it cleanly: ``log_error`` and ``stopped_at_s`` say
    so, and the log ends on its last complete record. ``telemetry``: ground-station telemetry
    (its tlog, with ``out_dir``, in ``out_dir/telemetry.tlog``); ``pace``: at most that many times
    real time (``hal.linux.pacer.Pacer``)."""
    log_path = None
    if out_dir is not None:
        run_dir.prepare(out_dir)
        log = run_dir.open_log(out_dir)
        log_path = out_dir / LOG_NAME
    else:
        log = LogWriter(stream=io.StringIO())
    if telemetry is not None and out_dir is not None and not telemetry.tlog_path:
        telemetry = replace(telemetry, tlog_path=telemetry_tlog_path(out_dir))
    live = LiveMetrics(log)
    sim = Simulation(scenario, log, comms, fidelity, nav, autopilot, telemetry)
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

    try:
        sim.run(progress, Pacer(pace) if pace else None)
    finally:
        sim.close()
    wall = watch.elapsed_s()
    if not quiet and tty:
        print(file=sys.stderr)
    log.close()
    return RunResult(scenario, out_dir, log_path, wall, sim.world, sim.nodes, sim, log.error, sim.stopped_at_s, live)
