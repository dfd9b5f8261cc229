"""The Linux implementation of the HAL: the only place that reads wall time or sleeps."""

from hal.linux.clock import HostStopwatch, MonotonicClock

__all__ = ["HostStopwatch", "MonotonicClock"]
