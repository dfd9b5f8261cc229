"""Wire-level twin of ``drivers/micromodem`` (design.md, Devices; issue 4).

* :mod:`.emulator`: one emulated WHOI Micro-Modem speaking the NMEA protocol of
  ``shared/reference/micromodem.md`` over a HAL byte stream.
* :mod:`.channel`: the shared acoustic channel (travel time, loss, collisions, half-duplex).
* :mod:`.sim_setup`: ``attach(sim)`` for ``cotrack sim --comms modem`` (lockstep, in-process).
* :mod:`.standalone`: ``cotrack emulate modem``: the same modems on ptys for a bench.

This module holds what they share: the emulator's settings and its typed ``faults``.

What the emulator does to satisfy goby-style and acomms-style clients (micromodem.md §9):
CR LF and UPPERCASE checksums on every line; commands accepted with or without a checksum,
hex in either case; ``$CCCFQ`` answered at once, ``$CCCFG`` echoed exactly; ``$CACYC`` echoed
with all six fields; one ``$CADRQ`` at a time, for rate 0 only after the cycle-init's
``$CATXP``/``$CATXF``; ``$CAXST`` version 6 after a transmission when ``XST=1``; on reception
``$CARXP``, ``$CACYC`` (NFRAMES = the ``$CARXD``s that follow), ``$CARXD``, then ``$CACST``
version 6 with exactly 6 decimals and a clock mode that says "PPS" only when synchronised;
the acknowledgement transmitted when ACK was set; ``$CAERR,hhmmss,NMEA,...`` for what it does
not understand. Periodic ``$CAREV`` (NVRAM ``REV``) and empty ``$CARXD`` (a fault) can be
switched off, since either wedges an acomms peer (§7).
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field

from drivers.micromodem import protocol as p

EPOCH_DATE = dt.date(1970, 1, 1)


@dataclass(frozen=True)
class EmulatorSettings:
    """Timing and clock defaults (s); airtimes per rate from §4 (estimates, **[U]**)."""

    firmware: str = "2.0.26038"
    cycle_init_s: float = 0.6
    mini_s: float = 0.5
    data_airtime_s: tuple[float, ...] = (3.2, 6.1, 3.1, 3.4, 3.2, 3.1)
    heartbeat_s: float = 10.0  # $CAREV period with REV=1 (§2)
    pps: bool = True  # an external PPS is wired to EXTPPS
    pps_offset_std_s: float = 1e-4
    drift_std_ppm: float = 1.0
    toa_jitter_std_s: float = 2e-4
    sync_guard_s: float = 0.02  # notice a transmission needs before a PPS edge
    ping_timeout_s: float = 8.0


@dataclass
class ModemFaults:
    """Faults to inject (design.md). ``silent``, ``pps_lost``, ``garbage_every`` and ``drop_echo``
    persist; ``stuck_drq``, ``caerr_mid_cycle``, ``carev_mid_cycle``, ``reboot_mid_cycle`` and each
    ``mangle`` entry fire once. ``mangle`` maps a sentence ID to what is done to its next line:
    ``checksum``, ``truncate``, ``overlong``, ``non_ascii``, ``bad_field``, ``no_checksum``,
    ``lowercase``, or (``CARXD`` only) ``empty_data``."""

    silent: bool = False
    pps_lost: bool = False
    garbage_every: int = 0
    garbage: bytes = b"\x07#~!\xfe@ "
    drop_echo: set[str] = field(default_factory=set)
    stuck_drq: bool = False
    caerr_mid_cycle: bool = False
    carev_mid_cycle: bool = False
    reboot_mid_cycle: bool = False
    mangle: dict[str, str] = field(default_factory=dict)


def mangle_line(line: bytes, kind: str) -> bytes:
    """A damaged copy of a framed ``line`` (see :class:`ModemFaults`)."""
    star = line.rindex(b"*")
    if kind == "checksum":
        return line[: star + 1] + (b"00" if line[star + 1 : star + 3] != b"00" else b"11") + b"\r\n"
    if kind == "truncate":
        return line[: max(4, len(line) // 2)]
    if kind == "overlong":
        return line[:star] + b"," + b"9" * (2 * p.MAX_LINE_BYTES) + line[star:]
    if kind == "non_ascii":
        return line[:3] + b"\xc3\xa9" + line[3:]
    if kind == "no_checksum":
        return line[:star] + b"\r\n"
    if kind == "lowercase":
        return line[: star + 1] + line[star + 1 : star + 3].lower() + b"\r\n"
    if kind == "bad_field":
        parts = line[1:star].decode("ascii").split(",")
        return p.frame_sentence(parts[0], ["x9", *parts[2:]])
    raise ValueError(f"unknown mangle kind {kind!r}")


def split_local(local_s: float, decimals: int = 6) -> tuple[dt.date, float]:
    """Modem time (s since the epoch) -> (date, seconds of day) cut to ``decimals`` (no carry)."""
    units = 10**decimals
    whole = math.floor(local_s * units)
    days, rem = divmod(whole, 86400 * units)
    return EPOCH_DATE + dt.timedelta(days=days), rem / units
