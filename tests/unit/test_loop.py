"""The Linux loop (hal/linux/loop.py) and its clock: tasks see their nominal times, a readable
descriptor runs its watch at once, a hung-up descriptor cannot spin the loop, UTC steps are
found. Host time bounds these tests only as guards (each runs well under a second)."""

from __future__ import annotations

import os
import socket
import time

import pytest

from hal.linux.clock import LoopClock
from hal.linux.loop import Loop, Watch


class Ticks:
    """A schedulable with a deadline every ``period_s``, recording the frame times it ran at."""

    def __init__(self, clock: LoopClock, period_s: float) -> None:
        self.clock, self.period_s = clock, period_s
        self.next_s = clock.now_s() + period_s
        self.seen: list[float] = []
        self.calls: list[float] = []

    def run_due(self, now_s: float) -> int:
        self.calls.append(now_s)
        n = 0
        while self.next_s <= now_s + 1e-12:
            self.seen.append(self.clock.now_s())
            self.next_s += self.period_s
            n += 1
        return n

    def next_deadline_s(self) -> float:
        return self.next_s


def test_deadline_frames_run_at_the_nominal_times() -> None:
    clock = LoopClock()
    ticks = Ticks(clock, 0.02)
    loop = Loop(ticks, clock, max_wait_s=0.05)
    loop.run(lambda: len(ticks.seen) >= 10)
    assert ticks.seen == pytest.approx([0.02 * (k + 1) for k in range(10)], abs=1e-12)
    assert loop.stats.deadline_frames == 10 and loop.stats.ready_frames == 0


def test_a_paced_clock_runs_pace_times_faster() -> None:
    host = time.monotonic()
    clock = LoopClock(pace=20.0)
    ticks = Ticks(clock, 1.0)  # 1 mission second = 50 ms of host time
    Loop(ticks, clock).run(lambda: len(ticks.seen) >= 4)
    assert ticks.seen == [1.0, 2.0, 3.0, 4.0]
    assert 0.15 < time.monotonic() - host < 1.0
    assert abs(clock.utc_s() - clock.utc_offset_s - 4.0) < 1e-9


def test_a_readable_descriptor_runs_its_watch_at_once_without_spinning() -> None:
    clock = LoopClock()
    ticks = Ticks(clock, 0.05)
    a, b = socket.socketpair()
    a.setblocking(False)
    got: list[tuple[float, bytes]] = []

    def ready() -> None:
        got.append((clock.now_s(), a.recv(100)))

    loop = Loop(ticks, clock, max_wait_s=0.05)
    loop.watch(Watch("pair", lambda: [a.fileno()], ready, lambda: len(got)))
    sent = 0

    def until() -> bool:
        nonlocal sent
        if len(ticks.seen) in (2, 5) and sent < len(ticks.seen) // 2:
            b.send(b"x" * (sent + 1))
            sent += 1
        return len(ticks.seen) >= 8
    try:
        loop.run(until)
    finally:
        a.close()
        b.close()
    assert [d for _t, d in got] == [b"x", b"xx"]
    assert loop.stats.ready_frames == 2
    frames = sorted(ticks.seen + [t for t, _d in got])
    assert frames == sorted(frames) and all(0.1 <= t <= 0.3 for t, _d in got)


def test_a_hung_up_descriptor_is_muted_instead_of_spinning_the_loop() -> None:
    clock = LoopClock()
    ticks = Ticks(clock, 0.05)
    r, w = os.pipe()
    os.close(w)  # EOF: readable for ever
    wakes = []
    loop = Loop(ticks, clock, max_wait_s=0.05)
    loop.watch(Watch("dead", lambda: [r], lambda: wakes.append(clock.now_s())))
    try:
        loop.run(lambda: len(ticks.seen) >= 6)
    finally:
        os.close(r)
    # at most three idle wakes per deadline interval, then muted until the next deadline frame
    assert 0 < len(wakes) <= 3 * 7
    assert loop.stats.muted >= 1
    assert loop.stats.waits <= 2 * len(wakes) + 3 * 7


def test_a_utc_step_moves_the_offset_and_is_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = LoopClock()
    offset0 = clock.utc_offset_s
    assert clock.check_step() == 0.0
    real = time.time
    monkeypatch.setattr(time, "time", lambda: real() + 30.0)
    step = clock.check_step()
    assert step == pytest.approx(30.0, abs=0.05)
    assert clock.utc_offset_s == pytest.approx(offset0 + 30.0, abs=0.05)
    assert clock.check_step() == 0.0 and clock.steps == 1


def test_a_resumed_clock_continues_the_mission_time() -> None:
    clock = LoopClock(t0_s=1234.5)
    assert clock.now_s() == 1234.5
    assert 1234.5 <= clock.real_now_s() < 1235.0
    with pytest.raises(ValueError):
        LoopClock(pace=0.0)


def test_a_loop_short_of_cpu_runs_every_deadline_late_and_says_how_late() -> None:
    clock = LoopClock()
    ticks = Ticks(clock, 0.01)
    slow = ticks.run_due

    def run_due(now_s: float) -> int:
        time.sleep(0.02)  # each frame takes twice its period: the loop falls behind
        return slow(now_s)

    ticks.run_due = run_due  # type: ignore[method-assign]
    loop = Loop(ticks, clock)
    loop.run(lambda: len(ticks.seen) >= 10)
    assert ticks.seen == pytest.approx([0.01 * (k + 1) for k in range(10)], abs=1e-12)  # none skipped
    assert loop.stats.waits <= 2  # always behind: no wait after the first frame
    assert loop.stats.lag_s == loop.stats.max_lag_s >= 0.08  # 10 frames of 20 ms for 10 ms of deadlines
