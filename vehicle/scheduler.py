"""Single-threaded cooperative scheduler (design.md, The vehicle process).

Tasks are either periodic (``every``) or triggered by a topic update (``on``). The
scheduler never waits: the backend does (``selectors`` on Linux, advancing the SimClock
in simulation) until ``next_deadline_s()``, then calls ``run_due``.
"""

from __future__ import annotations

import heapq
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from vehicle.bus import Bus
from vehicle.topics import Topic

M = TypeVar("M")

MAX_TRIGGER_ROUNDS = 1000  # guard against a subscriber that republishes what triggers it


@dataclass
class _Task:
    name: str
    period_s: float
    callback: Callable[[], None]
    start_s: float = 0.0
    runs: int = 0
    errors: int = 0


class Scheduler:
    def __init__(self, bus: Bus, strict: bool = False) -> None:
        """``strict`` re-raises task exceptions (simulation and tests); otherwise an
        exception is counted, reported on ``errors`` and the task keeps its schedule."""
        self.bus = bus
        self.strict = strict
        self._heap: list[tuple[float, int, _Task]] = []  # (deadline, sequence, task): compared in C
        self._seq = 0
        self.tasks: list[_Task] = []
        self.errors: list[str] = []

    def every(self, period_s: float, callback: Callable[[], None], name: str, phase_s: float = 0.0) -> None:
        """Run ``callback`` every ``period_s`` sim seconds, first at ``now + phase_s``."""
        if not period_s > 0:
            raise ValueError(f"task {name!r}: period must be > 0 s, got {period_s}")
        task = _Task(name, period_s, callback, self.bus.clock.now_s() + phase_s)
        self.tasks.append(task)
        self._push(task.start_s, task)

    def on(self, topic: Topic[M], callback: Callable[[M], None]) -> None:
        self.bus.subscribe(topic, callback)

    def _push(self, deadline_s: float, task: _Task) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (deadline_s, self._seq, task))

    def next_deadline_s(self) -> float:
        if self.bus.pending:
            return self.bus.clock.now_s()
        return self._heap[0][0] if self._heap else float("inf")

    def run_due(self, now_s: float) -> int:
        """Run every task due at ``now_s`` (in deadline order), and the topic triggers
        they cause. Returns the number of callbacks run."""
        ran = self._drain_triggers()
        heap = self._heap
        while heap and heap[0][0] <= now_s + 1e-9:
            task = heapq.heappop(heap)[2]
            self._call(task.name, task.callback)
            task.runs += 1
            # deadlines from the start time and a count, so that they never drift
            self._push(task.start_s + task.runs * task.period_s, task)
            ran += 1 + self._drain_triggers()
        return ran

    def _drain_triggers(self) -> int:
        pending = self.bus.pending
        n = 0
        while pending:
            cb, msg = pending.popleft()
            self._call(getattr(cb, "__qualname__", "trigger"), cb, msg)
            n += 1
            if n > MAX_TRIGGER_ROUNDS:
                pending.clear()
                self.errors.append("trigger storm: pending subscribers dropped")
                break
        return n

    def _call(self, name: str, cb: Callable[..., None], *args: Any) -> None:
        if self.strict:
            cb(*args)
            return
        try:
            cb(*args)
        except Exception:  # a task failure must not stop the vehicle (design.md)
            self.errors.append(f"{name}: {traceback.format_exc(limit=3)}")
            if len(self.errors) > 100:
                del self.errors[:50]
