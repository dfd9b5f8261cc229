"""The topside node (``role: topside``): the support boat, with a GPS and a modem and no array
or controller. It runs the same navigation filter as an AUV, on GPS alone (no compass or
speed through the water: its "current" states are the boat's drift), and broadcasts its
position in its TDMA slot: a state packet with ``FLAG_TOPSIDE | FLAG_AT_SURFACE``, no source
estimate, its ground velocity as speed and heading (so a receiver can move the position on
from the stamp to the transmission), and its position std. That std is never below the
std of its last fix: GPS errors are correlated over minutes, so a minute of fixes is not
sixty independent ones, whatever the filter (which treats them as independent) says.

AUVs use its packets only for ranging (``vehicle/navigation/navigator.py``); they are
no teammate to steer (``VehicleNode`` skips them). Packets it receives are counted and dropped.
"""

from __future__ import annotations

import math

from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.comms import state_packet as sp
from vehicle.comms.auth import PacketAuth, load_key
from vehicle.comms.link import Link
from vehicle.comms.schedule import TdmaSchedule
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.navigation.navigator import Navigator
from vehicle.scheduler import Scheduler

NO_ESTIMATE_COV = (1e6, 0.0, 1e6)


class TopsideNode:
    def __init__(self, cfg: VehicleConfig, bus: Bus, scheduler: Scheduler) -> None:
        self.cfg = cfg
        self.bus = bus
        self.nav = Navigator(bus, cfg.navigation, (cfg.datum_lat_deg, cfg.datum_lon_deg), cfg.id, cfg.team,
                             cfg.comms.sound_speed_mps, dead_reckoning=False)
        schedule = TdmaSchedule(cfg.comms.interval_s, tuple(cfg.team), cfg.id)
        auth = None  # fail closed, as an AUV: without comms.authenticate: false, no key is a start-up error
        if cfg.comms.authenticate:
            auth = PacketAuth(load_key(cfg.comms.key_file), cfg.comms.team_id, cfg.comms.replay_window_s)
        self.link = Link(bus, schedule, cfg.comms.max_packet_age_s, auth=auth)
        self.heard: dict[int, int] = {}
        scheduler.on(T.GPS, self.nav.on_gps)
        scheduler.on(T.MODEM_RX, self.link.on_frame)
        scheduler.every(cfg.navigation.period_s, self.step, "navigation")
        clock = bus.clock
        first = schedule.next_send_utc(clock.utc_s() + 1e-6)
        scheduler.every(cfg.comms.interval_s, self.send_state, "tdma", phase_s=first - clock.utc_s())

    def step(self) -> None:
        self.nav.step()
        for rx in self.link.take():
            self.heard[rx.packet.sender_id] = self.heard.get(rx.packet.sender_id, 0) + 1

    def send_state(self) -> None:
        nav = self.bus.latest(T.NAV)
        if nav is None:
            return
        clock = self.bus.clock
        stamp = clock.utc_s() - (clock.now_s() - nav.t_s)
        speed = math.hypot(nav.current_north_mps, nav.current_east_mps)
        heading = math.atan2(nav.current_east_mps, nav.current_north_mps) % (2.0 * math.pi)
        std = max(nav.pos_std_m, self.nav.last_gps_std_m) if math.isfinite(self.nav.last_gps_std_m) else nav.pos_std_m
        self.link.send(sp.StatePacket(
            self.cfg.id, stamp, nav.north_m, nav.east_m, heading, speed, 0.0, 0.0, 0.0, 0.0, 0.0,
            NO_ESTIMATE_COV, sp.FLAG_TOPSIDE | sp.FLAG_AT_SURFACE, std))
