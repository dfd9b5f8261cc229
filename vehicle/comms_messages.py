"""The messages of the acoustic link and of the device boundary: modem frames, received
packets, raw device bytes and inter-vehicle ranges. Their topics are in :mod:`vehicle.topics`,
which re-exports them; units and frames as there (SI units in the field names, mission-clock
``t_s``)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ModemFrame:
    """Bytes for or from the acoustic modem. ``src``/``dest`` are modem addresses
    (0 = broadcast); ``payload_hex`` is the frame, hex encoded for the log. A received frame
    carries its time of arrival (UTC s) and whether the modem's clock was PPS-synchronized
    then (``toa_synced``: only then does the TOA give a one-way travel time); a frame to
    send, or one from the topic-level channel, has ``toa_utc_s = 0`` and no sync."""

    t_s: float
    src: int
    dest: int
    payload_hex: str
    toa_utc_s: float = 0.0
    toa_synced: bool = False


@dataclass(frozen=True, slots=True)
class PacketReceived:
    t_s: float
    sender: int
    stamp_utc_s: float
    latency_s: float
    accepted: bool
    reason: str


@dataclass(frozen=True, slots=True)
class RawBytes:
    """Bytes as they crossed a device boundary, for replay through the real driver.
    ``direction`` is ``rx`` (device -> host) or ``tx``."""

    t_s: float
    device: str
    direction: str
    data_hex: str


@dataclass(frozen=True, slots=True)
class Range:
    """A range to a teammate, e.g. from a synchronous modem's one-way travel time.

    ``t_s`` is the time of validity: for ``owtt``, the time of arrival on the mission clock.
    An ``owtt`` range from a state packet also carries what the navigation filter needs
    (``vehicle/comms/ranging.py``): the travel time itself, the transmit time on the mission
    clock (``nan`` when the receiving modem's clock was not set), the sender's position at
    that time (its packet's position moved on from the packet's stamp) with the std it
    reported, and its packet flags (``vehicle/comms/state_packet.py``). ``range_m`` and
    ``variance_m2`` use the configured sound speed."""

    t_s: float
    vehicle_id: int
    range_m: float
    variance_m2: float
    method: str
    owtt_s: float = math.nan
    tx_t_s: float = math.nan
    sender_north_m: float = math.nan
    sender_east_m: float = math.nan
    sender_pos_std_m: float = math.nan
    sender_flags: int = 0
