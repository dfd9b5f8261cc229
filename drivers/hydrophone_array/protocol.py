"""TWA1 wire protocol, version 1 (``PROTOCOL.md``): pure encode/decode, no I/O, no clock.

Data channel: one UDP datagram = 40-byte big-endian header, ``S x C`` complex samples
(sample-major, int16 or float32 I/Q), CRC-32 (``zlib.crc32``) of everything before it.
Decoded samples are ``complex64`` of shape ``(S, C)`` in **fraction of digital full
scale** (int16: counts / 32768; float32: as sent); multiply by ``full_scale_upa`` for
pressure in micropascal. Decoding is vectorized (``numpy.frombuffer`` on the payload).

The control channel's lines are in ``control``; reassembly of datagrams into analysis
blocks in ``reassembly``. The error classes below serve all three.

Every malformed input raises a subclass of ``ProtocolError`` whose ``reason`` is a short
stable code (for health counters) and whose message carries the offending bytes in hex.
Stream-level problems (gaps, duplicates, reordering, parameter or clock changes) are not
errors of one datagram: ``reassembly.Reassembler`` counts and absorbs them.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import ClassVar

import numpy as np
import numpy.typing as npt

MAGIC = b"TWA1"
VERSION = 1
HEADER = struct.Struct(">4sBBBBIQIdHhf")  # 40 bytes, offsets as in PROTOCOL.md
CRC = struct.Struct(">I")
MIN_DATAGRAM_BYTES = HEADER.size + CRC.size  # 44
MAX_DATAGRAM_BYTES = 65507  # largest UDP payload over IPv4
INT16_FULL_SCALE = 32768.0  # counts at digital full scale
HEX_LIMIT_BYTES = 48  # offending bytes shown in an error message

# The physically meaningful range of each header value (PROTOCOL.md, Header bounds); outside
# it a datagram is rejected (``bad_channels``, ``bad_field``), so that nothing downstream
# (the steering wavelength c / (LO + f), block durations, time stamps) is asked to compute
# with an absurd number.
MAX_CHANNELS = 64
MAX_RATE_HZ = 10_000_000  # complex samples per second per channel
MAX_LO_HZ = 10_000_000.0  # mixing frequency; LO >= 0
MIN_FULL_SCALE_UPA = 1.0  # 0 dB re 1 uPa
MAX_FULL_SCALE_UPA = 1.0e13  # 260 dB re 1 uPa
MAX_T_NS = 4_102_444_800 * 1_000_000_000  # 2100-01-01T00:00:00Z

DEFAULT_DATA_PORT = 5601
DEFAULT_CONTROL_PORT = 5600


class DataFlags(IntFlag):
    """Header byte 5. Bits 3-7 are reserved (sent as 0, ignored on receipt)."""

    CLIPPED = 1
    PPS_LOCKED = 2
    TEST_SIGNAL = 4


class SampleFormat(IntEnum):
    """Header byte 7; the value is also the payload bytes per real component / 2."""

    INT16 = 1
    FLOAT32 = 2


_COMPONENT_BYTES = {int(SampleFormat.INT16): 2, int(SampleFormat.FLOAT32): 4}
_WIRE_DTYPE: dict[int, np.dtype[np.int16] | np.dtype[np.float32]] = {
    int(SampleFormat.INT16): np.dtype(">i2"), int(SampleFormat.FLOAT32): np.dtype(">f4"),
}
_INT16_SCALE = np.float32(1.0 / INT16_FULL_SCALE)


def hex_excerpt(raw: bytes | bytearray | memoryview, limit: int = HEX_LIMIT_BYTES) -> str:
    """``raw`` as hex, cut after ``limit`` bytes, with the total length."""
    b = bytes(raw[:limit])
    more = "..." if len(raw) > limit else ""
    return f"{b.hex()}{more} ({len(raw)} bytes)"


# ----------------------------------------------------------------------------- errors
class ProtocolError(ValueError):
    """Malformed input. ``reason`` is a stable short code; ``raw`` the offending bytes."""

    reason: ClassVar[str] = "protocol"

    def __init__(self, detail: str, raw: bytes | bytearray | memoryview = b"") -> None:
        self.detail = detail
        self.raw = bytes(raw)
        super().__init__(f"{self.reason}: {detail}; bytes {hex_excerpt(self.raw)}")


class TruncatedError(ProtocolError):
    reason = "truncated"


class OversizedError(ProtocolError):
    reason = "oversized"


class BadMagicError(ProtocolError):
    reason = "bad_magic"


class BadVersionError(ProtocolError):
    reason = "bad_version"


class BadFormatError(ProtocolError):
    reason = "bad_format"


class BadChannelsError(ProtocolError):
    reason = "bad_channels"


class EmptyError(ProtocolError):
    reason = "empty"


class LengthMismatchError(ProtocolError):
    reason = "length_mismatch"


class CrcError(ProtocolError):
    reason = "crc"


class BadFieldError(ProtocolError):
    reason = "bad_field"


class NonFiniteError(ProtocolError):
    reason = "nonfinite"


class BadLineError(ProtocolError):
    reason = "bad_line"


class UnknownCommandError(ProtocolError):
    reason = "unknown_command"


class BadArgumentError(ProtocolError):
    reason = "bad_argument"


class BadReplyError(ProtocolError):
    reason = "bad_reply"


class BadStatusError(ProtocolError):
    reason = "bad_status"


# ----------------------------------------------------------------------------- data datagrams
@dataclass(frozen=True, slots=True, eq=False)
class ArrayDatagram:
    """One data datagram. ``iq``: (S, C) complex64, fraction of full scale; ``t_ns``: array
    clock, ns since the Unix epoch, of sample 0; ``rate_hz``: complex rate per channel;
    ``lo_hz``: mixing frequency (a tone at f appears at f - LO); ``gain_cdb``: analog gain
    in hundredths of a dB; ``full_scale_upa``: pressure at digital full scale, uPa."""

    seq: int
    t_ns: int
    rate_hz: int
    lo_hz: float
    iq: npt.NDArray[np.complex64]
    flags: int = int(DataFlags.PPS_LOCKED)
    sample_format: int = int(SampleFormat.INT16)
    gain_cdb: int = 0
    full_scale_upa: float = 1.0e6
    version: int = VERSION

    @property
    def samples(self) -> int:
        return int(self.iq.shape[0])

    @property
    def channels(self) -> int:
        return int(self.iq.shape[1])

    @property
    def clipped(self) -> bool:
        return bool(self.flags & 1)

    @property
    def pps_locked(self) -> bool:
        return bool(self.flags & 2)

    @property
    def test_signal(self) -> bool:
        return bool(self.flags & 4)

    @property
    def gain_db(self) -> float:
        return self.gain_cdb / 100.0


def quantize_int16(iq: npt.ArrayLike, dtype: str = "=i2") -> tuple[npt.NDArray[np.int16], bool]:
    """Full-scale complex samples (S, C) -> int16 counts (S, C, 2) [I, Q] and a clipped flag.

    Rounds to nearest (``round(x * 32768)``) and saturates to [-32768, 32767]; ``dtype`` the
    counts' byte order (``">i2"``: the wire's, in the one conversion)."""
    z = np.asarray(iq)
    if z.ndim != 2:
        raise ValueError(f"samples must be (S, C), got shape {z.shape}")
    pairs = np.ascontiguousarray(z, dtype=np.complex128).view(np.float64).reshape(z.shape[0], z.shape[1], 2)
    scaled = pairs * INT16_FULL_SCALE
    np.rint(scaled, out=scaled)
    hi, lo = float(scaled.max()), float(scaled.min())  # NaN and inf propagate into these
    if not (math.isfinite(hi) and math.isfinite(lo)):
        raise ValueError("cannot quantize non-finite samples")
    clipped = hi > 32767.0 or lo < -32768.0
    if clipped:
        np.clip(scaled, -32768.0, 32767.0, out=scaled)
    return scaled.astype(dtype), clipped


def encode_datagram(d: ArrayDatagram) -> bytes:
    """Datagram bytes for ``d``. Int16: quantizes and ORs ``CLIPPED`` into the flags if any
    component saturated. Raises ``ValueError`` for values the header cannot carry."""
    fmt = SampleFormat(d.sample_format)
    iq = np.asarray(d.iq)
    if iq.ndim != 2 or not (1 <= iq.shape[1] <= 255) or not (1 <= iq.shape[0] <= 0xFFFF):
        raise ValueError(f"samples must be (S, C) with 1 <= S <= 65535, 1 <= C <= 255; got {iq.shape}")
    flags = d.flags
    if fmt is SampleFormat.INT16:
        counts, clipped = quantize_int16(iq, ">i2")
        payload = counts.tobytes()
        flags |= DataFlags.CLIPPED if clipped else 0
    else:
        f = np.ascontiguousarray(iq, dtype=np.complex64).view(np.float32)
        if not np.isfinite(f).all():
            raise ValueError("float32 samples must be finite")
        payload = f.astype(">f4").tobytes()
    if iq.shape[1] > MAX_CHANNELS:
        raise ValueError(f"at most {MAX_CHANNELS} channels, got {iq.shape[1]}")
    _check_range("seq", d.seq, 0, 0xFFFFFFFF)
    _check_range("t_ns", d.t_ns, 0, MAX_T_NS)
    _check_range("rate_hz", d.rate_hz, 1, MAX_RATE_HZ)
    _check_range("gain_cdb", d.gain_cdb, -0x8000, 0x7FFF)
    _check_range("flags", flags, 0, 0xFF)
    _check_range("version", d.version, 0, 0xFF)
    if not (0.0 <= d.lo_hz <= MAX_LO_HZ and MIN_FULL_SCALE_UPA <= d.full_scale_upa <= MAX_FULL_SCALE_UPA):
        raise ValueError(f"need 0 <= lo_hz <= {MAX_LO_HZ:g} and {MIN_FULL_SCALE_UPA:g} <= full_scale_upa <= "
                         f"{MAX_FULL_SCALE_UPA:g}, got {d.lo_hz}, {d.full_scale_upa}")
    head = HEADER.pack(
        MAGIC, d.version, flags, iq.shape[1], int(fmt), d.seq, d.t_ns, d.rate_hz, d.lo_hz,
        iq.shape[0], d.gain_cdb, d.full_scale_upa,
    )
    body = head + payload
    if len(body) + CRC.size > MAX_DATAGRAM_BYTES:
        raise ValueError(f"datagram of {len(body) + CRC.size} bytes exceeds {MAX_DATAGRAM_BYTES}")
    return body + CRC.pack(zlib.crc32(body))


def _check_range(name: str, value: int, lo: int, hi: int) -> None:
    if not (isinstance(value, int) and lo <= value <= hi):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


Header = tuple[bytes, int, int, int, int, int, int, int, float, int, int, float]


def decode_datagram(data: bytes | bytearray | memoryview) -> ArrayDatagram:
    """Parse one datagram. Checks, in order: size, magic, version, sample format, channel
    and sample counts, length against the header, CRC, header values against their bounds
    (PROTOCOL.md, Header bounds), finite samples."""
    return decode_checked(data, check_header(data))


def decode_checked(data: bytes | bytearray | memoryview, head: Header) -> ArrayDatagram:
    """``decode_datagram`` after ``check_header(data)`` returned ``head``: the samples."""
    _, version, flags, channels, fmt, seq, t_ns, rate, lo, samples, gain, fs = head
    comp = payload_components(data, head)
    if fmt == SampleFormat.FLOAT32 and not np.isfinite(comp).all():
        bad = int(np.flatnonzero(~np.isfinite(comp))[0])
        raise NonFiniteError(f"non-finite float at component {bad} (sample {bad // (2 * channels)})", data)
    return ArrayDatagram(
        seq=seq, t_ns=t_ns, rate_hz=rate, lo_hz=lo, iq=comp.view(np.complex64).reshape(samples, channels),
        flags=flags, sample_format=fmt, gain_cdb=gain, full_scale_upa=fs, version=version,
    )


def check_header(data: bytes | bytearray | memoryview) -> Header:
    """Every check of ``decode_datagram`` but the samples' (in its order); the header fields."""
    n = len(data)
    if n < MIN_DATAGRAM_BYTES:
        raise TruncatedError(f"{n} bytes, the header and CRC alone take {MIN_DATAGRAM_BYTES}", data)
    if n > MAX_DATAGRAM_BYTES:
        raise OversizedError(f"{n} bytes, at most {MAX_DATAGRAM_BYTES}", data)
    head: Header = HEADER.unpack_from(data)
    magic, version, _flags, channels, fmt, _seq, t_ns, rate, lo, samples, _gain, fs = head
    if magic != MAGIC:
        raise BadMagicError(f"magic {magic!r}, expected {MAGIC!r}", data)
    if version != VERSION:
        raise BadVersionError(f"version {version}, expected {VERSION}", data)
    if fmt not in _COMPONENT_BYTES:
        raise BadFormatError(f"sample format {fmt}, expected 1 (int16) or 2 (float32)", data)
    if not 1 <= channels <= MAX_CHANNELS:
        raise BadChannelsError(f"channel count {channels}, expected 1..{MAX_CHANNELS}", data)
    if samples == 0:
        raise EmptyError("0 samples per channel", data)
    expected = MIN_DATAGRAM_BYTES + 2 * samples * channels * _COMPONENT_BYTES[fmt]
    if n != expected:
        raise LengthMismatchError(
            f"{n} bytes, header (S={samples}, C={channels}, format {fmt}) says {expected}", data)
    (crc_rx,) = CRC.unpack_from(data, n - CRC.size)
    crc = zlib.crc32(memoryview(data)[: n - CRC.size])
    if crc != crc_rx:
        raise CrcError(f"CRC 0x{crc_rx:08x} received, 0x{crc:08x} computed", data)
    if not 1 <= rate <= MAX_RATE_HZ:
        raise BadFieldError(f"sample rate {rate} Hz, expected 1..{MAX_RATE_HZ}", data)
    if not math.isfinite(lo):
        raise NonFiniteError(f"LO frequency {lo}", data)
    if not 0.0 <= lo <= MAX_LO_HZ:
        raise BadFieldError(f"LO frequency {lo!r} Hz, expected 0..{MAX_LO_HZ:g}", data)
    if not MIN_FULL_SCALE_UPA <= fs <= MAX_FULL_SCALE_UPA:  # False for NaN too
        raise BadFieldError(f"full-scale pressure {fs!r} uPa, expected {MIN_FULL_SCALE_UPA:g}.."
                            f"{MAX_FULL_SCALE_UPA:g}", data)
    if t_ns > MAX_T_NS:
        raise BadFieldError(f"time stamp {t_ns} ns, after 2100-01-01 ({MAX_T_NS})", data)
    return head


def payload_components(data: bytes | bytearray | memoryview, head: Header,
                       count: int = 1) -> npt.NDArray[np.float32]:
    """The I/Q components of ``count`` consecutive datagrams of ``head``'s layout in ``data``
    (one buffer), float32 fraction of full scale: ``(2 S C,)`` for one, ``(count, 2 S C)``."""
    fmt, channels, samples = head[4], head[3], head[9]
    per = 2 * samples * channels
    if count == 1:
        wire = np.frombuffer(data, dtype=_WIRE_DTYPE[fmt], count=per, offset=HEADER.size)
    else:
        width = _COMPONENT_BYTES[fmt]
        rows = np.frombuffer(data, dtype=_WIRE_DTYPE[fmt]).reshape(count, -1)
        wire = rows[:, HEADER.size // width: HEADER.size // width + per]
    if fmt == SampleFormat.INT16:
        return np.multiply(wire, _INT16_SCALE, dtype=np.float32)  # one pass: byte swap, convert, scale
    return wire.astype(np.float32)
