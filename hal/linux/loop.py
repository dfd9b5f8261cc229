"""The Linux idle wait (design.md, The vehicle process): run the scheduler's due tasks, then
wait in ``selectors`` on the devices' file descriptors until the next deadline. No busy loop,
no sleep-polling: the process sleeps in ``select`` whenever nothing is due.

:class:`Loop` runs in *frames* on a :class:`~hal.linux.clock.LoopClock` (one time per frame):

* a **deadline frame** at the scheduler's next deadline ``d`` runs the tasks due then, with the
  clock at ``d`` exactly (``run_due(d)``), however late the process woke;
* a **ready frame**, when a watched descriptor becomes readable before ``d``, runs the watch's
  callback (a driver's ``poll``) at ``min(now, d)``, then the topic triggers it caused.

So a task always sees its nominal time and a device read the time it happened, and a run's log
of reads fixes every time the vehicle saw. A watch whose callback reads nothing three wakes in a
row (a hung-up descriptor that stays readable) is muted until the next deadline frame, so a
dead device cannot spin the loop; its driver's periodic poll then sees the error and reopens.
"""

from __future__ import annotations

import os
import selectors
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Protocol

from hal.linux.clock import LoopClock, MonotonicClock


class Schedulable(Protocol):
    """What the loop needs of the vehicle's scheduler (hal never imports vehicle)."""

    def run_due(self, now_s: float) -> int: ...

    def next_deadline_s(self) -> float: ...


MAX_WAIT_S = 0.5  # host seconds: the longest single wait (signals and the watchdog are checked after each)
IDLE_WAKES_TO_MUTE = 3


@dataclass
class Watch:
    """``fds()``: the descriptors to wait on now (they change when a device is reopened);
    ``on_ready()``: run in a ready frame; ``progress()``: a number that grows when the callback
    consumed input (e.g. bytes read), to tell a useful wake from an idle one."""

    name: str
    fds: Callable[[], Iterable[int]]
    on_ready: Callable[[], None]
    progress: Callable[[], int] = lambda: 0
    idle_wakes: int = 0
    muted: bool = False
    wakes: int = 0
    registered: tuple[int, ...] = field(default_factory=tuple)


@dataclass
class LoopStats:
    """``lag_s``: how far the last deadline frame ran behind its deadline, mission seconds
    (a loop short of CPU runs every deadline, late: its mission time falls behind the paced
    host clock, and devices served in real time look that far ahead); ``max_lag_s`` the most."""

    deadline_frames: int = 0
    ready_frames: int = 0
    waits: int = 0
    muted: int = 0
    lag_s: float = 0.0
    max_lag_s: float = 0.0


class Loop:
    def __init__(self, scheduler: Schedulable, clock: LoopClock, max_wait_s: float = MAX_WAIT_S) -> None:
        self.scheduler = scheduler
        self.clock = clock
        self.max_wait_s = max_wait_s
        self.watches: list[Watch] = []
        self.after_frame: list[Callable[[], object]] = []
        self.after_wait: list[Callable[[], object]] = []
        self.stats = LoopStats()
        self._sel = selectors.DefaultSelector()
        self._wakeup: int | None = None

    def watch(self, w: Watch) -> Watch:
        self.watches.append(w)
        return w

    def wakeup_fd(self, fd: int) -> None:
        """A descriptor that only wakes the loop (``signal.set_wakeup_fd``); its bytes are drained."""
        os.set_blocking(fd, False)
        self._wakeup = fd
        self._sel.register(fd, selectors.EVENT_READ, None)

    def _refresh(self) -> None:
        for w in self.watches:
            want = () if w.muted else tuple(sorted(set(w.fds())))
            if want == w.registered:
                continue
            for fd in w.registered:
                try:
                    self._sel.unregister(fd)
                except (KeyError, ValueError, OSError):
                    pass
            ok = []
            for fd in want:
                try:
                    self._sel.register(fd, selectors.EVENT_READ, w)
                    ok.append(fd)
                except (KeyError, ValueError, OSError):
                    pass  # closed meanwhile, or shared with another watch: its own poll still runs
            w.registered = tuple(ok)

    def _frame_done(self) -> None:
        for cb in self.after_frame:
            cb()

    def step(self) -> None:
        """One wait and at most one frame."""
        sched, clock = self.scheduler, self.clock
        d = sched.next_deadline_s()
        real_s = clock.real_now_s()
        if real_s >= d:
            clock.set_frame(d)
            st = self.stats
            st.lag_s = real_s - d
            if st.lag_s > st.max_lag_s:
                st.max_lag_s = st.lag_s
            for w in self.watches:
                w.muted = False
            self.stats.deadline_frames += 1
            sched.run_due(clock.now_s())
            self._frame_done()
            return
        self._refresh()
        wait = min(self.max_wait_s, clock.mission_to_host_s(d - clock.real_now_s()))
        self.stats.waits += 1
        self.stats.lag_s = 0.0
        events = self._sel.select(max(0.0, wait))
        for cb in self.after_wait:
            cb()
        ready: list[Watch] = []
        for key, _mask in events:
            if key.fd == self._wakeup:
                try:
                    while os.read(key.fd, 512):
                        pass
                except (BlockingIOError, InterruptedError):
                    pass
            elif isinstance(key.data, Watch) and key.data not in ready:
                ready.append(key.data)
        if not ready:
            return
        clock.set_frame(min(clock.real_now_s(), d))
        self.stats.ready_frames += 1
        for w in ready:
            before = w.progress()
            w.wakes += 1
            w.on_ready()
            if w.progress() != before:
                w.idle_wakes = 0
            else:
                w.idle_wakes += 1
                if w.idle_wakes >= IDLE_WAKES_TO_MUTE:
                    w.muted, w.idle_wakes = True, 0
                    self.stats.muted += 1
        sched.run_due(clock.now_s())
        self._frame_done()

    def run(self, until: Callable[[], bool]) -> None:
        try:
            while not until():
                self.step()
        finally:
            self.close()

    def close(self) -> None:
        self._sel.close()


def run_loop(scheduler: Schedulable, clock: MonotonicClock, fds: Iterable[int],
             until: Callable[[], bool], max_wait_s: float = MAX_WAIT_S) -> None:
    """The simple loop of probes and emulators (``MonotonicClock``): run the due tasks, wait in
    ``select`` on ``fds`` until the next deadline. A descriptor that wakes the loop is left out
    of the waits until the next deadline (the tasks read it then), so it cannot spin the loop."""
    sel = selectors.DefaultSelector()
    fds = sorted(set(fds))
    registered = False
    try:
        while not until():
            scheduler.run_due(clock.now_s())
            if not registered:
                for fd in fds:
                    sel.register(fd, selectors.EVENT_READ)
                registered = bool(fds)
            wait = min(max(0.0, scheduler.next_deadline_s() - clock.now_s()), max_wait_s)
            if registered:
                if sel.select(clock.host_s(wait)):
                    for fd in fds:
                        sel.unregister(fd)
                    registered = False
                    remaining = scheduler.next_deadline_s() - clock.now_s()
                    clock.sleep(min(max(0.0, remaining), max_wait_s))
            else:
                clock.sleep(wait)
    finally:
        sel.close()
