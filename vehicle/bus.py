"""An in-process bus of typed topics (design.md, The vehicle process).

``latest`` topics keep the newest message; ``queue`` topics keep a bounded FIFO that
a reader drains (the oldest message is dropped and counted when it is full). Every
publication is time-stamped with the injected clock and written to the run log.
Subscribers ("on topic update" tasks) are not called inside ``publish``: the
scheduler runs them after the task that published, so no callback ever re-enters
another. A *waker* (:meth:`Bus.wake_on`) is different: it is called inside ``publish``, sees no
message and only marks a scheduler poll as due (``PollTask.wake``), so it never re-enters either.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any, TypeVar

from hal.clock import Clock
from vehicle.log import LogWriter
from vehicle.topics import Topic

M = TypeVar("M")


class Bus:
    def __init__(self, node: str, clock: Clock, log: LogWriter | None = None) -> None:
        self.node = node
        self.clock = clock
        self.log = log
        self._latest: dict[str, Any] = {}
        self._queues: dict[str, deque[Any]] = {}
        self._subs: dict[str, list[Callable[[Any], None]]] = {}
        self._wakers: dict[str, list[Callable[[], None]]] = {}
        self.pending: deque[tuple[Callable[[Any], None], Any]] = deque()
        self.dropped: dict[str, int] = {}
        self.published = 0

    def publish(self, topic: Topic[M], msg: M) -> None:
        if not isinstance(msg, topic.type):
            raise TypeError(f"topic {topic.name!r} carries {topic.type.__name__}, got {type(msg).__name__}")
        name = topic.name
        if topic.kind == "queue":
            q = self._queues.get(name)
            if q is None:
                q = self._queues[name] = deque()
            if len(q) >= topic.maxlen:
                q.popleft()
                self.dropped[name] = self.dropped.get(name, 0) + 1
            q.append(msg)
        self._latest[name] = msg
        self.published += 1
        if self.log is not None:
            self.log.write(self.clock.now_s(), self.node, topic, msg)
        subs = self._subs.get(name)
        if subs:
            for cb in subs:
                self.pending.append((cb, msg))
        if self._wakers:
            for wake in self._wakers.get(name, ()):
                wake()

    def latest(self, topic: Topic[M]) -> M | None:
        return self._latest.get(topic.name)

    def drain(self, topic: Topic[M]) -> list[M]:
        """Every queued message of a ``queue`` topic, oldest first, removing them."""
        q = self._queues.get(topic.name)
        if not q:
            return []
        out = list(q)
        q.clear()
        return out

    def subscribe(self, topic: Topic[M], callback: Callable[[M], None]) -> None:
        self._subs.setdefault(topic.name, []).append(callback)

    def wake_on(self, topic: Topic[Any], wake: Callable[[], None]) -> None:
        """Call ``wake()`` (no arguments, nothing published) whenever ``topic`` is published: a
        driver that drains a queue topic in its poll is then polled when there is something in it."""
        self._wakers.setdefault(topic.name, []).append(wake)
