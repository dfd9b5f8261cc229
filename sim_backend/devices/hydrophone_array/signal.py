"""Pure signal-level synthesis of the towed array for tests and benchmarks.

* ``synthesize``: the downconverted complex baseband ``(S, C)`` of one far-field source
  (a tone, or band-limited Gaussian noise around it) plus white complex Gaussian noise,
  with gain and optional int16 quantization. Units: fraction of digital full scale.
* ``pack_datagrams``: those samples as TWA1 datagrams (``drivers.hydrophone_array.protocol``)
  with consecutive sequence numbers and PPS-locked time stamps.
* ``ArrayFaults`` / ``apply_faults``: a typed fault set applied to a datagram stream,
  deterministic for a given ``numpy.random.Generator``.

Physics (math.md 7.1, PROTOCOL.md): element m sits ``m d`` behind the forward element 0,
``p_m = p_0 - m d e_a``; a plane wave from the paper's bearing h reaches element m at
``tau_m = -m d sin h / c``; mixing with ``exp(-j 2 pi LO t)`` leaves the inter-element
phase ``exp(-j 2 pi f0 tau_m)`` of the **acoustic** frequency f0. The lockstep emulator
that drives this from world truth lives elsewhere; everything here is a pure function.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from drivers.hydrophone_array.protocol import (
    INT16_FULL_SCALE,
    ArrayDatagram,
    DataFlags,
    ProtocolError,
    SampleFormat,
    decode_datagram,
    encode_datagram,
    quantize_int16,
)

ComplexArray = npt.NDArray[np.complex128]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ArrayGeometry:
    """A uniform linear array: ``elements`` hydrophones, ``spacing_m`` apart, in water of
    sound speed ``sound_speed_mps``."""

    elements: int = 8
    spacing_m: float = 0.074
    sound_speed_mps: float = 1480.0


def plane_wave_delays_s(h_rad: float, geometry: ArrayGeometry) -> FloatArray:
    """Arrival delay of each element relative to element 0, s: ``tau_m = -m d sin h / c``."""
    m = np.arange(geometry.elements, dtype=np.float64)
    return -m * geometry.spacing_m * math.sin(h_rad) / geometry.sound_speed_mps


def element_positions_ne(front_ne: Sequence[float], heading_rad: float,
                         geometry: ArrayGeometry) -> FloatArray:
    """``(C, 2)`` [north, east] positions, m: ``p_m = p_0 - m d e_a``, ``e_a = [cos psi, sin psi]``."""
    e_a = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    m = np.arange(geometry.elements, dtype=np.float64)[:, None]
    return np.asarray(front_ne, dtype=np.float64)[None, :] - m * geometry.spacing_m * e_a[None, :]


def bearing_from_geometry(source_ne: Sequence[float], front_ne: Sequence[float], heading_rad: float) -> float:
    """The paper's ambiguous bearing (math.md 2.1): ``h = -arcsin(e_a . l)``, rad."""
    delta = np.asarray(source_ne, dtype=np.float64) - np.asarray(front_ne, dtype=np.float64)
    los = delta / np.linalg.norm(delta)
    return -math.asin(float(np.clip(math.cos(heading_rad) * los[0] + math.sin(heading_rad) * los[1], -1, 1)))


def spherical_delays_s(source_ne: Sequence[float], front_ne: Sequence[float], heading_rad: float,
                       geometry: ArrayGeometry) -> FloatArray:
    """Exact (spherical-wavefront) delays relative to element 0, s: ``(|x - p_m| - |x - p_0|) / c``."""
    r = np.linalg.norm(np.asarray(source_ne, dtype=np.float64)[None, :]
                       - element_positions_ne(front_ne, heading_rad, geometry), axis=1)
    return (r - r[0]) / geometry.sound_speed_mps


@dataclass(frozen=True, slots=True)
class SignalScene:
    """What one array block sees. ``snr_db``: source power over noise power per element per
    complex sample (whole band ``rate_hz``); ``noise_rms_fs``: white-noise RMS per complex
    sample, fraction of full scale; ``gain_db``: applied to signal and noise before
    quantization; ``source``: a tone at ``tone_hz`` or Gaussian noise of
    ``source_bandwidth_hz`` centred there (circular within one call)."""

    tone_hz: float = 10_000.0
    lo_hz: float = 9_000.0
    rate_hz: float = 8_000.0
    snr_db: float = 0.0
    noise_rms_fs: float = 0.01
    gain_db: float = 0.0
    source: Literal["tone", "noise"] = "tone"
    source_bandwidth_hz: float = 100.0
    phase_rad: float = 0.0


@dataclass(frozen=True, slots=True, eq=False)
class Synthesized:
    """``iq``: (S, C) complex128, fraction of full scale (on the int16 grid if quantized);
    ``clipped``: a component saturated in quantization."""

    iq: ComplexArray
    clipped: bool


def synthesize(scene: SignalScene, delays_s: npt.ArrayLike, n_samples: int, rng: np.random.Generator,
               t0_s: float = 0.0, quantize: bool = False) -> Synthesized:
    """Baseband samples ``x_m(t_n) = s(t_n - tau_m) exp(j 2 pi (f0 - LO) t_n) exp(-j 2 pi f0 tau_m) + n_m``
    at ``t_n = t0_s + n / rate_hz`` for the element delays ``delays_s`` (``(C,)``, s)."""
    tau = np.asarray(delays_s, dtype=np.float64)
    if tau.ndim != 1 or n_samples < 1:
        raise ValueError("delays must be (C,) and n_samples >= 1")
    c = tau.shape[0]
    amp = scene.noise_rms_fs * 10.0 ** (scene.snr_db / 20.0)
    f_bb = scene.tone_hz - scene.lo_hz
    t = t0_s + np.arange(n_samples) / scene.rate_hz
    if scene.source == "tone":
        phase = scene.phase_rad + 2.0 * np.pi * f_bb * t[:, None] - 2.0 * np.pi * scene.tone_hz * tau[None, :]
        x = amp * np.exp(1j * phase)
    else:
        x = _noise_source(scene, tau, n_samples, amp, rng)
    noise = rng.standard_normal((n_samples, c, 2)) * (scene.noise_rms_fs / math.sqrt(2.0))
    x = (x + noise.view(np.complex128)[..., 0]) * 10.0 ** (scene.gain_db / 20.0)
    if not quantize:
        return Synthesized(iq=x, clipped=False)
    counts, clipped = quantize_int16(x)
    q = counts.astype(np.float64).view(np.complex128)[..., 0] / INT16_FULL_SCALE
    return Synthesized(iq=q, clipped=clipped)


def _noise_source(scene: SignalScene, tau: FloatArray, n: int, amp: float,
                  rng: np.random.Generator) -> ComplexArray:
    """Band-limited complex Gaussian source of power ``amp^2``, delayed per element in the
    frequency domain with the acoustic frequency of each bin (circular over ``n`` samples)."""
    f = np.fft.fftfreq(n, 1.0 / scene.rate_hz)
    f_bb = scene.tone_hz - scene.lo_hz
    band = np.abs(f - f_bb) <= scene.source_bandwidth_hz / 2.0
    if not band.any():
        band[int(np.argmin(np.abs(f - f_bb)))] = True
    nb = int(band.sum())
    z = np.zeros(n, dtype=np.complex128)
    z[band] = (rng.standard_normal(nb) + 1j * rng.standard_normal(nb)) * (amp * n / math.sqrt(2.0 * nb))
    steer = np.exp(-2j * np.pi * (f + scene.lo_hz)[:, None] * tau[None, :])
    return np.fft.ifft(z[:, None] * steer, axis=0)


def sample_time_ns(t0_ns: int, index: int, rate_hz: int) -> int:
    """PPS-locked time of sample ``index`` of a stream starting at ``t0_ns``: ``t0 + round(n 1e9 / rate)``."""
    return t0_ns + (index * 1_000_000_000 + rate_hz // 2) // rate_hz


def pack_datagrams(iq: npt.ArrayLike, *, rate_hz: int, lo_hz: float, t0_ns: int, first_seq: int = 0,
                   samples_per_datagram: int = 256, sample_format: SampleFormat = SampleFormat.INT16,
                   gain_cdb: int = 0, full_scale_upa: float = 1.0e6, pps_locked: bool = True,
                   test_signal: bool = False) -> list[bytes]:
    """``(S, C)`` samples (fraction of full scale) -> TWA1 datagrams of ``samples_per_datagram``
    samples (the last may be shorter); sequence numbers from ``first_seq`` modulo 2^32."""
    x = np.asarray(iq)
    flags = (DataFlags.PPS_LOCKED if pps_locked else 0) | (DataFlags.TEST_SIGNAL if test_signal else 0)
    out = []
    for i, start in enumerate(range(0, x.shape[0], samples_per_datagram)):
        d = ArrayDatagram(
            seq=(first_seq + i) % (1 << 32), t_ns=sample_time_ns(t0_ns, start, rate_hz), rate_hz=rate_hz,
            lo_hz=lo_hz, iq=x[start:start + samples_per_datagram], flags=int(flags),
            sample_format=int(sample_format), gain_cdb=gain_cdb, full_scale_upa=full_scale_upa,
        )
        out.append(encode_datagram(d))
    return out


@dataclass(frozen=True, slots=True)
class ArrayFaults:
    """Faults of the array and its network, per datagram unless stated. Probabilities in
    [0, 1]; ``stuck_channel`` freezes that channel at its first sample; a clock jump
    shifts every later time stamp by ``clock_jump_ns``; a gap loses ``gap_datagrams``
    consecutive datagrams; garbage is up to ``garbage_max_bytes`` random bytes."""

    dropout_prob: float = 0.0
    gap_prob: float = 0.0
    gap_datagrams: int = 8
    reorder_prob: float = 0.0
    duplicate_prob: float = 0.0
    crc_error_prob: float = 0.0
    garbage_prob: float = 0.0
    garbage_max_bytes: int = 200
    stuck_channel: int | None = None
    clock_jump_prob: float = 0.0
    clock_jump_ns: int = 500_000_000


def _try_decode(raw: bytes) -> ArrayDatagram | None:
    try:
        return decode_datagram(raw)
    except ProtocolError:
        return None


FAULT_COUNTERS = ("dropped", "gaps", "gap_datagrams", "reordered", "duplicated", "crc_errors", "garbage",
                  "stuck", "clock_jumps")


def apply_faults(datagrams: Sequence[bytes], faults: ArrayFaults,
                 rng: np.random.Generator) -> tuple[list[bytes], dict[str, int]]:
    """The stream as the host would receive it, and how many of each fault were injected.
    Sample-level faults (stuck channel, clock jump) re-encode each datagram; input that is
    not a valid datagram passes through them unchanged."""
    n = {k: 0 for k in FAULT_COUNTERS}
    out: list[bytes] = []
    held: bytes | None = None
    offset_ns, gap_left = 0, 0
    stuck: np.complex64 | None = None
    for raw in datagrams:
        u = rng.random(7)
        if faults.clock_jump_prob and u[0] < faults.clock_jump_prob:
            offset_ns += faults.clock_jump_ns
            n["clock_jumps"] += 1
        data = raw
        d = _try_decode(raw) if offset_ns or faults.stuck_channel is not None else None
        if d is not None:
            iq = d.iq.copy()
            if faults.stuck_channel is not None and faults.stuck_channel < d.channels:
                stuck = iq[0, faults.stuck_channel] if stuck is None else stuck
                iq[:, faults.stuck_channel] = stuck
                n["stuck"] += 1
            data = encode_datagram(replace(d, iq=iq, t_ns=max(d.t_ns + offset_ns, 0)))
        if gap_left or (faults.gap_prob and u[1] < faults.gap_prob):
            if not gap_left:
                gap_left = max(faults.gap_datagrams, 1)
                n["gaps"] += 1
            gap_left -= 1
            n["gap_datagrams"] += 1
            continue
        if u[2] < faults.dropout_prob:
            n["dropped"] += 1
            continue
        if u[3] < faults.crc_error_prob and len(data) > 44:
            bit = int(rng.integers(40 * 8, (len(data) - 4) * 8))
            buf = bytearray(data)
            buf[bit // 8] ^= 1 << (bit % 8)
            data = bytes(buf)
            n["crc_errors"] += 1
        emit = [data, data] if u[4] < faults.duplicate_prob else [data]
        n["duplicated"] += len(emit) - 1
        if held is None and u[5] < faults.reorder_prob:
            held = emit[0]
            emit = emit[1:]
            n["reordered"] += 1
        elif held is not None:
            emit.append(held)
            held = None
        out.extend(emit)
        if u[6] < faults.garbage_prob:
            out.append(rng.bytes(int(rng.integers(1, faults.garbage_max_bytes + 1))))
            n["garbage"] += 1
    if held is not None:
        out.append(held)
    return out, n
