"""Control metrics (sim_backend/control_metrics.py) on synthetic tracks with hand-computed
answers, and the family's core acceptance (sim_backend/metrics.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend import control_metrics as cm
from sim_backend.metrics import core_acceptance


def test_min_vehicle_distance_sees_a_pass_between_samples() -> None:
    t = np.arange(0.0, 11.0)
    a = np.stack([np.zeros(11), -10.0 + 2.0 * t], axis=1)  # east at 2 m/s, through the origin at t = 5
    b = np.stack([3.0 + np.zeros(11), 10.0 - 2.0 * t + 1.0], axis=1)  # west, 3 m north, at e = 0 at t = 5.5
    d = cm.min_vehicle_distance({1: t, 2: t}, {1: a, 2: b}, 0.0)
    # relative position: (-3, -21 + 4t); closest at t = 5.25: 3 m, between the samples (3.6 m at t = 5, 5.5 unsampled)
    assert d == pytest.approx(3.0, abs=1e-9)
    assert cm.min_vehicle_distance({1: t, 2: t}, {1: a, 2: b}, 6.0) == pytest.approx(math.hypot(3.0, 3.0))


@pytest.mark.parametrize(("angles", "eff"), [
    ([0.0, math.pi / 2], 1.0),  # two lines at right angles: the optimum
    ([0.0, math.pi / 3, 2 * math.pi / 3], 1.0),  # three at pi/3
    ([0.0, math.pi / 2, math.pi, 3 * math.pi / 2], 1.0),  # four at pi/2 around: two orthogonal pairs, still optimal
    ([0.0, math.pi], 0.0),  # opposite sides: one line
    ([0.0, math.pi / 4], 0.5),  # |mean e^{2i theta}|^2 = |1 + i|^2/4 = 1/2
])
def test_geometry_efficiency(angles: list[float], eff: float) -> None:
    t = np.arange(0.0, 100.0)
    los = {k + 1: (t, np.full_like(t, a)) for k, a in enumerate(angles)}
    assert cm.geometry_efficiency(los, 80.0) == pytest.approx(eff, abs=1e-12)


def test_formation_metrics_after_the_switch() -> None:
    """Source moving north at 0.5 m/s; the pair 20 m apart along north (orientation 0),
    moving east at 1 m/s together (velocity at pi/2); before the switch, garbage."""
    t = np.arange(0.0, 200.0)
    after = t >= 100.0
    p1 = np.stack([np.where(after, 0.0, 50.0 * np.sin(t)), np.where(after, t - 100.0, 7.0)], axis=1)
    p2 = p1 + np.where(after[:, None], [20.0, 0.0], [3.0, -40.0])
    src_v = np.tile([0.5, 0.0], (len(t), 1))
    m = cm.formation({1: t, 2: t}, {1: p1, 2: p2}, t, src_v, 100.0)
    assert m["switch_time_s"] == 100.0
    assert m["formation_distance_m"] == pytest.approx(20.0)
    assert m["formation_orientation_rad"] == pytest.approx(0.0, abs=1e-6)
    assert m["velocity_angle_rad"] == pytest.approx(math.pi / 2, abs=1e-6)
    # baseline across the motion: orientation pi/2; moving with the source: angle 0
    p2b = p1 + np.array([0.0, 20.0])
    p1c = np.stack([0.5 * t, np.zeros_like(t)], axis=1)
    m = cm.formation({1: t, 2: t}, {1: p1c, 2: p1c + np.array([0.0, 20.0])}, t, src_v, 100.0)
    assert m["formation_orientation_rad"] == pytest.approx(math.pi / 2, abs=1e-6)
    assert m["velocity_angle_rad"] == pytest.approx(0.0, abs=1e-6)
    assert math.isnan(cm.formation({1: t, 2: t}, {1: p1, 2: p2b}, t, src_v, None)["formation_distance_m"])


def _metrics(**kw) -> dict:
    m = {"vehicles": [1, 2], "geometry_efficiency": 0.97, "separation_rad": math.pi / 2 - 0.1,
         "broadside_error_rad": {"1": 0.05, "2": 0.1}, "source_error_m": {"1": 3.0, "2": 4.0},
         "min_vehicle_distance_m": 30.0, "min_standoff_m": 60.0, "standoff_m": 50.0, "speed_range_mps": [0.9, 1.4]}
    m.update(kw)
    return m


def test_core_acceptance_names_every_failure() -> None:
    assert core_acceptance(_metrics()) == []
    fails = core_acceptance(_metrics(geometry_efficiency=0.8, min_vehicle_distance_m=9.0, min_standoff_m=44.0,
                                     source_error_m={"1": 3.0, "2": math.nan}, speed_range_mps=[0.7, 1.4]))
    assert sorted(k for k, _ in fails) == ["clearance", "geometry", "source_error", "speed", "standoff"]
    three = _metrics(vehicles=[1, 2, 3], separation_rad=math.radians(35.0))
    assert [k for k, _ in core_acceptance(three)] == ["separation"]
    four = _metrics(vehicles=[1, 2, 3, 4], separation_rad=0.1)  # N = 4: no separation criterion
    assert core_acceptance(four) == []
