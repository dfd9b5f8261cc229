"""The team link: TDMA schedule and the state packet on the modem topics.

Each vehicle owns one slot of the TDMA cycle (``interval_s`` long, one slot per team
member in id order) and sends one state packet (``vehicle.comms.state_packet``) at the
start of its slot, on a whole UTC second so that a synchronous modem can range on it.
Received frames are decoded and handed to the vehicle node; a frame that does not
decode is counted and logged with its bytes, never raised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.comms import state_packet as sp


@dataclass(frozen=True, slots=True)
class TdmaSchedule:
    interval_s: float
    team: tuple[int, ...]
    own_id: int

    @property
    def slot_s(self) -> float:
        return self.interval_s / len(self.team)

    def slot_offset_s(self) -> float:
        return sorted(self.team).index(self.own_id) * self.slot_s

    def next_send_utc(self, utc_s: float) -> float:
        """The first slot start at or after ``utc_s``, on a whole second."""
        k = math.ceil((utc_s - self.slot_offset_s()) / self.interval_s - 1e-9)
        return math.ceil(k * self.interval_s + self.slot_offset_s() - 1e-9)


@dataclass(frozen=True, slots=True)
class Received:
    packet: sp.StatePacket
    stamp_s: float  # mission time of the packet's stamp
    now_s: float


class Link:
    def __init__(self, bus: Bus, schedule: TdmaSchedule, max_age_s: float) -> None:
        self.bus = bus
        self.schedule = schedule
        self.max_age_s = max_age_s
        self.sent = 0
        self.received = 0
        self.bad = 0
        self.inbox: list[Received] = []

    def send(self, packet: sp.StatePacket) -> None:
        data = sp.encode(packet)
        self.bus.publish(T.MODEM_TX, T.ModemFrame(self.bus.clock.now_s(), self.schedule.own_id, 0, data.hex()))
        self.sent += 1

    def on_frame(self, frame: T.ModemFrame) -> None:
        clock = self.bus.clock
        now, utc = clock.now_s(), clock.utc_s()
        try:
            pkt = sp.decode(bytes.fromhex(frame.payload_hex), utc)
        except ValueError as exc:
            self.bad += 1
            self.bus.publish(T.PACKET_RX, T.PacketReceived(now, frame.src, 0.0, 0.0, False,
                                                            f"undecodable: {exc}"))
            return
        latency = utc - pkt.stamp_utc_s
        ok, reason = True, "ok"
        if pkt.sender_id == self.schedule.own_id:
            ok, reason = False, "own_packet"
        elif pkt.sender_id not in self.schedule.team:
            ok, reason = False, "not_in_team"
        elif latency > self.max_age_s or latency < -2.0:
            ok, reason = False, "stale"
        self.bus.publish(T.PACKET_RX, T.PacketReceived(now, pkt.sender_id, pkt.stamp_utc_s, latency, ok, reason))
        if ok:
            self.received += 1
            self.inbox.append(Received(pkt, now - latency, now))
        else:
            self.bad += 1

    def take(self) -> list[Received]:
        out, self.inbox = self.inbox, []
        return out
