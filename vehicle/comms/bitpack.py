"""MSB-first bit packing and float quantization for the modem codecs.

:class:`BitWriter` appends unsigned or two's-complement signed fields of any
positive width, most significant bit first; :class:`BitReader` reads them back in
the same order. Both are strict: a value that does not fit its field, or a read past
the end, raises ``ValueError``. Clamping belongs to the quantization helpers
(:func:`quantize`, :func:`quantize_unsigned`, :func:`quantize_signed`), which round
``x / step`` to the nearest integer, halves upwards (``floor(q + 0.5)``: deterministic,
unlike banker's ``round``), clamp the code into the field's range and report whether
clamping happened. "Clamped" means exactly that the rounded code fell outside the
range, i.e. the decoded value may be more than half a step away from the input.
"""

from __future__ import annotations

import math
from typing import NamedTuple


def uint_range(width: int) -> tuple[int, int]:
    """Inclusive code range of an unsigned field of ``width`` bits."""
    _check_width(width)
    return 0, (1 << width) - 1


def int_range(width: int) -> tuple[int, int]:
    """Inclusive code range of a two's-complement signed field of ``width`` bits."""
    _check_width(width)
    return -(1 << (width - 1)), (1 << (width - 1)) - 1


def _check_width(width: int) -> None:
    if width < 1:
        raise ValueError(f"field width must be at least 1 bit, got {width}")


class BitWriter:
    """Accumulates fields MSB-first; :meth:`to_bytes` pads the last byte with zeros."""

    def __init__(self) -> None:
        self._acc = 0
        self._nbits = 0

    @property
    def bit_length(self) -> int:
        """Number of bits written so far."""
        return self._nbits

    def write_uint(self, value: int, width: int) -> None:
        lo, hi = uint_range(width)
        if not lo <= value <= hi:
            raise ValueError(f"unsigned value {value} does not fit in {width} bits ({lo}..{hi})")
        self._acc = (self._acc << width) | value
        self._nbits += width

    def write_int(self, value: int, width: int) -> None:
        lo, hi = int_range(width)
        if not lo <= value <= hi:
            raise ValueError(f"signed value {value} does not fit in {width} bits ({lo}..{hi})")
        self.write_uint(value & ((1 << width) - 1), width)

    def to_bytes(self) -> bytes:
        nbytes = (self._nbits + 7) // 8
        pad = nbytes * 8 - self._nbits
        return (self._acc << pad).to_bytes(nbytes, "big")


class BitReader:
    """Reads fields MSB-first from ``data``."""

    def __init__(self, data: bytes | bytearray | memoryview) -> None:
        self._acc = int.from_bytes(bytes(data), "big")
        self._remaining = 8 * len(data)

    @property
    def bits_remaining(self) -> int:
        return self._remaining

    def read_uint(self, width: int) -> int:
        _check_width(width)
        if width > self._remaining:
            raise ValueError(f"cannot read {width} bits: only {self._remaining} left")
        self._remaining -= width
        return (self._acc >> self._remaining) & ((1 << width) - 1)

    def read_int(self, width: int) -> int:
        raw = self.read_uint(width)
        return raw - (1 << width) if raw >> (width - 1) else raw


class Quantized(NamedTuple):
    code: int
    clamped: bool


def quantize(x: float, step: float, lo: int, hi: int) -> Quantized:
    """Round ``x / step`` to the nearest integer (halves up) and clamp it to ``lo..hi``.

    ``x`` must be finite (``ValueError`` otherwise); ``step`` must be positive.
    """
    if not math.isfinite(x):
        raise ValueError(f"cannot quantize non-finite value {x}")
    if not step > 0:
        raise ValueError(f"quantization step must be positive, got {step}")
    if lo > hi:
        raise ValueError(f"empty code range {lo}..{hi}")
    q = x / step
    if not math.isfinite(q):  # a huge x over a small step: certainly out of range
        return Quantized(hi if q > 0 else lo, True)
    code = math.floor(q + 0.5)
    if code < lo:
        return Quantized(lo, True)
    if code > hi:
        return Quantized(hi, True)
    return Quantized(code, False)


def quantize_unsigned(x: float, step: float, width: int) -> Quantized:
    """:func:`quantize` into the range of an unsigned ``width``-bit field."""
    return quantize(x, step, *uint_range(width))


def quantize_signed(x: float, step: float, width: int) -> Quantized:
    """:func:`quantize` into the range of a two's-complement ``width``-bit field."""
    return quantize(x, step, *int_range(width))
