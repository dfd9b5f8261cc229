"""BitWriter/BitReader (MSB-first) and the quantization helpers."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehicle.comms.bitpack import (
    BitReader,
    BitWriter,
    int_range,
    quantize,
    quantize_signed,
    quantize_unsigned,
    uint_range,
)


def test_ranges() -> None:
    assert uint_range(1) == (0, 1)
    assert uint_range(8) == (0, 255)
    assert int_range(1) == (-1, 0)
    assert int_range(8) == (-128, 127)
    assert int_range(16) == (-32768, 32767)
    with pytest.raises(ValueError, match="at least 1 bit"):
        uint_range(0)


def test_msb_first_layout() -> None:
    w = BitWriter()
    w.write_uint(1, 1)  # 1
    w.write_uint(0b010, 3)  # 010
    w.write_int(-1, 4)  # 1111
    w.write_int(-2, 3)  # 110
    assert w.bit_length == 11
    # 1010 1111 110 + 5 zero bits of padding
    assert w.to_bytes() == bytes([0b10101111, 0b11000000])


def test_wide_fields_span_bytes() -> None:
    w = BitWriter()
    w.write_uint(0b101, 3)
    w.write_uint(0x1234, 16)
    w.write_int(-5, 5)
    assert w.to_bytes() == int("101" + format(0x1234, "016b") + "11011", 2).to_bytes(3, "big")
    r = BitReader(w.to_bytes())
    assert (r.read_uint(3), r.read_uint(16), r.read_int(5), r.bits_remaining) == (5, 0x1234, -5, 0)


def test_empty_writer() -> None:
    assert BitWriter().to_bytes() == b""


@pytest.mark.parametrize(("value", "width"), [(-1, 3), (8, 3), (2, 1)])
def test_write_uint_rejects_values_that_do_not_fit(value: int, width: int) -> None:
    with pytest.raises(ValueError, match="does not fit"):
        BitWriter().write_uint(value, width)


@pytest.mark.parametrize(("value", "width"), [(-5, 3), (4, 3), (1, 1)])
def test_write_int_rejects_values_that_do_not_fit(value: int, width: int) -> None:
    with pytest.raises(ValueError, match="does not fit"):
        BitWriter().write_int(value, width)


def test_read_past_end_raises() -> None:
    r = BitReader(b"\xff")
    assert r.read_uint(5) == 31
    with pytest.raises(ValueError, match="only 3 left"):
        r.read_uint(4)
    assert r.read_int(3) == -1


def test_signed_edges() -> None:
    w = BitWriter()
    for v in (-128, 127, 0, -1):
        w.write_int(v, 8)
    assert w.to_bytes() == bytes([0x80, 0x7F, 0x00, 0xFF])
    r = BitReader(w.to_bytes())
    assert [r.read_int(8) for _ in range(4)] == [-128, 127, 0, -1]


@st.composite
def _fields(draw: st.DrawFn) -> list[tuple[int, bool, int]]:
    out = []
    for _ in range(draw(st.integers(0, 20))):
        width = draw(st.integers(1, 40))
        signed = draw(st.booleans())
        lo, hi = int_range(width) if signed else uint_range(width)
        out.append((width, signed, draw(st.integers(lo, hi))))
    return out


@given(_fields())
def test_round_trip(fields: list[tuple[int, bool, int]]) -> None:
    w = BitWriter()
    for width, signed, value in fields:
        (w.write_int if signed else w.write_uint)(value, width)
    total = sum(f[0] for f in fields)
    data = w.to_bytes()
    assert w.bit_length == total and len(data) == (total + 7) // 8
    r = BitReader(data)
    for width, signed, value in fields:
        assert (r.read_int(width) if signed else r.read_uint(width)) == value
    assert r.bits_remaining == len(data) * 8 - total
    if r.bits_remaining:
        assert r.read_uint(r.bits_remaining) == 0  # padding is zeros


def test_quantize_rounds_to_nearest_halves_up() -> None:
    assert quantize(0.374, 0.25, -10, 10) == (1, False)
    assert quantize(0.375, 0.25, -10, 10) == (2, False)
    assert quantize(-0.375, 0.25, -10, 10) == (-1, False)
    assert quantize(-0.376, 0.25, -10, 10) == (-2, False)
    assert quantize(2.5, 1.0, 0, 10) == (3, False)  # not banker's rounding


def test_quantize_clamps_and_reports() -> None:
    assert quantize_unsigned(-0.01, 0.05, 6) == (0, False)  # rounds to 0: within half a step
    assert quantize_unsigned(-0.03, 0.05, 6) == (0, True)
    assert quantize_unsigned(3.17, 0.05, 6) == (63, False)
    assert quantize_unsigned(3.18, 0.05, 6) == (63, True)
    assert quantize_signed(1e6, 0.25, 16) == (32767, True)
    assert quantize_signed(-1e6, 0.25, 16) == (-32768, True)
    assert quantize_signed(1e308, 1e-10, 8) == (127, True)  # x / step overflows
    assert quantize_signed(-1e308, 1e-10, 8) == (-128, True)


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf])
def test_quantize_rejects_non_finite(x: float) -> None:
    with pytest.raises(ValueError, match="non-finite"):
        quantize(x, 1.0, 0, 1)


def test_quantize_rejects_bad_step_and_range() -> None:
    with pytest.raises(ValueError, match="step"):
        quantize(1.0, 0.0, 0, 1)
    with pytest.raises(ValueError, match="empty"):
        quantize(1.0, 1.0, 1, 0)


@given(st.floats(-8192.0, 8191.75), st.sampled_from([0.25, 0.1, 0.01, 0.001]))
def test_quantize_error_within_half_step_inside_range(x: float, step: float) -> None:
    lo, hi = math.floor(-8192.0 / step), math.ceil(8191.75 / step)
    code, clamped = quantize(x, step, lo, hi)
    assert not clamped
    assert abs(code * step - x) <= step / 2 * (1 + 1e-9)
