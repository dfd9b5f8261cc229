"""The towed-array emulator's physics on its own (no driver): element phases from the
spherical delays, the Doppler shift, the tow's tractrix. The driver's view of the same model
(SNR, band-limited sources) is in test_array_driver.py."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from drivers.hydrophone_array.protocol import ArrayDatagram, SampleFormat, decode_datagram
from hal.streams import Datagram
from sim_backend.clock import SimClock
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, EmulatorConfig, TowModel, Truth
from sim_backend.devices.hydrophone_array.signal import ArrayGeometry, spherical_delays_s
from sim_backend.streams import DatagramNet

HOST = ("10.0.1.1", 5601)
T0_UTC = 1.2e9


def _one_datagram(emu: ArrayEmulator, sink: Datagram, t: float) -> ArrayDatagram:
    emu.step(t)
    got = sink.recv()
    assert got is not None
    return decode_datagram(got[0])


def _quiet_emulator(**cfg: Any) -> tuple[ArrayEmulator, Datagram, SimClock]:
    clock = SimClock(T0_UTC)
    net = DatagramNet()
    sink = net.bind("sim://sink", HOST)
    base = EmulatorConfig(tow_length_m=0.0, noise_rms_fs=1e-3, sample_format=SampleFormat.FLOAT32, gain_db=0.0)
    emu = ArrayEmulator(replace(base, **cfg), net.bind("sim://dev", ("10.0.1.20", 5601)), clock,
                        np.random.default_rng(5), lambda r: 80.0, dest=HOST, streaming=True)
    return emu, sink, clock


def test_element_phases_follow_the_spherical_delays_at_the_acoustic_frequency() -> None:
    emu, sink, _ = _quiet_emulator()
    src = (12.0, 25.0)
    emu.observe(Truth(0.0, 0.0, 0.0, 0.4, *src))
    d = _one_datagram(emu, sink, 0.25)
    tau = spherical_delays_s(src, (0.0, 0.0), 0.4, ArrayGeometry())
    measured = np.angle(d.iq[0] * np.conj(d.iq[0, 0]))
    expected = np.angle(np.exp(-2j * np.pi * 10_000.0 * tau))
    assert np.allclose(np.angle(np.exp(1j * (measured - expected))), 0.0, atol=1e-3)


def test_doppler_shifts_the_tone_by_f0_v_over_c() -> None:
    emu, sink, clock = _quiet_emulator()
    v = 1.5
    for t in np.arange(0.0, 2.01, 0.25):
        clock.set(float(t))
        emu.observe(Truth(float(t), v * float(t), 0.0, 0.0, 200.0, 0.0))  # closing on the source
        emu.step(float(t))
    iq = [decode_datagram(g[0]).iq for g in iter(sink.recv, None)][-1]
    f_bb = np.mean(np.diff(np.unwrap(np.angle(iq[:, 0])))) * 512 / (2 * np.pi)
    assert f_bb == pytest.approx(128.0 + 10_000.0 * v / 1480.0, abs=0.02)


def test_the_tow_follows_a_tractrix_and_stays_taut() -> None:
    tow = TowModel(5.0)
    n = e = 0.0
    psi = 0.0
    for k in range(400):
        psi = 0.0 if k < 100 else min(math.pi / 2, psi + math.radians(3.0) * 0.25)
        n, e = n + 0.375 * math.cos(psi), e + 0.375 * math.sin(psi)
        fn, fe, axis = tow.update(n, e, psi)
        assert math.hypot(n - fn, e - fe) == pytest.approx(5.0)
        if k == 99:
            assert (fn, fe, axis) == pytest.approx((n - 5.0, e, 0.0))
        if 100 < k < 130:
            assert 0.0 < axis < psi  # the array lags the vehicle through the turn
    assert axis == pytest.approx(math.pi / 2, abs=1e-3)
