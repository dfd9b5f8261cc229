"""A device on one HAL byte stream, polled (design.md, Devices): the state machine the GPS and
compass drivers share, whatever they decode (NMEA sentences, gpsd JSON).

* ``connect``: open ``uri`` through ``hal.devices``; a failure backs off (below).
* ``configure``: the subclass's greeting (:meth:`StreamDriver.hello`, e.g. gpsd's ``?WATCH``) was
  sent; :meth:`StreamDriver.configured` (its answer) enters ``run``; no answer within
  ``configure_timeout_s``: ``recover``. A device without a greeting goes straight to ``run``.
* ``run``: every chunk read goes to the log (``RAW`` ``rx``) and to :meth:`StreamDriver.on_data`;
  the subclass calls :meth:`StreamDriver.heard` for each good sentence or report.
* ``stale``: nothing good for ``stale_after_s``; something good -> ``run``.
* ``recover``: ``recover_after_s`` more of silence, a read or write error (``DeviceError``: an
  unplugged port, gpsd gone), or no answer to the greeting: the stream is closed and reopened after a
  back-off that doubles from ``backoff_min_s`` to ``backoff_max_s`` and resets once data flows.

All durations are sim-domain seconds (the mission clock). Nothing raises out of :meth:`poll`.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

from drivers.base import DriverBase, DriverState
from hal.hal import DeviceError, Hal
from hal.streams import ByteStream
from vehicle import topics as T
from vehicle.bus import Bus

READ_BYTES = 4096


@dataclass(frozen=True)
class LinkTiming:
    """Timing of :class:`StreamDriver`, sim seconds (module docstring)."""

    poll_period_s: float = 0.1
    stale_after_s: float = 3.0
    recover_after_s: float = 10.0
    configure_timeout_s: float = 5.0
    backoff_min_s: float = 1.0
    backoff_max_s: float = 30.0
    health_period_s: float = 10.0
    reads_per_poll: int = 8
    log_raw: bool = True


class StreamDriver(DriverBase):
    """See the module docstring; subclasses implement :meth:`on_data` (and maybe :meth:`hello`)."""

    def __init__(self, name: str, bus: Bus, hal: Hal, uri: str, timing: LinkTiming) -> None:
        super().__init__(name, bus)
        self.hal, self.uri, self.timing = hal, uri, timing
        self.poll_period_s = timing.poll_period_s
        self.stream: ByteStream | None = None
        now = bus.clock.now_s()
        self.last_good_s = self._reopen_at_s = self._configure_deadline_s = now
        self._next_health_s = now + timing.health_period_s
        self._backoff_s = timing.backoff_min_s
        self._got_data = False  # the last poll read something (the next one may find the burst over)
        self._drained = True  # the last poll read until the stream was empty
        # a subclass with an on_quiet of its own is polled at the tick after data, to call it
        self._quiet_matters = type(self).on_quiet is not StreamDriver.on_quiet

    # ------------------------------------------------------------------ hooks
    def hello(self) -> bytes:
        """Bytes to send once the stream is open; non-empty: wait in ``configure`` for an answer."""
        return b""

    def on_open(self) -> None:
        """The stream was (re)opened: reset partial input."""

    def on_data(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def on_quiet(self, now: float) -> None:
        """A poll found nothing to read (a burst of lines is over)."""

    # ------------------------------------------------------------------ for subclasses
    def heard(self, now: float) -> None:
        """A good sentence or report arrived."""
        self.last_good_s = now
        if self.state is DriverState.STALE:
            self.set_state(DriverState.RUN, "heard again")
        if self.state is DriverState.RUN:
            self._backoff_s = self.timing.backoff_min_s

    def configured(self, now: float) -> None:
        """The device answered the greeting."""
        if self.state is DriverState.CONFIGURE:
            self.last_good_s = now
            self.set_state(DriverState.RUN, "configured")

    def reject(self, reason: str, raw: bytes, raw_log_bytes: int = 256) -> None:
        """A bad line or report: counted (``rejected``, ``rejected_<reason>``; ``reason`` from a
        fixed set) and its bytes logged as ``RAW`` ``rejected:<reason>``."""
        self.counters.update(("rejected", f"rejected_{reason}"))
        self.bus.publish(T.RAW, T.RawBytes(self.bus.clock.now_s(), self.name, f"rejected:{reason}",
                                           raw[:raw_log_bytes].hex()))

    def write(self, data: bytes) -> None:
        if self.stream is not None and data:
            self.stream.write(data)
            if self.timing.log_raw:
                self.log_raw("tx", data)

    def next_poll_s(self) -> float:
        """The timers :meth:`poll` checks (``drivers.base``); input on the stream wakes it besides.
        After a poll that read bytes the next tick polls too, to see the burst end (:meth:`on_quiet`), if
        the subclass has an ``on_quiet`` (or the poll left bytes unread)."""
        t = self.timing
        if self.stream is None:
            return min(self._reopen_at_s, self._next_health_s)
        if (self._got_data and self._quiet_matters) or not self._drained or not self.links_notify:
            return -math.inf
        due = self._next_health_s
        if self.state is DriverState.CONFIGURE:
            due = min(due, self._configure_deadline_s)
        elif self.state is DriverState.RUN:
            due = min(due, self.last_good_s + t.stale_after_s)
        elif self.state is DriverState.STALE:
            due = min(due, self.last_good_s + t.stale_after_s + t.recover_after_s)
        return due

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
        if self.stream is None and now >= self._reopen_at_s:
            self._open(now)
        self._got_data, self._drained = False, True
        if self.stream is not None:
            try:
                for k in range(self.timing.reads_per_poll):
                    data = self.stream.read(READ_BYTES)
                    if not data:
                        if k == 0:
                            self.on_quiet(now)
                        break
                    self._got_data = True
                    self.count("bytes_rx", len(data))
                    if self.timing.log_raw:
                        self.log_raw("rx", data)
                    self.on_data(data, now)
                else:  # reads_per_poll reads, every one with data: more may wait
                    self._drained = False
            except DeviceError as exc:
                self._recover(now, f"device: {exc}")
        self._supervise(now)
        if now >= self._next_health_s:
            self._next_health_s = now + self.timing.health_period_s
            self.publish_health()

    def _open(self, now: float) -> None:
        try:
            self.stream = self.hal.devices.open_stream(self.uri)
        except DeviceError:
            self.count("open_failed")
            self._back_off(now)
            self.set_state(DriverState.RECOVER, "cannot open")
            return
        self.count("opened")
        self.watch(self.stream)
        self.on_open()
        self.last_good_s = now
        greeting = self.hello()
        try:
            self.write(greeting)
        except DeviceError as exc:
            self._recover(now, f"device: {exc}")
            return
        if greeting:
            self._configure_deadline_s = now + self.timing.configure_timeout_s
            self.set_state(DriverState.CONFIGURE, "greeting sent")
        else:
            self.set_state(DriverState.RUN, "opened")

    def _back_off(self, now: float) -> None:
        self._reopen_at_s = now + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, self.timing.backoff_max_s)

    def _recover(self, now: float, reason: str) -> None:
        self.count("recover")
        self.close()
        self._back_off(now)
        self.set_state(DriverState.RECOVER, reason)

    def _supervise(self, now: float) -> None:
        t = self.timing
        silent_s = now - self.last_good_s
        if self.state is DriverState.CONFIGURE and now > self._configure_deadline_s:
            self.count("configure_timeout")
            self._recover(now, "no answer to the greeting")
        elif self.state is DriverState.RUN and silent_s > t.stale_after_s:
            self.count("stale")
            self.set_state(DriverState.STALE, "nothing heard")
        elif self.state is DriverState.STALE and silent_s > t.stale_after_s + t.recover_after_s:
            self._recover(now, "silent")
