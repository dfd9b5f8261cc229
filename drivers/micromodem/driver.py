"""WHOI Micro-Modem driver: an explicit state machine over a HAL byte stream (issue 4).

Reference ``shared/reference/micromodem.md``; the pure layer is :mod:`.protocol`. States:
``connect`` (open ``hal.devices.open_stream(uri)``) -> ``configure``: one command at a time,
re-sent after ``command_timeout_s`` and given up after ``command_retries`` (goby: 5 s, 3, §6
**[S]**): query ``SRC``, set ``SRC`` = ``cfg.id``, ``CST``, ``XST``, ``REV`` (echo must match, §2
**[2]**), the clock 50-300 ms after a UTC second to the *next* second as goby does (§2 **[S]**),
``SNV=1`` (§5 **[S]**) -> ``run``: one ``MODEM_TX`` frame per cycle, ``$CCCYC`` (rate 0, 1
frame) -> ``$CACYC`` -> ``$CADRQ`` -> ``$CCTXD`` -> ``$CATXF`` (§3, §6 **[2]**) with sim-second
timeouts; a lost echo re-sends ``$CCCYC``; a missing ``$CADRQ``, ``$CAERR`` or reboot restarts
the cycle ``cycle_retries`` times, then the frame is given up (counted). ``$CACYC`` + ``$CARXD``
+ ``$CACST`` -> ``MODEM_RX`` ``ModemFrame`` with the TOA and whether the clock mode says
PPS-synced (§5 **[S]**). :meth:`~MicromodemDriver.ping`: ``$CCMPC`` -> ``$CAMPR`` -> ``T.RANGE``
"twoway". ``stale``: nothing heard for ``stale_after_s`` (``$CAREV`` comes every ~10 s):
probe with ``$CCCFQ,SRC``; ``recover_after_s`` more -> ``recover``: back off (sim seconds,
doubling), then reopen a failed port (any ``DeviceError``) or repeat the handshake.
``$CAREV,..,INIT`` (reboot, §2 **[2]**) -> ``configure``.
The transmit and receive cycles themselves are in :mod:`.cycle`.

Every chunk read and line written goes to ``RAW`` (``rx``/``tx``); every bad line (splitter
errors, checksums, fields, an empty ``$CARXD``) is counted by reason in the health counters and
published on ``RAW`` as ``rejected:<reason>`` with its bytes; nothing from the device raises."""

from __future__ import annotations

import contextlib
import datetime as dt
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.base import DriverBase, DriverState
from drivers.micromodem import protocol as p
from drivers.micromodem.config import ModemDriverConfig
from drivers.micromodem.cycle import MAX_FRAME_BYTES as MAX_FRAME_BYTES
from drivers.micromodem.cycle import RATE, CycleMixin, _Cycle
from hal.hal import DeviceError, Hal
from hal.streams import ByteStream
from vehicle import topics as T
from vehicle.bus import Bus

TX_QUEUE_MAX = 8
READ_BYTES = 4096
HEALTH_PERIOD_S = 10.0
_BAD = ((p.NonAsciiError, "non_ascii"), (p.FramingError, "framing"), (p.ChecksumError, "checksum"),
        (p.FieldCountError, "field_count"), (p.FieldValueError, "field_value"))


class _Unsendable(Exception):
    """``_Request.build`` cannot express this command now (a clock no modem date can carry)."""


@dataclass
class _Request:
    """A command awaiting its reply; ``build`` may return ``None`` for "not yet" (clock window)
    or raise :class:`_Unsendable` for "never" (the request is dropped and counted)."""

    name: str
    build: Callable[[float], p.Sentence | None]
    accept: Callable[[p.Sentence], bool]
    timeout_s: float = 0.0  # 0: the command timeout
    retries: int = -1  # -1: the command retries
    tries: int = 0
    deadline_s: float = math.inf


class MicromodemDriver(CycleMixin, DriverBase):
    """``modem_id``: the address to set (``None``: keep the modem's own ``SRC``)."""

    WAKE_TOPICS = (T.MODEM_TX,)  # drained by the poll: a frame to send wakes it

    def __init__(self, bus: Bus, hal: Hal, uri: str, modem_id: int | None,
                 settings: ModemDriverConfig | None = None, name: str = "modem",
                 sound_speed_mps: float = 1480.0) -> None:
        super().__init__(name, bus)
        self.hal = hal
        self.uri = uri
        self.modem_id = modem_id
        self.settings = s = settings or ModemDriverConfig()
        self.sound_speed_mps = sound_speed_mps
        self.poll_period_s = 0.05
        self.stream: ByteStream | None = None
        self.splitter = p.LineSplitter()
        self.reported_src: int | None = None
        self.firmware = ""
        self.encoding: p.ClockModeEncoding | None = None
        self._requests: deque[_Request] = deque()
        self._txq: deque[tuple[T.ModemFrame, int]] = deque()  # (frame, restarts so far)
        self._cycle: _Cycle | None = None
        self._rx_frames: list[tuple[int, int, bytes]] = []
        self._rx_deadline_s = math.inf
        self._clock_for_s = 0.0
        self._backoff_s = s.backoff_initial_s
        self._reopen_at_s = self.last_rx_s = self._next_probe_s = self._next_health_s = bus.clock.now_s()
        self._read_all = True

    @property
    def address(self) -> int:
        return self.modem_id if self.modem_id is not None else (self.reported_src or 0)

    def ping(self, dest: int) -> None:
        """Queue a two-way ping to modem ``dest``: ``$CCMPC`` -> ``$CAMPR`` (§5 **[2]**), published as
        a ``T.RANGE`` with method ``"twoway"``; a reply without a travel time is counted."""
        st = self.settings

        def accept(s: p.Sentence) -> bool:
            if not (isinstance(s, p.PingReply) and s.dest == self.address and s.src == dest):
                return False
            self.count("ping_ok" if s.owtt_s is not None else "ping_no_travel_time")
            if s.owtt_s is not None:
                c, now = self.sound_speed_mps, self.bus.clock.now_s()
                self.bus.publish(T.RANGE, T.Range(now, s.src, abs(s.owtt_s) * c, (c * st.twoway_std_s) ** 2, "twoway"))
            return True

        self._requests.append(_Request("ping", lambda _u: p.PingCommand(self.address, dest), accept,
                                       st.ping_timeout_s, 0))
        self._input_arrived()  # something to send: poll at the next tick

    def filenos(self) -> list[int]:
        fd = self.stream.fileno() if self.stream is not None else None
        return [] if fd is None else [fd]

    def close(self) -> None:
        if self.stream is not None:
            with contextlib.suppress(DeviceError, OSError):
                self.stream.close()
            self.stream = None

    # ------------------------------------------------------------------ poll
    def poll(self) -> None:
        now = self.bus.clock.now_s()
        try:
            if self.stream is None and (self.state is DriverState.CONNECT or now >= self._reopen_at_s):
                self._open(now)
            elif self.state is DriverState.RECOVER and now >= self._reopen_at_s:
                self._configure()  # the port is fine but the modem was silent: handshake again
            data = self.stream.read(READ_BYTES) if self.stream is not None else b""  # 19200 baud: < 100 B a poll
            self._read_all = len(data) < READ_BYTES
            if data:
                self.log_raw("rx", data)
                self.last_rx_s = now
                for ev in self.splitter.feed(data):
                    self._on_event(ev, now)
            if self.stream is not None:
                self._advance(now)
        except DeviceError as exc:
            self._recover(now, f"device: {exc}", reopen=True)
        if now >= self._next_health_s:
            self._next_health_s = now + HEALTH_PERIOD_S
            self.publish_health()

    def next_poll_s(self) -> float:
        """The earliest of the timers :meth:`poll` checks (``drivers.base``); input (the modem's
        lines, a ``MODEM_TX`` frame: :data:`WAKE_TOPICS`) wakes it besides."""
        st = self.settings
        if self.stream is None:
            return -math.inf if self.state is DriverState.CONNECT else min(self._reopen_at_s, self._next_health_s)
        if not self.links_notify or not self._read_all:
            return -math.inf
        due = self._next_health_s
        if self.state is DriverState.RECOVER:
            due = min(due, self._reopen_at_s)
        if self._requests:
            deadline = self._requests[0].deadline_s
            if deadline == math.inf:
                return -math.inf  # to be sent (the clock waits for its window in the second)
            due = min(due, deadline)
        if self.state is DriverState.CONFIGURE and not self._requests:
            return -math.inf
        if self.state is DriverState.RUN:
            due = min(due, self.last_rx_s + st.stale_after_s)
        elif self.state is DriverState.STALE:
            due = min(due, self.last_rx_s + st.stale_after_s + st.recover_after_s)
            if not self._requests:
                due = min(due, self._next_probe_s)
        if self.state in (DriverState.RUN, DriverState.STALE):
            if self._cycle is not None:
                due = min(due, self._cycle.deadline_s)
            if self._rx_frames:
                due = min(due, self._rx_deadline_s)
            if self._cycle is None and self._txq and not self._requests and self.state is DriverState.RUN:
                return -math.inf
        return due

    def _write(self, s: p.Sentence) -> None:
        if self.stream is None:
            return
        self.stream.write(line := p.encode(s))
        self.log_raw("tx", line)

    def _open(self, now: float) -> None:
        try:
            self.stream = self.hal.devices.open_stream(self.uri)
        except DeviceError:
            self.count("open_failed")
            self._schedule_reopen(now)
            return self.set_state(DriverState.RECOVER)
        self.splitter, self.last_rx_s = p.LineSplitter(), now
        self.watch(self.stream)
        self._configure()

    def _schedule_reopen(self, now: float) -> None:
        self._reopen_at_s = now + self._backoff_s
        self._backoff_s = min(2 * self._backoff_s, self.settings.backoff_max_s)

    def _recover(self, now: float, reason: str, reopen: bool = False) -> None:
        """Back off; then reopen the port (``reopen``: it failed) or repeat the handshake on it."""
        self.count("recover")
        if reopen and self.stream is not None:
            with contextlib.suppress(DeviceError):
                self.stream.close()
            self.stream = None
        self._abort_transactions()
        self._requests.clear()
        self._schedule_reopen(now)
        self.set_state(DriverState.RECOVER, reason)

    # ------------------------------------------------------------------ configuration
    def _set(self, name: str, value: str) -> _Request:
        return _Request(f"cfg_{name}", lambda _u: p.ConfigSet(name, value),
                        lambda s: isinstance(s, p.ConfigValue) and s.name == name and s.value == value)

    def _query_src(self) -> _Request:
        def accept(s: p.Sentence) -> bool:
            if isinstance(s, p.ConfigValue) and s.name == "SRC":
                self.reported_src = int(s.value) if s.value.isdigit() else None
                return True
            return False

        return _Request("query_src", lambda _u: p.ConfigQuery("SRC"), accept)

    def _clock_request(self) -> _Request:
        lo, hi = self.settings.clock_window_s

        def build(utc: float) -> p.Sentence | None:
            try:  # first: a clock no modem date can carry must not wait for a window forever
                when = dt.datetime.fromtimestamp(math.floor(utc) + 1.0, dt.UTC)
            except (OverflowError, ValueError, OSError):
                raise _Unsendable("the host clock is outside the dates $CCCLK can carry") from None
            if not lo <= utc - math.floor(utc) <= hi:
                return None
            self._clock_for_s = math.floor(utc) + 1.0
            return p.ClockSet(when)

        return _Request("clock", build, lambda s: isinstance(s, p.ClockValue)
                        and abs(s.utc.timestamp() - self._clock_for_s) <= 1.0)

    def _configure(self) -> None:
        reqs = [self._query_src()]
        if self.modem_id is not None:
            reqs.append(self._set("SRC", str(self.modem_id)))
        reqs += [self._set(n, "1") for n in ("CST", "XST", "REV")]
        reqs += [self._clock_request(), self._set("SNV", "1")]
        self._requests = deque(reqs)
        self.set_state(DriverState.CONFIGURE)

    def _service_request(self, now: float) -> None:
        req = self._requests[0]
        if req.deadline_s == math.inf:
            try:
                sentence = req.build(self.bus.clock.utc_s())
            except _Unsendable:  # e.g. a host clock no modem date can express: skip it, counted
                self.count(f"unsendable_{req.name}")
                self._requests.popleft()
                return
            if sentence is not None:
                req.tries, req.deadline_s = req.tries + 1, now + (req.timeout_s or self.settings.command_timeout_s)
                self._write(sentence)
        elif now > req.deadline_s:
            if req.tries <= (self.settings.command_retries if req.retries < 0 else req.retries):
                self.count("command_retry")
                req.deadline_s = math.inf
            else:
                self.count(f"give_up_{req.name}")
                self._requests.popleft()
                if self.state is DriverState.CONFIGURE:
                    self._recover(now, f"no reply to {req.name}")

    # ------------------------------------------------------------------ state machine
    def _advance(self, now: float) -> None:
        s = self.settings
        if self._requests:
            self._service_request(now)
        if self.state is DriverState.CONFIGURE and not self._requests:
            self._backoff_s = s.backoff_initial_s
            self.set_state(DriverState.RUN)
        for frame in self.bus.drain(T.MODEM_TX):
            if len(self._txq) >= TX_QUEUE_MAX:
                self._txq.popleft()
                self.count("tx_queue_overflow")
            self._txq.append((frame, 0))
        if self.state not in (DriverState.RUN, DriverState.STALE):
            return
        silent_s = now - self.last_rx_s
        if self.state is DriverState.RUN and silent_s > s.stale_after_s:
            self.set_state(DriverState.STALE, "nothing heard")
        if self.state is DriverState.STALE:
            if silent_s > s.stale_after_s + s.recover_after_s:
                return self._recover(now, "silent")
            if not self._requests and now >= self._next_probe_s:
                self._next_probe_s = now + s.stale_after_s / 3.0
                self._requests.append(self._query_src())
        self._service_cycle(now)
        if self._rx_frames and now > self._rx_deadline_s:
            self.count("rx_without_cst")
            self._flush_rx(None)
        if self._cycle is None and self._txq and not self._requests and self.state is DriverState.RUN:
            self._start_cycle(now)

    # ------------------------------------------------------------------ input
    def _reject(self, reason: str, raw: bytes) -> None:
        self.counters.update(("bad_lines", f"bad_{reason}"))
        self.bus.publish(T.RAW, T.RawBytes(self.bus.clock.now_s(), self.name, f"rejected:{reason}", raw.hex()))

    def _on_event(self, ev: p.SplitterEvent, now: float) -> None:
        if isinstance(ev, p.LineError):
            return self._reject(ev.kind.value, ev.raw)
        try:
            s = p.parse_sentence(ev.raw)
        except p.ProtocolError as exc:
            return self._reject(next((why for cls, why in _BAD if isinstance(exc, cls)), "protocol"), ev.raw)
        self.count("lines")
        if self.state is DriverState.STALE:
            self.set_state(DriverState.RUN, "heard again")
        if self._requests and self._requests[0].deadline_s != math.inf and self._requests[0].accept(s):
            self._requests.popleft()
        self._dispatch(s, now)

    def _dispatch(self, s: p.Sentence, now: float) -> None:
        c, st = self._cycle, self.settings
        if isinstance(s, p.CycleInitReport):
            if c is not None and (s.src, s.dest, s.rate, s.nframes) == (self.address, c.frame.dest, RATE, 1):
                if c.phase == "echo":
                    c.phase, c.deadline_s = "drq", now + st.drq_timeout_s
                return
            if s.src == self.address:
                return self.count("unexpected_cacyc")
            self._flush_rx(None)
            self.count("rx_cycles")
        elif isinstance(s, p.DataRequest):
            if c is not None and c.phase in ("echo", "drq") and s.src == self.address:
                if c.phase == "echo":
                    self.count("cacyc_echo_missing")
                self._write(p.TxData(self.address, c.frame.dest, False, c.data))
                c.phase, c.deadline_s = "txf", now + st.txf_timeout_s
            else:  # an uplink request or a stale one: "no data" ends it (§3)
                self.count("unexpected_drq")
                self._write(p.TxData(s.src, s.dest, s.ack, b""))
        elif isinstance(s, p.TxFinished):
            if c is not None and c.phase == "txf":
                self.count("tx_ok")
                self._cycle = None
        elif isinstance(s, p.RxData):
            if not s.data:
                return self._reject("empty_rxd", p.encode(s))
            self._rx_frames.append((s.src, s.dest, s.data))
            self._rx_deadline_s = now + st.cst_wait_s
        elif isinstance(s, p.CycleStats):
            if self._rx_frames:
                self._flush_rx(s)
            elif s.mode == 2:
                self.count("rx_packet_timeout")
        elif isinstance(s, p.ModemMessage):
            self.count_device("msg_", s.kind.upper())  # device text: bounded (drivers/base.py)
            if self._rx_frames:
                self._flush_rx(None)
        elif isinstance(s, p.ModemError):
            self.count_device("caerr_", s.module)
            if c is not None:
                self._restart_cycle(now, "cycle_caerr")
        elif isinstance(s, p.Revision):
            self._on_revision(s, now)
        elif isinstance(s, p.UnknownSentence):
            self.count("unknown_sentences")

    def _on_revision(self, s: p.Revision, now: float) -> None:
        if s.version != self.firmware:
            self.firmware = s.version
            self.encoding = p.clock_mode_encoding_for(s.version)
        if s.is_boot:
            self.count("reboots")
            self._abort_transactions()
            return self._configure()
        if self.state is DriverState.RUN and not self._requests:
            utc_tod = self.bus.clock.utc_s() % 86400.0
            diff = (s.time_of_day_s - utc_tod + 43200.0) % 86400.0 - 43200.0
            if not -2.0 <= diff <= 1.0:
                self.count("clock_mismatch")
                self._requests.append(self._clock_request())


def create(cfg: Any, hal: Hal, bus: Bus) -> MicromodemDriver:
    """For ``vehicle/main.py``: the modem at ``cfg.devices.modem``, address ``cfg.id``, settings
    ``cfg.drivers['modem']``, sound speed ``cfg.comms.sound_speed_mps``."""
    settings = cfg.drivers.section("modem", ModemDriverConfig)
    return MicromodemDriver(bus, hal, cfg.devices.modem, int(cfg.id), settings,
                            sound_speed_mps=cfg.comms.sound_speed_mps)
