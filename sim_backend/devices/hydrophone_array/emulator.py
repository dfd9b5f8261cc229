"""The towed-array emulator: exactly the TWA1 datagrams (``PROTOCOL.md``) the real array
would send, from world truth, and its TCP control protocol (design.md, Devices).

Model (math.md 2.3, 7.1), per datagram of S samples, vectorized with numpy:

* **Towed geometry.** The array's front element hangs on a tow cable of ``tow_length_m``
  behind the vehicle and follows it as a tractrix (pulled straight toward the tow point,
  the cable always taut); the array axis points along the tow direction, from the front
  element to the vehicle. Element m sits ``m d`` behind the front element (PROTOCOL.md).
* **Propagation.** Element m receives the tone at ``f0`` with the exact (spherical) delay
  ``r_m(t) / c``, ``r_m`` the range from the source, linear in time within a datagram
  between the geometries at its first and last sample. After mixing,
  ``x_m(t) = A exp(j (phi0 + 2 pi (f0 - LO) t - 2 pi f0 r_m(t) / c))``: element delays,
  the acoustic-frequency phase of math.md 7.1 and the Doppler shift all follow. The
  ``noise`` source (band-limited Gaussian, ``source_bandwidth_hz``) is delayed per bin
  instead (``signal.synthesize``).
* **Level.** Spherical spreading and absorption come from the world's true SNR law
  ``snr_law(r)`` (``NoiseModel.snr_db``, math.md 2.3), read as the per-element SNR in the
  reference band ``reference_band_hz`` (the decimated complex band of math.md 7.4). The
  ambient noise is white with RMS ``noise_rms_fs`` (fraction of full scale at 0 dB gain) in
  that band, so at rate R its RMS is ``noise_rms_fs sqrt(R / B_ref)``: per-sample SNR =
  ``snr_law(r) + 10 log10(B_ref / R)``, and the SNR of an FFT bin grows with the block length.
* **Digitization.** Analog gain (signal and noise), int16 quantization with clipping
  (the flag set by the encoder), full-scale pressure ``full_scale_upa / gain``.
* **Time.** Sample n of a stream started on a PPS edge ``t0`` is stamped
  ``t0 + round(n 1e9 / rate)`` ns of UTC (``Clock.utc_s``); the PPS flag is set while locked.
* **Faults** (``EmulatorFaults``, applied by ``FaultInjector``; both in :mod:`.faults`): the
  stream faults of ``signal.ArrayFaults`` (dropout, gaps, reordering, duplicates, CRC errors,
  garbage, stuck channel, clock jumps) applied datagram by datagram, ``ERR`` answers and
  dropped control connections, a muted (silent) front end, lost PPS lock; ``reboot()``
  restarts the array.

``step(t)`` runs in lockstep: it answers the control lines waiting and sends every datagram
whose last sample is due by ``t`` through a HAL ``Datagram`` endpoint.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from drivers.hydrophone_array import control as C
from drivers.hydrophone_array.protocol import (
    MAX_DATAGRAM_BYTES,
    MIN_DATAGRAM_BYTES,
    ArrayDatagram,
    DataFlags,
    ProtocolError,
    SampleFormat,
    encode_datagram,
)
from hal.clock import Clock
from hal.hal import DeviceError
from hal.streams import ByteStream, Datagram
from sim_backend.devices.hydrophone_array.faults import EmulatorFaults as EmulatorFaults
from sim_backend.devices.hydrophone_array.faults import FaultInjector as FaultInjector
from sim_backend.devices.hydrophone_array.signal import ArrayGeometry, SignalScene, sample_time_ns, synthesize


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """The emulated array. ``axis_bias_rad``: a constant misalignment of the array axis (array
    shape, mounting: the bearing bias of the bearing-fidelity model); ``rate_hz .. block``:
    power-on settings (the host changes them)."""

    geometry: ArrayGeometry = field(default_factory=ArrayGeometry)
    tone_hz: float = 10_000.0
    source: Literal["tone", "noise"] = "tone"
    source_bandwidth_hz: float = 20.0
    reference_band_hz: float = 512.0
    noise_rms_fs: float = 1e-3
    full_scale_upa: float = 1.0e6
    tow_length_m: float = 5.0
    axis_bias_rad: float = 0.0
    sample_format: SampleFormat = SampleFormat.INT16
    rate_hz: int = 512
    lo_hz: float = 9_872.0
    gain_db: float = 20.0
    block: int = 128
    max_rate_hz: int = 1_000_000
    max_datagrams_per_step: int = 100_000


@dataclass(frozen=True, slots=True)
class Truth:
    """World truth at ``t_s`` (mission time): the towing vehicle and the source, NED metres,
    heading clockwise from north, rad."""

    t_s: float
    vehicle_n: float
    vehicle_e: float
    heading_rad: float
    source_n: float
    source_e: float


class TowModel:
    """The tractrix of a taut tow cable (module docstring): front element and axis heading."""

    def __init__(self, length_m: float) -> None:
        self.length_m = length_m
        self.front: tuple[float, float] | None = None
        self.axis_rad = 0.0

    def update(self, n: float, e: float, heading_rad: float) -> tuple[float, float, float]:
        L = self.length_m
        if L <= 0.0:
            self.front, self.axis_rad = (n, e), heading_rad
            return n, e, heading_rad
        if self.front is None:
            self.front, self.axis_rad = (n - L * math.cos(heading_rad), e - L * math.sin(heading_rad)), heading_rad
        fn, fe = self.front
        dn, de = n - fn, e - fe
        d = math.hypot(dn, de)
        if d > 1e-6:
            self.axis_rad = math.atan2(de, dn)
            if d > L:
                fn, fe = n - L * dn / d, e - L * de / d
        self.front = (fn, fe)
        return fn, fe, self.axis_rad


class ControlServer:
    """The array's TCP control endpoint (PROTOCOL.md, Control): one client at a time over a
    ``ByteStream``; a new connection replaces the old one."""

    def __init__(self, array: ArrayEmulator) -> None:
        self.array = array
        self.stream: ByteStream | None = None
        self.lines = C.LineBuffer()
        self.commands = 0
        self.bad_lines = 0

    def connect(self, stream: ByteStream) -> None:
        self.drop()
        self.stream, self.lines = stream, C.LineBuffer()

    def drop(self) -> None:
        if self.stream is not None:
            self.stream.close()
        self.stream = None

    def poll(self) -> None:
        s = self.stream
        if s is None:
            return
        peer = getattr(s, "peer", None)
        try:
            data = s.read(65536)
            for line in self.lines.feed(data):
                reply = self._answer(line)
                if reply is None:
                    return self.drop()
                s.write(reply)
        except DeviceError:
            return self.drop()
        if peer is not None and getattr(peer, "closed", False) and not data:
            self.drop()  # the host hung up

    def _answer(self, line: bytes) -> bytes | None:
        self.commands += 1
        faults, rng = self.array.faults, self.array.rng
        if faults.control_drop_prob and rng.random() < faults.control_drop_prob:
            return None
        if faults.control_err_prob and rng.random() < faults.control_err_prob:
            return C.encode_reply(C.ErrReply("busy"))
        try:
            cmd = C.decode_command(line)
        except ProtocolError as exc:
            self.bad_lines += 1
            return C.encode_reply(C.ErrReply(exc.reason))
        if isinstance(cmd, C.QueryStatus):
            return C.encode_status(self.array.status())
        err = self.array.apply(cmd)
        return C.encode_reply(C.ErrReply(err) if err else (C.PONG if isinstance(cmd, C.Ping) else C.OkReply()))


class ArrayEmulator:
    """One towed array (module docstring). ``snr_law(range_m)``: per-element SNR, dB, in the
    reference band; ``observe(truth)`` feeds the world, ``step(t_s)`` runs the device."""

    def __init__(self, config: EmulatorConfig, data: Datagram, clock: Clock, rng: np.random.Generator,
                 snr_law: Callable[[float], float], faults: EmulatorFaults | None = None,
                 dest: tuple[str, int] | None = None, streaming: bool = False) -> None:
        self.config, self.data, self.clock, self.rng, self.snr_law = config, data, clock, rng, snr_law
        self.faults = faults or EmulatorFaults()
        self.control = ControlServer(self)
        self.tow = TowModel(config.tow_length_m)
        self.injector = FaultInjector(rng)
        self.datagrams_sent = self.reboots = 0
        self._snaps: list[tuple[float, float, float, float, float, float]] = []
        self._phase0 = float(rng.uniform(0.0, 2.0 * math.pi))
        self._index_col: np.ndarray | None = None
        self._offsets_m = np.arange(config.geometry.elements) * config.geometry.spacing_m  # behind element 0
        self._power_on(dest, streaming)

    def _power_on(self, dest: tuple[str, int] | None, streaming: bool) -> None:
        c = self.config
        self.rate_hz, self.lo_hz, self.gain_db, self.block = c.rate_hz, c.lo_hz, c.gain_db, c.block
        self.dest, self.streaming = dest, False
        self.seq = int(self.rng.integers(0, 1 << 32))
        if streaming:
            self._start()

    # ------------------------------------------------------------------ control
    def status(self) -> C.ArrayStatus:
        return C.ArrayStatus(self.streaming, self.lo_hz, self.rate_hz, self.gain_db, self.block, self.seq,
                             not self.faults.pps_lost)

    def apply(self, cmd: C.ControlCommand) -> str:
        """Carry out one command; the ``ERR`` reason, or "" for ``OK``."""
        c = self.config
        match cmd:
            case C.Start():
                if self.dest is None:
                    return "no_destination"
                if not self.streaming:
                    self._start()
            case C.Stop():
                self.streaming = False
            case C.SetDest(host, port):
                self.dest = (host, port)
            case C.SetLo(hz):
                if hz > c.max_rate_hz * 100:
                    return "unsupported_lo"
                self.lo_hz = hz
            case C.SetRate(hz):
                if hz > c.max_rate_hz:
                    return "unsupported_rate"
                if hz != self.rate_hz:
                    self.rate_hz = hz
                    if self.streaming:
                        self._start()  # a new sample grid on the next PPS edge
            case C.SetGain(db):
                self.gain_db = round(db * 100.0) / 100.0
            case C.SetBlock(samples):
                width = 4 if c.sample_format == SampleFormat.INT16 else 8
                if MIN_DATAGRAM_BYTES + samples * c.geometry.elements * width > MAX_DATAGRAM_BYTES:
                    return "block_too_large"
                self.block = samples
        return ""

    def _start(self) -> None:
        """Start the sample grid on the last PPS edge (a whole UTC second)."""
        now, utc = self.clock.now_s(), self.clock.utc_s()
        pps_utc = math.floor(utc)
        self._t0_s = now - (utc - pps_utc)
        self._t0_ns = int(pps_utc) * 1_000_000_000
        self._n = math.ceil((now - self._t0_s) * self.rate_hz - 1e-6)
        self.streaming = True

    def reboot(self) -> None:
        """Power cycle: the control connection drops, settings and sequence number restart."""
        self.control.drop()
        self.reboots += 1
        self._power_on(None, False)

    # ------------------------------------------------------------------ world
    def observe(self, truth: Truth) -> None:
        """World truth at ``truth.t_s``: advances the tow; the geometry between the last few
        observations is interpolated linearly (one continuous path, so the phase is too)."""
        fn, fe, axis = self.tow.update(truth.vehicle_n, truth.vehicle_e, truth.heading_rad)
        axis += self.config.axis_bias_rad
        if self._snaps:
            if truth.t_s <= self._snaps[-1][0]:
                return
            axis = self._snaps[-1][3] + math.remainder(axis - self._snaps[-1][3], 2.0 * math.pi)
        self._snaps = [*self._snaps[-3:], (truth.t_s, fn, fe, axis, truth.source_n, truth.source_e)]

    def _ranges(self, t_s: float) -> np.ndarray | None:
        """Range from the source to each element at ``t_s``, m (geometry interpolated, held at the ends)."""
        pair = self._range_pair(t_s, t_s)
        return None if pair is None else pair[0]

    def _geometry_at(self, t_s: float) -> tuple[float, float, float, float, float]:
        """Front element (n, e), axis heading and source (n, e) at ``t_s``, interpolated between the
        snapshots around it (held at the ends); ``_snaps`` is not empty."""
        snaps = self._snaps
        i = 1
        while i < len(snaps) - 1 and snaps[i][0] < t_s:
            i += 1
        a, b = snaps[i - 1] if len(snaps) > 1 else snaps[0], snaps[i] if len(snaps) > 1 else snaps[0]
        w = 0.0 if b[0] <= a[0] else min(max((t_s - a[0]) / (b[0] - a[0]), 0.0), 1.0)
        return (a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3]),
                a[4] + w * (b[4] - a[4]), a[5] + w * (b[5] - a[5]))

    def _range_pair(self, t_a: float, t_b: float) -> np.ndarray | None:
        """(2, C): :meth:`_ranges` at ``t_a`` and at ``t_b``, in one numpy pass (the same floats)."""
        if not self._snaps:
            return None
        fn_a, fe_a, ax_a, sn_a, se_a = self._geometry_at(t_a)
        fn_b, fe_b, ax_b, sn_b, se_b = self._geometry_at(t_b)
        g = np.array([[fn_a, fe_a, math.cos(ax_a), math.sin(ax_a), sn_a, se_a],
                      [fn_b, fe_b, math.cos(ax_b), math.sin(ax_b), sn_b, se_b]])
        m = self._offsets_m
        dn = g[:, 4:5] - (g[:, 0:1] - m * g[:, 2:3])
        de = g[:, 5:6] - (g[:, 1:2] - m * g[:, 3:4])
        return np.hypot(dn, de)

    # ------------------------------------------------------------------ data
    def step(self, t_s: float) -> int:
        """Answer the control channel, then send every datagram due by ``t_s``; returns the count."""
        self.control.poll()
        sent = 0
        while self.streaming and self.dest is not None and sent < self.config.max_datagrams_per_step:
            t_a = self._t0_s + self._n / self.rate_hz
            if t_a + self.block / self.rate_hz > t_s + 1e-9:
                break
            self._send_one(t_a)
            sent += 1
        return sent

    def _samples(self, t_a: float) -> np.ndarray:
        """(S, C) complex baseband of the datagram starting at mission time ``t_a`` (module docstring)."""
        c, s, rate = self.config, self.block, float(self.rate_hz)
        geo = c.geometry
        noise_rms = c.noise_rms_fs * math.sqrt(rate / c.reference_band_hz)
        gain = 10.0 ** (self.gain_db / 20.0)
        if self.faults.silent:
            return np.zeros((s, geo.elements), dtype=np.complex128)
        pair = self._range_pair(t_a, t_a + s / rate)
        if pair is None:
            noise = self.rng.standard_normal((s, geo.elements, 2)) * (noise_rms / math.sqrt(2.0))
            return noise.view(np.complex128)[..., 0] * gain
        r_a, r_b = pair[0], pair[1]
        snr_db = self.snr_law(float(r_a[0]))
        if c.source == "noise":
            scene = SignalScene(tone_hz=c.tone_hz, lo_hz=self.lo_hz, rate_hz=rate,
                                snr_db=snr_db + 10.0 * math.log10(c.reference_band_hz / rate),
                                noise_rms_fs=noise_rms, gain_db=self.gain_db, source="noise",
                                source_bandwidth_hz=c.source_bandwidth_hz)
            return synthesize(scene, (0.5 * (r_a + r_b) - 0.5 * (r_a[0] + r_b[0])) / geo.sound_speed_mps, s,
                              self.rng).iq
        # the phase of element m is linear in the sample index n within a datagram (the range is
        # interpolated linearly): cycles = a_m + b_m n, computed in place, reduced modulo 1 cycle
        # (floor: the bits of np.remainder(cycles, 1.0), a tenth of its cost)
        f_bb, f0, cs = c.tone_hz - self.lo_hz, c.tone_hz, geo.sound_speed_mps
        a = f_bb * t_a - f0 * r_a / cs
        b = f_bb / rate - f0 * (r_b - r_a) / (s * cs)
        cycles = np.multiply(self._sample_index(s, geo.elements), b)
        cycles += a
        cycles -= np.floor(cycles)
        cycles *= 2.0 * np.pi
        cycles += self._phase0
        # x = amp (cos + j sin) + noise, built on the (S, C, 2) [I, Q] floats of the noise draw: the
        # same products and sums as in complex arithmetic (a real scale times a complex is exact
        # per component), without a complex temporary
        x = self.rng.standard_normal((s, geo.elements, 2))
        x *= noise_rms / math.sqrt(2.0) * gain
        amp = c.noise_rms_fs * 10.0 ** (snr_db / 20.0) * gain
        tone = np.cos(cycles)
        tone *= amp
        x[..., 0] += tone
        np.sin(cycles, out=tone)
        tone *= amp
        x[..., 1] += tone
        return x.view(np.complex128)[..., 0]

    def _sample_index(self, s: int, channels: int) -> np.ndarray:
        """``n`` for sample n of every channel, (S, C) float, cached per datagram shape (a product of
        two (S, C) arrays costs less than a broadcast one, with the same floats)."""
        col = self._index_col
        if col is None or col.shape != (s, channels):
            col = self._index_col = np.repeat(np.arange(s, dtype=np.float64)[:, None], channels, axis=1)
        return col

    def _send_one(self, t_a: float) -> None:
        f, inj = self.faults, self.injector
        iq = self._samples(t_a)
        inj.before_encode(f.stream, iq)
        pps = not f.pps_lost
        t_ns = sample_time_ns(self._t0_ns, self._n, self.rate_hz) + inj.offset_ns
        if not pps:
            t_ns += round(f.unlocked_offset_s * 1e9)
        d = ArrayDatagram(seq=self.seq, t_ns=max(t_ns, 0), rate_hz=self.rate_hz, lo_hz=self.lo_hz, iq=iq,
                          flags=int(DataFlags.PPS_LOCKED) if pps else 0, sample_format=int(self.config.sample_format),
                          gain_cdb=round(self.gain_db * 100.0),
                          full_scale_upa=self.config.full_scale_upa / 10.0 ** (self.gain_db / 20.0))
        raw = encode_datagram(d)
        self._n += self.block
        self.seq = (self.seq + 1) % (1 << 32)
        assert self.dest is not None
        for out in inj.network(f.stream, raw):
            self.data.send(out, self.dest)
            self.datagrams_sent += 1

    def with_faults(self, **changes: Any) -> None:
        """Replace fields of ``faults`` (``stream=ArrayFaults(...)``, ``silent=True``, ...)."""
        self.faults = replace(self.faults, **changes)
