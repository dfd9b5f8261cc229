"""The shared acoustic channel between emulated Micro-Modems (issue 4).

Every transmission (a cycle-init, a data packet, a ping and its reply, a mini-packet, an
acknowledgement) reaches every other registered modem after the travel time ``r / c`` (``r``
between the two positions when it leaves, ``c`` = ``CommsSpec.sound_speed_mps``), and lasts
as long at the receiver as at the sender. Times are true UTC seconds (the sim clock).

* Loss: ``p(r) = loss + (1 - loss) / (1 + exp(-(r - range_m) / range_width_m))``, the law of
  the topic-level channel (``sim_backend/world/world.py``), drawn once per *cycle* and receiver,
  so that a rate-0 cycle-init and its data packet (micromodem.md §6) share one fate and a
  "packet" is lost as often as at topic level. A lost arrival is not detected at all.
* Collisions: two arrivals overlapping in time at one receiver corrupt each other.
* Half-duplex: a modem that transmits during any part of an arrival does not hear it.

A detected arrival calls the receiver's ``on_rx_start`` at its start (the modem prints
``$CARXP``) and ``on_rx_end(arrival, ok)`` at its end; ``ok`` is false for a collision or a
half-duplex overlap (the modem reports a bad CRC). :meth:`AcousticChannel.deliver` runs after
every modem has been stepped to ``now``, so every transmission that could overlap an arrival
ending by ``now`` is already known (it left before that arrival ended).
"""

from __future__ import annotations

import heapq
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from hal.rng import Rng
from sim_backend.scenario import CommsSpec

HISTORY_S = 120.0  # how long transmissions and arrivals are kept for overlap checks
MAX_FATES = 4096


@dataclass(frozen=True, slots=True)
class Transmission:
    """One acoustic transmission. ``kind``: ``ci`` (rate-0 cycle-init mini-packet), ``data``,
    ``ping``, ``ping_reply``, ``mini``, ``ack``. ``src``/``dest`` are modem addresses (0 =
    broadcast); ``cycle`` groups the transmissions of one cycle for the loss draw."""

    node: int
    kind: str
    start_s: float
    duration_s: float
    cycle: int
    src: int
    dest: int
    rate: int = 0
    ack: bool = False
    nframes: int = 0
    frames: tuple[bytes, ...] = ()
    value: int = 0

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class Arrival:
    tx: Transmission
    receiver: int
    start_s: float
    end_s: float
    range_m: float


class Listener(Protocol):
    def on_rx_start(self, arrival: Arrival) -> None: ...

    def on_rx_end(self, arrival: Arrival, ok: bool) -> None: ...


class AcousticChannel:
    """``position_m(node) -> (north_m, east_m)`` gives a modem's position now."""

    def __init__(self, spec: CommsSpec, rng: Rng, position_m: Callable[[int], tuple[float, float]]) -> None:
        self.spec = spec
        self.rng = rng
        self.position_m = position_m
        self.listeners: dict[int, Listener] = {}
        self._events: list[tuple[float, int, int, Arrival]] = []  # (time, seq, 0 start / 1 end, arrival)
        self._seq = 0
        self._cycles = 0
        self._tx_log: dict[int, deque[tuple[float, float]]] = {}
        self._rx_log: dict[int, deque[Arrival]] = {}
        self._fates: dict[tuple[int, int], bool] = {}
        self.stats: Counter[str] = Counter()

    def register(self, node: int, listener: Listener) -> None:
        self.listeners[node] = listener
        self._tx_log[node] = deque()
        self._rx_log[node] = deque()

    def new_cycle(self) -> int:
        self._cycles += 1
        return self._cycles

    def range_m(self, a: int, b: int) -> float:
        pa, pb = self.position_m(a), self.position_m(b)
        return math.hypot(pa[0] - pb[0], pa[1] - pb[1])

    def loss_probability(self, r_m: float) -> float:
        c = self.spec
        far = 1.0 / (1.0 + math.exp(max(-700.0, min(700.0, -(r_m - c.range_m) / c.range_width_m))))
        return c.loss + (1.0 - c.loss) * far

    def transmit(self, tx: Transmission) -> None:
        self.stats["transmissions"] += 1
        self._tx_log[tx.node].append((tx.start_s, tx.end_s))
        for rid in self.listeners:
            if rid == tx.node:
                continue
            r = self.range_m(tx.node, rid)
            key = (tx.cycle, rid)
            lost = self._fates.get(key)
            if lost is None:
                lost = self._fates[key] = self.rng.random() < self.loss_probability(r)
                if len(self._fates) > MAX_FATES:
                    del self._fates[next(iter(self._fates))]
            if lost:
                self.stats["lost"] += 1
                continue
            tau = r / self.spec.sound_speed_mps
            arr = Arrival(tx, rid, tx.start_s + tau, tx.end_s + tau, r)
            self._rx_log[rid].append(arr)
            for when, kind in ((arr.start_s, 0), (arr.end_s, 1)):
                self._seq += 1
                heapq.heappush(self._events, (when, self._seq, kind, arr))

    def _transmitting(self, node: int, t0: float, t1: float) -> bool:
        return any(s < t1 and e > t0 for s, e in self._tx_log[node])

    def _collided(self, arr: Arrival) -> bool:
        return any(o is not arr and o.start_s < arr.end_s and o.end_s > arr.start_s for o in self._rx_log[arr.receiver])

    def next_event_s(self) -> float:
        """UTC of the next arrival start or end (``inf``: none)."""
        return self._events[0][0] if self._events else math.inf

    def deliver(self, now_s: float) -> None:
        """Report every arrival start and end due by ``now_s``, in time order."""
        events = self._events
        while events and events[0][0] <= now_s:
            _t, _seq, kind, arr = heapq.heappop(events)
            listener = self.listeners[arr.receiver]
            if kind == 0:
                if not self._transmitting(arr.receiver, arr.start_s, arr.start_s + 1e-6):
                    listener.on_rx_start(arr)
                continue
            if self._transmitting(arr.receiver, arr.start_s, arr.end_s):
                self.stats["deaf"] += 1
                ok = False
            elif self._collided(arr):
                self.stats["collided"] += 1
                ok = False
            else:
                self.stats["delivered"] += 1
                ok = True
            listener.on_rx_end(arr, ok)
        horizon = now_s - HISTORY_S
        for log in self._tx_log.values():
            while log and log[0][1] < horizon:
                log.popleft()
        for rx in self._rx_log.values():
            while rx and rx[0].end_s < horizon:
                rx.popleft()
