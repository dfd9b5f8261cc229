"""Receding-horizon control (vehicle/control/rhc.py, rhc_problem.py): the adjoint gradient
against finite differences for every objective, the vectorized information terms against
the scalar ones, the warm start, the budget, the phase switch, and bad config."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vehicle.config.control_config import ControlConfig, RhcConfig
from vehicle.config.schema import ConfigError, load_mapping
from vehicle.control import information_np as inp
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.objective import Information, ObjectiveSettings, one_sensor
from vehicle.control.rhc import RecedingHorizonLaw
from vehicle.control.rhc_problem import Problem
from vehicle.estimation.bearing_model import NoiseModel

NOISE = NoiseModel(snr_ref_db=-10.0)


def _problem(mode: str, estimation: str, variance_info: str = "radial", H: int = 10) -> Problem:
    st = ObjectiveSettings(noise=NOISE, variance_info=variance_info, prior_std_m=30.0)  # type: ignore[arg-type]
    q0 = np.array([[80.0, 10.0, 1.0, 1.1, 0.0], [-20.0, 70.0, 2.5, 1.0, 0.0], [-60.0, -40.0, -1.0, 1.2, 0.0]])
    N = len(q0)
    return Problem(T=1.0, H=H, q0=q0, src=np.array([0.0, 0.0]), src_vel=np.array([0.1, -0.05]),
                   P0=np.array([[30.0, 5.0], [5.0, 20.0]]), settings=st, v_min=0.8, v_max=1.5, w_max=0.105,
                   current=np.array([0.05, -0.02]), mode=mode, estimation=estimation, q_s=0.3,
                   circ=np.array([1.0, 2.0, 0.5]), circ_radius=np.array([65.0, 70.0, 60.0]),
                   src_radius=np.array([75.0, 85.0, 90.0]), places=[(np.array([30.0, 30.0]), np.full(N, 60.0))],
                   clear_D=np.full((N, N, H), 90.0), form_u=np.array([0.6, 0.8]), form_e=np.array([-0.8, 0.6]))


@pytest.mark.parametrize(("mode", "estimation", "variance_info"), [
    ("estimation", "information", "radial"), ("estimation", "information", "full"),
    ("estimation", "information", "none"), ("estimation", "paper", "radial"), ("formation", "information", "radial"),
])
def test_adjoint_gradient_matches_finite_differences(mode: str, estimation: str, variance_info: str) -> None:
    p = _problem(mode, estimation, variance_info)
    lo, hi = p.bounds()
    rng = np.random.default_rng(5)
    for _ in range(2):
        z = lo + rng.uniform(0.05, 0.95, lo.size) * (hi - lo)
        f, g = p.evaluate(z)
        fd = np.array([(p.evaluate(z + e)[0] - p.evaluate(z - e)[0]) / 2e-6 for e in np.eye(z.size) * 1e-6])
        assert np.max(np.abs(g - fd)) <= 2e-6 * np.max(np.abs(fd)), (mode, estimation)
        assert math.isfinite(f)
    # every term is active in this case (the check is not vacuous)
    v, w = p.controls(z)
    qn, qe, _ = p.rollout(v, w)
    assert np.min(np.hypot(qn, qe)) < p.src_radius.max()  # type: ignore[union-attr]


def test_rollout_is_the_unicycle_of_math_md_5_1() -> None:
    p = _problem("estimation", "information")
    rng = np.random.default_rng(2)
    v = rng.uniform(0.8, 1.5, (p.N, p.H))
    w = rng.uniform(-0.1, 0.1, (p.N, p.H))
    qn, qe, psi = p.rollout(v, w)
    for i in range(p.N):
        n, e, h = p.q0[i, 0], p.q0[i, 1], p.q0[i, 2]
        for j in range(p.H):
            n, e, h = n + v[i, j] * math.cos(h) + 0.05, e + v[i, j] * math.sin(h) - 0.02, h + w[i, j]
        assert (qn[i, -1], qe[i, -1], psi[i, -1]) == pytest.approx((n, e, h), rel=1e-12)


@pytest.mark.parametrize("variance_info", ["full", "radial", "none"])
def test_vectorized_information_terms_match_the_scalar_ones(variance_info: str) -> None:
    st = ObjectiveSettings(noise=NOISE, variance_info=variance_info)  # type: ignore[arg-type]
    rng = np.random.default_rng(11)
    qn, qe, ps = rng.uniform(-300, 300, 40), rng.uniform(-300, 300, 40), rng.uniform(-3, 3, 40)
    t = inp.sensor_terms(np.full(40, 7.0), np.full(40, -3.0), qn, qe, ps, st)
    for k in range(40):
        s = one_sensor(7.0, -3.0, float(qn[k]), float(qe[k]), float(ps[k]), st)
        info = Information([s], 30.0)
        M = (np.full(40, info.w11), np.full(40, info.w12), np.full(40, info.w22))
        tr = inp.trace_with(M, t)
        assert [-tr[j][k] for j in range(3)] == pytest.approx(list(info.grad(s)), rel=1e-9, abs=1e-15)
        assert [t.U[c][k] for c in range(3)] == pytest.approx(list(s.U), rel=1e-12)


def _team(n: int, r: float = 70.0) -> list[Member]:
    return [Member(k + 1, (r * math.cos(2 * math.pi * k / n + 0.3), r * math.sin(2 * math.pi * k / n + 0.3),
                           2 * math.pi * k / n + 0.3 + math.pi / 2 + 0.2, 1.1, 0.0), 3.0,
                   0.0 if k == 0 else 3.0, 0.0 if k == 0 else 0.15) for k in range(n)]


BELIEF = SourceBelief(0.0, 0.0, (9.0, 0.0, 9.0))


def test_warm_start_is_the_previous_plan_shifted() -> None:
    law = RecedingHorizonLaw(ControlConfig(law="rhc"), NOISE, 0.02)
    team = _team(2)
    law.solve(0.0, BELIEF, team)
    old = {k: (v.copy(), w.copy()) for k, (v, w) in law.plan.items()}
    p = law.problem(BELIEF, team)
    z = law._warm_start(3.0, p, team)
    v, w = p.controls(z)
    for i, m in enumerate(team):
        ov, ow = old[m.vehicle_id]
        np.testing.assert_allclose(v[i, :-3], ov[3:], atol=1e-12)
        np.testing.assert_allclose(w[i, :-3], ow[3:], atol=1e-12)
        np.testing.assert_allclose(v[i, -3:], ov[-1], atol=1e-12)  # the last step repeated
    # warm, the next solve needs fewer iterations than the first, cold one
    cold = law.last_result
    warm = law.solve(3.0, BELIEF, team)
    assert cold is not None and warm.iterations <= cold.iterations


def test_budget_ends_a_solve_with_its_best_feasible_plan_and_counts_it() -> None:
    cfg = ControlConfig(law="rhc", rhc=RhcConfig(max_iterations=2, tolerance=1e-12))
    law = RecedingHorizonLaw(cfg, NOISE, 0.02)
    out = law.commands(0.0, BELIEF, _team(3))
    assert out.events == {"rhc_solves": 1, "rhc_not_converged": 1} and law.not_converged == 1
    assert law.last_result is not None and law.last_result.iterations == 2
    for v, w in out.commands:
        assert cfg.speed_min_mps <= v <= cfg.speed_max_mps and abs(w) <= cfg.yaw_rate_max_rad_s
    # between solves (replan_s = 4 s) the commands come off the plan: no solve
    assert law.commands(1.0, BELIEF, _team(3)).events == {}


def test_phase_switch_by_time_and_by_quality() -> None:
    moving = replace(BELIEF, velocity_north_mps=0.3)
    cfg = ControlConfig(law="rhc", rhc=RhcConfig(switch="time", switch_after_s=60.0))
    law = RecedingHorizonLaw(cfg, NOISE, 0.02)
    assert law.commands(0.0, moving, _team(2)).mode == "estimation"
    assert law.commands(59.0, moving, _team(2)).mode == "estimation"
    out = law.commands(60.0, moving, _team(2))
    assert out.mode == "formation" and law.switch_reason == "time"
    e = law.e_perp
    assert e is not None and abs(e @ np.array([1.0, 0.0])) < 1e-12  # perpendicular to the source velocity
    mean = np.mean([[m.state[0], m.state[1]] for m in _team(2)], axis=0)
    assert e @ mean > 0.0  # away from the source's path
    cfg = ControlConfig(law="rhc", rhc=RhcConfig(switch="quality", switch_std_m=4.0))
    law = RecedingHorizonLaw(cfg, NOISE, 0.02)
    assert law.commands(0.0, replace(moving, cov=(25.0, 0.0, 9.0)), _team(2)).mode == "estimation"
    assert law.commands(1.0, replace(moving, cov=(9.0, 0.0, 9.0)), _team(2)).mode == "formation"
    law = RecedingHorizonLaw(cfg, NOISE, 0.02)  # a static source has no direction to form up along
    assert law.commands(0.0, BELIEF, _team(2)).mode == "estimation"


@pytest.mark.parametrize(("key", "value"), [
    ("horizon_steps", 1), ("horizon_steps", 500), ("c1", -1.0), ("clearance_weight", 1e9),
    ("step_s", 0.0), ("max_iterations", 0), ("switch", "never"), ("replan_s", 40.0),
])
def test_horizon_weights_and_bounds_out_of_range_are_config_errors(key: str, value: object) -> None:
    with pytest.raises(ConfigError) as err:
        load_mapping(ControlConfig, {"rhc": {key: value}}, "vehicle.yaml", "control")
    assert f"control.rhc.{key}" in str(err.value) and "vehicle.yaml" in str(err.value)
    with pytest.raises(ConfigError) as err:
        load_mapping(ControlConfig, {"speed_min_mps": 1.4, "speed_max_mps": 1.0}, "vehicle.yaml", "control")
    assert "speed_min_mps" in str(err.value)


def test_planned_paths_start_at_each_vehicle_and_follow_the_plan() -> None:
    law = RecedingHorizonLaw(ControlConfig(law="rhc"), NOISE, 0.02)
    team = _team(2)
    law.commands(0.0, BELIEF, team)
    paths = law.planned_paths(0.0, team, [0.0, 2.0, 4.0])
    for k, m in enumerate(team):
        assert paths[k][0] == pytest.approx((m.state[0], m.state[1]))
        qn, qe = law.plan_paths[m.vehicle_id]
        assert paths[k][2] == pytest.approx((qn[4], qe[4]))
