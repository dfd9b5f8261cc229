"""GradientLaw (vehicle/control/law.py): command limits, turning off endfire, the steady
state on the circle, one sense of rotation from any start, and O(N) per vehicle."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle.config.control_config import ControlConfig
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.law import GradientLaw, circulation_weight
from vehicle.control.safety import circle_radius_m, filter_commands
from vehicle.dynamics import Dynamics, propagate
from vehicle.estimation.bearing_model import NoiseModel

CFG = ControlConfig()
NOISE = NoiseModel()


def _law(**kw) -> GradientLaw:
    return GradientLaw(replace(CFG, **kw), NOISE)


def _belief(n: float = 0.0, e: float = 0.0, std: float = 2.0) -> SourceBelief:
    return SourceBelief(n, e, (std * std, 0.0, std * std))


def _team(states, nav_std: float = 3.0) -> list[Member]:
    return [Member(k + 1, tuple(s), nav_std, 0.0 if k == 0 else 3.0, 0.0 if k == 0 else 0.15)  # type: ignore[arg-type]
            for k, s in enumerate(states)]


def _check_limits(cfg: ControlConfig, cmds) -> None:
    for v, w in cmds:
        assert math.isfinite(v) and math.isfinite(w)
        assert cfg.speed_min_mps <= v <= cfg.speed_max_mps
        assert abs(w) <= cfg.yaw_rate_max_rad_s


_coord = st.floats(-800.0, 800.0)
_state = st.tuples(_coord, _coord, st.floats(-math.pi, math.pi), st.floats(0.0, 2.5), st.floats(-0.3, 0.3))


@settings(max_examples=120, deadline=None, derandomize=True, database=None)
@given(team=st.lists(_state, min_size=1, max_size=4), src=st.tuples(_coord, _coord), std=st.floats(0.0, 500.0),
       nav_std=st.floats(0.0, 300.0), variance_info=st.sampled_from(["full", "radial", "none"]))
def test_commands_stay_within_limits(team, src, std, nav_std, variance_info) -> None:
    law = _law(variance_info=variance_info)
    out = law.commands(0.0, _belief(src[0], src[1], std), _team(team, nav_std))
    assert len(out.commands) == len(team)
    _check_limits(law.cfg, out.commands)
    # the clamps would hide a NaN (max(lo, nan) == lo): the objective itself must be finite
    assert math.isfinite(out.ln_j) and math.isfinite(out.standoff_cost) and math.isfinite(out.grad_norm)


@pytest.mark.parametrize("team", [
    [(0.0, 0.0, 0.0, 1.0, 0.0)],  # on the source
    [(5.0, 5.0, 1.0, 1.0, 0.0), (5.0, 5.0, 1.0, 1.0, 0.0)],  # two vehicles in the same place
    [(1e5, -1e5, 2.0, 1.5, 0.1)],  # very far
    [(30.0, 0.0, 0.0, 0.0, 0.0), (0.0, 30.0, 0.0, 0.0, 0.0), (-30.0, 0.0, 0.0, 0.0, 0.0)],
])
def test_degenerate_geometries_give_bounded_commands(team) -> None:
    for vi in ("full", "radial", "none"):
        law = _law(variance_info=vi)
        out = law.commands(0.0, _belief(std=0.0), _team(team))
        _check_limits(law.cfg, out.commands)
        assert math.isfinite(out.ln_j)


def test_vehicle_heading_at_the_source_turns() -> None:
    law = _law()
    # the source dead ahead (bow endfire): a heading maximum, the vehicle turns
    for off in (0.0, -0.02, 0.02):
        out = law.commands(0.0, _belief(250.0, 0.0), _team([(0.0, 0.0, off, 1.0, 0.0)]))
        assert abs(out.commands[0][1]) > 0.3 * CFG.yaw_rate_max_rad_s


def _circle(r: float, phis: list[float], sense: int = 1, v: float = 1.15):
    """Vehicles on the circle of radius r about the origin; sense +1: clockwise (source to starboard)."""
    return [(r * math.cos(p), r * math.sin(p), p + sense * math.pi / 2, v, 0.0) for p in phis]


def test_on_its_circle_at_broadside_the_vehicle_turns_with_the_circle() -> None:
    law = _law()
    belief = _belief(std=2.0)
    probe = _team(_circle(70.0, [0.3]))[0]
    R = circle_radius_m(CFG, belief, probe)
    cmds = law.commands(0.0, belief, _team(_circle(R, [0.3, 0.3 + math.pi / 2]))).commands
    for v, w in cmds:
        assert v == pytest.approx(CFG.speed_nominal_mps, abs=0.05)  # pi/2 apart: almost no separation gradient
        assert 0.0 < w < 3.0 * v / R  # turning to starboard, about the circle's own rate (J pulls a little in)
    # restoring: well outside, turn in (to starboard) harder; well inside, turn out (to port)
    outside = law.commands(0.0, belief, _team(_circle(R + 25.0, [0.3, 0.3 + math.pi / 2]))).commands
    inside = law.commands(0.0, belief, _team(_circle(R - 12.0, [0.3, 0.3 + math.pi / 2]))).commands
    assert all(wo > w for (_, wo), (_, w) in zip(outside, cmds))
    assert all(wi < 0.0 for _, wi in inside)


def test_speeds_open_a_small_separation() -> None:
    """Clockwise circling: the vehicle ahead (larger angular position) speeds up, the other slows."""
    law = _law()
    cmds = law.commands(0.0, _belief(), _team(_circle(72.0, [0.0, math.pi / 4]))).commands
    assert cmds[1][0] > CFG.speed_nominal_mps > cmds[0][0]
    cmds = law.commands(0.0, _belief(), _team(_circle(72.0, [0.0, 3 * math.pi / 4]))).commands
    assert cmds[1][0] < CFG.speed_nominal_mps < cmds[0][0]


def test_circulation_weight_is_twice_the_bound_of_j_heading_curvature() -> None:
    for eps in (0.0, 0.03, 0.3):
        assert circulation_weight(NoiseModel(eps=eps)) == pytest.approx(2.0 * 2.0 / (1.0 + eps))


@pytest.mark.parametrize("std", [1.0, 20.0, 120.0])
@pytest.mark.parametrize("snr_ref_db", [-10.0, 5.0])
def test_circling_with_the_source_to_port_is_not_a_stable_heading(std: float, snr_ref_db: float) -> None:
    """On its circle at broadside (circles of 70-400 m, two noise levels), counter-clockwise: a
    small heading error grows (the law turns further the same way), where clockwise it is
    corrected; no weight was tuned to these geometries."""
    law = GradientLaw(CFG, replace(NOISE, snr_ref_db=snr_ref_db))
    belief = _belief(std=std)
    for sense in (-1, 1):
        R = circle_radius_m(CFG, belief, _team(_circle(100.0, [0.4], sense))[0])
        base = _circle(R, [0.4], sense=sense)[0]
        w0 = law.commands(0.0, belief, _team([base])).commands[0][1]
        for d in (-0.05, 0.05):
            w = law.commands(0.0, belief, _team([(base[0], base[1], base[2] + d, 1.15, 0.0)])).commands[0][1]
            assert (w - w0) * d * sense < 0.0, (R, sense, d, w, w0)  # cw: corrected; ccw: it grows


def _closed_loop(states, steps: int, cfg: ControlConfig = CFG):
    law = GradientLaw(cfg, NOISE)
    dyn = Dynamics()
    belief = _belief(std=2.0)
    closest = math.inf
    for _ in range(steps):
        team = _team(states)
        cmds = law.commands(0.0, belief, team).commands
        cmds, _ = filter_commands(cfg, belief, team, cmds, list(range(len(states))))
        states = [propagate(s, v, w, 1.0, dyn) for s, (v, w) in zip(states, cmds)]
        closest = min([closest, *(math.hypot(s[0] - t[0], s[1] - t[1])
                                  for i, s in enumerate(states) for t in states[i + 1:])])
    return states, closest


def test_one_sense_of_rotation_from_any_start() -> None:
    """Exact source, exact copies: from random starts 100-800 m out, headings anywhere within
    90 deg of the line to the source, every vehicle ends circling clockwise, broadside; a
    team started circling counter-clockwise turns round too."""
    rng = random.Random(7)
    final, _ = _closed_loop(_circle(75.0, [0.0, 1.5], sense=-1), 600)
    for s in final:
        assert math.sin(math.atan2(-s[1], -s[0]) - s[2]) > math.cos(math.radians(20.0))
    for _ in range(6):
        n = rng.choice([2, 3, 4])
        d, b = rng.uniform(100.0, 800.0), rng.uniform(-math.pi, math.pi)
        hdg = b + math.pi + rng.uniform(-math.pi / 2, math.pi / 2)
        sp = rng.uniform(15.0, 100.0)
        states = [(d * math.cos(b) - (k - (n - 1) / 2) * sp * math.sin(hdg),
                   d * math.sin(b) + (k - (n - 1) / 2) * sp * math.cos(hdg), hdg, 1.0, 0.0) for k in range(n)]
        final, closest = _closed_loop(states, 1200)
        assert closest >= CFG.vehicle_clearance_m
        for s in final:
            gamma = math.atan2(-s[1], -s[0]) - s[2]
            assert math.sin(gamma) > math.cos(math.radians(20.0))  # the source within 20 deg of starboard beam


def test_one_vehicle_command_alone_equals_the_team_computation() -> None:
    law = _law()
    team = _team([*_circle(80.0, [0.0, 1.0, 2.5, 4.0]), (300.0, -200.0, 1.0, 1.2, 0.0)])
    belief = SourceBelief(3.0, -4.0, (9.0, 1.0, 16.0), 0.1, -0.05, ((40.0, 40.0, (25.0, 0.0, 25.0), True),), 1)
    full = law.commands(0.0, belief, team).commands
    for i in range(len(team)):
        assert law.command_of(0.0, belief, team, i) == pytest.approx(full[i], rel=1e-12)
