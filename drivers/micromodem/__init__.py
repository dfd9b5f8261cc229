"""WHOI Micro-Modem (MM1/MM2) over its NMEA-style serial interface.

:mod:`.protocol` is the pure layer (bytes <-> typed sentences, no I/O, no clock), built from
:mod:`.nmea` (framing, line splitter, field codecs) and :mod:`.sentences`; its public API is
re-exported here. Reference: ``shared/reference/micromodem.md``.
"""

from . import protocol
from .protocol import *  # noqa: F403 -- the package's public API is the protocol's

__all__: list[str] = []
__all__ += protocol.__all__
