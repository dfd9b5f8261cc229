"""The topside node (``vehicle/topside.py``) on its own bus, and how a scenario places one."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim_backend.clock import SimClock
from sim_backend.scenario import Scenario, TopsideSpec
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.comms import state_packet as sp
from vehicle.config.schema import ConfigError, load_mapping
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.geo import to_latlon
from vehicle.main import build_vehicle
from vehicle.scheduler import Scheduler
from vehicle.topside import TopsideNode


def test_topside_broadcasts_its_gps_position_drift_and_std() -> None:
    base = VehicleConfig()
    cfg = replace(base, id=9, role="topside", team=[1, 2, 9], comms=replace(base.comms, authenticate=False))
    clock = SimClock(1.2e9)
    bus = Bus("v9", clock)
    sched = Scheduler(bus, strict=True)
    vehicle = build_vehicle(cfg, None, bus, sched)  # type: ignore[arg-type]  # no devices: no Hal needed
    node = vehicle.node
    assert isinstance(node, TopsideNode)
    drift = (0.1, -0.05)
    sent = []
    while clock.now_s() < 120.0:
        t = sched.next_deadline_s()
        clock.set(t)
        if t == int(t):
            lat, lon = to_latlon(50.0 + drift[0] * t, -20.0 + drift[1] * t, cfg.datum_lat_deg, cfg.datum_lon_deg)
            bus.publish(T.GPS, T.GpsFix(t, lat, lon, 1.0, True))
        sched.run_due(t)
        sent += bus.drain(T.MODEM_TX)
    assert len(sent) == 6  # one per 20 s cycle
    pkt = sp.decode(bytes.fromhex(sent[-1].payload_hex), clock.utc_s())
    assert pkt.sender_id == 9 and pkt.flags == sp.FLAG_TOPSIDE | sp.FLAG_AT_SURFACE
    t_stamp = pkt.stamp_utc_s - 1.2e9
    assert pkt.north_m == pytest.approx(50.0 + drift[0] * t_stamp, abs=0.5)
    assert pkt.east_m == pytest.approx(-20.0 + drift[1] * t_stamp, abs=0.5)
    assert pkt.speed_mps == pytest.approx(math.hypot(*drift), abs=0.05)
    assert pkt.heading_rad == pytest.approx(math.atan2(drift[1], drift[0]) % (2 * math.pi), abs=0.05)
    # never surer than one fix (GPS errors are correlated): hdop 1 * gps_uere_m
    assert pkt.pos_std_m >= cfg.navigation.gps_uere_m
    assert bus.latest(T.COMMAND) is None and node.nav.counters["gps_used"] >= 100


def test_a_scenario_places_a_topside_in_the_team() -> None:
    sc = load_mapping(Scenario, {"topside": {"id": 9, "north_m": 100.0}}, "s.yaml")
    assert sc.team == [1, 2, 9]
    cfg = sc.vehicle_config(sc.vehicles[0])
    assert cfg.team == [1, 2, 9] and cfg.role == "auv"
    top = sc.topside_config()
    assert top.id == 9 and top.role == "topside" and top.team == [1, 2, 9]
    assert load_mapping(Scenario, {}, "s.yaml").team == [1, 2]


@pytest.mark.parametrize(("data", "key"), [
    ({"topside": {"id": 1}}, "topside.id"),  # a vehicle's address
    ({"topside": {"north_m": 100.0}}, "topside.id"),  # placed without an id
    ({"topside": {"id": 40}}, "topside.id"),
])
def test_a_bad_topside_is_refused_naming_the_key(data: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_mapping(Scenario, data, "s.yaml")


def test_the_vehicles_assume_their_own_sound_speed_not_the_channels() -> None:
    sc = load_mapping(Scenario, {"comms": {"sound_speed_mps": 1450.0}}, "s.yaml")
    assert sc.comms.sound_speed_mps == 1450.0
    assert sc.vehicle_config(sc.vehicles[0]).comms.sound_speed_mps == VehicleConfig().comms.sound_speed_mps
    assert TopsideSpec().id == 0
