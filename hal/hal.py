"""The ``Hal`` bundle: the clock, the random streams and a device opener, handed to
everything above the HAL by the composition root."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from hal.clock import Clock
from hal.rng import RngFactory
from hal.streams import ByteStream, Datagram


class DeviceError(RuntimeError):
    """A device could not be opened, or went away. Carries the URI in its message."""


class DeviceOpener(Protocol):
    """Opens devices by URI (``serial:///dev/ttyUSB0?baud=19200``, ``udp://0.0.0.0:5601``,
    ``tcp://host:port``, ``sim://...``). Each backend supports its own schemes and raises
    ``DeviceError`` naming the URI for the others."""

    def open_stream(self, uri: str) -> ByteStream: ...

    def open_datagram(self, uri: str) -> Datagram: ...


@dataclass(frozen=True)
class Hal:
    clock: Clock
    rng: RngFactory
    devices: DeviceOpener
