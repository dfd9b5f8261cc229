"""Text-level framing and field formats of the WHOI Micro-Modem serial sentences (pure).

Reference: ``shared/reference/micromodem.md`` §1 "Sentence framing".

* Shape ``$`` + ID + ``,``-separated fields + ``*`` + 2 hex digits + CR LF **[2]**. Fields are
  trimmed of surrounding whitespace on input **[2]**.
* Checksum: XOR of every byte strictly between ``$`` and ``*``. Written UPPERCASE, accepted in
  either case on input; a line without ``*CS`` is accepted but flagged **[S]**.

:func:`split_sentence` raises a :class:`ProtocolError` subclass carrying the raw line, so a
driver can count, log and skip it (design.md, "Config and errors"). The field codecs at the end
read and write the typed fields (integers, numbers, hex payloads, modem time stamps). The
streaming side (bytes -> lines) is :class:`drivers.micromodem.protocol.LineSplitter`.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from decimal import Decimal
from functools import reduce
from typing import Any, Generic, TypeVar

_ID_RE = re.compile(r"[A-Z]{2}[A-Z0-9]{2,8}")
_CHECKSUM_RE = re.compile(rb"[0-9A-Fa-f]{2}")
_NOT_PRINTABLE_RE = re.compile(rb"[^\x20-\x7e]")
_FORBIDDEN_IN_FIELD_RE = re.compile(r"[^\x20-\x7e]|[$*,]")


# --------------------------------------------------------------------------- errors


class ProtocolError(Exception):
    """A line that is not a valid Micro-Modem sentence. ``raw`` is the offending line, as received."""

    def __init__(self, reason: str, raw: bytes | str = b"") -> None:
        self.reason = reason
        self.raw = raw.encode("utf-8", "replace") if isinstance(raw, str) else bytes(raw)
        super().__init__(f"{reason}: {self.raw!r}")


class FramingError(ProtocolError):
    """Not shaped like a sentence: no leading ``$``, a bad sentence ID, a stray ``$``."""


class NonAsciiError(FramingError):
    """The line holds a byte outside printable ASCII (0x20-0x7E)."""


class ChecksumError(ProtocolError):
    """The ``*CS`` field is malformed, does not match, or is missing where one was required."""


class FieldCountError(ProtocolError):
    """A known sentence with too few or too many fields."""


class FieldValueError(ProtocolError):
    """A known sentence with a field of the wrong type or out of range (empty, non-numeric, bad hex)."""


class EncodeError(ValueError):
    """A message that cannot be written as a sentence (a field with ``,``/``*``/``$``, a value
    out of range). This is a programming error on our side, not bad input from a device."""


# --------------------------------------------------------------------------- framing


def nmea_checksum(body: bytes) -> int:
    """XOR of ``body``, the bytes strictly between ``$`` and ``*`` (§1, **[S]**)."""
    return reduce(lambda acc, b: acc ^ b, body, 0)


def frame_sentence(sentence_id: str, fields: Sequence[str]) -> bytes:
    """One full output line: ``$ID,f1,...*CS\\r\\n`` with an UPPERCASE checksum (§1, §9).

    Raises :class:`EncodeError` if the ID is malformed or a field holds a character that would
    change the framing (``,``, ``*``, ``$``, non-printable) or surrounding whitespace (which a
    reader trims, so it would not survive a round trip)."""
    if not _ID_RE.fullmatch(sentence_id):
        raise EncodeError(f"bad sentence ID {sentence_id!r}")
    for i, text in enumerate(fields, start=1):
        if _FORBIDDEN_IN_FIELD_RE.search(text) or text != text.strip():
            raise EncodeError(f"{sentence_id} field {i} cannot be written: {text!r}")
    body = ",".join([sentence_id, *fields]).encode("ascii")
    return b"$" + body + b"*" + f"{nmea_checksum(body):02X}".encode("ascii") + b"\r\n"


@dataclass(frozen=True)
class RawSentence:
    """A framed line split into its sentence ID and trimmed fields (checksum already verified)."""

    sentence_id: str
    fields: tuple[str, ...]
    checksum_present: bool


def split_sentence(line: str | bytes, *, require_checksum: bool = False) -> RawSentence:
    """Check the framing and checksum of one line and split it into fields.

    ``line`` may carry its CR/LF terminator and surrounding whitespace. A line without ``*CS``
    is accepted with ``checksum_present=False`` (§1 **[S]**: both reference clients accept it)
    unless ``require_checksum`` is set. Note that a line cut short before its ``*`` looks exactly
    like one sent without a checksum; a driver that cannot tolerate that should require one.

    Raises :class:`NonAsciiError`, :class:`FramingError` or :class:`ChecksumError`.
    """
    raw = line.encode("utf-8", "replace") if isinstance(line, str) else bytes(line)
    data = raw.strip(b" \t\r\n")
    if _NOT_PRINTABLE_RE.search(data):
        raise NonAsciiError("byte outside printable ASCII", raw)
    if not data.startswith(b"$"):
        raise FramingError("does not start with '$'", raw)
    star = data.find(b"*")
    if star >= 0:
        body, cs_text = data[1:star], data[star + 1 :]
        if not _CHECKSUM_RE.fullmatch(cs_text):
            raise ChecksumError("malformed checksum field (expected 2 hex digits)", raw)
        computed = nmea_checksum(body)
        if int(cs_text, 16) != computed:
            raise ChecksumError(
                f"checksum mismatch: line says {cs_text.decode().upper()}, computed {computed:02X}", raw
            )
    elif require_checksum:
        raise ChecksumError("missing checksum", raw)
    else:
        body = data[1:]
    if b"$" in body:
        raise FramingError("'$' inside a sentence", raw)
    parts = body.decode("ascii").split(",")
    if not _ID_RE.fullmatch(parts[0]):
        raise FramingError(f"bad sentence ID {parts[0]!r}", raw)
    return RawSentence(parts[0], tuple(p.strip() for p in parts[1:]), star >= 0)


# --------------------------------------------------------------------------- field codecs

T = TypeVar("T")

MINI_PACKET_MAX = 0x1FFF
"""A mini-packet carries 13 bits of user data (§3 **[2]**)."""
_TIME_OF_DAY = r"(?:[01][0-9]|2[0-3])[0-5][0-9][0-5][0-9]"


@dataclass(frozen=True)
class FieldCodec(Generic[T]):
    """How one field is read (``decode``, raising :class:`FieldValueError`) and written (``encode``).
    An ``optional`` codec reads an empty field as ``None``; a reader also treats a missing
    trailing optional field as ``None``, and a writer leaves trailing ``None`` fields out."""

    kind: str
    decode: Callable[[str], T]
    encode: Callable[[T], str]
    optional: bool = False


def optional(codec: FieldCodec[T]) -> FieldCodec[T | None]:
    """``codec``, with an empty (or absent trailing) field read as ``None``."""

    def decode(text: str) -> T | None:
        return None if text == "" else codec.decode(text)

    def encode(value: T | None) -> str:
        return "" if value is None else codec.encode(value)

    return FieldCodec(codec.kind, decode, encode, optional=True)


def _codec(
    kind: str, pattern: str, what: str, read: Callable[[str], T], write: Callable[[T], str]
) -> FieldCodec[T]:
    """A codec accepting exactly the texts that fully match ``pattern``."""
    compiled = re.compile(pattern)

    def decode(text: str) -> T:
        if not compiled.fullmatch(text):
            raise FieldValueError(f"expected {what}, found {text!r}")
        return read(text)

    return FieldCodec(kind, decode, write)


def _write_uint(value: int) -> str:
    if value < 0:
        raise EncodeError(f"negative value {value} for an unsigned field")
    return str(value)


def _write_float(value: float) -> str:
    """Shortest text that reads back as the same float, positional (no exponent, no ``nan``)."""
    if not math.isfinite(value):
        raise EncodeError(f"non-finite number {value}")
    return format(Decimal(repr(float(value))), "f")


def _write_mini(value: int) -> str:
    if not 0 <= value <= MINI_PACKET_MAX:
        raise EncodeError(f"mini-packet value {value:#x} is outside 13 bits")
    return f"{value:04X}"


def _read_time_of_day(text: str) -> float:
    """``hhmmss[.s...]`` -> seconds of day. The fraction is a decimal fraction of a second with any
    number of digits (acomms wrongly reads it as whole microseconds: §2 **[S]**)."""
    return float(f"{3600 * int(text[:2]) + 60 * int(text[2:4]) + int(text[4:6])}{text[6:]}")


def format_time_of_day(seconds: float, decimals: int) -> str:
    """Seconds of day -> ``hhmmss`` plus exactly ``decimals`` digits after a point (none if 0)."""
    scale = 10**decimals
    if not (math.isfinite(seconds) and 0 <= round(seconds * scale) < 86400 * scale):
        raise EncodeError(f"time of day {seconds} s is outside [0, 86400)")
    whole, frac = divmod(round(seconds * scale), scale)
    hms = f"{whole // 3600:02d}{whole // 60 % 60:02d}{whole % 60:02d}"
    return f"{hms}.{frac:0{decimals}d}" if decimals else hms


def _read_date(text: str) -> dt.date:
    try:
        return dt.date(int(text[:4]), int(text[4:6]), int(text[6:8]))
    except ValueError:
        raise FieldValueError(f"expected a date YYYYMMDD, found {text!r}") from None


def _write_date(value: dt.date) -> str:
    return f"{value.year:04d}{value.month:02d}{value.day:02d}"


UINT = _codec("uint", r"[0-9]+", "an unsigned integer", int, _write_uint)
INT = _codec("int", r"[+-]?[0-9]+", "an integer", int, str)
FLOAT = _codec(
    "float", r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", "a number", float, _write_float
)
BOOL = _codec("bool", r"[01]", "0 or 1", lambda t: t == "1", lambda v: "1" if v else "0")
HEX = _codec("hex", r"(?:[0-9A-Fa-f]{2})*", "even-length hex", bytes.fromhex, lambda v: v.hex().upper())
"""Payload hex: UPPERCASE out, either case in (acomms and goby write lowercase: §1 **[S]**)."""
MINI = _codec("mini", r"[0-9A-Fa-f]{1,3}|[01][0-9A-Fa-f]{3}", "hex 0-1FFF", lambda t: int(t, 16), _write_mini)
NAME = _codec("name", r".+", "a non-empty name", str, str)
TEXT = _codec("text", r".*", "text", str, str)
HHMMSS = _codec(
    "hhmmss", _TIME_OF_DAY, "hhmmss", lambda t: int(_read_time_of_day(t)), lambda v: format_time_of_day(v, 0)
)
"""``hhmmss`` <-> whole seconds of day."""
TIME_OF_DAY_4 = _codec(
    "time_of_day",
    _TIME_OF_DAY + r"(?:\.[0-9]+)?",
    "hhmmss.ssss",
    _read_time_of_day,
    lambda v: format_time_of_day(v, 4),
)
"""``hhmmss.ssss`` <-> seconds of day: MM1 TOA resolution, 0.1 ms (§5 **[2]**)."""
TIME_OF_DAY_6 = dataclasses.replace(TIME_OF_DAY_4, encode=lambda v: format_time_of_day(v, 6))
"""As ``TIME_OF_DAY_4``, written with 6 decimals so acomms' microsecond reading is right (§2, §9)."""
DATE = _codec("date", r"[0-9]{8}", "a date YYYYMMDD", _read_date, _write_date)
DATE_TIME = _codec(
    "date_time",
    r"[0-9]{8}" + _TIME_OF_DAY + r"(?:\.[0-9]+)?",
    "YYYYMMDDhhmmss.ffffff",
    lambda t: (_read_date(t[:8]), _read_time_of_day(t[8:])),
    lambda v: _write_date(v[0]) + format_time_of_day(v[1], 6),
)
"""The MM2 ``$CACST`` TOA ``YYYYMMDDhhmmss.ffffff`` <-> (date, seconds of day), written with
exactly 6 decimals (§2 **[S]**, §9)."""


# --------------------------------------------------------------------------- field helpers


def check_field_count(sentence_id: str, values: Sequence[str], low: int, high: int | None) -> None:
    """Raise :class:`FieldCountError` unless ``low <= len(values) <= high`` (``None``: no upper bound)."""
    if len(values) < low or (high is not None and len(values) > high):
        expected = f"{low}" if low == high else f"{low}..{high if high is not None else ''}"
        raise FieldCountError(f"{sentence_id} expects {expected} fields, found {len(values)}")


def decode_field(sentence_id: str, index: int, name: str, codec: FieldCodec[Any], text: str) -> Any:
    """Decode field ``index`` (0-based, reported 1-based), naming it in any error."""
    try:
        return codec.decode(text)
    except FieldValueError as err:
        raise FieldValueError(f"{sentence_id} field {index + 1} ({name}): {err.reason}") from None


def decode_named(
    sentence_id: str, values: Sequence[str], start: int, layout: Sequence[tuple[str, FieldCodec[Any]]]
) -> dict[str, Any]:
    """Decode consecutive fields from ``values[start]`` by a ``(name, codec)`` layout; an absent
    trailing optional field reads as ``None``."""
    out: dict[str, Any] = {}
    for offset, (name, codec) in enumerate(layout):
        i = start + offset
        out[name] = decode_field(sentence_id, i, name, codec, values[i]) if i < len(values) else None
    return out


def encode_values(sentence_id: str, values: Sequence[Any], codecs: Sequence[FieldCodec[Any]]) -> list[str]:
    """Encode ``values`` with their codecs; trailing ``None`` (optional) values are left out."""
    values = list(values)
    while values and values[-1] is None and codecs[len(values) - 1].optional:
        values.pop()
    out = []
    for i, (value, codec) in enumerate(zip(values, codecs), start=1):
        if value is None and not codec.optional:
            raise EncodeError(f"{sentence_id} field {i} is required")
        out.append(codec.encode(value))
    return out


# --------------------------------------------------------------------------- typed sentence base


@functools.cache
def _value_field_names(cls: type[Sentence]) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.name != "checksum_present")


@dataclass(frozen=True)
class Sentence:
    """Base of every typed sentence. ``checksum_present`` is ``False`` for a line read without
    ``*CS`` (accepted, §1 **[S]**); it takes no part in equality and ``encode`` always writes one."""

    SENTENCE_ID: ClassVar[str] = ""
    LAYOUT: ClassVar[tuple[FieldCodec[Any], ...]] = ()

    checksum_present: bool = field(default=True, kw_only=True, compare=False, repr=False)

    @property
    def sentence_id(self) -> str:
        """The 5-character ID, e.g. ``"CARXD"``."""
        return self.SENTENCE_ID

    @classmethod
    def from_fields(cls, values: Sequence[str], *, checksum_present: bool = True) -> Self:
        """Build from the trimmed fields after the ID, by ``LAYOUT``."""
        names = _value_field_names(cls)
        required = sum(1 for c in cls.LAYOUT if not c.optional)
        check_field_count(cls.SENTENCE_ID, values, required, len(cls.LAYOUT))
        decoded = decode_named(cls.SENTENCE_ID, values, 0, list(zip(names, cls.LAYOUT)))
        return cls(**decoded, checksum_present=checksum_present)

    def to_fields(self) -> list[str]:
        """The fields after the ID, as written on the wire."""
        values = [getattr(self, name) for name in _value_field_names(type(self))]
        return encode_values(self.SENTENCE_ID, values, self.LAYOUT)


@dataclass(frozen=True)
class UnknownSentence(Sentence):
    """A well-formed sentence of a type we do not decode (``$SNTTA``, ``$CATMS``, ``$UPDONE``...).
    Reported, not an error (issue 4)."""

    talker: str
    type: str
    fields: tuple[str, ...]

    @property
    def sentence_id(self) -> str:
        return self.talker + self.type

    def to_fields(self) -> list[str]:
        return list(self.fields)
