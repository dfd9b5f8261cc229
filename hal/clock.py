"""The injected clock. The only source of time for vehicle and driver code (design.md, Time)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Mission time and UTC.

    ``now_s`` is the *sim-domain* mission clock: seconds since the process (or the
    simulation) started, monotonic, the time base of every bus message and every
    mission, link and device timeout. ``utc_s`` is UTC seconds since the Unix epoch,
    the time base shared between vehicles (packet time stamps, modem clocks), which
    on a real vehicle comes from GPS/PPS.
    """

    def now_s(self) -> float: ...

    def utc_s(self) -> float: ...
