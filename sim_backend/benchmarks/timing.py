"""Timing that holds on a shared machine, for every ``cotrack benchmark`` (issue 11).

* **CPU and wall time.** Each measurement keeps both (``HostStopwatch``: the process's CPU
  seconds and host wall seconds, never mission time). Other load on the machine stretches wall
  time far more than CPU time; CPU time is the figure a target is read on.
* **Best of interleaved repeats.** :func:`best_of` runs every case once per round (a, b, c, a,
  b, c, ...) and keeps each case's best CPU and best wall: a burst of load inflates one round
  of every case alike rather than one case's every round, and the best is the least disturbed.
* **A ratio to a reference in the same run.** A speed figure is also stated against a reference
  workload timed in the same rounds (:func:`ratio`; the plain-float EKF for the GEKF, the 2-AUV
  mission for the scaling table), so that it means the same on a faster or a busier machine.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hal.linux.clock import HostStopwatch


@dataclass(frozen=True)
class Timing:
    """Best CPU and best wall seconds of ``rounds`` runs of one case (``calls`` calls each)."""

    cpu_s: float
    wall_s: float
    rounds: int
    calls: int = 1
    result: Any = None  # what the case returned in its last round (a run's result, for counts)

    @property
    def cpu_us_per_call(self) -> float:
        return 1e6 * self.cpu_s / self.calls

    @property
    def wall_us_per_call(self) -> float:
        return 1e6 * self.wall_s / self.calls


def best_of(cases: Mapping[str, Callable[[], Any]], rounds: int = 3, calls: Mapping[str, int] | None = None,
            collect: bool = True) -> dict[str, Timing]:
    """Run every case once per round, ``rounds`` rounds, interleaved; the best CPU and the best wall
    of each case. ``calls[name]``: how many calls one run of that case makes (for per-call figures).
    ``collect``: a garbage collection before each run, so that one case's garbage is not collected
    on another's time."""
    watch = HostStopwatch()
    cpu = dict.fromkeys(cases, math.inf)
    wall = dict.fromkeys(cases, math.inf)
    results: dict[str, Any] = {}
    n = max(1, rounds)
    for _ in range(n):
        for name, fn in cases.items():
            if collect:
                gc.collect()
            c0 = watch.process_cpu_s()
            watch.restart()
            results[name] = fn()
            w = watch.elapsed_s()
            c = watch.process_cpu_s() - c0
            cpu[name] = min(cpu[name], c)
            wall[name] = min(wall[name], w)
    per = calls or {}
    return {name: Timing(cpu[name], wall[name], n, per.get(name, 1), results[name]) for name in cases}


def repeat(fn: Callable[[], Any], calls: int) -> Callable[[], None]:
    """A case that calls ``fn`` ``calls`` times (a batch, for a per-call figure)."""

    def batch() -> None:
        for _ in range(calls):
            fn()

    return batch


def ratio(t: Timing, reference: Timing) -> float:
    """CPU time per call of ``t`` against that of ``reference`` (both from the same rounds)."""
    ref = reference.cpu_s / reference.calls
    return (t.cpu_s / t.calls) / ref if ref > 0 else math.nan


def header(what: str, rounds: int) -> str:
    """The line every table starts with: how it was timed."""
    return (f"{what}; best of {rounds} interleaved rounds, CPU time (process) and wall time (host), "
            "ratios of CPU time to a reference timed in the same rounds")
