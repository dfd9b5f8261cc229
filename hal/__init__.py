"""Hardware abstraction layer: the small interfaces every layer above is written against.

Two implementations exist: ``hal.linux`` (the real clock, serial ports and sockets) and
``sim_backend`` (a lockstep simulated clock and in-memory streams). Nothing here imports
either of them.
"""

from hal.clock import Clock
from hal.hal import DeviceError, DeviceOpener, Hal
from hal.rng import Rng, RngFactory
from hal.streams import ByteStream, Datagram

__all__ = ["ByteStream", "Clock", "Datagram", "DeviceError", "DeviceOpener", "Hal", "Rng", "RngFactory"]
