"""COMMAND_LONG transactions (MAVLink command protocol): one command in flight at a time,
re-sent with an incremented ``confirmation`` when no COMMAND_ACK came within the timeout, and
what to do when the autopilot refuses it. No I/O, no clock: the driver passes ``now`` and a
``send`` function.

A :class:`Step` is one thing to achieve: a command to send (``command`` < 0: a message that is not
answered, sent once) and, optionally, ``done()``, the state
that shows it took effect (a mode in the heartbeat, the armed flag). A step whose ``done()`` holds
is finished without sending anything. An accepted command finishes a step without ``done`` at
once, and one with ``done`` when that holds (re-sent if it does not within the timeout). A
``persistent`` step (mode, arming) that is refused or unanswered is tried again after
``reject_retry_s``, for ever (each time counted); any other step is given up after a refusal or
``retries`` unanswered re-sends (counted ``rejected_<name>`` / ``give_up_<name>``).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass

from drivers.autopilot_mavlink.protocol import CommandAck
from drivers.mavlink.codec import Message

Build = Callable[[int], Message]  # confirmation -> the COMMAND_LONG


@dataclass
class Step:
    name: str
    command: int
    build: Build
    done: Callable[[], bool] | None = None
    persistent: bool = False
    tries: int = 0
    acked: bool = False
    deadline_s: float = -math.inf
    next_try_s: float = -math.inf


@dataclass(frozen=True, slots=True)
class Outcome:
    """What happened to a step this call, for the driver's events: ``kind`` is ``done``,
    ``rejected`` (``result`` the MAV_RESULT) or ``give_up``."""

    step: str
    kind: str
    result: int = -1


class CommandQueue:
    def __init__(self, timeout_s: float, retries: int, reject_retry_s: float) -> None:
        self.timeout_s = timeout_s
        self.retries = retries
        self.reject_retry_s = reject_retry_s
        self.steps: deque[Step] = deque()
        self.counters: Counter[str] = Counter()

    def __bool__(self) -> bool:
        return bool(self.steps)

    def clear(self) -> None:
        self.steps.clear()

    def add(self, step: Step) -> None:
        self.steps.append(step)

    def next_due_s(self) -> float:
        """When :meth:`service` next sends or gives up on the first step (a step found done by then
        is finished at the next service too): ``inf`` with nothing queued."""
        if not self.steps:
            return math.inf
        step = self.steps[0]
        return max(step.next_try_s, step.deadline_s)

    def service(self, now: float, send: Callable[[Message], object]) -> list[Outcome]:
        """Finish what is done, send or re-send the first step when due."""
        out: list[Outcome] = []
        while self.steps:
            step = self.steps[0]
            if step.done is not None and step.done():
                self.steps.popleft()
                out.append(Outcome(step.name, "done"))
                continue
            if now < step.next_try_s or now < step.deadline_s:
                return out
            if step.tries > self.retries:
                self.counters[f"give_up_{step.name}"] += 1
                if not step.persistent:
                    self.steps.popleft()
                    out.append(Outcome(step.name, "give_up"))
                    continue
                step.tries, step.next_try_s = 0, now + self.reject_retry_s
                out.append(Outcome(step.name, "give_up"))
                return out
            if step.command < 0:
                send(step.build(0))
                self.steps.popleft()
                out.append(Outcome(step.name, "done"))
                continue
            if step.tries:
                self.counters["command_resends"] += 1
            send(step.build(min(step.tries, 255)))
            step.tries += 1
            step.deadline_s = now + self.timeout_s
            return out
        return out

    def on_ack(self, ack: CommandAck, now: float) -> Outcome | None:
        """A COMMAND_ACK: it answers the first step if the command matches (else counted)."""
        step = self.steps[0] if self.steps else None
        if step is None or ack.command != step.command or step.tries == 0:
            self.counters["unexpected_acks"] += 1
            return None
        if ack.result == 5:  # in progress: a final ACK follows
            step.deadline_s = now + self.timeout_s
            return None
        if ack.result == 0:
            step.acked = True
            if step.done is None:
                self.steps.popleft()
                return Outcome(step.name, "done", 0)
            step.tries = 0  # a re-send, if the state does not show it in time, counts afresh
            return None
        self.counters[f"rejected_{step.name}"] += 1
        if step.persistent:
            step.tries, step.acked = 0, False
            step.next_try_s, step.deadline_s = now + self.reject_retry_s, -math.inf
        else:
            self.steps.popleft()
        return Outcome(step.name, "rejected", ack.result)
