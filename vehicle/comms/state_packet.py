"""Team state packet: one node's own state, its navigation std and its source estimate in
160 bits (20 bytes).

With the authentication tag it fits one 32-byte rate-0 Micro-Modem frame (a 96-bit tag
leaves 20 bytes for the payload). Fields are written MSB-first (:mod:`vehicle.comms.bitpack`)
in this order; ``PACKET_BITS = 160``, ``PACKET_BYTES = 20``. What each field costs:

==================  ====  ======================  ===================================
field               bits  resolution              range (inputs outside are clamped)
==================  ====  ======================  ===================================
version             3     --                      must equal ``VERSION`` (2)
sender_id           5     1                       0..31 (out of range: ValueError)
stamp_utc_s         16    0.1 s                   ticks modulo 2^16 (wraps every 6553.6 s)
north_m, east_m     15+15 0.5 m, signed           -8192 .. +8191.5 m
heading_rad         10    2pi/1024 rad            [0, 2pi), input wrapped first
speed_mps           6     0.05 m/s                0 .. 3.15 m/s
yaw_rate_rad_s      8     0.001 rad/s, signed     -0.128 .. +0.127 rad/s
pos_std_m           6     code k: 2**(k/4 - 2) m  0.25 .. 2**13.75 m, rounded *up*
source_north_m/E    15+15 0.5 m, signed           -8192 .. +8191.5 m
source_vel_N/E      8+8   0.01 m/s, signed        -1.28 .. +1.27 m/s
std_N, std_E        7+7   code k: 2**(k/8 - 4) m  0.0625 .. 2**11.875 m (log2 step 1/8)
rho                 8     1/127, signed           -1 .. +1 (code -128 is invalid)
flags               8     7 flag bits             top bit must be 0
==================  ====  ======================  ===================================

Version 2 against version 1: ``pos_std_m`` is new (the std of the sender's own position
along the major axis of its navigation covariance, which a receiver adds to the variance
of the range it measures on the packet); it is paid for by a 0.5 m instead of 0.25 m step on
the four positions (quantization std 0.14 m against navigation errors of metres) and a
smaller top for the source stds (3.8 km instead of 2.5e8 m: a std beyond that is no
estimate). Flag 64 (reserved in version 1) marks a topside node (``FLAG_TOPSIDE``).

Rounding is to the nearest code, so a value inside its range comes back within half a
step (``*_STEP*`` constants; std within a factor ``STD_MAX_RATIO = 2**(1/16)``, rho
within ``RHO_STEP / 2``), except ``pos_std_m``, which is rounded up: a receiver never
believes the sender surer than it is (decoded/true in [1, ``NAV_STD_MAX_RATIO = 2**(1/4)``)).
``source_cov`` is ``(var_N, cov_NE, var_E)`` in m^2; it is sent as the two standard
deviations (log-quantized) and the correlation coefficient, and decoded as
``(sN^2, rho*sN*sE, sE^2)``, positive semi-definite since |rho| <= 1.

The stamp carries only 16 bits of 0.1 s ticks; :func:`decode` picks the unwrapped time
nearest the receiver's clock ``ref_utc_s``, which is right while the two differ by less
than ``STAMP_MAX_OFFSET_S`` (half the wrap period, 3276.8 s). The positions are the
sender's at the stamp.

:func:`encode` never raises for out-of-range values; :func:`encode_with_report` also
names the fields that were clamped (``source_cov`` for any of its three parts, ``flags``
for bits outside the seven flag bits, which are dropped). Non-finite floats raise
``ValueError`` naming the field; so does a ``sender_id`` outside 0..31, because clamping
an identity would impersonate another vehicle. :func:`decode` raises
:class:`PacketError` (a ``ValueError``) naming what is wrong, with the packet in hex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from fractions import Fraction

from vehicle.comms.bitpack import BitReader, BitWriter, quantize, quantize_signed, quantize_unsigned

VERSION = 2
PACKET_BITS = 160
PACKET_BYTES = 20

SENDER_ID_MAX = 31

STAMP_STEP_S = 0.1
STAMP_TICKS_PER_S = 10
STAMP_BITS = 16
STAMP_WRAP_S = (1 << STAMP_BITS) * STAMP_STEP_S  # 6553.6 s
STAMP_MAX_OFFSET_S = STAMP_WRAP_S / 2  # |packet time - ref| must stay below this

POSITION_STEP_M = 0.5
POSITION_BITS = 15
HEADING_BITS = 10
HEADING_STEP_RAD = 2.0 * math.pi / (1 << HEADING_BITS)
SPEED_STEP_MPS = 0.05
YAW_RATE_STEP_RAD_S = 0.001
VELOCITY_STEP_MPS = 0.01

STD_BITS = 7
STD_CODES_PER_OCTAVE = 8  # std code k -> 2**(k / 8 - 4) m
STD_CODE_OFFSET = 4 * STD_CODES_PER_OCTAVE
STD_CODE_MAX = (1 << STD_BITS) - 1
STD_MIN_M = 2.0**-4
STD_MAX_M = 2.0 ** (STD_CODE_MAX / STD_CODES_PER_OCTAVE - 4)
STD_MAX_RATIO = 2.0 ** (1 / (2 * STD_CODES_PER_OCTAVE))  # bound on decoded/true std (and inverse)
NAV_STD_BITS = 6
NAV_STD_CODES_PER_OCTAVE = 4  # nav std code k -> 2**(k / 4 - 2) m
NAV_STD_CODE_OFFSET = 2 * NAV_STD_CODES_PER_OCTAVE
NAV_STD_CODE_MAX = (1 << NAV_STD_BITS) - 1
NAV_STD_MIN_M = 2.0**-2
NAV_STD_MAX_M = 2.0 ** (NAV_STD_CODE_MAX / NAV_STD_CODES_PER_OCTAVE - 2)  # also "unknown"
NAV_STD_MAX_RATIO = 2.0 ** (1 / NAV_STD_CODES_PER_OCTAVE)  # bound on decoded/true nav std (>= 1)
RHO_CODE_MAX = 127
RHO_STEP = 1.0 / RHO_CODE_MAX

FLAG_ESTIMATE_VALID = 1
FLAG_SIDE_RESOLVED = 2
FLAG_TRACKING = 4
FLAG_VELOCITY_VALID = 8
FLAG_AT_SURFACE = 16
FLAG_ABORT = 32
FLAG_TOPSIDE = 64  # the sender is a topside node (support boat: GPS, no array)
FLAGS_MASK = 0x7F
_FLAGS_BYTE_TOP_BIT = 0x80


class PacketError(ValueError):
    """A received byte string is not a valid state packet."""


@dataclass(frozen=True, slots=True)
class StatePacket:
    sender_id: int
    stamp_utc_s: float
    north_m: float
    east_m: float
    heading_rad: float
    speed_mps: float
    yaw_rate_rad_s: float
    source_north_m: float
    source_east_m: float
    source_vel_north_mps: float
    source_vel_east_mps: float
    source_cov: tuple[float, float, float]  # (var_N m^2, cov_NE m^2, var_E m^2)
    flags: int
    pos_std_m: float = NAV_STD_MAX_M  # std of the sender's own position (major axis); the top: unknown


# Plain signed/unsigned fields after the heading: (name, step, width, signed), in wire order.
_LINEAR_FIELDS_A = (
    ("north_m", POSITION_STEP_M, POSITION_BITS, True),
    ("east_m", POSITION_STEP_M, POSITION_BITS, True),
)
_LINEAR_FIELDS_B = (
    ("speed_mps", SPEED_STEP_MPS, 6, False),
    ("yaw_rate_rad_s", YAW_RATE_STEP_RAD_S, 8, True),
)
_LINEAR_FIELDS_C = (
    ("source_north_m", POSITION_STEP_M, POSITION_BITS, True),
    ("source_east_m", POSITION_STEP_M, POSITION_BITS, True),
    ("source_vel_north_mps", VELOCITY_STEP_MPS, 8, True),
    ("source_vel_east_mps", VELOCITY_STEP_MPS, 8, True),
)


def encode(p: StatePacket) -> bytes:
    """The 20-byte packet for ``p``; out-of-range values are clamped silently."""
    return encode_with_report(p)[0]


def encode_with_report(p: StatePacket) -> tuple[bytes, tuple[str, ...]]:
    """The 20-byte packet for ``p`` and the names of the fields that were clamped."""
    _check_inputs(p)
    clamped: list[str] = []
    w = BitWriter()
    w.write_uint(VERSION, 3)
    w.write_uint(p.sender_id, 5)
    w.write_uint(_stamp_ticks(p.stamp_utc_s), STAMP_BITS)

    def put_linear(specs: tuple[tuple[str, float, int, bool], ...]) -> None:
        for name, step, width, signed in specs:
            value: float = getattr(p, name)
            if signed:
                q = quantize_signed(value, step, width)
                w.write_int(q.code, width)
            else:
                q = quantize_unsigned(value, step, width)
                w.write_uint(q.code, width)
            if q.clamped:
                clamped.append(name)

    put_linear(_LINEAR_FIELDS_A)
    w.write_uint(_heading_code(p.heading_rad), HEADING_BITS)
    put_linear(_LINEAR_FIELDS_B)
    nav_code, nav_clamped = _nav_std_code(p.pos_std_m)
    w.write_uint(nav_code, NAV_STD_BITS)
    if nav_clamped:
        clamped.append("pos_std_m")
    put_linear(_LINEAR_FIELDS_C)

    std_n_code, std_e_code, rho_code, cov_clamped = _cov_codes(p.source_cov)
    w.write_uint(std_n_code, STD_BITS)
    w.write_uint(std_e_code, STD_BITS)
    w.write_int(rho_code, 8)
    if cov_clamped:
        clamped.append("source_cov")

    flags = p.flags & FLAGS_MASK
    if flags != p.flags:
        clamped.append("flags")
    w.write_uint(flags, 8)

    assert w.bit_length == PACKET_BITS, w.bit_length
    return w.to_bytes(), tuple(clamped)


def decode(data: bytes | bytearray | memoryview, ref_utc_s: float) -> StatePacket:
    """Parse a packet; the stamp is unwrapped to the time nearest ``ref_utc_s``."""
    data = bytes(data)
    if len(data) != PACKET_BYTES:
        raise PacketError(f"state packet must be {PACKET_BYTES} bytes, got {len(data)}: {_hex(data)}")
    if not math.isfinite(ref_utc_s * STAMP_TICKS_PER_S):
        raise ValueError(f"ref_utc_s must be a finite time in seconds, got {ref_utc_s!r}")
    r = BitReader(data)
    version = r.read_uint(3)
    if version != VERSION:
        raise PacketError(
            f"unknown state packet version {version} (this decoder reads {VERSION}): {_hex(data)}"
        )
    sender_id = r.read_uint(5)
    stamp_utc_s = _unwrap_stamp(r.read_uint(STAMP_BITS), ref_utc_s)
    values: dict[str, float] = {}
    for name, step, width, signed in _LINEAR_FIELDS_A:
        values[name] = (r.read_int(width) if signed else r.read_uint(width)) * step
    heading_rad = r.read_uint(HEADING_BITS) * HEADING_STEP_RAD
    for name, step, width, signed in _LINEAR_FIELDS_B:
        values[name] = (r.read_int(width) if signed else r.read_uint(width)) * step
    pos_std_m = _nav_std_from_code(r.read_uint(NAV_STD_BITS))
    for name, step, width, signed in _LINEAR_FIELDS_C:
        values[name] = (r.read_int(width) if signed else r.read_uint(width)) * step
    std_n_code = r.read_uint(STD_BITS)
    std_e_code = r.read_uint(STD_BITS)
    rho_code = r.read_int(8)
    if not -RHO_CODE_MAX <= rho_code <= RHO_CODE_MAX:
        raise PacketError(f"correlation code {rho_code} is outside -127..127: {_hex(data)}")
    flags_byte = r.read_uint(8)
    if flags_byte & _FLAGS_BYTE_TOP_BIT:
        raise PacketError(f"reserved top bit of the flags byte is set (0x{flags_byte:02x}): {_hex(data)}")
    assert r.bits_remaining == 0

    std_n = _std_from_code(std_n_code)
    std_e = _std_from_code(std_e_code)
    rho = rho_code / RHO_CODE_MAX
    return StatePacket(
        sender_id=sender_id,
        stamp_utc_s=stamp_utc_s,
        north_m=values["north_m"],
        east_m=values["east_m"],
        heading_rad=heading_rad,
        speed_mps=values["speed_mps"],
        yaw_rate_rad_s=values["yaw_rate_rad_s"],
        source_north_m=values["source_north_m"],
        source_east_m=values["source_east_m"],
        source_vel_north_mps=values["source_vel_north_mps"],
        source_vel_east_mps=values["source_vel_east_mps"],
        source_cov=(std_n * std_n, rho * std_n * std_e, std_e * std_e),
        flags=flags_byte,
        pos_std_m=pos_std_m,
    )


# ----------------------------------------------------------------------------- helpers
def _hex(data: bytes) -> str:
    return data.hex() if data else "(empty)"


def _check_inputs(p: StatePacket) -> None:
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name in ("sender_id", "flags"):
            if not isinstance(value, int):
                raise TypeError(f"StatePacket.{f.name} must be an int, got {value!r}")
        elif f.name == "source_cov":
            if len(value) != 3:
                raise ValueError(f"StatePacket.source_cov must be (var_N, cov_NE, var_E), got {value!r}")
            for i, v in enumerate(value):
                if not math.isfinite(v):
                    raise ValueError(f"StatePacket.source_cov[{i}] must be finite, got {v!r}")
        elif not math.isfinite(value):
            raise ValueError(f"StatePacket.{f.name} must be finite, got {value!r}")
    if not 0 <= p.sender_id <= SENDER_ID_MAX:
        raise ValueError(f"StatePacket.sender_id must be in 0..{SENDER_ID_MAX}, got {p.sender_id}")


def _stamp_ticks(stamp_utc_s: float) -> int:
    # Exact rational arithmetic: no overflow or rounding surprises for any finite stamp.
    ticks = math.floor(Fraction(stamp_utc_s) * STAMP_TICKS_PER_S + Fraction(1, 2))
    return ticks % (1 << STAMP_BITS)


def _unwrap_stamp(ticks: int, ref_utc_s: float) -> float:
    period = 1 << STAMP_BITS
    wraps = math.floor((ref_utc_s * STAMP_TICKS_PER_S - ticks) / period + 0.5)
    return (ticks + wraps * period) / STAMP_TICKS_PER_S


def _heading_code(heading_rad: float) -> int:
    wrapped = heading_rad % (2.0 * math.pi)
    return math.floor(wrapped / HEADING_STEP_RAD + 0.5) % (1 << HEADING_BITS)


def _std_code(var: float) -> tuple[int, bool]:
    if var <= 0.0:
        return 0, True
    # code = 8 * (log2(std) + 4) with log2(std) = log2(var) / 2, rounded in the log domain.
    q = quantize(STD_CODES_PER_OCTAVE / 2 * math.log2(var) + STD_CODE_OFFSET, 1.0, 0, STD_CODE_MAX)
    return q.code, q.clamped


def _std_from_code(code: int) -> float:
    return 2.0 ** ((code - STD_CODE_OFFSET) / STD_CODES_PER_OCTAVE)


def _nav_std_code(std_m: float) -> tuple[int, bool]:
    """The smallest code whose std is at least ``std_m`` (rounded up, in the log domain)."""
    if std_m <= NAV_STD_MIN_M:
        return 0, std_m < NAV_STD_MIN_M
    if std_m > NAV_STD_MAX_M:
        return NAV_STD_CODE_MAX, True
    code = math.ceil(NAV_STD_CODES_PER_OCTAVE * math.log2(std_m) + NAV_STD_CODE_OFFSET - 1e-9)
    return min(max(code, 0), NAV_STD_CODE_MAX), False


def _nav_std_from_code(code: int) -> float:
    return 2.0 ** ((code - NAV_STD_CODE_OFFSET) / NAV_STD_CODES_PER_OCTAVE)


def _cov_codes(cov: tuple[float, float, float]) -> tuple[int, int, int, bool]:
    var_n, cov_ne, var_e = cov
    n_code, n_clamped = _std_code(var_n)
    e_code, e_clamped = _std_code(var_e)
    denom = math.sqrt(var_n) * math.sqrt(var_e) if var_n > 0.0 and var_e > 0.0 else 0.0
    if denom > 0.0:
        rho, rho_clamped = cov_ne / denom, False
        if not math.isfinite(rho):  # |cov| wildly larger than the stds allow
            rho = math.copysign(2.0, cov_ne)  # quantize() clamps it to +-1 and reports it
    else:
        rho, rho_clamped = 0.0, cov_ne != 0.0
    q = quantize(rho, RHO_STEP, -RHO_CODE_MAX, RHO_CODE_MAX)
    return n_code, e_code, q.code, n_clamped or e_clamped or rho_clamped or q.clamped
