"""``cotrack sim --comms modem``: one emulated Micro-Modem per vehicle, in lockstep (issue 4).

``attach(sim)`` runs before the vehicles are built (``sim_backend/runner.py``). It builds the
shared :class:`~.channel.AcousticChannel` over the world's true vehicle positions, one
:class:`~.emulator.MicromodemEmulator` per vehicle with a virtual serial cable
(``sim_backend.streams.pipe``) registered as ``sim://v<id>/modem``, and a world poll on a grid of
``STEP_S`` sim seconds that steps the emulators and the channel at the ticks where something is
due: a host's bytes arrived, an emulator's timer or the channel's next arrival
(:meth:`ModemNetwork.next_due_s`); a tick with nothing due is skipped (the same log as stepping
every tick: ``vehicle/scheduler.py``). Each vehicle's driver
(``drivers/micromodem/driver.py``) opens that URI exactly as it would open a serial port.

Every vehicle's link authenticates its packets (a 12-byte tag, 32 bytes on the wire:
:mod:`vehicle.comms.auth`) with the per-run team key file the runner writes and every
vehicle's config names (``sim_backend/runner.py``), and synchronous TOAs give OWTT ranges
(:mod:`vehicle.comms.ranging`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Any

from drivers.micromodem.config import ModemDriverConfig
from drivers.micromodem.driver import MicromodemDriver
from hal.clock import Clock
from hal.hal import Hal
from hal.rng import RngFactory
from hal.streams import notify_on_input
from sim_backend.clock import SimClock
from sim_backend.devices.micromodem.channel import AcousticChannel
from sim_backend.devices.micromodem.emulator import EmulatorSettings, MicromodemEmulator, ModemFaults
from sim_backend.scenario import CommsSpec
from sim_backend.streams import MemoryByteStream, SimDevices, pipe
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.scheduler import Scheduler

STEP_S = 0.05
UTC_ROUNDING_S = 1e-6  # > the rounding of UTC seconds near 1.2e9 (2.4e-7)
ATTACHMENT = "micromodem"


class ModemNetwork:
    """The channel and its emulators, stepped together: every emulator to ``now`` (host input,
    timers, transmissions that start), then the channel's deliveries, then the output."""

    def __init__(self, clock: Clock, channel: AcousticChannel, emulators: dict[int, MicromodemEmulator]) -> None:
        self.clock = clock
        self.channel = channel
        self.emulators = emulators
        self.host_ends: dict[int, MemoryByteStream] = {}
        self.wake: Callable[[], None] | None = None  # the world poll's wake: a host wrote to a modem

    def next_due_s(self) -> float:
        """Mission time of the earliest emulator timer or channel event (UTC inside), a little early
        (the UTC to mission time difference is rounded at UTC's precision)."""
        due = self.channel.next_event_s()
        for emu in self.emulators.values():
            due = min(due, emu.next_due_s())
        if due == math.inf:
            return due
        return due - (self.clock.utc_s() - self.clock.now_s()) - UTC_ROUNDING_S

    def step(self) -> None:
        t = self.clock.utc_s()
        emus = self.emulators.values()
        for emu in emus:
            emu.step(t)
        self.channel.deliver(t)
        for emu in emus:
            emu.flush()

    def _host_wrote(self) -> None:
        if self.wake is not None:
            self.wake()

    def replug(self, node: int, uri: str) -> tuple[MemoryByteStream, MemoryByteStream]:
        """A new serial cable for ``node`` (after an unplug test): returns (host end, modem end)."""
        host, modem = pipe(uri, f"emulator://{node}/modem")
        notify_on_input(modem, self._host_wrote)
        self.emulators[node].attach(modem)
        self.host_ends[node] = host
        return host, modem


def build_network(clock: Clock, rngs: RngFactory, comms: CommsSpec,
                  positions: Mapping[int, Callable[[], tuple[float, float]]], settings: EmulatorSettings | None = None,
                  faults: dict[int, ModemFaults] | None = None, uri: str = "sim://v{id}/modem",
                  nvram: dict[str, str] | None = None) -> ModemNetwork:
    """A channel over ``positions`` (node -> () -> (north_m, east_m)) and one emulator per node,
    each on a pipe whose host end is ``network.host_ends[node]`` (URI from ``uri``)."""
    channel = AcousticChannel(comms, rngs.stream("world.modem.channel"), lambda node: positions[node]())
    net = ModemNetwork(clock, channel, {})
    for node in sorted(positions):
        emu = MicromodemEmulator(node, clock, channel, rngs.stream(f"world.modem.v{node}"), None, settings,
                                 (faults or {}).get(node), nvram)
        net.emulators[node] = emu
        net.replug(node, uri.format(id=node))
    return net


def attach(sim: Any) -> dict[int, dict[str, str]]:
    """Emulated modems for ``sim`` (a ``sim_backend.runner.Simulation``); returns the device URIs."""
    bodies = {b.spec.id: b for b in sim.world.comms_nodes}  # the AUVs and the topside node

    def position(vid: int) -> Callable[[], tuple[float, float]]:
        body = bodies[vid]
        return lambda: (body.state[0], body.state[1])

    airtimes = (sim.sc.comms.airtime_s, *EmulatorSettings().data_airtime_s[1:])
    net = build_network(sim.clock, sim.hal.rng, sim.sc.comms, {vid: position(vid) for vid in bodies},
                        EmulatorSettings(data_airtime_s=airtimes))
    for vid, host in net.host_ends.items():
        sim.devices.register_stream(f"v{vid}/modem", host)
    sim.attachments[ATTACHMENT] = net
    net.wake = sim.world_sched.poll(STEP_S, net.step, "micromodem", due=net.next_due_s).wake
    return {vid: {"modem": f"sim://v{vid}/modem"} for vid in bodies}


class ModemRig:
    """Emulated modems on one channel, each with our driver on its own bus, stepped in lockstep
    outside a whole mission: for the driver's unit and contract tests and for benches.
    ``positions`` (node -> (north_m, east_m)) may be changed between runs to move a modem."""

    def __init__(self, positions: dict[int, tuple[float, float]], comms: CommsSpec | None = None,
                 settings: EmulatorSettings | None = None, faults: dict[int, ModemFaults] | None = None,
                 seed: int = 1, start_utc_s: float = 1216130400.0, driver_settings: ModemDriverConfig | None = None,
                 with_drivers: bool = True) -> None:
        self.clock = SimClock(start_utc_s)
        rngs = RngFactory(seed)
        self.devices = SimDevices()
        self.hal = Hal(self.clock, rngs, self.devices)
        self.positions = dict(positions)
        pos = {n: functools.partial(self.positions.__getitem__, n) for n in self.positions}
        self.net = build_network(self.clock, rngs, comms or CommsSpec(loss=0.0), pos, settings, faults)
        for node, host in self.net.host_ends.items():
            self.devices.register_stream(f"v{node}/modem", host)
        world = Scheduler(Bus("world", self.clock), strict=True)
        world.every(STEP_S, self.net.step, "micromodem")
        self.order = [world]
        self.buses: dict[int, Bus] = {}
        self.drivers: dict[int, MicromodemDriver] = {}
        for node in self.positions if with_drivers else ():
            bus = self.buses[node] = Bus(f"v{node}", self.clock)
            sched = Scheduler(bus, strict=True)
            drv = self.drivers[node] = MicromodemDriver(bus, self.hal, f"sim://v{node}/modem", node, driver_settings)
            sched.every(drv.poll_period_s, drv.safe_poll, f"driver.v{node}")
            self.order.append(sched)

    def add_scheduler(self, sched: Scheduler) -> None:
        self.order.append(sched)

    def run(self, seconds: float) -> None:
        self.run_until(lambda: False, seconds)

    def run_until(self, done: Callable[[], bool], max_s: float) -> bool:
        """Step until ``done()`` or ``max_s`` more sim seconds; returns ``done()``."""
        end = self.clock.now_s() + max_s
        while not done():
            t = min(s.next_deadline_s() for s in self.order)
            if t > end:
                return done()
            self.clock.set(t)
            for s in self.order:
                s.run_due(t)
        return True

    def send(self, node: int, payload: bytes, dest: int = 0) -> None:
        self.buses[node].publish(T.MODEM_TX, T.ModemFrame(self.clock.now_s(), node, dest, payload.hex()))

    def unplug(self, node: int) -> None:
        """Pull the serial cable: the driver's next read raises ``DeviceError``."""
        self.net.host_ends[node].close()
        self.net.emulators[node].attach(None)

    def replug(self, node: int) -> None:
        host, _modem = self.net.replug(node, f"sim://v{node}/modem")
        self.devices.register_stream(f"v{node}/modem", host)
