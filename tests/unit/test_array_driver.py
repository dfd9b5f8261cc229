"""The towed-array driver against the emulator, in lockstep through the in-memory HAL streams:
configure and start, true bearings, and every bad input of issue 3, each counted, logged and
survived (no exception, no stall). All times are sim seconds."""

from __future__ import annotations

import itertools
import math
import struct
import zlib
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.base import DriverState
from drivers.hydrophone_array.config import ArrayDriverConfig
from drivers.hydrophone_array.driver import ArrayDriver
from drivers.hydrophone_array.protocol import ArrayDatagram, SampleFormat, encode_datagram
from hal.hal import Hal
from hal.rng import RngFactory
from sim_backend.clock import SimClock
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, EmulatorConfig, Truth
from sim_backend.devices.hydrophone_array.signal import (
    ArrayFaults,
    pack_datagrams,
)
from sim_backend.devices.hydrophone_array.sim_setup import SimTcpLink, bind_host
from sim_backend.streams import DatagramNet, SimDevices
from vehicle import topics as T
from vehicle.acoustics.spectral import tone_gain_db
from vehicle.bus import Bus
from vehicle.config.vehicle_config import ArrayConfig
from vehicle.estimation.bearing_model import variance
from vehicle.scheduler import Scheduler

H_TRUE = math.radians(30.0)
HOST = ("10.0.1.1", 5601)
ARRAY = ("10.0.1.20", 5601)
T0_UTC = 1.2e9


class Rig:
    """Clock, world (emulator + compass) and vehicle (driver) schedulers, run like the sim runner."""

    def __init__(self, drv: ArrayDriverConfig | None = None, control: bool = True, range_m: float = 60.0,
                 emu_cfg: EmulatorConfig | None = None, data_uri: str = "sim://v1/array") -> None:
        self.clock = SimClock(T0_UTC)
        self.bus = Bus("v1", self.clock)
        self.world = Scheduler(Bus("world", self.clock), strict=True)
        self.sched = Scheduler(self.bus, strict=True)
        net = DatagramNet()
        host = bind_host(net, "sim://v1/array", HOST)
        self.inject = net.bind("sim://inject", ("10.0.1.99", 5601))
        cfg = emu_cfg or EmulatorConfig(tow_length_m=0.0)
        self.emu = ArrayEmulator(cfg, net.bind("sim://dev", ARRAY), self.clock,
                                 np.random.default_rng(7), lambda r: -10.0 - 20.0 * math.log10(r / 100.0),
                                 dest=None if control else HOST, streaming=not control)
        self.link = SimTcpLink("sim://v1/array-control", self.emu.control, (ARRAY[0], 5600))
        devices = SimDevices()
        devices.register_datagram("v1/array", host)
        devices.register_stream("v1/array-control", self.link)
        self.driver = ArrayDriver(Hal(self.clock, RngFactory(1), devices), self.bus, ArrayConfig(),
                                  drv or ArrayDriverConfig(), data_uri, "sim://v1/array-control" if control else "")
        self.sched.every(self.driver.poll_period_s, self.driver.poll, "driver")
        self.heading, self.yaw_rate, self.compass = 0.0, 0.0, True
        self.src = (-range_m * math.sin(H_TRUE), range_m * math.cos(H_TRUE))
        self.world.every(0.25, self._emulate, "emulator", phase_s=0.25)
        self.world.every(0.5, self._compass, "compass")
        self.bearings: list[T.Bearing] = []
        self.raw: list[T.RawBytes] = []
        self.sched.on(T.BEARING, self.bearings.append)
        self.sched.on(T.RAW, self.raw.append)

    def _emulate(self) -> None:
        t = self.clock.now_s()
        self.emu.observe(Truth(t, 0.0, 0.0, self.heading + self.yaw_rate * t, *self.src))
        self.emu.step(t)

    def _compass(self) -> None:
        t = self.clock.now_s()
        if self.compass:
            self.bus.publish(T.COMPASS, T.CompassReading(t, (self.heading + self.yaw_rate * t) % (2 * math.pi)))

    def run_until(self, t_end: float) -> None:
        order = (self.world, self.sched)
        while (t := min(s.next_deadline_s() for s in order)) <= t_end:
            self.clock.set(t)
            for s in order:
                s.run_due(t)

    def counter(self, key: str) -> int:
        return self.driver.sync_counters().get(key, 0)

    def send(self, raw: bytes) -> None:
        """``raw`` from the array's own address (the driver accepts data from nowhere else)."""
        self.emu.data.send(raw, HOST)


def _float_datagram(seq: int = 1, t_ns: int = int(T0_UTC * 1e9), channels: int = 8, samples: int = 32) -> bytes:
    iq = (np.random.default_rng(seq).standard_normal((samples, channels)) * 0.01).astype(np.complex64)
    return encode_datagram(ArrayDatagram(seq=seq, t_ns=t_ns, rate_hz=512, lo_hz=9872.0, iq=iq,
                                         sample_format=int(SampleFormat.FLOAT32)))


def _recrc(body: bytes) -> bytes:
    return body[:-4] + struct.pack(">I", zlib.crc32(body[:-4]))


def _patch(raw: bytes, offset: int, value: bytes, fix_crc: bool = True) -> bytes:
    out = raw[:offset] + value + raw[offset + len(value):]
    return _recrc(out) if fix_crc else out


GOOD = _float_datagram()
BAD_DATAGRAMS = {
    "truncated": GOOD[:30],
    "oversized": GOOD[:40] + bytes(70_000),
    "bad_magic": _patch(GOOD, 0, b"TWA2"),
    "bad_version": _patch(GOOD, 4, b"\x02"),
    "bad_format": _patch(GOOD, 7, b"\x03"),
    "length_mismatch": _recrc(GOOD[:-4] + bytes(8) + GOOD[-4:]),
    "crc": _patch(GOOD, 50, bytes([GOOD[50] ^ 1]), fix_crc=False),
    "nonfinite": _patch(GOOD, 40, struct.pack(">f", math.nan)),
    "nonfinite_inf": _patch(GOOD, 44, struct.pack(">f", math.inf)),
    "bad_field": _patch(GOOD, 20, bytes(4)),
}


def _within_3_sigma(b: T.Bearing, h_true: float = H_TRUE) -> bool:
    return abs(b.h_rad - h_true) <= 3.0 * math.sqrt(b.sigma_rad2)


# ----------------------------------------------------------------------------- the good path
def test_configures_starts_and_publishes_true_bearings() -> None:
    rig = Rig()
    rig.run_until(12.0)
    emu, drv = rig.emu, rig.driver
    assert drv.state is DriverState.RUN
    assert emu.dest == HOST and emu.streaming
    assert (emu.rate_hz, emu.lo_hz, emu.gain_db, emu.block) == (512, 10_000.0 - 128.0, 20.0, 128)
    assert drv.status is not None and drv.status.streaming and drv.status.pps_locked
    assert len(rig.bearings) >= 6
    for b in rig.bearings:
        assert _within_3_sigma(b) and b.freq_hz == pytest.approx(10_000.0, abs=20.0)
        assert b.array_heading_rad == 0.0 and not b.turning
        assert 11.0 - 8.0 < b.t_s < 12.0
    assert [b.t_s for b in rig.bearings] == sorted(b.t_s for b in rig.bearings)
    health = rig.bus.latest(T.HEALTH)
    assert health is not None and health.state == "run"
    keys = dict(health.counters)
    assert keys["datagrams_rx"] > 0 and "reasm_blocks" in keys and "pipe_bearings" in keys
    assert not any(k.startswith(("datagram_", "reply_")) for k in keys)


def test_sigma_and_snr_are_what_the_tracker_assumes() -> None:
    """The tracker computes sigma = sigma0 + kappa(K) g c(h) with g = 10^(-snr/10) and K =
    array.snapshots (math.md 2.4, 2.5a): the driver's K is the same, so the numbers agree."""
    rig = Rig()
    rig.run_until(10.0)
    assert rig.driver.pipeline.config.snapshots == ArrayConfig().snapshots
    model = ArrayConfig().noise_model()
    for b in rig.bearings:
        assert variance(model, b.h_rad, 10.0 ** (-b.snr_db / 10.0))[0] == pytest.approx(b.sigma_rad2, rel=0.01)


def test_float32_stream_and_data_only_mode() -> None:
    rig = Rig(control=False, emu_cfg=EmulatorConfig(tow_length_m=0.0, sample_format=SampleFormat.FLOAT32))
    rig.run_until(10.0)
    assert rig.driver.state is DriverState.RUN and rig.counter("control_connects") == 0
    assert len(rig.bearings) >= 4 and all(_within_3_sigma(b) for b in rig.bearings)


def test_turning_is_flagged_from_the_compass_history() -> None:
    rig = Rig()
    rig.yaw_rate = math.radians(6.0)
    rig.run_until(10.0)
    assert rig.bearings and all(b.turning for b in rig.bearings)
    slow = Rig()
    slow.yaw_rate = math.radians(1.0)
    slow.run_until(10.0)
    assert slow.bearings and not any(b.turning for b in slow.bearings)


def test_without_a_heading_no_bearing_is_published() -> None:
    rig = Rig()
    rig.compass = False
    rig.run_until(10.0)
    assert rig.bearings == [] and rig.counter("bearings_no_heading") >= 4


# ----------------------------------------------------------------------------- bad datagrams
@pytest.mark.parametrize("case", sorted(BAD_DATAGRAMS))
def test_bad_datagrams_are_counted_logged_and_skipped(case: str) -> None:
    rig = Rig()
    rig.run_until(6.0)
    before = len(rig.bearings)
    rig.send(BAD_DATAGRAMS[case])
    rig.run_until(6.3)
    reason = case.removesuffix("_inf")
    assert rig.counter(f"datagram_{reason}") == 1 and rig.counter("bad_datagrams") == 1
    logged = [r for r in rig.raw if r.direction == "rx" and r.t_s >= 6.0]
    assert logged and logged[-1].data_hex == BAD_DATAGRAMS[case][:256].hex()
    rig.run_until(10.0)
    assert len(rig.bearings) >= before + 3 and rig.driver.state is DriverState.RUN


@settings(max_examples=40, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.binary(max_size=300), st.sampled_from(sorted(BAD_DATAGRAMS.values()))), max_size=12))
def test_random_bytes_never_crash_the_driver(chunks: list[bytes]) -> None:
    rig = Rig()
    rig.run_until(2.0)
    for c in chunks:
        rig.send(c)
    rig.run_until(2.5)
    assert rig.counter("bad_datagrams") <= len(chunks)
    assert rig.driver.state in (DriverState.CONFIGURE, DriverState.RUN)


# ----------------------------------------------------------------------------- stream faults
def test_stream_faults_are_counted_and_bearings_continue() -> None:
    rig = Rig()
    rig.emu.with_faults(stream=ArrayFaults(dropout_prob=0.02, gap_prob=0.01, gap_datagrams=3, reorder_prob=0.05,
                                           duplicate_prob=0.05, crc_error_prob=0.03, garbage_prob=0.03,
                                           clock_jump_prob=0.01, clock_jump_ns=300_000_000))
    rig.run_until(90.0)
    for key in ("reasm_gaps", "reasm_duplicates", "reasm_reordered", "reasm_time_jumps", "datagram_crc",
                "window_resets"):
        assert rig.counter(key) > 0, key
    assert rig.counter("bad_datagrams") >= rig.emu.injector.counts["crc_errors"]
    assert rig.driver.state is DriverState.RUN and len(rig.bearings) >= 30
    assert np.mean([_within_3_sigma(b) for b in rig.bearings]) > 0.9


def _crafted_stream(channels: list[int], t_jump_at: int = -1, dup_at: int = -1, swap_at: int = -1) -> list[bytes]:
    out, t_ns = [], int(T0_UTC * 1e9)
    for i, c in enumerate(channels):
        if i == t_jump_at:
            t_ns += 250_000_000
        out.append(pack_datagrams(np.full((128, c), 0.01, np.complex64), rate_hz=512, lo_hz=9872.0, t0_ns=t_ns,
                                  first_seq=100 + i, samples_per_datagram=128)[0])
        t_ns += 250_000_000
    if dup_at >= 0:
        out.insert(dup_at, out[dup_at])
    if swap_at >= 0:
        out[swap_at], out[swap_at + 1] = out[swap_at + 1], out[swap_at]
    return out


def test_channel_count_change_duplicates_reordering_and_time_jumps_are_counted() -> None:
    rig = Rig(control=False)
    rig.emu.streaming = False
    for raw in _crafted_stream([8] * 6 + [7] * 3 + [8] * 6, t_jump_at=12, dup_at=2, swap_at=6):
        rig.send(raw)
    rig.run_until(1.0)
    assert rig.counter("reasm_channel_changes") == 2 and rig.counter("reasm_duplicates") == 1
    assert rig.counter("reasm_reordered") == 1 and rig.counter("reasm_time_jumps") == 1
    assert rig.counter("pipe_bad_blocks") == 3 * 4  # the 7-channel blocks never reach the beamformer
    assert rig.counter("window_resets") == 3 and rig.counter("bad_datagrams") == 0


def test_clipped_blocks_are_left_out() -> None:
    rig = Rig(drv=ArrayDriverConfig(gain_db=75.0), range_m=20.0)
    rig.run_until(10.0)
    assert rig.counter("reasm_clipped_blocks") > 0 and rig.counter("clipped_dropped") == rig.counter(
        "reasm_clipped_blocks")
    assert rig.bearings == []


def test_silence_gives_no_bearing_and_no_stall() -> None:
    rig = Rig()
    rig.emu.with_faults(silent=True)
    rig.run_until(10.0)
    assert rig.bearings == [] and rig.counter("pipe_silent") >= 4 and rig.driver.state is DriverState.RUN
    rig.emu.with_faults(silent=False)
    rig.run_until(20.0)
    assert len(rig.bearings) >= 4


# ----------------------------------------------------------------------------- control link
def test_a_dropped_control_connection_is_reopened() -> None:
    rig = Rig()
    rig.run_until(8.0)
    rig.emu.control.drop()
    rig.run_until(8.3)
    assert rig.driver.state is DriverState.RECOVER and rig.counter("control_dropped") == 1
    n = len(rig.bearings)
    rig.run_until(16.0)
    assert rig.driver.state is DriverState.RUN and rig.counter("control_connects") == 2
    assert rig.link.connections == 2 and len(rig.bearings) >= n + 6  # data never stopped


def test_err_answers_back_off_in_sim_seconds_then_recover() -> None:
    rig = Rig()
    rig.emu.with_faults(control_err_prob=1.0)
    states: list[tuple[float, str]] = []
    rig.sched.on(T.HEALTH, lambda h: states.append((h.t_s, h.state)))
    rig.run_until(20.0)
    assert rig.counter("control_err") >= 4 and rig.counter("err_busy") == rig.counter("control_err")
    retries = [t for t, s in states if s == "connect"]
    gaps = np.diff(retries)
    assert len(retries) >= 4 and all(b > a for a, b in itertools.pairwise(gaps))  # 1, 2, 4, 8 s ...
    assert rig.bearings == [] and rig.emu.dest is None
    rig.emu.with_faults(control_err_prob=0.0)
    rig.run_until(60.0)
    assert rig.driver.state is DriverState.RUN and rig.bearings


def test_a_stopped_array_goes_stale_and_is_restarted() -> None:
    rig = Rig()
    rig.run_until(8.0)
    rig.emu.streaming = False
    rig.run_until(11.5)
    assert rig.driver.state is DriverState.STALE and rig.counter("stale") == 1
    rig.run_until(20.0)
    assert rig.driver.state is DriverState.RUN and rig.counter("stale_restarts") >= 1
    assert rig.bearings[-1].t_s > 15.0


def test_an_array_reboot_is_survived() -> None:
    rig = Rig()
    rig.run_until(8.0)
    rig.emu.reboot()
    rig.run_until(25.0)
    assert rig.driver.state is DriverState.RUN and rig.counter("reasm_seq_restarts") >= 1
    assert rig.counter("control_connects") == 2 and rig.bearings[-1].t_s > 20.0


def test_garbage_replies_and_unsolicited_lines_are_counted() -> None:
    rig = Rig()
    rig.run_until(8.0)
    assert rig.emu.control.stream is not None
    rig.emu.control.stream.write(b"\x00\xffnot a reply\n" + b"OK surprise\n" + b"x" * 2000 + b"\n")
    rig.run_until(10.0)
    assert rig.counter("reply_bad_line") == 2 and rig.counter("unsolicited_replies") == 1
    assert rig.driver.state is DriverState.RUN


def test_a_device_that_cannot_be_opened_is_retried_without_crashing() -> None:
    rig = Rig(data_uri="sim://v1/nothing")
    rig.run_until(40.0)
    assert rig.driver.state is DriverState.RECOVER and rig.counter("open_failed") >= 4
    assert rig.counter("open_failed") <= 8  # backed off, not once per poll


def test_driver_config_reaches_the_array() -> None:
    drv = replace(ArrayDriverConfig(), rate_hz=1024, block_samples=64, datagram_samples=256, gain_db=10.0)
    rig = Rig(drv=drv)
    rig.run_until(10.0)
    assert (rig.emu.rate_hz, rig.emu.block, rig.emu.gain_db, rig.emu.lo_hz) == (1024, 256, 10.0, 10_000.0 - 256.0)
    assert rig.bearings and all(_within_3_sigma(b) for b in rig.bearings)


# ----------------------------------------------------------------------------- against the emulator's model
def test_measured_snr_is_the_snr_law_plus_the_fft_gain() -> None:
    rig = Rig()
    rig.run_until(10.0)
    # per element per snapshot of 32 samples: the rectangular gain, since the half-step
    # snapshots give back what the Hann window discards (pipeline docstring)
    expected = -10.0 - 20.0 * math.log10(60.0 / 100.0) + tone_gain_db(32, "rect")
    assert np.mean([b.snr_db for b in rig.bearings]) == pytest.approx(expected, abs=1.0)


def test_a_band_limited_noise_source_gives_true_bearings() -> None:
    rig = Rig(emu_cfg=EmulatorConfig(tow_length_m=0.0, source="noise", source_bandwidth_hz=10.0))
    rig.run_until(12.0)
    assert len(rig.bearings) >= 5 and all(_within_3_sigma(b) for b in rig.bearings)

