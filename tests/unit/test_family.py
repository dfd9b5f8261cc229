"""The random mission family (sim_backend/family.py): every mission drawn from its seed
alone, within the stated distributions; and the --set / --vary overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.family import describe, family_mission, random_mission
from sim_backend.overrides import apply_all, override, parse_pair
from sim_backend.scenario import Scenario
from vehicle.config.schema import ConfigError


def test_the_seed_names_the_mission() -> None:
    assert random_mission(17) == random_mission(17)
    assert random_mission(17) != random_mission(18)
    assert family_mission("family:random", 5) == random_mission(5)
    with pytest.raises(ValueError, match="random"):
        family_mission("family:nope", 1)


def test_draws_stay_within_the_stated_distributions() -> None:
    rows = [describe(random_mission(s)) for s in range(1, 401)]
    scs = [random_mission(s) for s in range(1, 401)]
    n = np.array([r["vehicles"] for r in rows])
    assert set(n) == {2, 3, 4}
    d = np.array([r["start_distance_m"] for r in rows])
    assert d.min() >= 100.0 - 0.1 and d.max() <= 800.0 + 0.1
    off = np.array([r["heading_off_deg"] for r in rows])
    assert np.all(np.abs(off) <= 90.0 + 0.1) and off.min() < -80 and off.max() > 80
    sp = np.array([r["spacing_m"] for r in rows])
    assert sp.min() >= 15.0 - 0.1 and sp.max() <= 100.0 + 0.1
    assert max(r["current_mps"] for r in rows) <= 0.2 + 1e-9
    assert all(0.0 <= r["loss"] <= 0.5 for r in rows)
    assert all(20.0 <= r["interval_s"] <= 60.0 for r in rows)
    assert {r["source_model"] for r in rows} == {"static", "drift", "constant_velocity"}
    assert max(r["source_speed_mps"] for r in rows) <= 0.2 + 1e-9
    for sc in scs:
        assert sc.vehicle.mission.surface_every_s == 300.0 and sc.vehicle.mission.surface_for_s == 30.0
        c = (sc.vehicle.mission.region_center_n_m, sc.vehicle.mission.region_center_e_m)
        assert math.hypot(*c) <= 200.0 + 1e-9  # the operator's guess of the source
        assert all(math.hypot(v.north_m - c[0], v.east_m - c[1]) < sc.vehicle.mission.region_radius_m
                   for v in sc.vehicles)
        assert sc.vehicle.team == [v.id for v in sc.vehicles]
        assert sc.validate() is None


def test_overrides_validate_like_the_files() -> None:
    sc = Scenario()
    out = apply_all(sc, [parse_pair("vehicle.control.law=rhc"), parse_pair("comms.loss=0.4"),
                         parse_pair("vehicle.control.yaw_rate_max_rad_s=5 deg/s")])
    assert out.vehicle.control.law == "rhc" and out.comms.loss == 0.4
    assert out.vehicle.control.yaw_rate_max_rad_s == pytest.approx(math.radians(5.0))
    for bad, key in (("vehicle.control.law=magic", "vehicle.control.law"), ("comms.loss=2", "comms.loss"),
                     ("vehicle.control.nope=1", "vehicle.control.nope"),
                     ("vehicle.control.rhc.horizon_steps=1", "vehicle.control.rhc.horizon_steps")):
        with pytest.raises(ConfigError) as err:
            apply_all(sc, [parse_pair(bad)])
        assert key in str(err.value)
    with pytest.raises(ConfigError):
        parse_pair("no-equals-sign")
    with pytest.raises(ConfigError) as err:  # a cross-field check of the section
        override(sc, "vehicle.control.speed_min_mps", 1.49)
    assert "speed" in str(err.value)
