"""A MAVLink endpoint on a HAL device: :class:`~drivers.mavlink.codec.MavlinkCodec` over a
``ByteStream`` or a ``Datagram`` opened by URI (design.md, Devices). No thread, no clock: the
owner calls :meth:`MavlinkEndpoint.receive` from its ``poll`` and :meth:`send` when it has
something to say.

URIs: ``udp://HOST:PORT`` binds there and answers whoever spoke last (pymavlink's ``udpin``,
how a GCS listens on 14550); ``udp://HOST:PORT?peer=PEERHOST:PEERPORT`` binds there (port 0: any)
and sends to that peer from the start (``udpout``). Anything else is a byte stream opened with
``open_stream`` (``serial:///dev/ttyACM0?baud=115200``, ``tcp://127.0.0.1:5760``, ``pty://...``,
``sim://v1/autopilot``). Device failures raise ``DeviceError`` from ``open``, ``receive`` and
``send``; the owner decides when to reopen.

``on_raw(direction, data)`` sees every chunk read (``rx``), written (``tx``) and every frame the
parser rejected (``rejected:<reason>``), for the raw log that lets a capture replay through the
real driver.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from urllib.parse import parse_qs, urlsplit

from drivers.mavlink.codec import BadFrame, MavlinkCodec, Message
from hal.hal import DeviceError, DeviceOpener
from hal.streams import ByteStream, Datagram

READ_BYTES = 65536
MAX_DATAGRAMS_PER_RECEIVE = 256
RawSink = Callable[[str, bytes], None]


def udp_peer(uri: str) -> tuple[str, int] | None:
    """The ``?peer=HOST:PORT`` of a ``udp://`` URI, or ``None``; raises ``DeviceError`` when malformed."""
    parts = urlsplit(uri)
    peer = parse_qs(parts.query).get("peer", [""])[0]
    if not peer:
        return None
    host, _, port = peer.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise DeviceError(f"{uri}: expected peer=HOST:PORT, found {peer!r}")
    return host, int(port)


class MavlinkEndpoint:
    """See the module docstring. ``codec`` carries our system and component ids."""

    def __init__(self, devices: DeviceOpener, uri: str, codec: MavlinkCodec, on_raw: RawSink | None = None) -> None:
        self.devices = devices
        self.uri = uri
        self.codec = codec
        self.on_raw = on_raw
        self.is_udp = urlsplit(uri).scheme == "udp"
        self.stream: ByteStream | None = None
        self.datagram: Datagram | None = None
        self.peer: tuple[str, int] | None = None
        self._fixed_peer = False
        self.read_all = True  # the last receive left nothing behind (a full read may have)
        self.hold_writes = False  # on a byte stream: frames wait for flush(), written (and logged) together
        self._held: list[bytes] = []

    @property
    def is_open(self) -> bool:
        return self.stream is not None or self.datagram is not None

    def open(self) -> None:
        """Open the device (``DeviceError`` if it cannot be); a new connection starts a clean parser."""
        self.close()
        if self.is_udp:
            self.peer = udp_peer(self.uri)
            self._fixed_peer = self.peer is not None
            self.datagram = self.devices.open_datagram(self.uri)
        else:
            self.stream = self.devices.open_stream(self.uri)
        self.codec.reset()

    def close(self) -> None:
        self._held.clear()
        for dev in (self.stream, self.datagram):
            if dev is not None:
                with contextlib.suppress(DeviceError, OSError):
                    dev.close()
        self.stream = self.datagram = None

    def fileno(self) -> int | None:
        dev = self.stream or self.datagram
        return dev.fileno() if dev is not None else None

    @property
    def device(self) -> ByteStream | Datagram | None:
        """The stream or datagram endpoint open now."""
        return self.stream or self.datagram

    def _raw(self, direction: str, data: bytes) -> None:
        if self.on_raw is not None and data:
            self.on_raw(direction, data)

    def receive(self) -> list[Message]:
        """The good messages that arrived since the last call; rejected frames are counted by the
        codec and handed to ``on_raw``."""
        chunks: list[bytes] = []
        self.read_all = True
        if self.stream is not None:
            data = self.stream.read(READ_BYTES)
            if data:
                chunks.append(data)
                self.read_all = len(data) < READ_BYTES
        elif self.datagram is not None:
            for _ in range(MAX_DATAGRAMS_PER_RECEIVE):
                got = self.datagram.recv()
                if got is None:
                    break
                chunks.append(got[0])
                if not self._fixed_peer:
                    self.peer = got[1]
            else:
                self.read_all = False
        out: list[Message] = []
        for data in chunks:
            self._raw("rx", data)
            for item in self.codec.decode(data):
                if isinstance(item, BadFrame):
                    self._raw(f"rejected:{item.reason}", item.raw)
                else:
                    out.append(item)
        return out

    def flush(self) -> None:
        """Write the frames held since the last flush (``hold_writes``) in one write and one ``tx``
        raw record: a poll's heartbeat and setpoint together, as one chunk a serial port sends."""
        if not self._held:
            return
        data = b"".join(self._held)
        self._held.clear()
        if self.stream is not None:
            self.stream.write(data)
            self._raw("tx", data)

    def send(self, msg: Message, signing_timestamp_10us: int | None = None) -> bool:
        """Encode and write ``msg``; ``False`` (counted ``tx_no_peer``) when a listening UDP endpoint
        has not heard anyone yet."""
        frame = self.codec.encode(msg, signing_timestamp_10us)
        if self.stream is not None:
            if self.hold_writes:
                self._held.append(frame)
                return True
            self.stream.write(frame)
        elif self.datagram is not None and self.peer is not None:
            self.datagram.send(frame, self.peer)
        else:
            self.codec.counters["tx_no_peer"] += 1
            return False
        self._raw("tx", frame)
        return True
