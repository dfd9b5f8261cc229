"""Source motion models and the constant-velocity filter (issue 8): the predict step against
numpy (math.md 6.2), time alignment, NEES in a Monte Carlo, and the auto model selection
picking CV for a moving source and the random walk for a static one (synthetic orbits of
``sim_backend.benchmarks.estimator_cv``: one vehicle orbiting the source at 70 m)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.benchmarks import estimator_cv as E
from vehicle.config.vehicle_config import TrackerConfig
from vehicle.estimation.model_selection import ModelSelectingTracker, make_tracker
from vehicle.estimation.source_model import ConstantVelocitySource, RandomWalkSource
from vehicle.estimation.tracker import MirrorTracker


@pytest.mark.parametrize("T", [0.5, 1.0, 7.0])
def test_constant_velocity_predict_is_F_P_Ft_plus_Q(T: float) -> None:
    rng = np.random.default_rng(int(10 * T))
    A = rng.normal(size=(4, 4))
    P = A @ A.T + 0.1 * np.eye(4)
    x = [10.0, -3.0, 0.2, 0.1]
    q = 3e-4
    xn, Pn = ConstantVelocitySource(q).predict(x, P.tolist(), T)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = T
    Q = q * np.block([[T**3 / 3 * np.eye(2), T**2 / 2 * np.eye(2)], [T**2 / 2 * np.eye(2), T * np.eye(2)]])
    np.testing.assert_allclose(xn, F @ x, rtol=1e-14)
    np.testing.assert_allclose(np.array(Pn), F @ P @ F.T + Q, rtol=1e-12, atol=1e-14)
    assert np.array_equal(np.array(Pn), np.array(Pn).T)
    assert ConstantVelocitySource(q).propagate_mean(x, T) == pytest.approx(list(F @ x))
    assert ConstantVelocitySource(q).predict(x, P.tolist(), 0.0) == (x, P.tolist())


def test_random_walk_predict_and_alignment() -> None:
    rw = RandomWalkSource(0.02)
    x, P = rw.predict([1.0, 2.0], [[4.0, 1.0], [1.0, 9.0]], 10.0)
    assert x == [1.0, 2.0] and P == [[4.2, 1.0], [1.0, 9.2]]
    assert rw.propagate_mean([1.0, 2.0, 0.3, 0.4], 10.0) == [1.0, 2.0, 0.3, 0.4]
    assert rw.position_noise_m2(10.0) == pytest.approx(0.2)
    assert ConstantVelocitySource(3e-4).position_noise_m2(10.0) == pytest.approx(3e-4 * 1000 / 3)


def test_the_constant_velocity_filter_is_consistent_and_the_random_walk_is_not() -> None:
    """20 orbits at 0.3 m/s: the CV filter's 4-state NEES averages within the chi-square band
    (conservative allowed: its velocity hold and process noise), no restarts; the random walk
    on the same bearings is overconfident and restarts."""
    o = E.cv_consistency(runs=20, speed_mps=0.3, duration_s=600.0, seed=3)
    assert 1.0 <= o.nees4 <= 6.0, o
    assert o.restarts == 0 and o.rmse_m < 10.0 and o.vel_rmse_mps < 0.15
    assert o.rw_nees2 > 10.0 * o.nees2 and o.rw_rmse_m > 2.0 * o.rmse_m


@pytest.mark.parametrize(("speed", "expect_cv"), [(0.0, False), (0.16, True), (0.3, True)])
def test_auto_picks_the_model_the_bearings_favour(speed: float, expect_cv: bool) -> None:
    frac, switches = E.selection(runs=4, speed_mps=speed, duration_s=600.0, seed=2)
    assert frac == (1.0 if expect_cv else 0.0)
    assert switches <= 2.0


def test_make_tracker_follows_the_config() -> None:
    noise = E.noise_model()
    for name, cls, dim in (("random_walk", MirrorTracker, 2), ("constant_velocity", MirrorTracker, 4)):
        tr = make_tracker(TrackerConfig(source_model=name), noise, 1.3)
        assert isinstance(tr, cls) and tr.source.dim == dim and tr.model_name == name  # type: ignore[union-attr]
    auto = make_tracker(TrackerConfig(source_model="auto"), noise, 1.3)
    assert isinstance(auto, ModelSelectingTracker) and auto.model_name == "random_walk"
    auto.start(0.0, 0.1, 0.0, 0.0, 0.0)
    assert [len(h.x) for h in auto.trackers["constant_velocity"].hypotheses] == [4, 4]
    assert auto.started and len(auto.hypotheses) == 2 and math.isinf(auto.llr()) is False
