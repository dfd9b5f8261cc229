"""The pilot's self-copy (``vehicle.pilot``, "What the team sees of this vehicle"): a
teammate's predicted command swerves from where the team believes this vehicle to be (its
last sent packet, moved on as the teammates move their copies of it), not from where it is."""

from __future__ import annotations

import math

from sim_backend.clock import SimClock
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.dynamics import Dynamics
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.model_selection import make_tracker
from vehicle.observer import TeamObserver
from vehicle.pilot import Pilot

T0 = 1000.0


def _pilot(self_copy: tuple[float, float, float, float, float] | None,
           own_east_m: float = 0.0) -> tuple[Pilot, tuple[float, float]]:
    """Vehicle 1 at (0, ``own_east_m``) heading north, tracking a source ~1 km abeam; teammate
    2's copy at (0, 40) heading west (tracking the same source): from the origin its path runs
    through vehicle 1 within the filter's horizon. Returns the pilot after one step and the
    command (speed, yaw rate) it predicted for teammate 2."""
    cfg = VehicleConfig(id=1, team=[1, 2])
    clock = SimClock(1.0e9, T0)
    bus = Bus("v1", clock, None)
    tracker = make_tracker(cfg.tracker, cfg.array.noise_model(), cfg.array.max_abs_bearing_rad)
    tracker.start(T0, 0.0, 0.0, 0.0, 0.0, 1000.0)
    observer = TeamObserver(cfg.observer, Dynamics())
    observer.init_copy(2, (0.0, 40.0, -0.5 * math.pi, 1.2, 0.0), T0)
    pilot = Pilot(cfg, bus, tracker, observer)
    pilot.mission.phase, pilot.mission.transit_start_s = "track", 0.0
    pilot.teammate_tracking[2] = True
    best = tracker.best()
    assert best is not None
    mate = TeammateEstimate(2, list(best.x[:2]), [list(r[:2]) for r in best.P[:2]], False, T0)
    if self_copy is not None:
        pilot.note_sent(T0 - 1.0, self_copy, True, TeammateEstimate(1, list(best.x[:2]),
                                                                    [list(r[:2]) for r in best.P[:2]], False, T0))
    nav = T.NavState(T0, 0.0, own_east_m, 0.0, 1.2, 0.0, 1.0, 0.0, 0.0, "dr")
    pilot.step(T0, nav, [mate])
    _t, v, w = observer.copies[2].controls[-1]
    return pilot, (v, w)


def test_a_teammate_is_predicted_to_swerve_from_the_self_copy_not_from_the_vehicle() -> None:
    far = (0.0, -500.0, 0.0, 1.2, 0.0)  # the team believes vehicle 1 500 m to the west
    _, here = _pilot(far)  # vehicle 1 in teammate 2's way
    _, away = _pilot(far, -500.0)  # ... or where the team believes it is
    assert here == away  # teammate 2 is predicted to do what it will: it does not know vehicle 1 is there
    _, no_packet_here = _pilot(None)  # nothing sent yet: the vehicle as it is
    _, no_packet_away = _pilot(None, -500.0)
    assert no_packet_away == away and no_packet_here != no_packet_away  # it swerves from vehicle 1


def test_the_self_copy_moves_as_the_teammates_move_their_copies() -> None:
    pilot, _ = _pilot((0.0, -500.0, 0.0, 1.2, 0.0))
    assert pilot.self_copy is not None
    n, e = pilot.self_copy[0], pilot.self_copy[1]
    assert 0.5 < n < 1.5 * pilot.cfg.control.period_s * 1.5 and abs(e + 500.0) < 1.0  # on north, from its packet
