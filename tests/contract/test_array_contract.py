"""One conformance suite for a TWA1 towed array (PROTOCOL.md), run against the emulator in
lockstep and, when ``COTRACK_ARRAY_URI`` is set, against a real array (design.md, Tests).

Hardware run, e.g. ``COTRACK_ARRAY_URI=tcp://192.168.2.20:5600 COTRACK_ARRAY_HOST=192.168.2.1
pytest tests/contract -m hardware``: ``COTRACK_ARRAY_URI`` is the control channel,
``COTRACK_ARRAY_DATA`` the local data endpoint (default ``udp://0.0.0.0:5601``) and
``COTRACK_ARRAY_HOST`` the address the array can reach this host at (for ``SET DEST``).
Emulator waits are in sim seconds; the hardware target's waits are bounded host-time guards.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterator
from typing import Protocol

import numpy as np
import pytest

from drivers.base import DriverState
from drivers.hydrophone_array import control as C
from drivers.hydrophone_array.config import ArrayDriverConfig
from drivers.hydrophone_array.driver import ArrayDriver
from drivers.hydrophone_array.protocol import decode_datagram
from hal.hal import DeviceOpener, Hal
from hal.rng import RngFactory
from hal.streams import ByteStream, Datagram
from sim_backend.clock import SimClock
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, EmulatorConfig, Truth
from sim_backend.devices.hydrophone_array.sim_setup import SimTcpLink, bind_host
from sim_backend.streams import DatagramNet, SimDevices
from vehicle.bus import Bus
from vehicle.config.vehicle_config import ArrayConfig

ARRAY_URI = os.environ.get("COTRACK_ARRAY_URI", "")
SETTINGS = {"lo_hz": 9872.0, "rate_hz": 512, "gain_db": 20.0, "block": 128}


class Target(Protocol):
    host: tuple[str, int]
    devices: DeviceOpener
    data_uri: str
    control_uri: str

    def command(self, line: str) -> bytes: ...

    def collect(self, duration_s: float) -> list[bytes]: ...

    def run_driver(self, driver: ArrayDriver, duration_s: float) -> None: ...


class EmulatorTarget:
    """The emulator behind the in-memory HAL, stepped in lockstep (0.25 s sim steps)."""

    def __init__(self) -> None:
        self.clock = SimClock(1.2e9)
        net = DatagramNet()
        self.host = ("10.0.1.1", 5601)
        self._rx: Datagram = bind_host(net, "sim://v1/array", self.host)
        self.emu = ArrayEmulator(EmulatorConfig(tow_length_m=0.0), net.bind("sim://dev", ("10.0.1.20", 5601)),
                                 self.clock, np.random.default_rng(3), lambda r: -10.0 - 20.0 * math.log10(r / 100))
        self._ctl: ByteStream = SimTcpLink("sim://v1/array-control", self.emu.control)
        devices = SimDevices()
        devices.register_datagram("v1/array", self._rx)
        devices.register_stream("v1/array-control", SimTcpLink("sim://v1/array-control", self.emu.control))
        self.devices: DeviceOpener = devices
        self.data_uri, self.control_uri = "sim://v1/array", "sim://v1/array-control"
        self._buf = C.LineBuffer()

    def _advance(self, dt: float) -> None:
        t = self.clock.now_s() + dt
        self.clock.set(t)
        self.emu.observe(Truth(t, 0.0, 0.0, 0.0, 30.0, 50.0))
        self.emu.step(t)

    def command(self, line: str) -> bytes:
        self._ctl.write(line.encode("ascii") + b"\n")
        for _ in range(8):
            self._advance(0.0)
            lines = self._buf.feed(self._ctl.read(65536))
            if lines:
                return lines[0]
        raise AssertionError(f"no reply to {line!r}")

    def collect(self, duration_s: float) -> list[bytes]:
        out: list[bytes] = []
        for _ in range(round(duration_s / 0.25)):
            self._advance(0.25)
            while (got := self._rx.recv()) is not None:
                out.append(got[0])
        return out

    def run_driver(self, driver: ArrayDriver, duration_s: float) -> None:
        for _ in range(round(duration_s / 0.05)):
            self._advance(0.05)
            driver.poll()


class HardwareTarget:
    """A real array on the network; waits are bounded by host time (hal.linux)."""

    def __init__(self) -> None:
        from hal.linux.clock import MonotonicClock
        from hal.linux.devices import LinuxDevices

        self.clock = MonotonicClock()
        self.devices: DeviceOpener = LinuxDevices()
        self.control_uri = ARRAY_URI
        self.data_uri = os.environ.get("COTRACK_ARRAY_DATA", "udp://0.0.0.0:5601")
        port = int(self.data_uri.rsplit(":", 1)[1])
        self.host = (os.environ.get("COTRACK_ARRAY_HOST", "127.0.0.1"), port)
        self._ctl = self.devices.open_stream(self.control_uri)
        self._rx = self.devices.open_datagram(self.data_uri)
        self._buf = C.LineBuffer()

    def _until(self, duration_s: float) -> Iterator[None]:
        end = self.clock.now_s() + duration_s
        while self.clock.now_s() < end:
            yield
            self.clock.sleep(0.005)

    def command(self, line: str) -> bytes:
        self._ctl.write(line.encode("ascii") + b"\n")
        for _ in self._until(3.0):
            lines = self._buf.feed(self._ctl.read(65536))
            if lines:
                return lines[0]
        raise AssertionError(f"no reply to {line!r} within 3 s")

    def collect(self, duration_s: float) -> list[bytes]:
        out: list[bytes] = []
        for _ in self._until(duration_s):
            while (got := self._rx.recv()) is not None:
                out.append(got[0])
        return out

    def run_driver(self, driver: ArrayDriver, duration_s: float) -> None:
        self._ctl.close()
        self._rx.close()
        for _ in self._until(duration_s):
            driver.poll()

    def close(self) -> None:
        self._ctl.close()
        self._rx.close()


@pytest.fixture(params=["emulator", pytest.param("hardware", marks=pytest.mark.hardware)])
def target(request: pytest.FixtureRequest) -> Iterator[Target]:
    if request.param == "emulator":
        yield EmulatorTarget()
        return
    if not ARRAY_URI:
        pytest.skip("set COTRACK_ARRAY_URI=tcp://HOST:PORT to run the suite against a real array")
    hw = HardwareTarget()
    yield hw
    hw.close()


def _ok(reply: bytes) -> C.OkReply:
    r = C.decode_reply(reply)
    assert isinstance(r, C.OkReply), reply
    return r


def _configure(t: Target) -> None:
    for line in (f"SET LO {SETTINGS['lo_hz']:g}", f"SET RATE {SETTINGS['rate_hz']}",
                 f"SET GAIN {SETTINGS['gain_db']:g}", f"SET BLOCK {SETTINGS['block']}",
                 f"SET DEST {t.host[0]} {t.host[1]}"):
        _ok(t.command(line))


def test_ping_answers_pong(target: Target) -> None:
    assert _ok(target.command("PING")).text == "PONG"


def test_status_reports_every_key(target: Target) -> None:
    st = C.decode_status(target.command("STATUS"))
    assert st.rate_hz >= 1 and st.block >= 1 and math.isfinite(st.lo_hz) and 0 <= st.seq < 1 << 32


def test_settings_are_taken_and_reported(target: Target) -> None:
    _configure(target)
    st = C.decode_status(target.command("STATUS"))
    assert (st.lo_hz, st.rate_hz, st.gain_db, st.block) == tuple(SETTINGS.values())


@pytest.mark.parametrize("line", ["FOO", "SET RATE abc", "SET BLOCK 0", "SET DEST host", "set rate 512"])
def test_bad_commands_answer_err_and_the_link_stays_up(target: Target, line: str) -> None:
    assert isinstance(C.decode_reply(target.command(line)), C.ErrReply)
    assert _ok(target.command("PING")).text == "PONG"


def test_the_stream_is_valid_twa1(target: Target) -> None:
    _configure(target)
    _ok(target.command("START"))
    raw = target.collect(3.0)
    _ok(target.command("STOP"))
    assert len(raw) >= 6
    ds = [decode_datagram(r) for r in raw]
    for d in ds:
        assert (d.channels, d.samples, d.rate_hz, d.lo_hz, d.gain_cdb) == (8, 128, 512, 9872.0, 2000)
        assert d.full_scale_upa > 0
    for a, b in itertools.pairwise(ds):
        assert b.seq == (a.seq + 1) % (1 << 32)
        if a.pps_locked and b.pps_locked:
            assert abs(b.t_ns - a.t_ns - 128 * 1_000_000_000 // 512) <= 1


def test_stop_stops_the_stream(target: Target) -> None:
    _configure(target)
    _ok(target.command("START"))
    assert target.collect(1.0)
    _ok(target.command("STOP"))
    target.collect(0.5)
    assert target.collect(1.0) == []
    assert not C.decode_status(target.command("STATUS")).streaming


def test_the_driver_configures_it_and_receives_data(target: Target) -> None:
    from hal.linux.clock import MonotonicClock

    clock = MonotonicClock() if isinstance(target, HardwareTarget) else target.clock  # type: ignore[attr-defined]
    drv = ArrayDriverConfig(dest_host=target.host[0])
    driver = ArrayDriver(Hal(clock, RngFactory(1), target.devices), Bus("v1", clock), ArrayConfig(), drv,
                         target.data_uri, target.control_uri)
    target.run_driver(driver, 4.0)
    driver.sync_counters()
    assert driver.state is DriverState.RUN and driver.counters["datagrams_rx"] > 0
    assert driver.counters["bad_datagrams"] == 0 and driver.status is not None and driver.status.rate_hz == 512
    driver.close()
