"""Real clocks. ``MonotonicClock`` is the flight ``Clock``; ``HostStopwatch`` measures
*host-domain* durations (process start-up, benchmark wall time), never mission time."""

from __future__ import annotations

import time


class MonotonicClock:
    """Mission time from the monotonic clock, UTC from the system clock (GPS-disciplined
    on the vehicle)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def utc_s(self) -> float:
        return time.time()

    @staticmethod
    def sleep(seconds: float) -> None:
        """The idle wait of a loop with no descriptors to watch (hal/linux only)."""
        if seconds > 0.0:
            time.sleep(seconds)


class HostStopwatch:
    """Host-domain elapsed time, for wall-time figures (``wall_s``) and benchmarks."""

    def __init__(self) -> None:
        self._t0 = time.perf_counter()

    def elapsed_s(self) -> float:
        return time.perf_counter() - self._t0

    def restart(self) -> None:
        self._t0 = time.perf_counter()

    @staticmethod
    def process_cpu_s() -> float:
        return time.process_time()
