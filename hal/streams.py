"""Byte-stream and datagram interfaces that drivers read and write.

Both are non-blocking: a read returns what is there now (possibly nothing). The
scheduler's idle wait (a ``selectors`` wait on ``fileno()`` on Linux, "advance the
SimClock" in simulation) decides when to look again.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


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
