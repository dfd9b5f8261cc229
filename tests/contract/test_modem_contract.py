"""One contract suite for the Micro-Modem driver (design.md, Tests; issue 4), run against the
emulator through a sim pipe and, when ``COTRACK_MODEM_URI`` names a real modem (e.g.
``serial:///dev/ttyUSB0?baud=19200``), against the hardware (marked ``hardware``, skipped
otherwise). ``COTRACK_MODEM_ID`` (default 1) is the address to give it; ``COTRACK_MODEM_PEER``
an address to transmit to and ping (the ping test is skipped without one).

Durations are in the driver's clock: sim seconds against the emulator, where they cost nothing,
host seconds on hardware (a rate-0 cycle takes about 6 s there).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest

from drivers.base import DriverState
from drivers.micromodem import protocol as p
from drivers.micromodem.driver import MicromodemDriver
from sim_backend.devices.micromodem.sim_setup import ModemRig
from vehicle import topics as T
from vehicle.bus import Bus

RANGE_M = 300.0


@dataclass
class Bench:
    driver: MicromodemDriver
    bus: Bus
    peer: int | None
    run_until: Callable[[Callable[[], bool], float], bool]
    expect_range_m: float | None = None

    def counters(self) -> dict[str, int]:
        return dict(self.driver.counters)


def _emulator() -> Iterator[Bench]:
    rig = ModemRig({1: (0.0, 0.0), 2: (0.0, RANGE_M)})
    yield Bench(rig.drivers[1], rig.buses[1], 2, rig.run_until, RANGE_M)


def _hardware() -> Iterator[Bench]:
    uri = os.environ.get("COTRACK_MODEM_URI")
    if not uri:
        pytest.skip("no modem: set COTRACK_MODEM_URI=serial:///dev/ttyUSB0?baud=19200 to run on hardware")
    from hal.hal import Hal
    from hal.linux.clock import MonotonicClock
    from hal.linux.devices import LinuxDevices
    from hal.linux.loop import run_loop
    from hal.rng import RngFactory
    from vehicle.scheduler import Scheduler

    clock = MonotonicClock()
    bus = Bus("hw", clock)
    sched = Scheduler(bus, strict=True)
    driver = MicromodemDriver(bus, Hal(clock, RngFactory(0), LinuxDevices()), uri,
                              int(os.environ.get("COTRACK_MODEM_ID", "1")))
    sched.every(driver.poll_period_s, driver.poll, "driver.modem")

    def run_until(done: Callable[[], bool], max_s: float) -> bool:
        end = clock.now_s() + max_s
        run_loop(sched, clock, [], lambda: done() or clock.now_s() > end, max_wait_s=0.05)
        return done()

    peer = os.environ.get("COTRACK_MODEM_PEER")
    try:
        yield Bench(driver, bus, int(peer) if peer else None, run_until)
    finally:
        if driver.stream is not None:
            driver.stream.close()


@pytest.fixture(params=["emulator", pytest.param("hardware", marks=pytest.mark.hardware)])
def bench(request: pytest.FixtureRequest) -> Iterator[Bench]:
    yield from (_emulator() if request.param == "emulator" else _hardware())


def _configured(b: Bench) -> None:
    assert b.run_until(lambda: b.driver.state is DriverState.RUN, 30.0), b.counters()


def test_configures_the_modem_and_reports_health(bench: Bench) -> None:
    _configured(bench)
    c = bench.counters()
    assert bench.driver.reported_src is not None
    assert not any(k.startswith("give_up_") for k in c), c
    bench.run_until(lambda: False, 1.0)
    health = bench.bus.latest(T.HEALTH)
    assert health is not None and health.component == "modem" and health.state == "run"


def test_every_byte_in_and_out_is_on_the_raw_topic(bench: Bench) -> None:
    _configured(bench)
    raw = bench.bus.drain(T.RAW)
    tx = b"".join(bytes.fromhex(m.data_hex) for m in raw if m.direction == "tx")
    rx = b"".join(bytes.fromhex(m.data_hex) for m in raw if m.direction == "rx")
    assert b"$CCCFQ,SRC*" in tx and b"$CCCFG,SNV,1*" in tx and b"$CCCLK," in tx
    assert b"$CACFG,SNV,1*" in rx
    assert all(p.parse_sentence(line) for line in tx.split(b"\r\n") if line)  # what we write is valid


def test_transmits_one_frame(bench: Bench) -> None:
    _configured(bench)
    dest = bench.peer or 0
    bench.bus.publish(T.MODEM_TX, T.ModemFrame(bench.bus.clock.now_s(), bench.driver.address, dest, "c0ffee" * 8))
    assert bench.run_until(lambda: bench.driver.counters["tx_ok"] == 1, 30.0), bench.counters()
    assert bench.driver.counters["tx_give_up"] == 0


def test_survives_a_command_the_modem_rejects(bench: Bench) -> None:
    """A line with a bad checksum (what the modem answers is [U], micromodem.md §1): the driver
    stays up and the next exchange still works."""
    _configured(bench)
    stream = bench.driver.stream
    assert stream is not None
    stream.write(b"$CCCFQ,SRC*00\r\n$CCXYZ,1*00\r\n")
    bench.run_until(lambda: False, 3.0)
    assert bench.driver.state is DriverState.RUN
    bench.driver.ping(bench.peer or 31)  # any exchange: the echo comes back even without a peer
    assert bench.run_until(lambda: bench.driver.counters["ping_ok"] + bench.driver.counters["give_up_ping"] > 0,
                           30.0)


def test_two_way_ping_to_the_peer(bench: Bench) -> None:
    if bench.peer is None:
        pytest.skip("no peer modem: set COTRACK_MODEM_PEER")
    _configured(bench)
    bench.driver.ping(bench.peer)
    assert bench.run_until(lambda: bench.driver.counters["ping_ok"] == 1, 30.0), bench.counters()
    (rng,) = bench.bus.drain(T.RANGE)
    assert rng.method == "twoway" and rng.vehicle_id == bench.peer and rng.range_m > 0.0
    if bench.expect_range_m is not None:
        assert rng.range_m == pytest.approx(bench.expect_range_m, abs=1.0)
