"""Random mission families for ``cotrack study --family NAME``: every mission drawn from its
seed alone (``numpy.random.default_rng(seed)``), so a seed names a mission and
``cotrack sim family:NAME --seed S`` runs it again.

``random`` (issue 8's acceptance family). Every draw is independent and uniform:

=========================  ==============================================================
quantity                   distribution
=========================  ==============================================================
team size N                {2, 3, 4}
source model               {static, drift, constant_velocity}
  drift                    circle radius U(5, 30) m, rms speed U(0.02, 0.08) m/s
  constant velocity        speed U(0, 0.2) m/s, direction U(0, 2 pi)
start of the team          nearest vehicle U(100, 800) m from the source, the team's centre
                           on a bearing U(0, 2 pi) from it
transit heading            the centre's line to the source + U(-90, 90) deg (shared by the team)
spacing                    U(15, 100) m between neighbours, abreast of the heading
water current              speed U(0, 0.2) m/s, direction U(0, 2 pi)
packet loss                U(0, 0.5) at short range
packet interval            U(20, 60) s per vehicle
operating region           radius 2000 m about the operator's guess of the source,
                           which is off the true start by U(disc of 200 m)
=========================  ==============================================================

Fixed: GPS at the surface every 300 s for 30 s (as the shipped scenarios), 2400 s, the
source at the origin at t = 0, every other value at its default (``cotrack scenario
--example``). Draw order is fixed by the code below; changing it changes every mission.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim_backend.scenario import CommsSpec, Scenario, SourceSpec, VehicleSpec
from vehicle.config.vehicle_config import VehicleConfig

DEG = math.pi / 180.0
FAMILY_PREFIX = "family:"
FAMILIES = ("random",)
DURATION_S = 2400.0
SURFACE_EVERY_S = 300.0
SURFACE_FOR_S = 30.0
REGION_RADIUS_M = 2000.0


def random_mission(seed: int, base: Scenario | None = None) -> Scenario:
    """The ``random`` family's mission number ``seed`` (see the module for the distributions)."""
    rng = np.random.default_rng(seed)
    base = base or Scenario()
    n = int(rng.integers(2, 5))
    model = ("static", "drift", "constant_velocity")[int(rng.integers(0, 3))]
    drift_r = float(rng.uniform(5.0, 30.0))
    drift_v = float(rng.uniform(0.02, 0.08))
    cv_speed = float(rng.uniform(0.0, 0.2))
    cv_dir = float(rng.uniform(0.0, 2.0 * math.pi))
    d = float(rng.uniform(100.0, 800.0))
    bearing = float(rng.uniform(0.0, 2.0 * math.pi))
    heading = bearing + math.pi + float(rng.uniform(-90.0, 90.0)) * DEG
    spacing = float(rng.uniform(15.0, 100.0))
    cur_speed = float(rng.uniform(0.0, 0.2))
    cur_dir = float(rng.uniform(0.0, 2.0 * math.pi))
    loss = float(rng.uniform(0.0, 0.5))
    interval = float(rng.uniform(20.0, 60.0))
    guess_r = 200.0 * math.sqrt(float(rng.uniform(0.0, 1.0)))  # uniform in the disc
    guess_a = float(rng.uniform(0.0, 2.0 * math.pi))

    source = SourceSpec(model=model, north_m=0.0, east_m=0.0, drift_radius_m=drift_r, drift_speed_mps=drift_v,
                        velocity_north_mps=cv_speed * math.cos(cv_dir) if model == "constant_velocity" else 0.0,
                        velocity_east_mps=cv_speed * math.sin(cv_dir) if model == "constant_velocity" else 0.0)
    psi = math.atan2(math.sin(heading), math.cos(heading))
    # abreast, along the heading's starboard normal; the team moved out along the bearing until
    # its nearest vehicle is d from the source
    offsets = [((k - 0.5 * (n - 1)) * spacing * -math.sin(psi), (k - 0.5 * (n - 1)) * spacing * math.cos(psi))
               for k in range(n)]
    u = (math.cos(bearing), math.sin(bearing))
    c = 0.0
    for o_n, o_e in offsets:  # |c u + o| = d for the vehicle that needs the largest c
        uo = u[0] * o_n + u[1] * o_e
        c = max(c, -uo + math.sqrt(max(0.0, uo * uo - (o_n * o_n + o_e * o_e) + d * d)))
    c_n, c_e = c * u[0], c * u[1]
    vehicles = [VehicleSpec(k + 1, c_n + o_n, c_e + o_e, psi) for k, (o_n, o_e) in enumerate(offsets)]
    v: VehicleConfig = base.vehicle
    mission = replace(v.mission, surface_every_s=SURFACE_EVERY_S, surface_for_s=SURFACE_FOR_S,
                      max_duration_s=DURATION_S, region_radius_m=REGION_RADIUS_M,
                      region_center_n_m=guess_r * math.cos(guess_a), region_center_e_m=guess_r * math.sin(guess_a))
    vehicle = replace(v, team=[s.id for s in vehicles], mission=mission)
    comms = CommsSpec(interval_s=interval, loss=loss, range_m=base.comms.range_m,
                      range_width_m=base.comms.range_width_m, sound_speed_mps=base.comms.sound_speed_mps,
                      airtime_s=base.comms.airtime_s)
    return replace(base, name="family:random", description=f"random family, mission {seed}", seed=seed,
                   duration_s=DURATION_S, current_north_mps=cur_speed * math.cos(cur_dir),
                   current_east_mps=cur_speed * math.sin(cur_dir), source=source, vehicles=vehicles,
                   comms=comms, vehicle=vehicle)


def is_family(name: str) -> bool:
    return name.startswith(FAMILY_PREFIX)


def family_mission(name: str, seed: int, base: Scenario | None = None) -> Scenario:
    """``family:NAME`` at ``seed``; a ``ValueError`` naming the families for an unknown one."""
    fam = name[len(FAMILY_PREFIX):] if is_family(name) else name
    if fam != "random":
        raise ValueError(f"unknown mission family {fam!r}; have {list(FAMILIES)}")
    return random_mission(seed, base)


def describe(sc: Scenario) -> dict[str, float | int | str]:
    """The drawn quantities of a family mission, for the study's CSV."""
    src = sc.source
    v0 = sc.vehicles[0]
    centre_n = sum(v.north_m for v in sc.vehicles) / len(sc.vehicles)
    centre_e = sum(v.east_m for v in sc.vehicles) / len(sc.vehicles)
    los = math.atan2(src.east_m - centre_e, src.north_m - centre_n)
    spacing = math.hypot(sc.vehicles[1].north_m - v0.north_m, sc.vehicles[1].east_m - v0.east_m) \
        if len(sc.vehicles) > 1 else 0.0
    return {
        "vehicles": len(sc.vehicles),
        "source_model": src.model,
        "source_speed_mps": round(math.hypot(src.velocity_north_mps, src.velocity_east_mps), 4),
        "start_distance_m": round(min(math.hypot(v.north_m - src.north_m, v.east_m - src.east_m)
                                      for v in sc.vehicles), 1),
        "heading_off_deg": round(math.degrees(math.atan2(math.sin(v0.heading_rad - los),
                                                         math.cos(v0.heading_rad - los))), 1),
        "spacing_m": round(spacing, 1),
        "current_mps": round(math.hypot(sc.current_north_mps, sc.current_east_mps), 4),
        "loss": round(sc.comms.loss, 3),
        "interval_s": round(sc.comms.interval_s, 1),
    }
