"""Where a simulated mission's CPU time goes, by part (issue 11: the scaling table's breakdown).

:class:`Ledger` wraps callables so that each call's process CPU time is booked to a part, the
time of calls nested inside it (a log write inside a driver poll, the control law inside the
control step) to their own part and not twice. :func:`instrument` wraps the parts of a built
:class:`~sim_backend.runner.Simulation` before it runs: every scheduler task, poll and topic
trigger by what it is, the control law (the own command and the teammates' predicted ones), the
safety filter (``vehicle.pilot``'s ``filter_commands``, wrapped in that module until the undo
:func:`instrument` returns is called) and the log writer. The wrappers cost about a
microsecond a call, so an instrumented run is for the shares, not for the timing itself.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

from hal.linux.clock import HostStopwatch

PARTS = ("control law", "safety filter", "control step", "estimation", "navigation", "comms link", "drivers",
         "emulators", "world", "log", "scheduler, bus, runner")
_WORLD_TASKS = {"physics", "nav_sensors", "gps", "array", "truth"}


class Ledger:
    """Exclusive CPU seconds per part."""

    def __init__(self) -> None:
        self.cpu_s: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[float] = []  # CPU seconds of the nested calls of each open call

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        cpu = HostStopwatch.process_cpu_s
        stack = self._stack
        book, count = self.cpu_s, self.calls

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            t0 = cpu()
            stack.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                spent = cpu() - t0
                nested = stack.pop()
                book[part] += spent - nested
                count[part] += 1
                if stack:
                    stack[-1] += spent

        wrapped.__qualname__ = getattr(fn, "__qualname__", part)
        return wrapped


def _task_part(name: str, world: bool) -> str:
    if world:
        return "world" if name in _WORLD_TASKS else "emulators"
    if name.startswith("driver."):
        return "drivers"
    return {"control": "control step", "navigation": "navigation", "tdma": "comms link"}.get(name, "control step")


def _trigger_part(callback: Any) -> str:
    name = getattr(callback, "__qualname__", "")
    if "on_bearing" in name:
        return "estimation"
    if "on_gps" in name or "DeadReckoning" in name:
        return "navigation"
    return "comms link"


def instrument(sim: Any, ledger: Ledger) -> Callable[[], None]:
    """Wrap ``sim``'s parts (a built, not yet run ``Simulation``) so that ``ledger`` books them;
    returns the undo of the one module-level wrapper (the safety filter's)."""
    for sched in sim.order:
        world = sched is sim.world_sched
        for task in sched.tasks:
            task.callback = ledger.wrap(_task_part(task.name, world), task.callback)
        for poll in sched.polls:
            poll.callback = ledger.wrap(_task_part(poll.name, world), poll.callback)
        subs = sched.bus._subs
        for topic, callbacks in subs.items():
            subs[topic] = [ledger.wrap(_trigger_part(cb), cb) for cb in callbacks]
    for node in sim.nodes.values():
        node.law.commands = ledger.wrap("control law", node.law.commands)
        if hasattr(node.law, "command_of"):  # a teammate's command, predicted on its estimate
            node.law.command_of = ledger.wrap("control law", node.law.command_of)
    log = sim.log
    if log is not None:
        log.write = ledger.wrap("log", log.write)
        log.flush = ledger.wrap("log", log.flush)
    from vehicle import pilot

    filt = getattr(pilot, "filter_commands", None)
    if filt is None:
        return lambda: None
    pilot.filter_commands = ledger.wrap("safety filter", filt)

    def undo() -> None:
        pilot.filter_commands = filt

    return undo


def shares(ledger: Ledger, total_cpu_s: float) -> dict[str, float]:
    """CPU seconds per part of :data:`PARTS`; what no wrapper booked is the scheduler's, the
    buses' (publishing outside a log write) and the runner's."""
    out = {p: ledger.cpu_s.get(p, 0.0) for p in PARTS}
    out["scheduler, bus, runner"] = max(0.0, total_cpu_s - sum(v for k, v in out.items()
                                                               if k != "scheduler, bus, runner"))
    return out
