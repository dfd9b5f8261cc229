"""The receding-horizon formation phase (vehicle/control/rhc.py, rhc_problem.py; issue 8's
``moving-source``): a teammate's command predicted with its own law on its own estimate, the
line of the source's motion the team forms up along, the switch that waits for the team to
agree on it, and the mean-velocity term of the formation cost."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.config.control_config import ControlConfig, RhcConfig
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.objective import ObjectiveSettings
from vehicle.control.rhc import RecedingHorizonLaw
from vehicle.control.rhc_problem import Problem
from vehicle.estimation.bearing_model import NoiseModel

NOISE = NoiseModel(snr_ref_db=-10.0)
CFG = ControlConfig(law="rhc", rhc=RhcConfig(switch="time", switch_after_s=10.0))


def _member(vid: int, n: float, e: float, psi: float, copy_std: float = 0.0) -> Member:
    return Member(vid, (n, e, psi, 1.1, 0.0), 1.0, copy_std, 0.2 if copy_std else 0.0)


def test_command_of_is_the_teammates_own_law_on_its_own_estimate() -> None:
    """Vehicle 1 predicts vehicle 2 with a shadow law; vehicle 2 runs its own. Given the inputs
    vehicle 2 has (its estimate, the team in its order, vehicle 1's estimate from a packet), the
    prediction is vehicle 2's command at every step of the formation, from the switch on (both
    switch at the same step); estimating, it is vehicle 1's plan for vehicle 2."""
    b1 = SourceBelief(0.0, 0.0, (16.0, 0.0, 9.0), 0.25, 0.15)
    b2 = SourceBelief(6.0, -4.0, (9.0, 2.0, 12.0), 0.22, 0.20)  # a different estimate
    team1 = [_member(1, -120.0, -110.0, 1.6), _member(2, -140.0, -80.0, 1.2, copy_std=4.0)]
    team2 = [team1[1], team1[0]]  # vehicle 2's view: itself first (the same states, for the check)
    law1, law2 = RecedingHorizonLaw(CFG, NOISE, 0.02), RecedingHorizonLaw(CFG, NOISE, 0.02)
    law2.team_velocity[1] = (b1.velocity_north_mps, b1.velocity_east_mps, b1.cov[0] + b1.cov[2])
    modes = []
    for t in np.arange(0.0, 20.0, 1.0):
        mine = law1.commands(t, b1, team1)
        predicted = law1.command_of(t, b2, team1, 1)
        own = law2.commands(t, b2, team2)
        law2.command_of(t, b1, team2, 1)
        assert predicted == (own.commands[0] if own.mode == "formation" else mine.commands[1]), t
        assert law1.shadows[2].mode == own.mode, t
        modes.append(own.mode)
    assert modes[0] == "estimation" and modes[-1] == "formation"  # the check went through the switch
    # the safety filter sees the teammate on its own plan (moved to where the copy is now)
    qn, qe = law2.plan_paths[2]
    assert np.array_equal(law1.shadows[2].plan_paths[2][0], qn) and law1.shadows[2].plan_t_s == law2.plan_t_s
    path = law1.planned_paths(19.0, team1, [0.0, 4.0])[1]
    k = round(19.0 - law2.plan_t_s)
    assert path[1] == pytest.approx((qn[k + 4] - qn[k] + team1[1].state[0], qe[k + 4] - qe[k] + team1[1].state[1]))


def _law_with(velocities: dict[int, tuple[float, float, float]]) -> RecedingHorizonLaw:
    law = RecedingHorizonLaw(CFG, NOISE, 0.02)
    law.team_velocity = dict(velocities)
    return law


def test_the_line_of_motion_ignores_the_sign_and_weighs_the_better_track() -> None:
    team = [_member(1, 0.0, 100.0, 0.0), _member(2, 0.0, 120.0, 0.0)]
    line = _law_with({1: (0.3, 0.0, 9.0), 2: (-0.2, 0.0, 9.0)})._team_line(team)
    assert line is not None and abs(line[0][0]) == 1.0 and line[1] == pytest.approx(1.0)  # opposite: one line
    line = _law_with({1: (0.3, 0.0, 9.0), 2: (0.0, 0.3, 9.0)})._team_line(team)
    assert line is not None and line[1] < 1e-12  # perpendicular: no agreement
    line = _law_with({1: (0.3, 0.0, 4.0), 2: (0.0, 0.3, 400.0)})._team_line(team)
    assert line is not None and abs(line[0][0]) > math.cos(math.radians(1.0))  # the 10x sharper track
    assert _law_with({1: (0.3, 0.0, 9.0), 2: (0.0, 0.0, 9.0)})._team_line(team) is None  # a held velocity


def test_the_switch_waits_until_the_team_agrees_on_the_line_and_the_formation_turns_with_it() -> None:
    own = SourceBelief(0.0, 0.0, (9.0, 0.0, 9.0), 0.3, 0.0)
    team = [_member(1, 0.0, 100.0, 0.0), _member(2, 0.0, 120.0, 0.0, copy_std=3.0)]
    law = RecedingHorizonLaw(CFG, NOISE, 0.02)
    law.commands(0.0, own, team)
    law.command_of(0.0, SourceBelief(0.0, 0.0, (9.0, 0.0, 9.0), 0.0, 0.3), team, 1)  # 90 degrees off
    assert law.commands(11.0, own, team).mode == "estimation"
    law.command_of(11.0, SourceBelief(0.0, 0.0, (9.0, 0.0, 9.0), 0.28, 0.05), team, 1)  # 10 degrees off
    assert law.commands(12.0, own, team).mode == "formation"
    e0 = law.e_perp
    assert e0 is not None and e0[1] > 0.99  # east: perpendicular, on the team's side of the path
    # the source turns 60 degrees; the perpendicular follows it and stays on the team's side
    turned = SourceBelief(0.0, 0.0, (9.0, 0.0, 9.0), 0.3 * math.cos(1.047), 0.3 * math.sin(1.047))
    law.command_of(16.0, turned, team, 1)
    law.commands(16.0, turned, team)
    e1 = law.e_perp
    assert e1 is not None and abs(float(e1 @ np.array([math.cos(1.047), math.sin(1.047)]))) < 1e-9
    assert float(e1 @ np.array([0.0, 110.0])) > 0.0 and float(e0 @ e1) > 0.0  # still the team's side


def test_the_mean_velocity_term_asks_for_the_velocity_not_only_its_direction() -> None:
    """Two vehicles 80 degrees either side of e make a short mean velocity along e: its direction
    alone costs nothing there, the vector cost c_v |V - v_nom e|^2 / v_nom^2 does."""
    st = ObjectiveSettings(noise=NOISE, prior_std_m=30.0)
    e = np.array([0.0, 1.0])
    q0 = np.array([[0.0, 0.0, 0.0, 1.15, 0.0], [20.0, 0.0, 0.0, 1.15, 0.0]])

    def cost(headings: tuple[float, float]) -> float:
        p = Problem(T=1.0, H=10, q0=q0.copy(), src=np.array([-300.0, 0.0]), src_vel=np.array([0.3, 0.0]),
                    P0=np.eye(2), settings=st, v_min=0.8, v_max=1.5, w_max=0.105, mode="formation",
                    form_u=np.array([1.0, 0.0]), form_e=e, form_w=(0.0, 0.0, 5.0, 0.0), turn_w=0.0)
        p.q0[:, 2] = headings
        return p.evaluate(p.scaled(np.full((2, 10), 1.15), np.zeros((2, 10))))[0]

    along = cost((math.pi / 2, math.pi / 2))
    apart = cost((math.pi / 2 - math.radians(80.0), math.pi / 2 + math.radians(80.0)))
    assert along < 1e-12
    assert apart == pytest.approx(5.0 * (1.0 - math.cos(math.radians(80.0))) ** 2, rel=1e-9)
