"""The 20-byte team state packet codec (version 2: with the sender's navigation std)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehicle.comms import state_packet as sp
from vehicle.comms.state_packet import PacketError, StatePacket, decode, encode, encode_with_report

TAU = 2.0 * math.pi
EPS = 1e-9
GOOD = bytes.fromhex("453039fe7007d6007b38f0fa1c17ccb9d418b405")  # make(), by hand in test_hand_computed_vector
# (field, step, lowest, highest) of the plain linear fields, for the property tests.
LINEAR = [
    ("north_m", 0.5, -8192.0, 8191.5),
    ("east_m", 0.5, -8192.0, 8191.5),
    ("speed_mps", 0.05, 0.0, 3.15),
    ("yaw_rate_rad_s", 0.001, -0.128, 0.127),
    ("source_north_m", 0.5, -8192.0, 8191.5),
    ("source_east_m", 0.5, -8192.0, 8191.5),
    ("source_vel_north_mps", 0.01, -1.28, 1.27),
    ("source_vel_east_mps", 0.01, -1.28, 1.27),
]


def make(**kw: object) -> StatePacket:
    base = StatePacket(
        sender_id=5,
        stamp_utc_s=1234.5,
        north_m=-100.25,
        east_m=250.5,
        heading_rad=math.pi,
        speed_mps=1.5,
        yaw_rate_rad_s=-0.05,
        source_north_m=1000.0,
        source_east_m=-2000.75,
        source_vel_north_mps=0.5,
        source_vel_east_mps=-0.25,
        source_cov=(4.0, -0.6, 0.25),  # std_N 2 m, std_E 0.5 m, rho -0.6
        flags=sp.FLAG_TRACKING | sp.FLAG_ESTIMATE_VALID,
        pos_std_m=3.0,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def bits(value: int, width: int) -> str:
    """``value`` as a ``width``-character two's-complement bit string (independent of bitpack)."""
    return format(value % (1 << width), f"0{width}b")


def test_sizes_and_flag_constants() -> None:
    assert sp.PACKET_BITS == 160 and sp.PACKET_BYTES == 20 and len(encode(make())) == 20 and sp.VERSION == 2
    names = "ESTIMATE_VALID SIDE_RESOLVED TRACKING VELOCITY_VALID AT_SURFACE ABORT TOPSIDE".split()
    assert [getattr(sp, f"FLAG_{n}") for n in names] == [1 << i for i in range(7)]
    assert sp.FLAGS_MASK == 127


def test_hand_computed_vector() -> None:
    # fmt: off
    expected_bits = "".join([
        bits(2, 3), bits(5, 5),            # version, sender
        bits(12345, 16),                   # 1234.5 s / 0.1 s
        bits(-200, 15), bits(501, 15),     # -100.25 m / 0.5 = -200.5 -> -200 (halves up), 250.5 m / 0.5
        bits(512, 10),                     # pi / (2 pi / 1024)
        bits(30, 6), bits(-50, 8),         # 1.5 / 0.05, -0.05 / 0.001
        bits(15, 6),                       # nav std 3 m: ceil(4 * (log2(3) + 2)) = ceil(14.34)
        bits(2000, 15), bits(-4001, 15),   # 1000 / 0.5, -2000.75 / 0.5 = -4001.5 -> -4001
        bits(50, 8), bits(-25, 8),         # 0.5 / 0.01, -0.25 / 0.01
        bits(40, 7), bits(24, 7),          # std 2 m: 8 * (log2(2) + 4), std 0.5 m: 8 * (log2(0.5) + 4)
        bits(-76, 8),                      # rho: -0.6 * 127 = -76.2
        bits(5, 8),                        # flags TRACKING | ESTIMATE_VALID
    ])
    # fmt: on
    assert len(expected_bits) == 160
    expected = int(expected_bits, 2).to_bytes(20, "big")
    assert expected == GOOD
    data, clamped = encode_with_report(make())
    assert data == expected and clamped == ()

    p = decode(expected, ref_utc_s=1240.0)
    assert p == make(north_m=-100.0, yaw_rate_rad_s=-50 * 0.001, source_east_m=-2000.5,
                     source_cov=(4.0, -76 / 127 * 2.0 * 0.5, 0.25), pos_std_m=2.0 ** (15 / 4 - 2))


# ----------------------------------------------------------------------------- property tests
@st.composite
def packets(draw: st.DrawFn) -> StatePacket:
    kw: dict[str, object] = {name: draw(st.floats(lo, hi, allow_nan=False)) for name, _step, lo, hi in LINEAR}
    std_n = 2.0 ** draw(st.floats(-4.0, 11.875))
    std_e = 2.0 ** draw(st.floats(-4.0, 11.875))
    rho = draw(st.floats(-1.0, 1.0))
    nav_std = 2.0 ** draw(st.floats(-2.0, 13.75))
    return StatePacket(
        sender_id=draw(st.integers(0, 31)),
        stamp_utc_s=draw(st.floats(0.0, 2.0e9)),
        heading_rad=draw(st.floats(-100.0, 100.0)),
        source_cov=(std_n * std_n, rho * std_n * std_e, std_e * std_e),
        flags=draw(st.integers(0, 127)),
        pos_std_m=nav_std,
        **kw,  # type: ignore[arg-type]
    )


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % TAU - math.pi)


@given(packets(), st.floats(-3000.0, 3000.0))
def test_round_trip_within_half_a_step(p: StatePacket, clock_offset_s: float) -> None:
    data, clamped = encode_with_report(p)
    assert len(data) == 20 and clamped == ()
    q = decode(data, ref_utc_s=p.stamp_utc_s + clock_offset_s)
    assert q.sender_id == p.sender_id and q.flags == p.flags
    assert abs(q.stamp_utc_s - p.stamp_utc_s) <= 0.05 + 1e-6
    for name, step, _lo, _hi in LINEAR:
        assert abs(getattr(q, name) - getattr(p, name)) <= step / 2 + EPS, name
    assert 0.0 <= q.heading_rad < TAU
    assert angle_diff(q.heading_rad, p.heading_rad) <= sp.HEADING_STEP_RAD / 2 + EPS
    # the navigation std is rounded up: never surer than the sender
    assert 1.0 - EPS <= q.pos_std_m / p.pos_std_m < sp.NAV_STD_MAX_RATIO + EPS
    # covariance: std within a factor 2**(1/16), rho within 1/254
    (pvn, pc, pve), (qvn, qc, qve) = p.source_cov, q.source_cov
    for pv, qv in ((pvn, qvn), (pve, qve)):
        ratio = math.sqrt(qv / pv)
        assert 1 / sp.STD_MAX_RATIO - EPS <= ratio <= sp.STD_MAX_RATIO + EPS
    p_rho = pc / math.sqrt(pvn * pve)
    q_rho = qc / math.sqrt(qvn * qve)
    assert abs(q_rho - p_rho) <= 1 / 254 + EPS


def make_valid(b: bytes) -> bytes:
    """Force version 2, a rho code other than -128 (byte 18) and a clear top flags bit (byte 19)."""
    return bytes([0x40 | (b[0] & 0x1F)]) + b[1:18] + bytes([b[18] if b[18] != 0x80 else 0x81, b[19] & 0x7F])


valid_packets = st.binary(min_size=20, max_size=20).map(make_valid)


@given(valid_packets, st.floats(-1e9, 1e9))
def test_every_valid_packet_decodes_psd_and_re_encodes_identically(data: bytes, ref: float) -> None:
    p = decode(data, ref)
    var_n, cov, var_e = p.source_cov
    assert var_n > 0 and var_e > 0 and sp.NAV_STD_MIN_M <= p.pos_std_m <= sp.NAV_STD_MAX_M
    assert cov * cov <= var_n * var_e * (1 + 1e-12)  # PSD up to rounding
    assert abs(p.stamp_utc_s - ref) <= sp.STAMP_MAX_OFFSET_S + 0.1
    assert encode_with_report(p) == (data, ())


# ----------------------------------------------------------------------------- edges and wrap-around
@pytest.mark.parametrize(
    ("name", "value"),
    [(n, v) for n, _s, lo, hi in LINEAR for v in (lo, hi)],
)
def test_range_edges_are_exact(name: str, value: float) -> None:
    data, clamped = encode_with_report(make(**{name: value}))
    assert clamped == ()
    assert getattr(decode(data, 1234.5), name) == pytest.approx(value, abs=EPS)


def test_cov_edges() -> None:
    lo, hi = sp.STD_MIN_M**2, sp.STD_MAX_M**2
    for cov in ((lo, lo, lo), (hi, -hi, hi), (lo, 0.0, hi)):
        data, clamped = encode_with_report(make(source_cov=cov))
        assert clamped == ()
        assert decode(data, 0.0).source_cov == pytest.approx(cov, rel=1e-12)


@pytest.mark.parametrize(("std", "code"), [(0.25, 0), (0.2500001, 1), (1.0, 8), (1.1, 9), (2.0 ** 13.75, 63)])
def test_nav_std_rounds_up_to_its_code(std: float, code: int) -> None:
    data, clamped = encode_with_report(make(pos_std_m=std))
    assert clamped == ()
    assert (int.from_bytes(data, "big") >> (160 - 84)) & 63 == code  # bits 78..83
    assert decode(data, 0.0).pos_std_m == pytest.approx(2.0 ** (code / 4 - 2), rel=1e-12)


@pytest.mark.parametrize(("std", "decoded"), [(0.0, 0.25), (0.01, 0.25), (1e5, 2.0**13.75), (1e300, 2.0**13.75)])
def test_nav_std_outside_its_range_clamps_and_is_reported(std: float, decoded: float) -> None:
    data, clamped = encode_with_report(make(pos_std_m=std))
    assert clamped == ("pos_std_m",)
    assert decode(data, 0.0).pos_std_m == pytest.approx(decoded, rel=1e-12)


def test_nav_std_defaults_to_unknown() -> None:
    p = dataclasses.replace(make(), pos_std_m=sp.NAV_STD_MAX_M)
    assert StatePacket(*dataclasses.astuple(p)[:13]).pos_std_m == sp.NAV_STD_MAX_M  # type: ignore[arg-type]
    assert decode(encode(p), 0.0).pos_std_m == sp.NAV_STD_MAX_M


# fmt: off
HEADING_CASES = [(0.0, 0), (TAU, 0), (-1e-12, 0), (TAU - 1e-12, 0), (-math.pi / 2, 768), (5 * math.pi, 512),
                 (TAU - sp.HEADING_STEP_RAD, 1023), (-sp.HEADING_STEP_RAD, 1023), (101 * TAU + 1.0, 163)]
# fmt: on


@pytest.mark.parametrize(("heading_in", "expected_code"), HEADING_CASES)
def test_heading_wraps(heading_in: float, expected_code: int) -> None:
    q = decode(encode(make(heading_rad=heading_in)), 1234.5)
    assert q.heading_rad == pytest.approx(expected_code * TAU / 1024, abs=1e-9)


WRAP = 6553.6


@pytest.mark.parametrize(
    ("stamp", "ref"),
    [
        (3 * WRAP + 1.0, 3 * WRAP - 5.0),  # packet just after a wrap, receiver clock just before
        (3 * WRAP - 1.0, 3 * WRAP + 5.0),  # packet just before a wrap, receiver clock just after
        (3 * WRAP + 0.0, 3 * WRAP + 0.0),  # exactly on the wrap: ticks 0
        (1.7e9, 1.7e9 + 3000.0),  # 3000 s old
        (1.7e9, 1.7e9 - 3000.0),  # 3000 s in the future (receiver clock behind)
        (3 * WRAP + 100.0, 3 * WRAP - 2900.0),
        (3 * WRAP - 100.0, 3 * WRAP + 2900.0),
        (0.0, -3000.0),
        (-50.0, 20.0),  # negative stamps wrap too
    ],
)
def test_stamp_unwraps_to_nearest_ref(stamp: float, ref: float) -> None:
    assert decode(encode(make(stamp_utc_s=stamp)), ref).stamp_utc_s == pytest.approx(stamp, abs=0.05 + 1e-6)


def test_stamp_ticks_on_the_wire() -> None:
    for stamp, ticks in ((0.0, 0), (0.04, 0), (0.05, 1), (6553.5, 65535), (6553.6, 0), (6553.7, 1)):
        data = encode(make(stamp_utc_s=stamp))
        assert int.from_bytes(data[1:3], "big") == ticks, stamp


# ----------------------------------------------------------------------------- clamping
# fmt: off
CLAMP_CASES = [("north_m", 1e6, 8191.5), ("east_m", -1e6, -8192.0), ("speed_mps", -0.5, 0.0),
               ("speed_mps", 10.0, 3.15), ("yaw_rate_rad_s", 1.0, 0.127), ("yaw_rate_rad_s", -1.0, -0.128),
               ("source_north_m", -9000.0, -8192.0), ("source_east_m", 1e300, 8191.5),
               ("source_vel_north_mps", 2.0, 1.27), ("source_vel_east_mps", -2.0, -1.28)]
# fmt: on


@pytest.mark.parametrize(("name", "value", "decoded"), CLAMP_CASES)
def test_out_of_range_values_clamp_and_are_reported(name: str, value: float, decoded: float) -> None:
    data, clamped = encode_with_report(make(**{name: value}))
    assert clamped == (name,)
    assert getattr(decode(data, 1234.5), name) == pytest.approx(decoded, abs=EPS)
    assert encode(make(**{name: value})) == data


@pytest.mark.parametrize(
    ("cov", "decoded"),
    [
        ((0.0, 0.0, 0.0), (2.0**-8, 0.0, 2.0**-8)),
        ((-1.0, 0.0, 4.0), (2.0**-8, 0.0, 4.0)),
        ((1e-6, 0.0, 1e-6), (2.0**-8, 0.0, 2.0**-8)),
        ((1e60, 0.0, 4.0), (2.0**23.75, 0.0, 4.0)),
        ((1e8, 0.0, 4.0), (2.0**23.75, 0.0, 4.0)),  # 10 km: above the 3.8 km top of version 2
        ((4.0, 3.0, 1.0), (4.0, 2.0, 1.0)),  # |rho| = 1.5 -> 1
        ((0.0, 1.0, 4.0), (2.0**-8, 0.0, 4.0)),  # a covariance term with a zero variance
        ((1e-300, -1e308, 1e-300), (2.0**-8, -(2.0**-8), 2.0**-8)),  # cov / std overflows
    ],
)
def test_cov_clamps_and_is_reported(cov: tuple[float, float, float], decoded: tuple[float, ...]) -> None:
    data, clamped = encode_with_report(make(source_cov=cov))
    assert clamped == ("source_cov",)
    assert decode(data, 0.0).source_cov == pytest.approx(decoded, rel=1e-12, abs=1e-15)


def test_rho_of_psd_input_slightly_above_one_is_not_reported() -> None:
    assert encode_with_report(make(source_cov=(4.0, 2.0 * (1 + 1e-12), 1.0)))[1] == ()


def test_flag_bits_outside_seven_are_dropped_and_reported() -> None:
    data, clamped = encode_with_report(make(flags=0x80 | sp.FLAG_ABORT))
    assert clamped == ("flags",)
    assert decode(data, 0.0).flags == sp.FLAG_ABORT
    assert decode(encode(make(flags=sp.FLAGS_MASK)), 0.0).flags == 127


def test_several_clamped_fields_reported_in_wire_order() -> None:
    p = make(speed_mps=9.0, north_m=1e5, source_cov=(0.0, 0.0, 1.0), flags=-1, pos_std_m=0.0)
    assert encode_with_report(p)[1] == ("north_m", "speed_mps", "pos_std_m", "source_cov", "flags")


# ----------------------------------------------------------------------------- input errors
FLOAT_FIELDS = [
    f.name for f in dataclasses.fields(StatePacket) if f.name not in ("sender_id", "flags", "source_cov")
]


@pytest.mark.parametrize("name", FLOAT_FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_raise_naming_the_field(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=rf"StatePacket\.{name} must be finite"):
        encode(make(**{name: bad}))


@pytest.mark.parametrize("index", [0, 1, 2])
def test_non_finite_cov_raises_naming_the_element(index: int) -> None:
    cov = [4.0, 0.0, 1.0]
    cov[index] = math.nan
    with pytest.raises(ValueError, match=rf"source_cov\[{index}\] must be finite"):
        encode(make(source_cov=tuple(cov)))


@pytest.mark.parametrize("sender", [-1, 0, 31, 32, 1000])
def test_sender_id_is_never_clamped(sender: int) -> None:
    if 0 <= sender <= 31:
        assert decode(encode(make(sender_id=sender)), 0.0).sender_id == sender
    else:
        with pytest.raises(ValueError, match=r"sender_id must be in 0\.\.31"):
            encode(make(sender_id=sender))


# ----------------------------------------------------------------------------- decode errors


@pytest.mark.parametrize("n", [0, 1, 19, 21, 32])
def test_wrong_length_raises_with_length_and_hex(n: int) -> None:
    data = (GOOD * 2)[:n]
    with pytest.raises(PacketError, match=rf"20 bytes, got {n}: {data.hex() or '.empty.'}$"):
        decode(data, 0.0)


@pytest.mark.parametrize("version", [0, 1, 3, 7])
def test_unknown_version_raises(version: int) -> None:
    data = bytes([(version << 5) | (GOOD[0] & 0x1F)]) + GOOD[1:]
    with pytest.raises(PacketError, match=rf"unknown state packet version {version} .*{data.hex()}"):
        decode(data, 0.0)


def test_reserved_top_flag_bit_raises_but_topside_flag_64_is_carried_through() -> None:
    with pytest.raises(PacketError, match="reserved top bit of the flags byte is set"):
        decode(GOOD[:19] + bytes([GOOD[19] | 0x80]), 0.0)
    assert decode(GOOD[:19] + bytes([GOOD[19] | sp.FLAG_TOPSIDE]), 0.0).flags == 5 | 64


def test_invalid_rho_code_raises() -> None:
    data = GOOD[:18] + b"\x80" + GOOD[19:]
    with pytest.raises(PacketError, match="correlation code -128"):
        decode(data, 0.0)


def test_packet_error_is_value_error_bytes_like_accepted_and_ref_checked() -> None:
    assert issubclass(PacketError, ValueError)
    assert decode(bytearray(GOOD), 1234.0) == decode(memoryview(GOOD), 1234.0) == decode(GOOD, 1234.0)
    for ref in (math.nan, math.inf, 1e308):
        with pytest.raises(ValueError, match="ref_utc_s must be a finite time"):
            decode(GOOD, ref)
