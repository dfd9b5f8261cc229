"""Single-threaded cooperative scheduler (design.md, The vehicle process).

Tasks are periodic (``every``), triggered by a topic update (``on``), or **polls** (``poll``): a
device driver's or emulator's poll on the grid ``start + k * period`` that runs at a grid tick
only when it has something to do there: it was woken (:meth:`PollTask.wake`, by an in-memory
stream that got bytes or by a topic it watches) or its own next deadline (``due()``, the
driver's timers) has come. The ticks in between are skipped without a call. The scheduler never
waits: the backend does (``selectors`` on Linux, advancing the SimClock in simulation) until
``next_deadline_s()``, then calls ``run_due``.

**Same order as polling every tick.** A skipped tick is *virtual*: the run order of the tasks
due at one time, and the cycle times themselves, are those of a scheduler that called every poll
at every tick (so a lockstep run gives the same log byte for byte either way). Tasks due at one
time run in the order their entries were queued, as a heap of ``(deadline, sequence)`` orders
them: a periodic task is queued when it has run, a poll at the virtual tick before its next one.
Each cycle, a poll whose virtual ticks were passed gets its sequence from the last one
(:meth:`Scheduler._catch_up`), and one with a tick in the cycle joins the heap there, run or
not. :meth:`Scheduler.cycle_start_s` gives the runner the start of the cycle an old-style
scheduler would have had (a virtual tick a few ulps before the next real deadline).
"""

from __future__ import annotations

import heapq
import math
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from vehicle.bus import Bus
from vehicle.topics import Topic

M = TypeVar("M")

MAX_TRIGGER_ROUNDS = 1000  # guard against a subscriber that republishes what triggers it
SAME_CYCLE_S = 1e-9  # deadlines this close to a cycle's time run in that cycle
NEVER_S = 1e15  # a due time beyond this (sim s) means: only when woken
DUE_MARGIN_S = 1e-6  # a poll is run from this long before its due time (float rounding of the timers)


@dataclass
class _Task:
    name: str
    period_s: float
    callback: Callable[[], None]
    start_s: float = 0.0
    runs: int = 0
    errors: int = 0


class PollTask:
    """A poll on the grid ``start_s + k * period_s`` (see the module docstring). ``due()`` gives,
    after each run, the sim time by which the poll must run again without input (``-inf``: at the
    next tick, as a plain periodic task; ``inf``: only when woken)."""

    __slots__ = (
        "_sched",
        "callback",
        "due",
        "due_k",
        "k",
        "name",
        "period_s",
        "queued",
        "rank",
        "runs",
        "seq",
        "start_s",
    )

    def __init__(self, sched: Scheduler, name: str, period_s: float, start_s: float, callback: Callable[[], None],
                 due: Callable[[], float] | None, rank: int) -> None:
        self._sched = sched
        self.name, self.period_s, self.start_s, self.callback, self.due = name, period_s, start_s, callback, due
        self.rank = rank
        self.k = 0  # the first tick that has not passed, run or skipped
        self.seq: tuple[Any, ...] = (rank,)  # the heap order of tick k: queued as a periodic task would be
        self.due_k: int | None = 0  # the tick it must run at (None: until woken); the first tick runs
        self.queued = False
        self.runs = 0

    def tick_s(self, k: int) -> float:
        return self.start_s + k * self.period_s

    def wake(self) -> None:
        """Run at the first tick that has not passed: this cycle's, if the scheduler has yet to run it
        (or is running it and this poll's turn is to come), else the next."""
        sched = self._sched
        now = sched.bus.clock.now_s()
        k = self.k
        if self.start_s + k * self.period_s < now:  # ticks passed unseen: the first one at or after now
            k = max(k, math.ceil((now - self.start_s) / self.period_s) - 1)
            while self.start_s + k * self.period_s < now:
                k += 1
        if not sched._running and self.start_s + k * self.period_s <= sched._passed_s:
            k += 1  # this cycle is over for the scheduler (run, or passed over with nothing due)
        if self.due_k is None or k < self.due_k:
            self.due_k = k
            sched._polls_changed = True

    def _arm_from_due(self) -> None:
        """After a run: the first tick from ``k`` on at or after ``due()`` (or an earlier one a wake
        during the run asked for)."""
        due = -math.inf
        if self.due is not None:
            try:
                due = self.due() - DUE_MARGIN_S
            except Exception:  # a driver's timer arithmetic failed: poll it at every tick, and say so
                if self._sched.strict:
                    raise
                self._sched.errors.append(f"{self.name}: due(): {traceback.format_exc(limit=3)}")
        k = self.k
        if due > NEVER_S or due != due:
            return  # only when woken (a wake during the run has set due_k)
        if self.start_s + k * self.period_s < due:
            k = max(k, math.ceil((due - self.start_s) / self.period_s) - 1)
            while self.start_s + k * self.period_s < due:
                k += 1
        if self.due_k is None or k < self.due_k:
            self.due_k = k


class Scheduler:
    def __init__(self, bus: Bus, strict: bool = False, skip_idle_polls: bool = True) -> None:
        """``strict`` re-raises task exceptions (simulation and tests); otherwise an
        exception is counted, reported on ``errors`` and the task keeps its schedule.
        ``skip_idle_polls=False`` runs every poll at every tick (as a periodic task: the reference
        the skipping is checked against)."""
        self.bus = bus
        self.strict = strict
        self.skip_idle_polls = skip_idle_polls
        self._heap: list[tuple[float, tuple[Any, ...], Any]] = []  # (deadline, sequence, task): compared in C
        self._seq = 0
        self.tasks: list[_Task] = []
        self.polls: list[PollTask] = []
        self._polls_changed = False
        self._next_poll_s = math.inf
        self._running = False  # inside run_due
        self._passed_s = -math.inf  # the end of the last cycle run or passed over
        self.errors: list[str] = []

    def every(self, period_s: float, callback: Callable[[], None], name: str, phase_s: float = 0.0) -> None:
        """Run ``callback`` every ``period_s`` sim seconds, first at ``now + phase_s``."""
        if not period_s > 0:
            raise ValueError(f"task {name!r}: period must be > 0 s, got {period_s}")
        task = _Task(name, period_s, callback, self.bus.clock.now_s() + phase_s)
        self.tasks.append(task)
        self._push(task.start_s, task)

    def poll(self, period_s: float, callback: Callable[[], None], name: str,
             due: Callable[[], float] | None = None, phase_s: float = 0.0) -> PollTask:
        """A poll every ``period_s`` sim seconds from ``now + phase_s``, run at a tick only when woken
        or due (the module docstring); without ``due`` it runs at every tick, as ``every`` would."""
        if not period_s > 0:
            raise ValueError(f"task {name!r}: period must be > 0 s, got {period_s}")
        self._seq += 1  # registered where a periodic task would have been queued
        task = PollTask(self, name, period_s, self.bus.clock.now_s() + phase_s, callback,
                        due if self.skip_idle_polls else None, self._seq)
        self.polls.append(task)
        self._polls_changed = True
        return task

    def on(self, topic: Topic[M], callback: Callable[[M], None]) -> None:
        self.bus.subscribe(topic, callback)

    def _push(self, deadline_s: float, task: _Task) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (deadline_s, (self._seq,), task))

    def next_deadline_s(self) -> float:
        if self.bus.pending:
            return self.bus.clock.now_s()
        t = self._heap[0][0] if self._heap else math.inf
        if self.polls:
            if self._polls_changed:
                self._polls_changed = False
                self._next_poll_s = min((p.tick_s(p.due_k) for p in self.polls if p.due_k is not None),
                                        default=math.inf)
            return min(t, self._next_poll_s)
        return t

    def cycle_start_s(self, t_s: float) -> float:
        """The start of the cycle that runs the deadline ``t_s``: a poll's skipped tick up to
        ``SAME_CYCLE_S`` before it (a few ulps apart: a scheduler polling every tick would have run
        that cycle at the earlier time), else ``t_s``."""
        start = t_s
        for p in self.polls:
            k = round((t_s - p.start_s) / p.period_s)
            if k >= p.k:
                tick = p.start_s + k * p.period_s
                if t_s - SAME_CYCLE_S <= tick < start:
                    start = tick
        return start

    def _catch_up(self, now_s: float) -> None:
        """Give every poll whose ticks were passed unseen the order of its last one, and queue the
        polls with a tick in this cycle (module docstring)."""
        last = now_s + SAME_CYCLE_S
        for p in self.polls:
            k = p.k
            if p.start_s + k * p.period_s < now_s:
                j = max(k, math.ceil((now_s - p.start_s) / p.period_s) - 1)
                while p.start_s + j * p.period_s >= now_s and j > k:
                    j -= 1
                while p.start_s + (j + 1) * p.period_s < now_s:
                    j += 1
                # ticks k..j passed in cycles that ran nothing here: queued after every entry so far
                p.seq = (self._seq, p.start_s + j * p.period_s, p.rank)
                p.k = k = j + 1
                if p.due_k is not None and p.due_k < k:  # due at a tick the clock jumped past (a late
                    p.due_k = k  # host loop): the first tick from now on, never a deadline in the past
                    self._polls_changed = True
            tick = p.start_s + k * p.period_s
            if tick <= last and not p.queued:
                p.queued = True
                heapq.heappush(self._heap, (tick, p.seq, p))

    def run_due(self, now_s: float) -> int:
        """Run every task due at ``now_s`` (in deadline order), and the topic triggers
        they cause. Returns the number of callbacks run."""
        self._running = True
        try:
            ran = self._drain_triggers()
            if self.polls:
                self._catch_up(now_s)
            heap = self._heap
            while heap and heap[0][0] <= now_s + SAME_CYCLE_S:
                task = heapq.heappop(heap)[2]
                if type(task) is PollTask:
                    ran += self._run_poll(task)
                    continue
                self._call(task.name, task.callback)
                task.runs += 1
                # deadlines from the start time and a count, so that they never drift
                self._push(task.start_s + task.runs * task.period_s, task)
                ran += 1 + self._drain_triggers()
        finally:
            self._running = False
            self.pass_cycle(now_s)
        return ran

    def pass_cycle(self, now_s: float) -> None:
        """The cycle at ``now_s`` is over here (run, or passed over with nothing due): a poll woken
        from now on runs at a later tick."""
        self._passed_s = now_s + SAME_CYCLE_S

    def _run_poll(self, p: PollTask) -> int:
        """One tick of a queued poll: run if woken or due, else pass; queued again for the next."""
        p.queued = False
        run = p.due_k is not None and p.due_k <= p.k
        p.k += 1
        if run:
            p.due_k = None  # a wake during the call sets it again (to the next tick)
            self._call(p.name, p.callback)
            p.runs += 1
        self._seq += 1
        p.seq = (self._seq,)
        if run:
            p._arm_from_due()
            self._polls_changed = True
            return 1 + self._drain_triggers()
        return 0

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
