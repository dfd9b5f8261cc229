"""One lockstep cycle over several schedulers (design.md, Time): the world's and every vehicle's.

A cycle runs at the earliest deadline of any scheduler (:func:`cycle_time`); every scheduler with
something due then runs it, in order (the world first, so that what the emulators wrote is read by
the drivers in the same cycle); one with nothing due is passed over. Where schedulers skip idle
polls (``vehicle/scheduler.py``), the cycle starts where a scheduler calling every poll at every
tick would have started it: at a skipped tick a few ulps before the deadline, if there is one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from vehicle.scheduler import SAME_CYCLE_S, Scheduler


def cycle_time(order: Sequence[Scheduler]) -> float:
    """The time of the next cycle (``inf``: nothing left to run)."""
    t = min(s.next_deadline_s() for s in order)
    if t == math.inf:
        return t
    start = t
    for s in order:
        if s.polls:
            start = min(start, s.cycle_start_s(t))
    return start


def run_cycle(order: Sequence[Scheduler], t_s: float) -> None:
    """Run what is due at ``t_s`` (the clock already set to it), scheduler by scheduler."""
    last = t_s + SAME_CYCLE_S
    for s in order:
        if s.next_deadline_s() <= last:  # an earlier scheduler may have woken a poll here
            s.run_due(t_s)
        else:
            s.pass_cycle(t_s)
