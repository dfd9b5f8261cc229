"""What every driver shares (design.md, Devices): an explicit state machine, a health
topic with counters, and the raw bytes in and out on the log so that a field capture
replays through the real driver.

A driver has no thread: the scheduler calls ``safe_poll()`` (goby's ``do_work``) on a grid of
``poll_period_s`` sim seconds; it runs the subclass's ``poll()``, which reads what its HAL
stream has, feeds its pure ``protocol`` module, advances its state machine and publishes
typed events on the bus.

Polled when there is something to do (``vehicle.scheduler.PollTask``): a driver says by
:meth:`DriverBase.next_poll_s` when its next timer falls due, and :meth:`DriverBase.watch` asks
each link it opens to call :attr:`DriverBase.on_input` (set by the composition root to the poll's
``wake``) when input arrives; a link that cannot (a real port or socket, read by the Linux
``selectors`` loop or polled) makes the driver polled every tick, as before.

Two guarantees hold for every driver, whatever its device sends:

* **No exception escapes a poll.** ``safe_poll`` catches anything ``poll`` raises, counts
  it (``driver_exception``), publishes the traceback on ``T.DRIVER_EXCEPTION`` once per
  distinct site (exception type + innermost file and line; at most ``MAX_EXCEPTION_SITES``
  sites, at most one traceback per ``EXCEPTION_LOG_PERIOD_S`` sim seconds), calls
  ``on_exception`` (the subclass drops half-processed state) and returns. The composition
  root and the probes schedule ``safe_poll``; ``poll`` stays what a subclass implements.
* **Counters are bounded.** ``count(key)`` is for names written in the code; a name built
  from device text goes through ``count_device(prefix, text)``, which keeps at most
  ``MAX_DEVICE_NAMES`` distinct names per prefix (the rest go to ``<prefix>other``). As a
  last guard, ``count`` folds any name beyond ``MAX_COUNTER_NAMES`` into ``other``.

``count_error`` counts a name and the ``errors`` total; ``error_counts()`` is what a probe
prints (``driver_exception`` included).
"""

from __future__ import annotations

import math
import traceback
from collections import Counter
from collections.abc import Callable
from enum import StrEnum
from typing import Any

from hal.streams import notify_on_input
from vehicle import topics as T
from vehicle.bus import Bus

MAX_COUNTER_NAMES = 128  # distinct counter names per driver (the health record carries them all)
MAX_DEVICE_NAMES = 16  # distinct names built from device text, per prefix
NAMED_COUNTERS_MAX = MAX_DEVICE_NAMES  # the same cap, for count_named
DEVICE_NAME_CHARS = 24  # device text kept in a counter name
MAX_EXCEPTION_SITES = 32  # distinct exception sites whose traceback is published
EXCEPTION_LOG_PERIOD_S = 1.0  # at most one traceback per this many sim seconds
TRACEBACK_CHARS = 4000  # of one published traceback
OTHER = "other"


class DriverState(StrEnum):
    CONNECT = "connect"
    CONFIGURE = "configure"
    RUN = "run"
    STALE = "stale"
    RECOVER = "recover"


def device_name(text: str, limit: int = DEVICE_NAME_CHARS) -> str:
    """``text`` (from a device) as a counter-name part: ASCII letters, digits and ``_`` only,
    at most ``limit`` characters; ``unknown`` if nothing is left."""
    kept = "".join(ch if ch.isascii() and (ch.isalnum() or ch == "_") else "_" for ch in text[:limit])
    return kept.strip("_") or "unknown"


class DriverBase:
    """Counters, state transitions, raw-byte logging and the exception guard; subclasses
    implement ``poll`` (and may override ``on_exception``)."""

    poll_period_s: float = 0.1
    on_input: Callable[[], None] | None = None  # the poll's wake (the composition root sets it)
    links_notify = False  # every link open now says when input arrives (watch)

    def __init__(self, name: str, bus: Bus) -> None:
        self.name = name
        self.bus = bus
        self.state = DriverState.CONNECT
        self.counters: Counter[str] = Counter()
        self._named: dict[str, set[str]] = {}
        self.state_since_s = bus.clock.now_s()
        self.rx_bytes = 0
        self._device_names: dict[str, set[str]] = {}
        self._exception_sites: set[str] = set()
        self._last_traceback_s = -float("inf")
        self._error_keys: set[str] = {"errors"}

    def poll(self) -> None:
        raise NotImplementedError

    def filenos(self) -> list[int]:
        """Descriptors of the links open now, for the Linux loop's ``selectors`` wait (none by default)."""
        return []

    def close(self) -> None:
        """Close the device links (the service calls it once at exit); nothing by default."""

    # ------------------------------------------------------------------ the exception guard
    def safe_poll(self) -> None:
        """``poll()``, with every exception counted, reported once per site and absorbed."""
        try:
            self.poll()
        except Exception as exc:  # the guard's whole point (module docstring)
            self._on_poll_exception(exc)

    def on_exception(self, exc: Exception) -> None:
        """Called after ``poll`` raised: drop what may be half-processed. Default: nothing."""

    def _on_poll_exception(self, exc: Exception) -> None:
        self.count_error("driver_exception")
        frames = traceback.extract_tb(exc.__traceback__)
        where = frames[-1] if frames else None
        site = f"{type(exc).__name__} at {where.filename}:{where.lineno}" if where else type(exc).__name__
        now = self.bus.clock.now_s()
        if site not in self._exception_sites and len(self._exception_sites) < MAX_EXCEPTION_SITES \
                and now - self._last_traceback_s >= EXCEPTION_LOG_PERIOD_S:
            self._exception_sites.add(site)
            self._last_traceback_s = now
            text = "".join(traceback.format_exception(exc))
            self.bus.publish(T.DRIVER_EXCEPTION, T.DriverException(
                now, self.name, site, f"{type(exc).__name__}: {str(exc)[:200]}", text[-TRACEBACK_CHARS:]))
        else:
            self.count("driver_exception_unlogged")
        try:
            self.on_exception(exc)
        except Exception:  # a broken clean-up must not escape either
            self.count("on_exception_failed")

    # ------------------------------------------------------------------ state and counters
    def set_state(self, state: DriverState, reason: str = "") -> None:
        if state is not self.state:
            self.state = state
            self.state_since_s = self.bus.clock.now_s()
            self.count(f"state_{state.value}")
            self.publish_health()

    def count(self, key: str, n: int = 1) -> None:
        """Count ``key`` (a name written in the code); bounded by ``MAX_COUNTER_NAMES``."""
        c = self.counters
        if key not in c and len(c) >= MAX_COUNTER_NAMES:
            key = OTHER
        c[key] += n

    def count_device(self, prefix: str, text: str, n: int = 1) -> str:
        """Count ``prefix + text`` for ``text`` from a device (a message kind, a module name),
        cleaned by ``device_name``; beyond ``MAX_DEVICE_NAMES`` distinct names per prefix the
        count goes to ``prefix + "other"``. Returns the name counted."""
        seen = self._device_names.setdefault(prefix, set())
        name = device_name(text)
        if name not in seen:
            if len(seen) >= MAX_DEVICE_NAMES:
                name = OTHER
            else:
                seen.add(name)
        key = prefix + name
        self.count(key, n)
        return key

    def count_error(self, key: str, n: int = 1) -> None:
        """Count an error: ``key`` and the ``errors`` total."""
        self.count(key, n)
        self.count("errors", n)
        self._error_keys.add(key if key in self.counters else OTHER)

    def error_counts(self) -> dict[str, int]:
        """The error counters a probe shows: ``errors`` (total of ``count_error``) and each
        name counted through it, ``driver_exception`` included; zeros left out."""
        return {k: v for k, v in sorted(self.counters.items()) if v and k in self._error_keys}

    def count_named(self, prefix: str, name: str, cap: int = NAMED_COUNTERS_MAX) -> None:
        """Count ``prefix + name`` for a ``name`` that comes from the device (a sentence type, a
        report class): at most ``cap`` distinct names per prefix, the rest in ``prefix + "other"``,
        so that the health record stays bounded (issue 7 item 6). The name is used as given;
        ``count_device`` also cleans it (any text)."""
        key = prefix + name
        if key not in self.counters:
            seen = self._named.setdefault(prefix, set())
            if len(seen) >= cap:
                key = prefix + "other"
            else:
                seen.add(name)
        self.count(key)

    def log_raw(self, direction: str, data: bytes, channel: str = "") -> None:
        """``data`` on the ``raw`` topic as device ``NAME`` (``NAME.CHANNEL`` for a driver's second
        link, e.g. the array's datagrams beside its control stream), for replay."""
        if data:
            if direction == "rx":
                self.rx_bytes += len(data)
            device = f"{self.name}.{channel}" if channel else self.name
            self.bus.publish(T.RAW, T.RawBytes(self.bus.clock.now_s(), device, direction, data.hex()))

    def publish_health(self) -> None:
        self.bus.publish(T.HEALTH, T.Health(self.bus.clock.now_s(), self.name, self.state.value,
                                            tuple(sorted(self.counters.items()))))

    # ------------------------------------------------------------------ when to poll
    def next_poll_s(self) -> float:
        """Sim time of the next timer (a deadline, a retry, a health record) by which ``poll`` must
        run even if no input arrives; ``-inf``: at every tick (the default, for a driver that does
        not say, and whenever a link open now cannot notify: :attr:`links_notify`)."""
        return -math.inf

    def watch(self, *endpoints: Any) -> bool:
        """Ask the links just opened to wake the poll when input arrives; sets and returns
        :attr:`links_notify` (all of them can)."""
        ok = True
        for ep in endpoints:
            ok = notify_on_input(ep, self._input_arrived) and ok
        self.links_notify = ok
        return ok

    def _input_arrived(self) -> None:
        if self.on_input is not None:
            self.on_input()
