"""In-memory implementations of the HAL streams, and the ``sim://`` device opener.

``pipe(a_uri, b_uri)`` gives two connected ``ByteStream`` ends (a virtual serial cable:
what one end writes the other reads, in order, with no delay: device timing belongs to
the emulators, which run in lockstep). Every end *notifies* (``hal.streams.notify_on_input``):
its ``on_input`` hook is called when bytes or a datagram arrive for it, so the scheduler polls
a driver or an emulator when there is input rather than every tick. ``DatagramNet`` is a loopback network of
``Datagram`` endpoints addressed by ``(host, port)``. ``SimDevices`` maps ``sim://NAME``
URIs to the ends registered by the simulation, so the composition root opens simulated
devices exactly as it opens real ones.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from urllib.parse import urlsplit

from hal.hal import DeviceError, DeviceOpener
from hal.streams import ByteStream, Datagram

MAX_BUFFER_BYTES = 1 << 20


class MemoryByteStream:
    """One end of an in-memory byte pipe. Bytes beyond ``MAX_BUFFER_BYTES`` unread are
    dropped and counted, as a real UART would overrun. ``on_input()`` is called after bytes
    arrived (module docstring)."""

    notifies = True

    def __init__(self, uri: str) -> None:
        self.uri = uri
        self._rx = bytearray()
        self.peer: MemoryByteStream | None = None
        self.closed = False
        self.overruns = 0
        self.written = 0
        self.on_input: Callable[[], None] | None = None

    def read(self, max_bytes: int = 4096) -> bytes:
        if self.closed:
            raise DeviceError(f"{self.uri}: closed")
        out = bytes(self._rx[:max_bytes])
        del self._rx[:max_bytes]
        return out

    def write(self, data: bytes) -> int:
        if self.closed:
            raise DeviceError(f"{self.uri}: closed")
        peer = self.peer
        self.written += len(data)
        if peer is None or peer.closed:
            return len(data)  # nobody listening: the bytes go nowhere, like an unplugged cable
        room = MAX_BUFFER_BYTES - len(peer._rx)
        if len(data) > room:
            peer.overruns += len(data) - room
            data = data[:room]
        peer._rx += data
        if data and peer.on_input is not None:
            peer.on_input()
        return len(data)

    def pending(self) -> int:
        return len(self._rx)

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        self.closed = True


def pipe(a_uri: str, b_uri: str) -> tuple[MemoryByteStream, MemoryByteStream]:
    a, b = MemoryByteStream(a_uri), MemoryByteStream(b_uri)
    a.peer, b.peer = b, a
    return a, b


class ReopenableStream(MemoryByteStream):
    """The host end of a virtual serial line that can be closed and opened again, as a real port
    can: ``SimDevices.open_stream`` reopens it. Bytes sent to it while closed, and what was
    unread when it closed, are lost."""

    def reopen(self) -> None:
        self.closed = False
        self._rx.clear()


def serial_line(host_uri: str, device_uri: str) -> tuple[ReopenableStream, MemoryByteStream]:
    """A virtual serial cable whose host end (registered with ``SimDevices``) may be reopened."""
    a, b = ReopenableStream(host_uri), MemoryByteStream(device_uri)
    a.peer, b.peer = b, a
    return a, b


class DatagramNet:
    """A loopback network of in-memory datagram endpoints."""

    def __init__(self) -> None:
        self.endpoints: dict[tuple[str, int], MemoryDatagram] = {}

    def bind(self, uri: str, addr: tuple[str, int]) -> MemoryDatagram:
        if addr in self.endpoints and not self.endpoints[addr].closed:
            raise DeviceError(f"{uri}: address {addr[0]}:{addr[1]} already in use")
        ep = MemoryDatagram(uri, addr, self)
        self.endpoints[addr] = ep
        return ep


class MemoryDatagram:
    def __init__(self, uri: str, addr: tuple[str, int], net: DatagramNet, maxlen: int = 4096) -> None:
        self.uri = uri
        self.addr = addr
        self.net = net
        self.queue: deque[tuple[bytes, tuple[str, int]]] = deque()
        self.maxlen = maxlen
        self.dropped = 0
        self.closed = False
        self.on_input: Callable[[], None] | None = None

    notifies = True

    def recv(self) -> tuple[bytes, tuple[str, int]] | None:
        if self.closed:
            raise DeviceError(f"{self.uri}: closed")
        return self.queue.popleft() if self.queue else None

    def send(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.closed:
            raise DeviceError(f"{self.uri}: closed")
        dest = self.net.endpoints.get(addr)
        if dest is None or dest.closed:
            return  # UDP: nobody there, nothing happens
        if len(dest.queue) >= dest.maxlen:
            dest.dropped += 1
            return
        dest.queue.append((bytes(data), self.addr))
        if dest.on_input is not None:
            dest.on_input()

    def local_address(self) -> tuple[str, int]:
        """The bound address (as ``hal.linux.devices.UdpDatagram`` reports it)."""
        return self.addr

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        self.closed = True


class SimDevices:
    """The ``DeviceOpener`` of the simulated HAL: ``sim://NAME`` opens what the simulation
    registered under NAME. With a ``host`` opener (``hal.linux``'s ``LinuxDevices``: ``cotrack sim
    --telemetry``, a real ground station watching a simulated mission), every other URI is opened
    through it: real sockets on the host, read and written in lockstep like the rest."""

    def __init__(self, host: DeviceOpener | None = None) -> None:
        self.streams: dict[str, ByteStream] = {}
        self.datagrams: dict[str, Datagram] = {}
        self.host = host
        self.host_devices: list[ByteStream | Datagram] = []  # what the host opener opened (closed at the end)

    def register_stream(self, name: str, stream: ByteStream) -> None:
        self.streams[name] = stream

    def register_datagram(self, name: str, endpoint: Datagram) -> None:
        self.datagrams[name] = endpoint

    @staticmethod
    def _name(uri: str) -> str:
        parts = urlsplit(uri)
        if parts.scheme != "sim":
            raise DeviceError(f"{uri}: the simulated HAL opens sim:// devices only")
        return (parts.netloc + parts.path).strip("/")

    def _on_host(self, uri: str) -> bool:
        return self.host is not None and urlsplit(uri).scheme != "sim"

    def close_host_devices(self) -> None:
        for dev in self.host_devices:
            try:
                dev.close()
            except (DeviceError, OSError):
                pass
        self.host_devices.clear()

    def open_stream(self, uri: str) -> ByteStream:
        if self.host is not None and self._on_host(uri):
            stream = self.host.open_stream(uri)
            self.host_devices.append(stream)
            return stream
        name = self._name(uri)
        if name not in self.streams:
            raise DeviceError(f"{uri}: no simulated byte stream named {name!r} (have {sorted(self.streams)})")
        stream = self.streams[name]
        if isinstance(stream, ReopenableStream) and stream.closed:
            stream.reopen()
        return stream

    def open_datagram(self, uri: str) -> Datagram:
        if self.host is not None and self._on_host(uri):
            datagram = self.host.open_datagram(uri)
            self.host_devices.append(datagram)
            return datagram
        name = self._name(uri)
        if name not in self.datagrams:
            raise DeviceError(f"{uri}: no simulated datagram endpoint named {name!r} (have {sorted(self.datagrams)})")
        return self.datagrams[name]
