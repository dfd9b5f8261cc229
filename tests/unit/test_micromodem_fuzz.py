"""Property tests for the Micro-Modem protocol layer (hypothesis).

* Random instances of every sentence type survive encode -> parse.
* Random and mutated bytes (bit flips, truncation, insertion, deletion) fed through the
  LineSplitter and the parser produce only events and ProtocolError subclasses, never another
  exception; the splitter's events do not depend on how the bytes are chunked.
* Valid sentences separated by garbage all come out intact.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import itertools
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.micromodem import protocol as p

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_word = st.from_regex(r"[A-Za-z0-9_.]([A-Za-z0-9_. #/-]{0,10}[A-Za-z0-9_.])?", fullmatch=True)
_KIND: dict[str, st.SearchStrategy[Any]] = {
    "uint": st.integers(0, 10**6),
    "int": st.integers(-(10**6), 10**6),
    "float": st.floats(-1e6, 1e6, allow_nan=False),
    "bool": st.booleans(),
    "hex": st.binary(max_size=32),
    "mini": st.integers(0, 0x1FFF),
    "name": _word,
    "text": st.one_of(st.just(""), _word),
    "hhmmss": st.integers(0, 86399),
    "time_of_day": st.integers(0, 86400 * 10**4 - 1).map(lambda u: u / 10**4),
}


def _layout_sentence(cls: type[p.Sentence]) -> st.SearchStrategy[p.Sentence]:
    codecs = [(c, _KIND[c.kind]) for c in cls.LAYOUT]
    values = [st.one_of(st.none(), s) if c.optional else s for c, s in codecs]
    return st.tuples(*values).map(lambda v: cls(*v))


_tod6 = st.integers(0, 86400 * 10**6 - 1).map(lambda u: u / 10**6)
_utc = st.datetimes(dt.datetime(1, 1, 1), dt.datetime(9999, 12, 31), timezones=st.just(dt.UTC)).map(
    lambda t: t.replace(microsecond=0)
)
_message = st.one_of(st.none(), st.lists(_word, min_size=1, max_size=3).map(",".join))


def _typed(draw: st.DrawFn, cls: type[p.Sentence], skip: set[str]) -> dict[str, Any]:
    """Draw every required int/bool/float field of ``cls`` not in ``skip`` (annotations are strings)."""
    kinds = {"int": "int", "bool": "bool", "float": "float"}
    return {
        f.name: draw(_KIND[kinds[str(f.type)]])
        for f in dataclasses.fields(cls)
        if f.name not in skip and f.name != "checksum_present" and str(f.type) in kinds
    }


@st.composite
def _tx_stats(draw: st.DrawFn) -> p.TxStats:
    version = draw(st.sampled_from([0, 6, 7, 8]))
    values = _typed(draw, p.TxStats, {"version", "time_of_day_s"})
    for name in ("rate", "src", "dest", "nframes_expected", "nframes_sent", "nbytes"):
        values[name] = abs(values[name])
    return p.TxStats(
        version=version,
        date=draw(st.dates()),
        time_of_day_s=draw(_KIND["time_of_day"] if version == 0 else _tod6),
        actual_carrier_hz=draw(_KIND["int"]) if version >= 7 else None,
        pwramp_txlevel=draw(_KIND["int"]) if version >= 8 else None,
        **values,
    )


@st.composite
def _cycle_stats(draw: st.DrawFn) -> p.CycleStats:
    version = draw(st.sampled_from([0, 6, 7, 8]))
    values = _typed(draw, p.CycleStats, {"version", "toa_s"})
    for name in ("rate", "src", "dest", "nframes", "nbad_frames"):
        values[name] = abs(values[name])
    values["mode"] = draw(st.integers(0, 2))  # 0 good, 1 bad CRC, 2 packet timeout
    values["toa_s"] = draw(_KIND["time_of_day"] if version == 0 else _tod6)
    for name in ("noise_stddev", "carrier_hz", "bandwidth_hz"):
        values[name] = draw(st.one_of(st.none(), _KIND["float"]) if version == 0 else _KIND["float"])
    if version:
        values["toa_date"] = draw(st.dates())
    if version == 8:
        for name in ("sequence_number", "data_rate", "num_data_frames", "num_bad_data_frames"):
            values[name] = draw(_KIND["uint"])
    if version >= 7:
        values["extra_fields"] = tuple(draw(st.lists(st.one_of(st.just(""), _word), max_size=3)))
    return p.CycleStats(version=version, **values)


_unknown = st.builds(
    p.UnknownSentence,
    st.from_regex(r"[A-Z]{2}", fullmatch=True),
    st.from_regex(r"[A-Z][A-Z0-9]{2,5}", fullmatch=True),
    st.lists(st.one_of(st.just(""), _word), max_size=6).map(tuple),
).filter(lambda u: u.sentence_id not in p.SENTENCE_TYPES)

_CUSTOM: dict[type[p.Sentence], st.SearchStrategy[p.Sentence]] = {
    p.ClockSet: _utc.map(p.ClockSet),
    p.ClockValue: _utc.map(p.ClockValue),
    p.ModemError: st.builds(p.ModemError, _KIND["hhmmss"], _word, _KIND["int"], _message),
    p.TxStats: _tx_stats(),
    p.CycleStats: _cycle_stats(),
}
BY_TYPE: dict[str, st.SearchStrategy[p.Sentence]] = {
    sid: _CUSTOM[cls] if cls in _CUSTOM else _layout_sentence(cls) for sid, cls in p.SENTENCE_TYPES.items()
}
BY_TYPE["unknown"] = _unknown
SENTENCES: st.SearchStrategy[p.Sentence] = st.one_of(*BY_TYPE.values())


@pytest.mark.parametrize("sentence_id", sorted(BY_TYPE))
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_every_sentence_type_round_trips(sentence_id: str, data: st.DataObject) -> None:
    msg = data.draw(BY_TYPE[sentence_id])
    wire = p.encode(msg)
    assert wire.endswith(b"\r\n") and wire[-5:-4] == b"*" and wire[-4:-2] == wire[-4:-2].upper()
    back = p.parse_sentence(wire)
    assert type(back) is type(msg) and back == msg


# ------------------------------------------------------------------------------- fuzzing


def _mutate(data: bytes, draw: st.DrawFn) -> bytes:
    buf = bytearray(data)
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["flip", "truncate", "insert", "delete"]))
        pos = draw(st.integers(0, max(0, len(buf) - 1)))
        if op == "flip" and buf:
            buf[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            del buf[pos:]
        elif op == "insert":
            special = st.sampled_from([b"$", b"*", b",", b"\r\n"])
            buf[pos:pos] = draw(st.binary(min_size=1, max_size=8) | special)
        elif buf:
            del buf[pos : pos + draw(st.integers(1, 8))]
    return bytes(buf)


@st.composite
def _noisy_stream(draw: st.DrawFn) -> bytes:
    parts = []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["valid", "mutated", "mutated", "random"]))
        if kind == "random":
            parts.append(draw(st.binary(max_size=64)))
        else:
            wire = p.encode(draw(SENTENCES))
            parts.append(wire if kind == "valid" else _mutate(wire, draw))
    return b"".join(parts)


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({0, len(data), *(c % (len(data) + 1) for c in cuts)})
    return [data[a:b] for a, b in itertools.pairwise(points)]


def _run(splitter: p.LineSplitter, chunks: list[bytes]) -> list[p.SplitterEvent]:
    return [event for chunk in chunks for event in splitter.feed(chunk)] + splitter.flush()


@FAST
@given(_noisy_stream(), st.lists(st.integers(0, 10**4), max_size=12), st.sampled_from([40, 120, 300]))
def test_noise_only_ever_gives_events_and_protocol_errors(data: bytes, cuts: list[int], cap: int) -> None:
    events = _run(p.LineSplitter(max_line_bytes=cap), _chunks(data, cuts))
    assert events == _run(p.LineSplitter(max_line_bytes=cap), [data])  # chunking does not matter
    for event in events:
        if isinstance(event, p.LineError):
            assert isinstance(event.kind, p.LineErrorKind) and 0 < len(event.raw) <= min(cap, event.length)
            continue
        assert isinstance(event, p.Line) and event.raw.startswith(b"$") and len(event.raw) <= cap
        assert b"\r" not in event.raw and b"\n" not in event.raw
        for require in (False, True):
            try:
                msg = p.parse_sentence(event.raw, require_checksum=require)
            except p.ProtocolError as err:
                assert err.raw == event.raw
            else:
                assert isinstance(msg, p.Sentence)


@FAST
@given(st.binary(max_size=400) | st.text(max_size=200))
def test_parser_on_arbitrary_input_raises_only_protocol_errors(line: bytes | str) -> None:
    try:
        p.parse_sentence(line)
    except p.ProtocolError:
        pass


@FAST
@given(
    st.lists(SENTENCES, min_size=1, max_size=5),
    st.lists(st.binary(max_size=20).map(lambda b: b.replace(b"$", b"")), min_size=6, max_size=6),
    st.lists(st.integers(0, 10**4), max_size=8),
)
def test_valid_sentences_survive_garbage_between_them(
    msgs: list[p.Sentence], garbage: list[bytes], cuts: list[int]
) -> None:
    wires = [p.encode(m) for m in msgs]
    stream = b"".join(g + w for g, w in zip(garbage, wires)) + garbage[-1]
    events = _run(p.LineSplitter(max_line_bytes=4096), _chunks(stream, cuts))
    assert [p.parse_sentence(e.raw) for e in events if isinstance(e, p.Line)] == msgs
    assert all(e.kind is p.LineErrorKind.GARBAGE for e in events if isinstance(e, p.LineError))
