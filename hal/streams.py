"""Byte-stream and datagram interfaces that drivers read and write.

Both are non-blocking: a read returns what is there now (possibly nothing). The
scheduler's idle wait (a ``selectors`` wait on ``fileno()`` on Linux, "advance the
SimClock" in simulation) decides when to look again.

An endpoint without a descriptor may instead say when input arrives: one whose ``notifies`` is
true calls its ``on_input()`` hook (no arguments) each time bytes or a datagram arrive for it
(the in-memory streams of ``sim_backend``), so a driver on it need not be polled to find out
(:func:`notify_on_input`; ``vehicle.scheduler.PollTask.wake``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class ByteStream(Protocol):
    """A serial-port-like stream of bytes (serial, pty, TCP, in-memory)."""

    uri: str

    def read(self, max_bytes: int = 4096) -> bytes:
        """Bytes available now, at most ``max_bytes``; ``b""`` if none. Raises ``DeviceError`` on disconnect."""
        ...

    def write(self, data: bytes) -> int:
        """Queue ``data`` for sending; returns the number of bytes accepted."""
        ...

    def fileno(self) -> int | None:
        """A file descriptor to wait on, or ``None`` (in-memory streams)."""
        ...

    def close(self) -> None: ...


@runtime_checkable
class Datagram(Protocol):
    """A message-oriented endpoint (UDP, in-memory). Addresses are ``(host, port)``."""

    uri: str

    def recv(self) -> tuple[bytes, tuple[str, int]] | None:
        """One datagram and its sender if one is waiting, else ``None``."""
        ...

    def send(self, data: bytes, addr: tuple[str, int]) -> None: ...

    def fileno(self) -> int | None: ...

    def close(self) -> None: ...


def notify_on_input(endpoint: Any, callback: Callable[[], None] | None) -> bool:
    """Have ``endpoint`` call ``callback()`` whenever input arrives for it; ``False`` (and nothing
    set) if it cannot say (a real port or socket: its ``fileno()`` is for the ``selectors`` wait)."""
    if not getattr(endpoint, "notifies", False):
        return False
    endpoint.on_input = callback
    return True
