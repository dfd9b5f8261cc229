"""The run log: every bus message, append-only JSON lines, one file per run.

Format (one JSON array per line):

* ``["#topic", name, [field, ...]]`` once per topic, before its first record;
* ``[t_s, node, name, value, ...]``: the bus time stamp, the publishing node
  (``"v1"``, ``"world"``), the topic and the message's field values in declared order.

Bytes are logged as hex strings (``payload_hex``), a NaN or infinity as the string ``"nan"``
/ ``"inf"`` (the file stays strict JSON).

Writing (:class:`LogWriter`): records are buffered and written whole at :meth:`LogWriter.flush`
(every scheduler cycle), so a reader gets everything up to the last flushed line after a
crash. The writer never raises into the scheduler once the file is open: when a write fails
(a full disk, an I/O error) it cuts the file back to the end of the last complete write, so the
file still ends on a whole record, sets :attr:`LogWriter.error`, and from then on drops records
and counts them (:attr:`LogWriter.dropped`). The process decides what to do; a vehicle keeps
flying (issue 10: :meth:`LogWriter.health` is the record it publishes), the simulator stops the
run. Opening the file is the one step that raises (``OSError``), before anything runs.

Reading (:func:`read_log`): yields every complete record and skips what is not one, counting
each skipped line by reason with the line numbers of the first few in a :class:`LogReport`,
which also says where the log ends (the last complete record, its line and time).
"""

from __future__ import annotations

import errno
import io
import json
import math
import operator
import os
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import orjson

from vehicle.topics import Health, Topic

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
_fast_dumps = orjson.dumps
_loads = orjson.loads
_FAST = orjson.OPT_APPEND_NEWLINE | orjson.OPT_SERIALIZE_NUMPY
MAX_BUFFER_BYTES = 1 << 20
Tap = Callable[[float, str, str, tuple[str, ...], tuple[Any, ...]], None]


class LogWriter:
    """Append-only writer shared by every bus of a process (or a simulated team).

    ``path``: the file, opened for appending (``OSError`` here if it cannot be); or ``stream``:
    any text or binary file object (a test can give one that fails after N bytes).

    Each record is encoded once, by orjson, straight to the bytes written (about ten times the
    standard library's speed). orjson writes a NaN or an infinity as ``null``: a line with more
    ``null`` than the record has ``None`` is encoded again with those values as strings (the module
    docstring); a value orjson cannot encode (an integer beyond 64 bits) goes to the standard library.
    :meth:`tap` hands the records of chosen topics to a consumer as they are written (the
    simulator's metrics accumulate during the run this way instead of re-reading the log)."""

    def __init__(self, path: str | os.PathLike[str] | None = None, stream: IO[Any] | None = None,
                 max_buffer_bytes: int = MAX_BUFFER_BYTES) -> None:
        if (path is None) == (stream is None):
            raise ValueError("give exactly one of path or stream")
        self.path = Path(path) if path is not None else None
        self._fd = -1
        self._stream = stream
        self._text = isinstance(stream, io.TextIOBase)
        if self.path is not None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            self._good_bytes = os.fstat(self._fd).st_size
        else:
            self._good_bytes = 0
        self._max_buffer = max_buffer_bytes
        self._pending: list[bytes] = []
        self._pending_bytes = 0
        self._pending_records = 0
        # per topic: the values getter, the field names and the taps
        self._topics: dict[str, tuple[Callable[[Any], tuple[Any, ...]], tuple[str, ...], list[Tap]]] = {}
        self._taps: dict[str, list[Tap]] = {}
        self.records = 0  # written to the file
        self.bad_values = 0
        self.error: str | None = None  # the first write failure, e.g. "No space left on device"
        self.dropped = 0  # records lost to it (the failed write's and every one since)

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def bytes_written(self) -> int:
        return self._good_bytes

    def tap(self, topics: Iterable[str], consumer: Tap) -> None:
        """Call ``consumer(t_s, node, topic, field_names, values)`` for every record of ``topics``
        written from now on, with the values as logged (a NaN as the string the log holds)."""
        for name in topics:
            self._taps.setdefault(name, []).append(consumer)

    def _header(self, topic: Topic[Any]) -> tuple[Callable[[Any], tuple[Any, ...]], tuple[str, ...], list[Tap]]:
        names = tuple(topic.field_names())
        self._queue(_fast_dumps(["#topic", topic.name, list(names)], option=_FAST), 0)
        getter: Callable[[Any], tuple[Any, ...]]
        if len(names) > 1:
            getter = operator.attrgetter(*names)
        else:
            name = names[0]
            getter = lambda m: (getattr(m, name),)  # noqa: E731
        entry = self._topics[topic.name] = (getter, names, self._taps.setdefault(topic.name, []))
        return entry

    def write(self, t_s: float, node: str, topic: Topic[Any], msg: Any) -> None:
        if self.error is not None:
            self.dropped += 1
            return
        name = topic.name
        entry = self._topics.get(name) or self._header(topic)
        values = entry[0](msg)
        try:
            line = _fast_dumps([t_s, node, name, *values], option=_FAST)
        except TypeError:  # beyond orjson (an integer over 64 bits): the standard library's line
            line, values = self._stdlib(t_s, node, name, values)
        else:
            if b"null" in line and line.count(b"null") != _nones(values) and _nonfinite(values):
                self.bad_values += 1  # a NaN or an infinity, which orjson writes as null: as a string
                values = tuple(map(_safe, values))
                line = _fast_dumps([t_s, node, name, *values], option=_FAST)
        self._pending.append(line)
        self._pending_bytes += len(line)
        self._pending_records += 1
        if self._pending_bytes >= self._max_buffer:
            self.flush()
        taps = entry[2]
        if taps:
            for tap in taps:
                tap(t_s, node, name, entry[1], values)

    def _stdlib(self, t_s: float, node: str, name: str, values: tuple[Any, ...]) -> tuple[bytes, tuple[Any, ...]]:
        """The standard library's line (a value orjson does not take), a NaN or infinity as a string."""
        try:
            return (_dumps([t_s, node, name, *values]) + "\n").encode("utf-8"), values
        except ValueError:
            self.bad_values += 1
            safe = tuple(map(_safe, values))
            return (json.dumps([t_s, node, name, *safe], separators=(",", ":")) + "\n").encode("utf-8"), safe

    def _queue(self, line: bytes, records: int) -> None:
        self._pending.append(line)
        self._pending_bytes += len(line)
        self._pending_records += records
        if self._pending_bytes >= self._max_buffer:
            self.flush()

    def flush(self) -> bool:
        """Write what is buffered; ``False`` once the log has failed (see :attr:`error`)."""
        if self.error is not None or not self._pending:
            return self.error is None
        data = b"".join(self._pending)
        records = self._pending_records
        self._pending.clear()
        self._pending_bytes = self._pending_records = 0
        try:
            if self._fd >= 0:
                view = memoryview(data)
                while view:
                    view = view[os.write(self._fd, view):]
            elif self._text:
                assert self._stream is not None
                self._stream.write(data.decode("utf-8"))
                self._stream.flush()
            else:  # a binary file object: a raw one may take part of the data per call
                assert self._stream is not None
                view = memoryview(data)
                while view:
                    n = self._stream.write(view)
                    if n is None:
                        raise BlockingIOError(errno.EAGAIN, "the log stream would block")
                    view = view[n:]
                self._stream.flush()
        except OSError as exc:
            self._fail(exc, records)
            return False
        self._good_bytes += len(data)
        self.records += records
        return True

    def _fail(self, exc: OSError, records: int) -> None:
        self.error = exc.strerror or str(exc)
        self.dropped += records
        try:  # cut a partly written batch off: the file ends on a whole record
            if self._fd >= 0:
                os.ftruncate(self._fd, self._good_bytes)
            elif self._stream is not None and self._stream.seekable():
                self._stream.truncate(self._good_bytes)
        except (OSError, ValueError):
            pass

    def health(self, t_s: float) -> Health:
        """The writer's state as a health record (component ``log``), for the process to publish."""
        counters = (("bad_values", self.bad_values), ("bytes", self._good_bytes), ("dropped", self.dropped),
                    ("records", self.records))
        return Health(t_s, "log", "ok" if self.error is None else f"failed: {self.error}", counters)

    def close(self) -> None:
        self.flush()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _nones(values: tuple[Any, ...] | list[Any]) -> int:
    """How many ``None`` the values hold, in nested tuples and lists too (each one a ``null``)."""
    n = 0
    for v in values:
        if v is None:
            n += 1
        elif isinstance(v, (tuple, list)):
            n += _nones(v)
    return n


def _nonfinite(values: tuple[Any, ...] | list[Any]) -> bool:
    """A float NaN or infinity among the values (in nested tuples and lists too)."""
    for v in values:
        if isinstance(v, float):
            if not math.isfinite(v):
                return True
        elif isinstance(v, (tuple, list)) and _nonfinite(v):
            return True
    return False


def _safe(v: Any) -> Any:
    if isinstance(v, float) and (v != v or v in (float("inf"), float("-inf"))):
        return repr(v)
    if isinstance(v, tuple):
        return [_safe(x) for x in v]
    return v


@dataclass(frozen=True, slots=True)
class Record:
    t_s: float
    node: str
    topic: str
    data: dict[str, Any]


MAX_LINE_BYTES = 1 << 20
EXAMPLES = 5


@dataclass
class LogReport:
    """What :func:`read_log` saw: complete records, skipped lines by reason (with the line
    numbers of the first ``EXAMPLES``), and where the log ends."""

    path: str
    lines: int = 0
    records: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    examples: dict[str, list[int]] = field(default_factory=dict)
    last_record_line: int = 0
    last_t_s: float | None = None

    def skip(self, line_no: int, reason: str) -> None:
        self.skipped[reason] += 1
        lines = self.examples.setdefault(reason, [])
        if len(lines) < EXAMPLES:
            lines.append(line_no)

    @property
    def skipped_lines(self) -> int:
        return sum(self.skipped.values())

    @property
    def torn(self) -> bool:
        """The last line is incomplete (a crash or power cut while it was written)."""
        return self.skipped["torn_last_line"] > 0

    def summary(self) -> str:
        """One line: records, where the log ends, skipped lines by reason."""
        if self.records:
            end = f"the last at t = {self.last_t_s:.1f} s (line {self.last_record_line})"
        else:
            end = "no complete record"
        text = f"{self.path}: {self.records} records in {self.lines} lines, {end}"
        if self.skipped:
            parts = []
            for reason, n in sorted(self.skipped.items(), key=lambda kv: (-kv[1], kv[0])):
                ex = self.examples.get(reason, [])
                more = ", ..." if n > len(ex) else ""
                parts.append(f"{n} {reason} (line{'s' if n > 1 else ''} {', '.join(map(str, ex))}{more})")
            text += f"; skipped {self.skipped_lines}: " + "; ".join(parts)
        return text


def _lines(fh: IO[bytes], report: LogReport) -> Iterator[tuple[int, bytes]]:
    """(line number, line) for every line ending in a newline; over-long and torn lines are
    counted in ``report`` and not yielded."""
    n = 0
    while True:
        line = fh.readline(MAX_LINE_BYTES)
        if not line:
            return
        n += 1
        report.lines = n
        if line.endswith(b"\n"):
            yield n, line
            continue
        if len(line) < MAX_LINE_BYTES:
            report.skip(n, "torn_last_line")  # no newline before the end of the file
            return
        while line and not line.endswith(b"\n"):  # skip the rest of an over-long line
            line = fh.readline(MAX_LINE_BYTES)
        report.skip(n, "too_long")


def read_log(path: str | os.PathLike[str], report: LogReport | None = None) -> Iterator[Record]:
    """Yield every complete record of a run log. A line that is not one is skipped and counted
    in ``report`` by reason: ``not_utf8``, ``not_json``, ``not_a_record`` (not an array of
    time, node, topic, ...), ``bad_header``, ``unknown_topic`` (no ``#topic`` line before it),
    ``wrong_field_count``, ``bad_time`` (not a finite number), ``too_long``, ``torn_last_line``.
    ``OSError`` if the file cannot be opened."""
    rep = report if report is not None else LogReport(str(path))
    schemas: dict[str, list[str]] = {}
    with open(path, "rb") as fh:
        for n, raw in _lines(fh, rep):
            try:
                row = _loads(raw)
            except ValueError:  # orjson refused it; the standard library says why (or takes it: NaN)
                try:
                    row = json.loads(raw.decode("utf-8"))
                except UnicodeDecodeError:
                    rep.skip(n, "not_utf8")
                    continue
                except json.JSONDecodeError:
                    rep.skip(n, "not_json")
                    continue
            if not isinstance(row, list) or len(row) < 3:
                rep.skip(n, "not_a_record")
                continue
            if row[0] == "#topic":
                fields_ = row[2]
                if len(row) == 3 and isinstance(row[1], str) and isinstance(fields_, list) \
                        and all(isinstance(f, str) for f in fields_):
                    schemas[row[1]] = fields_
                else:
                    rep.skip(n, "bad_header")
                continue
            if not isinstance(row[1], str) or not isinstance(row[2], str):
                rep.skip(n, "not_a_record")
                continue
            names = schemas.get(row[2])
            if names is None:
                rep.skip(n, "unknown_topic")
                continue
            if len(row) != 3 + len(names):
                rep.skip(n, "wrong_field_count")
                continue
            t = row[0]
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
                rep.skip(n, "bad_time")
                continue
            rep.records += 1
            rep.last_record_line, rep.last_t_s = n, float(t)
            yield Record(float(t), row[1], row[2], dict(zip(names, row[3:])))
