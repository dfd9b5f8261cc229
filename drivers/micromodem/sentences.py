"""Typed Micro-Modem sentences: the frozen-dataclass base, and the configuration, clock, status,
data-transfer and mini-packet sentences. (Ranging and statistics sentences: :mod:`.protocol`.)

Reference: ``shared/reference/micromodem.md`` §2 (configuration, clock, status) and §3 (data
transfer, mini-packets); each class quotes its confidence tag. Field names carry units (``_s``);
times of day are seconds since 00:00 UTC; frame numbers are the modem's 1-based ones.

A class reads itself from its trimmed fields (:meth:`Sentence.from_fields`, raising
:class:`FieldCountError` / :class:`FieldValueError`) and writes them back (:meth:`Sentence.to_fields`,
raising :class:`EncodeError`). A simple sentence declares ``LAYOUT``, one codec per dataclass
field in order; optional fields come last and may be left out on the wire.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

from . import nmea
from .fields import check_field_count, decode_field, decode_named, encode_values
from .nmea import BOOL, HEX, HHMMSS, INT, MINI, NAME, TEXT, UINT, FieldCodec, optional

# --------------------------------------------------------------------------- typed sentence base


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}  # per sentence class (every sentence read or written asks)


def _value_field_names(cls: type[Sentence]) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls) if f.name != "checksum_present")
    return names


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
        required = sum(1 for c in cls.LAYOUT if not c.optional)
        check_field_count(cls.SENTENCE_ID, values, required, len(cls.LAYOUT))
        decoded = decode_named(cls.SENTENCE_ID, values, 0, list(zip(_value_field_names(cls), cls.LAYOUT)))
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


# --------------------------------------------------------------- configuration and clock (§2)


@dataclass(frozen=True)
class _NameValue(Sentence):
    name: str
    value: str
    LAYOUT = (NAME, TEXT)


@dataclass(frozen=True)
class ConfigSet(_NameValue):
    """``$CCCFG,NAME,VALUE``: set an NVRAM parameter (§2 **[2]**)."""

    SENTENCE_ID = "CCCFG"


@dataclass(frozen=True)
class ConfigValue(_NameValue):
    """``$CACFG,NAME,VALUE``: echo of a ``$CCCFG`` or one answer to ``$CCCFQ``; a group header
    line has an empty value (§2 **[2]**)."""

    SENTENCE_ID = "CACFG"


@dataclass(frozen=True)
class ConfigQuery(Sentence):
    """``$CCCFQ,NAME``: query a parameter, a group, ``ALL`` (MM1) or ``TOP`` (MM2) (§2 **[2]**)."""

    SENTENCE_ID = "CCCFQ"
    LAYOUT = (NAME,)
    name: str


@dataclass(frozen=True)
class _Clock(Sentence):
    """``YYYY,MM,DD,hh,mm,ss`` as an aware UTC datetime with whole seconds."""

    utc: dt.datetime

    @classmethod
    def from_fields(cls, values: Sequence[str], *, checksum_present: bool = True) -> Self:
        check_field_count(cls.SENTENCE_ID, values, 6, 6)
        y, mo, d, h, mi, s = (decode_field(cls.SENTENCE_ID, i, "time", UINT, t) for i, t in enumerate(values))
        try:
            utc = dt.datetime(y, mo, d, h, mi, s, tzinfo=dt.UTC)
        except (ValueError, OverflowError) as err:
            raise nmea.FieldValueError(f"{cls.SENTENCE_ID}: not a valid date and time ({err})") from None
        return cls(utc, checksum_present=checksum_present)

    def to_fields(self) -> list[str]:
        if self.utc.utcoffset() is None or self.utc.microsecond:
            raise nmea.EncodeError(f"{self.SENTENCE_ID} needs an aware datetime with whole seconds")
        t = self.utc.astimezone(dt.UTC)
        return [f"{t.year:04d}", *(f"{v:02d}" for v in (t.month, t.day, t.hour, t.minute, t.second))]


@dataclass(frozen=True)
class ClockSet(_Clock):
    """``$CCCLK,YYYY,MM,DD,hh,mm,ss``: set the MM1 clock; for synchronous navigation send the
    *next* second just after a PPS edge (§2 **[2]**, timing **[S]**)."""

    SENTENCE_ID = "CCCLK"


@dataclass(frozen=True)
class ClockValue(_Clock):
    """``$CACLK,YYYY,MM,DD,hh,mm,ss``: the modem's clock (§2 **[2]**)."""

    SENTENCE_ID = "CACLK"


@dataclass(frozen=True)
class Revision(Sentence):
    """``$CAREV,hhmmss,IDENT,VERSION``: firmware revision and heartbeat; ``IDENT`` is ``INIT``
    right after a boot (§2 **[2]**)."""

    SENTENCE_ID = "CAREV"
    LAYOUT = (HHMMSS, NAME, TEXT)
    time_of_day_s: int
    ident: str
    version: str

    @property
    def is_boot(self) -> bool:
        """True for the ``INIT`` line a modem prints as it boots (reboot detection)."""
        return self.ident == "INIT"


@dataclass(frozen=True)
class ModemError(Sentence):
    """``$CAERR,hhmmss,MODULE,NUMBER[,MESSAGE]``: module ``NMEA`` = bad or unknown command
    (goby); ``DATA_TIMEOUT,<frame#>`` has no message (acomms) (§2 **[S]**). A message holding
    commas is rejoined; an empty one reads as ``None``."""

    SENTENCE_ID = "CAERR"
    LAYOUT = (HHMMSS, NAME, INT, optional(TEXT))
    time_of_day_s: int
    module: str
    number: int
    message: str | None = None

    @classmethod
    def from_fields(cls, values: Sequence[str], *, checksum_present: bool = True) -> Self:
        check_field_count(cls.SENTENCE_ID, values, 3, None)
        joined = [*values[:3], ",".join(values[3:])] if len(values) > 3 else list(values)
        return super().from_fields(joined, checksum_present=checksum_present)

    def to_fields(self) -> list[str]:
        head = encode_values(self.SENTENCE_ID, [self.time_of_day_s, self.module, self.number], self.LAYOUT)
        return head if self.message is None else [*head, *self.message.split(",")]


@dataclass(frozen=True)
class ModemMessage(Sentence):
    """``$CAMSG,TYPE,NUMBER``: a transaction notice such as ``BAD_CRC`` (or ``Bad CRC``) or
    ``PACKET_TIMEOUT`` (§2 **[2]**)."""

    SENTENCE_ID = "CAMSG"
    LAYOUT = (NAME, INT)
    kind: str
    number: int


# ------------------------------------------------------------------------ data transfer (§3)


@dataclass(frozen=True)
class _Cycle(Sentence):
    cmd: int
    src: int
    dest: int
    rate: int
    ack: bool
    nframes: int
    LAYOUT = (UINT, UINT, UINT, UINT, BOOL, UINT)


@dataclass(frozen=True)
class CycleInit(_Cycle):
    """``$CCCYC,CMD,SRC,DEST,RATE,ACK,NFRAMES``: start a cycle; ``CMD`` is deprecated (send 0)
    (§3 **[2]**)."""

    SENTENCE_ID = "CCCYC"


@dataclass(frozen=True)
class CycleInitReport(_Cycle):
    """``$CACYC,...``: echo of a ``$CCCYC``, or a cycle-init received acoustically (the remote's
    values) (§3 **[2]**)."""

    SENTENCE_ID = "CACYC"


@dataclass(frozen=True)
class DataRequest(Sentence):
    """``$CADRQ,hhmmss,SRC,DEST,ACK,N,F#``: the modem asks for frame ``frame`` (1-based) of at
    most ``max_bytes`` bytes (§3 **[2]**)."""

    SENTENCE_ID = "CADRQ"
    LAYOUT = (HHMMSS, UINT, UINT, BOOL, UINT, UINT)
    time_of_day_s: int
    src: int
    dest: int
    ack: bool
    max_bytes: int
    frame: int


@dataclass(frozen=True)
class TxData(Sentence):
    """``$CCTXD,SRC,DEST,ACK,HEX``: one frame of data; empty data means "no more" (§3 **[2]**)."""

    SENTENCE_ID = "CCTXD"
    LAYOUT = (UINT, UINT, BOOL, HEX)
    src: int
    dest: int
    ack: bool
    data: bytes


@dataclass(frozen=True)
class TxDataEcho(Sentence):
    """``$CATXD,SRC,DEST,ACK,NBYTES``: echo of a ``$CCTXD`` (§2 **[2]**)."""

    SENTENCE_ID = "CATXD"
    LAYOUT = (UINT, UINT, BOOL, UINT)
    src: int
    dest: int
    ack: bool
    nbytes: int


@dataclass(frozen=True)
class RxData(Sentence):
    """``$CARXD,SRC,DEST,ACK,F#,HEX``: a received frame; the data may be empty (``b""``), which
    goby skips and acomms crashes on (§3 **[2]**, §7)."""

    SENTENCE_ID = "CARXD"
    LAYOUT = (UINT, UINT, BOOL, UINT, HEX)
    src: int
    dest: int
    ack: bool
    frame: int
    data: bytes


@dataclass(frozen=True)
class Ack(Sentence):
    """``$CAACK,SRC,DEST,F#,1``: ``src`` (the original destination) acknowledged frame ``frame``;
    the last field is always 1 (§3 **[2]**)."""

    SENTENCE_ID = "CAACK"
    LAYOUT = (UINT, UINT, UINT, BOOL)
    src: int
    dest: int
    frame: int
    acked: bool = True


@dataclass(frozen=True)
class TxStarted(Sentence):
    """``$CATXP,NBYTES``: an acoustic transmission starts (§2 **[2]**)."""

    SENTENCE_ID = "CATXP"
    LAYOUT = (UINT,)
    nbytes: int


@dataclass(frozen=True)
class TxFinished(Sentence):
    """``$CATXF,NBYTES``: an acoustic transmission ends (§2 **[2]**)."""

    SENTENCE_ID = "CATXF"
    LAYOUT = (UINT,)
    nbytes: int


@dataclass(frozen=True)
class RxStarted(Sentence):
    """``$CARXP,TYPE``: an incoming packet was detected; MM1 header type 0 = FSK, 1 = PSK (§2 **[2]**)."""

    SENTENCE_ID = "CARXP"
    LAYOUT = (INT,)
    packet_type: int


@dataclass(frozen=True)
class _Mini(Sentence):
    src: int
    dest: int
    value: int
    """13 bits of user data, 0x0000-0x1FFF, written as 4 hex digits."""
    LAYOUT = (UINT, UINT, MINI)


@dataclass(frozen=True)
class MiniPacketSend(_Mini):
    """``$CCMUC,SRC,DEST,HHHH``: send a mini-packet (§3 **[2]**)."""

    SENTENCE_ID = "CCMUC"


@dataclass(frozen=True)
class MiniPacketEcho(_Mini):
    """``$CAMUC,SRC,DEST,HHHH``: the local modem's echo of ``$CCMUC`` (§3 **[2]**)."""

    SENTENCE_ID = "CAMUC"


@dataclass(frozen=True)
class MiniPacketReceived(_Mini):
    """``$CAMUA,SRC,DEST,HHHH``: a mini-packet received acoustically (§3 **[2]**)."""

    SENTENCE_ID = "CAMUA"


__all__ = [
    "Ack", "ClockSet", "ClockValue", "ConfigQuery", "ConfigSet", "ConfigValue", "CycleInit",
    "CycleInitReport", "DataRequest", "MiniPacketEcho", "MiniPacketReceived", "MiniPacketSend",
    "ModemError", "ModemMessage", "Revision", "RxData", "RxStarted", "Sentence", "TxData", "TxDataEcho",
    "TxFinished", "TxStarted", "UnknownSentence", "check_field_count", "decode_field", "decode_named",
    "encode_values",
]  # fmt: skip
