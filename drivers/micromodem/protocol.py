"""WHOI Micro-Modem protocol: bytes in, typed sentences out, and back. Pure: no I/O, no clock.

Reference: ``shared/reference/micromodem.md``, §1 framing to §5 ranging. The public API:

* :class:`LineSplitter`: raw serial bytes, in any chunking -> :class:`Line` and :class:`LineError`
  events (garbage, overlong, non-ASCII, truncated), never an exception.
* :func:`parse_sentence`: one line -> a typed :class:`Sentence` (an :class:`UnknownSentence`
  for a well-formed line of a type we do not decode), or a :class:`ProtocolError` subclass
  carrying the raw line.
* :func:`encode`: any sentence, host side (``CC``) or modem side (``CA``, for the emulator) ->
  a full line with an UPPERCASE checksum and CR LF.
* :func:`pps_owtt` / :func:`pps_owtt_from`: the one-way travel time in a synchronous TOA.

Framing, the splitter and field codecs live in :mod:`.nmea`; the sentence base and the simple
sentences in :mod:`.sentences`; this module adds the ranging (§5) and statistics (§2) sentences.
Everything public in those modules is re-exported here.
"""

from __future__ import annotations

import datetime as dt
import enum
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Self

from . import nmea, sentences
from .fields import check_field_count, decode_field, decode_named, encode_values
from .nmea import *  # noqa: F403 -- re-export: errors, framing, splitter, codecs
from .nmea import BOOL, DATE, DATE_TIME, FLOAT, INT, TIME_OF_DAY_4, TIME_OF_DAY_6, UINT, FieldCodec, optional
from .sentences import *  # noqa: F403 -- re-export: the sentence base and the simple sentences
from .sentences import Sentence, UnknownSentence

# ----------------------------------------------------------------------------- ranging (§5)


@dataclass(frozen=True)
class _Ping(Sentence):
    src: int
    dest: int
    LAYOUT = (UINT, UINT)


@dataclass(frozen=True)
class PingCommand(_Ping):
    """``$CCMPC,SRC,DEST``: two-way ping (§5 **[2]**)."""

    SENTENCE_ID = "CCMPC"


@dataclass(frozen=True)
class PingEcho(_Ping):
    """``$CAMPC,SRC,DEST``: echo of ``$CCMPC`` (§5 **[2]**)."""

    SENTENCE_ID = "CAMPC"


@dataclass(frozen=True)
class PingReceived(_Ping):
    """``$CAMPA,SRC,DEST``: a ping was received; the modem answers by itself (§5 **[2]**)."""

    SENTENCE_ID = "CAMPA"


@dataclass(frozen=True)
class PingReply(Sentence):
    """``$CAMPR,SRC,DEST[,TRAVELTIME]``: ``src`` (the pinged modem) answered ``dest`` (us).
    ``owtt_s`` is the ONE-way travel time in seconds, already halved by the modem; the field may
    be missing, which goby tolerates (§5 **[2]**)."""

    SENTENCE_ID = "CAMPR"
    LAYOUT = (UINT, UINT, optional(FLOAT))
    src: int
    dest: int
    owtt_s: float | None = None


@dataclass(frozen=True)
class TimeOfArrival(Sentence):
    """``$CATOA,hhmmss.ssss,MODE``: MM1 time of arrival of the last packet with ``TOA=1`` and
    ``SNV=1``; ``clock_mode`` uses the MM1 0-3 enum (§5 **[2]**)."""

    SENTENCE_ID = "CATOA"
    LAYOUT = (TIME_OF_DAY_4, INT)
    toa_s: float
    clock_mode: int


# --------------------------------------------------------------------- statistics (§2 [S]/[2])

_Layout = tuple[tuple[str, FieldCodec[Any]], ...]
_XST_BODY: _Layout = (
    ("clock_mode", INT), ("mode", INT), ("probe_length", INT), ("bandwidth_hz", INT),
    ("carrier_hz", INT), ("rate", UINT), ("src", UINT), ("dest", UINT),
    ("ack", BOOL), ("nframes_expected", UINT), ("nframes_sent", UINT),
    ("packet_type", INT), ("nbytes", UINT),
)  # fmt: skip
_XST_EXTRA: _Layout = (("actual_carrier_hz", INT), ("pwramp_txlevel", INT))


@dataclass(frozen=True)
class TxStats(Sentence):
    """``$CAXST``: transmit statistics, one per transmission with ``XST=1`` (§2 **[S]**).

    ``version`` 0 is the MM1 layout (no version field: ``date,time,clock_mode,...``); 6, 7 and 8
    put the version first, 7 adds ``actual_carrier_hz``, 8 also ``pwramp_txlevel`` (acomms).
    ``mode``: 0 ok, 1 FETs too hot, 2 EXTSYNC timeout, 3 TX inhibited, 4 data timeout.
    ``packet_type``: -1 unknown, 1 FSK, 2 FSK mini, 3 PSK, 4 PSK mini, 5 FDP. The time is
    written with 4 decimals in version 0 and 6 from version 6 on.
    """

    SENTENCE_ID = "CAXST"
    version: int
    date: dt.date
    time_of_day_s: float
    clock_mode: int
    mode: int
    probe_length: int
    bandwidth_hz: int
    carrier_hz: int
    rate: int
    src: int
    dest: int
    ack: bool
    nframes_expected: int
    nframes_sent: int
    packet_type: int
    nbytes: int
    actual_carrier_hz: int | None = None
    pwramp_txlevel: int | None = None

    @staticmethod
    def _layout(version: int) -> _Layout:
        tod = TIME_OF_DAY_4 if version == 0 else TIME_OF_DAY_6
        return (("date", DATE), ("time_of_day_s", tod), *_XST_BODY, *_XST_EXTRA[: max(0, version - 6)])

    @classmethod
    def from_fields(cls, values: Sequence[str], *, checksum_present: bool = True) -> Self:
        sid = cls.SENTENCE_ID
        check_field_count(sid, values, 15, 18)
        if len(values[0]) == 8:  # a date first: the MM1 layout (goby: "field 1 > 19700000")
            version, start = 0, 0
        else:
            version, start = decode_field(sid, 0, "version", UINT, values[0]), 1
            if version not in (6, 7, 8):
                raise nmea.FieldValueError(f"{sid}: unsupported version {version}")
        layout = cls._layout(version)
        check_field_count(sid, values, start + len(layout), start + len(layout))
        decoded = decode_named(sid, values, start, layout)
        return cls(version=version, **decoded, checksum_present=checksum_present)

    def to_fields(self) -> list[str]:
        v = self.version
        if v not in (0, 6, 7, 8) or any(getattr(self, n) is not None for n, _ in _XST_EXTRA[max(0, v - 6) :]):
            raise nmea.EncodeError(f"CAXST version {v} cannot carry these fields")
        layout = self._layout(v)
        out = encode_values(self.SENTENCE_ID, [getattr(self, n) for n, _ in layout], [c for _, c in layout])
        return out if v == 0 else [str(v), *out]


_CST_BODY: _Layout = (
    ("clock_mode", INT), ("mfd_peak", FLOAT), ("mfd_pow_db", FLOAT), ("mfd_ratio", FLOAT),
    ("spl_db", FLOAT), ("agn", FLOAT), ("shift_ainp", FLOAT), ("shift_ain", FLOAT),
    ("shift_mfd", FLOAT), ("shift_p2b", FLOAT), ("rate", UINT), ("src", UINT),
    ("dest", UINT), ("psk_error", INT), ("packet_type", INT), ("nframes", UINT),
    ("nbad_frames", UINT), ("snr_rss_db", FLOAT), ("snr_in_db", FLOAT),
    ("snr_out_db", FLOAT), ("snr_symbols_db", FLOAT), ("mse_db", FLOAT), ("dqf", INT),
    ("doppler_m_per_s", FLOAT),
)  # fmt: skip
_CST_LATE: _Layout = (("noise_stddev", FLOAT), ("carrier_hz", FLOAT), ("bandwidth_hz", FLOAT))
_CST_LATE_OPTIONAL: _Layout = tuple((n, optional(c)) for n, c in _CST_LATE)
_CST_V8: _Layout = (
    ("sequence_number", UINT), ("data_rate", INT), ("num_data_frames", UINT),
    ("num_bad_data_frames", UINT),
)  # fmt: skip


_LAST_US_OF_DAY = 86_400 * 1_000_000 - 1


@dataclass(frozen=True)
class CycleStats(Sentence):
    """``$CACST``: receive statistics, one per reception with ``CST=1`` (§2 **[2]**).

    ``version`` 0 is the MM1 layout: 29 fields starting with ``mode``, the TOA as ``hhmmss.ssss``,
    fields 27-29 (``noise_stddev``, ``carrier_hz``, ``bandwidth_hz``) only on later firmware, so
    ``None`` when absent. Versions 6/7/8 (MM2, **[S]**) put the version first, then the same 29
    fields with the TOA as ``YYYYMMDDhhmmss.ffffff`` (``toa_date`` is set); 8 adds
    ``sequence_number .. num_bad_data_frames`` (acomms). What 7 adds is **[U]**: any fields after
    the known ones of a v7/v8 line are kept as text in ``extra_fields``.

    ``toa_s`` is the time of arrival in seconds of day (UTC); ``clock_mode`` is the TOA mode, read
    with :func:`clock_mode_synced`. ``mode``: 0 good, 1 bad CRC, 2 packet timeout. ``psk_error``:
    0 ok .. 6 missed start of PSK packet. ``packet_type`` as in :class:`TxStats`.
    """

    SENTENCE_ID = "CACST"
    version: int
    mode: int
    toa_s: float
    clock_mode: int
    mfd_peak: float
    mfd_pow_db: float
    mfd_ratio: float
    spl_db: float
    agn: float
    shift_ainp: float
    shift_ain: float
    shift_mfd: float
    shift_p2b: float
    rate: int
    src: int
    dest: int
    psk_error: int
    packet_type: int
    nframes: int
    nbad_frames: int
    snr_rss_db: float
    snr_in_db: float
    snr_out_db: float
    snr_symbols_db: float
    mse_db: float
    dqf: int
    doppler_m_per_s: float
    noise_stddev: float | None = None
    carrier_hz: float | None = None
    bandwidth_hz: float | None = None
    toa_date: dt.date | None = None
    sequence_number: int | None = None
    data_rate: int | None = None
    num_data_frames: int | None = None
    num_bad_data_frames: int | None = None
    extra_fields: tuple[str, ...] = ()

    @property
    def toa_utc(self) -> dt.datetime | None:
        """The full TOA as an aware UTC datetime (microsecond resolution), for versions 6+.
        Rounded to the microsecond but never past the last one of ``toa_date`` (the parser
        bounds ``toa_s`` below 86400 s), so every date the parser accepts has one, 9999-12-31
        included."""
        if self.toa_date is None:
            return None
        start = dt.datetime.combine(self.toa_date, dt.time(), dt.UTC)
        return start + dt.timedelta(microseconds=min(round(self.toa_s * 1e6), _LAST_US_OF_DAY))

    @classmethod
    def from_fields(cls, values: Sequence[str], *, checksum_present: bool = True) -> Self:
        sid = cls.SENTENCE_ID
        check_field_count(sid, values, 26, None)
        first = decode_field(sid, 0, "mode or version", INT, values[0])
        toa_date: dt.date | None
        if first < 6:  # MM1: the first field is the mode (0-2), no version field
            check_field_count(sid, values, 26, 29)
            version, start, tail, toa_date = 0, 2, _CST_LATE_OPTIONAL, None
            toa_s = decode_field(sid, 1, "toa", TIME_OF_DAY_4, values[1])
        elif first in (6, 7, 8):
            version, start, tail = first, 3, _CST_LATE + (_CST_V8 if first == 8 else ())
            check_field_count(sid, values, 34 if version == 8 else 30, 30 if version == 6 else None)
            toa_date, toa_s = decode_field(sid, 2, "toa", DATE_TIME, values[2])
        else:
            raise nmea.FieldValueError(f"{sid}: unsupported version {first}")
        layout = _CST_BODY + tail
        return cls(
            version=version,
            mode=decode_field(sid, start - 2, "mode", INT, values[start - 2]),
            toa_s=toa_s,
            toa_date=toa_date,
            **decode_named(sid, values, start, layout),
            extra_fields=tuple(values[start + len(layout) :]),
            checksum_present=checksum_present,
        )

    def to_fields(self) -> list[str]:
        v, v8_set = self.version, any(getattr(self, n) is not None for n, _ in _CST_V8)
        no_extra = not self.extra_fields
        # an MM1 mode >= 6 would read back as a version number (real modes are 0-2)
        fits = {0: no_extra and self.toa_date is None and self.mode < 6, 6: no_extra, 7: True, 8: True}
        if not fits.get(v, False) or (v and self.toa_date is None) or (v8_set and v != 8):
            raise nmea.EncodeError(f"CACST version {v}: mode, toa_date, extra or v8 fields do not fit")
        head: list[Any]
        codecs: list[FieldCodec[Any]]
        if v == 0:
            head, codecs, tail = [self.mode, self.toa_s], [INT, TIME_OF_DAY_4], _CST_LATE_OPTIONAL
        else:
            head, codecs = [v, self.mode, (self.toa_date, self.toa_s)], [UINT, INT, DATE_TIME]
            tail = _CST_LATE + (_CST_V8 if v == 8 else ())
        layout = _CST_BODY + tail
        values = [*head, *(getattr(self, n) for n, _ in layout)]
        out = encode_values(self.SENTENCE_ID, values, [*codecs, *(c for _, c in layout)])
        return [*out, *self.extra_fields]


# ---------------------------------------------------------------------------- parse / encode

SENTENCE_TYPES: Mapping[str, type[Sentence]] = MappingProxyType(
    {
        cls.SENTENCE_ID: cls
        for cls in (
            sentences.ConfigSet, sentences.ConfigValue, sentences.ConfigQuery, sentences.ClockSet,
            sentences.ClockValue, sentences.Revision, sentences.ModemError, sentences.ModemMessage,
            sentences.CycleInit, sentences.CycleInitReport, sentences.DataRequest, sentences.TxData,
            sentences.TxDataEcho, sentences.RxData, sentences.Ack, sentences.TxStarted, sentences.TxFinished,
            sentences.RxStarted, sentences.MiniPacketSend, sentences.MiniPacketEcho,
            sentences.MiniPacketReceived, PingCommand, PingEcho, PingReceived,
            PingReply, TimeOfArrival, TxStats, CycleStats,
        )
    }
)  # fmt: skip
"""Sentence ID -> the class that decodes it."""


def parse_sentence(line: str | bytes, *, require_checksum: bool = False) -> Sentence:
    """Decode one line (terminator optional) into its typed sentence.

    A well-formed line of an unknown type gives an :class:`UnknownSentence`. A line without
    ``*CS`` is accepted with ``checksum_present=False`` unless ``require_checksum`` (§1 **[S]**).
    Raises a :class:`ProtocolError` subclass, with ``raw`` set to ``line``, and nothing else.
    """
    frame = nmea.split_sentence(line, require_checksum=require_checksum)
    cls = SENTENCE_TYPES.get(frame.sentence_id)
    if cls is None:
        talker, kind = frame.sentence_id[:2], frame.sentence_id[2:]
        return UnknownSentence(talker, kind, frame.fields, checksum_present=frame.checksum_present)
    try:
        return cls.from_fields(frame.fields, checksum_present=frame.checksum_present)
    except (nmea.FieldCountError, nmea.FieldValueError) as err:
        raise type(err)(err.reason, line) from None


def encode(msg: Sentence) -> bytes:
    """The full line for ``msg``: ``$ID,...*CS\\r\\n``, UPPERCASE checksum and hex (§1, §9).
    Raises :class:`EncodeError` for a message that cannot be written."""
    return nmea.frame_sentence(msg.sentence_id, msg.to_fields())


# ------------------------------------------------------------------------ PPS one-way travel time


class ClockModeEncoding(enum.Enum):
    """How to read a ``clock_mode`` (TOA mode) field (§2 **[S]**)."""

    MM1_ENUM = "mm1_enum"
    """0 no PPS, clock not set; 1 no PPS, set; 2 PPS synced, not set; 3 PPS synced, set."""
    MM2_BIT_FIELD = "mm2_bit_field"
    """MM2 firmware >= 2.0.26038: bits 0-1 RTC source, bits 2-4 PPS source (3 = EXT)."""


def clock_mode_encoding_for(firmware_version: str) -> ClockModeEncoding:
    """The encoding a firmware uses, from the ``$CAREV`` VERSION: the bit field from 2.0.26038 on
    (goby; goby tests ``major == 2`` only, this also takes 3.x as MM2, **[U]**)."""
    match = re.match(r"([0-9]+)\.([0-9]+)\.([0-9]+)", firmware_version)
    if match and tuple(int(g) for g in match.groups()) >= (2, 0, 26038):
        return ClockModeEncoding.MM2_BIT_FIELD
    return ClockModeEncoding.MM1_ENUM


def clock_mode_synced(clock_mode: int, encoding: ClockModeEncoding) -> bool:
    """Whether the clock mode says "synchronised to PPS": MM1 enum 2 or 3; MM2 PPS source EXT
    (3) only, as goby counts it (§2, §5 **[S]**). Whether the clock was *set* does not matter."""
    if encoding is ClockModeEncoding.MM1_ENUM:
        return clock_mode in (2, 3)
    return (clock_mode >> 2) & 0x7 == 3


@dataclass(frozen=True)
class PpsOwtt:
    """``owtt_s``: the fractional second of the TOA, in [0, 1) s; it is the one-way travel time
    when the packet left on a PPS second (``SNV=1``), ambiguous by whole seconds (~1.5 km).
    ``synced``: the clock mode says PPS-synchronised; otherwise ``owtt_s`` means nothing."""

    owtt_s: float
    synced: bool


def pps_owtt(toa_s: float, clock_mode: int, encoding: ClockModeEncoding) -> PpsOwtt:
    """OWTT from a TOA (seconds of day) and clock mode (§5 **[S]**); rounded to 1 ns to drop
    float noise from the seconds-of-day representation."""
    return PpsOwtt(round(toa_s - math.floor(toa_s), 9) % 1.0, clock_mode_synced(clock_mode, encoding))


def pps_owtt_from(msg: CycleStats | TimeOfArrival, encoding: ClockModeEncoding | None = None) -> PpsOwtt:
    """:func:`pps_owtt` for a ``$CACST`` or ``$CATOA``. Without ``encoding``, a ``$CATOA`` or an
    MM1 ``$CACST`` uses the MM1 enum and a version 6+ ``$CACST`` the MM2 bit field; MM2 firmware
    older than 2.0.26038 uses the enum, so pass :func:`clock_mode_encoding_for` when known."""
    if encoding is None:
        mm2 = isinstance(msg, CycleStats) and msg.version >= 6
        encoding = ClockModeEncoding.MM2_BIT_FIELD if mm2 else ClockModeEncoding.MM1_ENUM
    return pps_owtt(msg.toa_s, msg.clock_mode, encoding)


__all__ = [
    "SENTENCE_TYPES", "ClockModeEncoding", "CycleStats", "PingCommand", "PingEcho", "PingReceived",
    "PingReply", "PpsOwtt", "TimeOfArrival", "TxStats", "clock_mode_encoding_for", "clock_mode_synced",
    "encode", "parse_sentence", "pps_owtt", "pps_owtt_from",
]  # fmt: skip
__all__ += nmea.__all__
__all__ += sentences.__all__
