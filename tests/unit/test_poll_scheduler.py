"""Polls that skip idle ticks (vehicle/scheduler.py) against the same polls run at every tick.

A small lockstep system of the runner's shape: a world scheduler with periodic tasks and an
emulator poll that emits at its own event times, and vehicle schedulers each with periodic tasks and
a driver poll that reads what the emulator wrote, answers it, keeps a timer and sends what a
periodic task queues on a topic it watches. Every task records what it does, with the clock; a poll
records only when it acts, as a real driver only logs when it has something. Run once with idle
polls skipped and once with every poll at every tick, the records must be the same, in the same
order at the same float times, while the skipping polls run far fewer times.
"""

from __future__ import annotations

import itertools
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from hal.streams import notify_on_input
from sim_backend.clock import SimClock
from sim_backend.lockstep import cycle_time, run_cycle
from sim_backend.streams import MemoryByteStream, pipe
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.scheduler import PollTask, Scheduler

Record = tuple[Any, ...]


class Emulator:
    """Writes a byte to every vehicle at its event times; reads what the drivers answered."""

    def __init__(self, clock: SimClock, events: list[float], out: list[Record]) -> None:
        self.clock, self.events, self.out = clock, sorted(events), out
        self.ends: list[MemoryByteStream] = []
        self.task: PollTask | None = None

    def due(self) -> float:
        return self.events[0] if self.events else float("inf")

    def step(self) -> None:
        now = self.clock.now_s()
        for i, end in enumerate(self.ends):
            got = end.read()
            if got:
                self.out.append(("emu-rx", now, i, got))
        while self.events and now >= self.events[0]:
            self.events.pop(0)
            self.out.append(("emu-tx", now))
            for end in self.ends:
                end.write(b"x")


class Driver:
    """Reads its stream, answers after ``delay_s`` (a timer), sends what its topic queued."""

    def __init__(self, name: str, bus: Bus, stream: MemoryByteStream, delay_s: float, out: list[Record]) -> None:
        self.name, self.bus, self.stream, self.delay_s, self.out = name, bus, stream, delay_s, out
        self.reply_at = float("inf")

    def due(self) -> float:
        return self.reply_at

    def poll(self) -> None:
        now = self.bus.clock.now_s()
        data = self.stream.read()
        if data:
            self.out.append((self.name, "rx", now, data))
            self.reply_at = min(self.reply_at, now + self.delay_s)
        if now >= self.reply_at:
            self.reply_at = float("inf")
            self.out.append((self.name, "reply", now))
            self.stream.write(b"r")
        for frame in self.bus.drain(T.MODEM_TX):
            self.out.append((self.name, "tx", now, frame.t_s))


def build(skip: bool, events: list[float], periods: list[tuple[float, float]], delays: list[float],
          grid_s: float) -> tuple[list[Scheduler], SimClock, list[Record], list[PollTask]]:
    clock = SimClock(1.2e9)
    out: list[Record] = []
    world = Scheduler(Bus("world", clock), strict=True, skip_idle_polls=skip)
    emu = Emulator(clock, events, out)

    def periodic(sched: Scheduler, name: str) -> Any:
        return lambda: out.append((name, clock.now_s()))

    world.every(0.2, periodic(world, "physics"), "physics", phase_s=0.2)
    for i, (period, phase) in enumerate(periods):
        world.every(period, periodic(world, f"w{i}"), f"w{i}", phase_s=phase)
    emu.task = world.poll(0.05, emu.step, "emulator", due=emu.due)
    order, polls = [world], [emu.task]
    for v, delay in enumerate(delays):
        bus = Bus(f"v{v}", clock)
        sched = Scheduler(bus, strict=True, skip_idle_polls=skip)
        host, dev = pipe(f"sim://v{v}", f"emu://v{v}")
        emu.ends.append(dev)
        notify_on_input(dev, emu.task.wake)
        drv = Driver(f"d{v}", bus, host, delay, out)
        task = sched.poll(grid_s, drv.poll, f"driver{v}", due=drv.due)
        notify_on_input(host, task.wake)
        bus.wake_on(T.MODEM_TX, task.wake)
        runs = [0]

        def control(bus: Bus = bus, runs: list[int] = runs, name: str = f"c{v}") -> None:
            runs[0] += 1
            out.append((name, clock.now_s()))
            if runs[0] % 3 == 0:
                bus.publish(T.MODEM_TX, T.ModemFrame(clock.now_s(), 1, 0, "00"))

        sched.every(0.5, control, "control", phase_s=0.5)
        sched.every(0.1, periodic(sched, f"nav{v}"), "navigation")
        order.append(sched)
        polls.append(task)
    return order, clock, out, polls


def run(order: list[Scheduler], clock: SimClock, end_s: float) -> None:
    while (t := cycle_time(order)) <= end_s:
        clock.set(t)
        run_cycle(order, t)


@settings(max_examples=25, deadline=None)
@given(events=st.lists(st.floats(0.0, 20.0), max_size=12),
       periods=st.lists(st.tuples(st.sampled_from([0.1, 0.25, 0.3, 0.7, 1.0, 1.0 / 3.0]),
                                  st.sampled_from([0.0, 0.05, 0.1, 0.15, 0.5])), max_size=3),
       delays=st.lists(st.sampled_from([0.0, 0.05, 0.12, 0.3, 1.7]), min_size=1, max_size=3),
       grid_s=st.sampled_from([0.05, 0.1]))
def test_skipping_idle_polls_changes_nothing_but_the_work(events: list[float], periods: list[tuple[float, float]],
                                                           delays: list[float], grid_s: float) -> None:
    ref_order, ref_clock, ref_out, ref_polls = build(False, events, periods, delays, grid_s)
    run(ref_order, ref_clock, 20.0)
    order, clock, out, polls = build(True, events, periods, delays, grid_s)
    run(order, clock, 20.0)
    assert out == ref_out  # the same records, in the same order, at the same float times
    assert sum(p.runs for p in polls) <= sum(p.runs for p in ref_polls)
    assert sum(p.runs for p in ref_polls) >= 200 * (1 + len(delays))


def test_a_poll_without_due_runs_at_every_tick_like_a_periodic_task() -> None:
    clock = SimClock(0.0)
    seen: list[tuple[str, float]] = []
    sched = Scheduler(Bus("x", clock), strict=True)
    sched.every(0.1, lambda: seen.append(("every", clock.now_s())), "every")
    sched.poll(0.1, lambda: seen.append(("poll", clock.now_s())), "poll")
    sched.every(0.3, lambda: seen.append(("slow", clock.now_s())), "slow", phase_s=0.05)
    run([sched], clock, 3.0)
    assert [n for n, _ in seen].count("poll") == 31 == [n for n, _ in seen].count("every")
    assert all(a[1] <= b[1] for a, b in itertools.pairwise(seen))


def test_a_woken_poll_runs_at_its_next_tick_and_an_idle_one_not_at_all() -> None:
    clock = SimClock(0.0)
    runs: list[float] = []
    sched = Scheduler(Bus("x", clock), strict=True)
    task = sched.poll(0.05, lambda: runs.append(clock.now_s()), "p", due=lambda: float("inf"))
    sched.every(1.0, lambda: None, "beat")
    clock.set(0.0)
    sched.run_due(0.0)
    assert runs == [0.0]  # the first tick runs
    clock.set(0.51)
    task.wake()
    assert sched.next_deadline_s() == 11 * 0.05  # the first tick at or after the wake
    run([sched], clock, 3.0)
    assert runs == [0.0, 11 * 0.05]


def test_a_poll_whose_due_fails_runs_at_every_tick_and_is_reported() -> None:
    clock = SimClock(0.0)
    runs: list[float] = []
    sched = Scheduler(Bus("x", clock), strict=False)

    def broken() -> float:
        raise ZeroDivisionError

    sched.poll(0.5, lambda: runs.append(clock.now_s()), "p", due=broken)
    run([sched], clock, 2.0)
    assert runs == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert sched.errors and "ZeroDivisionError" in sched.errors[0]


def test_a_due_tick_the_clock_jumped_past_is_kept_for_the_next_tick() -> None:
    """A host loop that wakes late (``run_due`` at a time past several ticks, one of them due):
    the poll runs at the first tick after the jump, and the next deadline is never in the past."""
    clock = SimClock(0.0)
    runs: list[float] = []
    dues = iter([0.35])
    sched = Scheduler(Bus("x", clock), strict=True)
    sched.poll(0.1, lambda: runs.append(clock.now_s()), "p", due=lambda: next(dues, float("inf")))
    sched.run_due(0.0)
    assert runs == [0.0] and sched.next_deadline_s() == 0.4  # due at 0.35: the tick at 0.4
    clock.set(1.03)  # ticks 0.4 .. 1.0 passed unseen
    sched.run_due(1.03)
    assert sched.next_deadline_s() == 0.1 * 11  # the first tick after the jump, not the lost 0.4
    run([sched], clock, 2.0)
    assert runs == [0.0, 0.1 * 11]
