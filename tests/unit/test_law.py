"""GradientLaw (vehicle/control/law.py): command limits, turning off endfire, and the
steady state on the standoff circle (math.md 3.2)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle.config.vehicle_config import ControlConfig
from vehicle.control.law import GradientLaw
from vehicle.control.objective import evaluate
from vehicle.estimation.bearing_model import NoiseModel

CFG = ControlConfig()
NOISE = NoiseModel()


def _law(**kw) -> GradientLaw:
    return GradientLaw(replace(CFG, **kw), NOISE)


def _check_limits(cfg: ControlConfig, cmds) -> None:
    for v, w in cmds:
        assert math.isfinite(v) and math.isfinite(w)
        assert cfg.speed_min_mps <= v <= cfg.speed_max_mps
        assert abs(w) <= cfg.yaw_rate_max_rad_s


_coord = st.floats(-800.0, 800.0)
_state = st.tuples(_coord, _coord, st.floats(-math.pi, math.pi), st.floats(0.0, 2.5), st.floats(-0.3, 0.3))


@settings(max_examples=120, deadline=None, derandomize=True, database=None)
@given(
    team=st.lists(_state, min_size=1, max_size=3),
    src=st.tuples(_coord, _coord),
    std=st.floats(0.0, 500.0),
    variance_info=st.sampled_from(["full", "radial", "none"]),
    circulation=st.sampled_from([0.0, 1.0, 5.0]),
)
def test_commands_stay_within_limits(team, src, std, variance_info, circulation) -> None:
    law = _law(variance_info=variance_info, circulation_weight=circulation)
    cmds, res = law.commands(src[0], src[1], std, team)
    assert len(cmds) == len(team)
    _check_limits(law.cfg, cmds)
    # the clamps would hide a NaN (max(lo, nan) == lo): the objective itself must be finite
    assert math.isfinite(res.cost)
    assert all(math.isfinite(v) for g in res.grads for v in g)


@pytest.mark.parametrize("team", [
    [(0.0, 0.0, 0.0, 1.0, 0.0)],  # on the source
    [(5.0, 5.0, 1.0, 1.0, 0.0), (5.0, 5.0, 1.0, 1.0, 0.0)],  # two vehicles in the same place
    [(1e5, -1e5, 2.0, 1.5, 0.1)],  # very far
    [(30.0, 0.0, 0.0, 0.0, 0.0), (0.0, 30.0, 0.0, 0.0, 0.0), (-30.0, 0.0, 0.0, 0.0, 0.0)],
])
def test_degenerate_geometries_give_bounded_commands(team) -> None:
    for vi in ("full", "radial", "none"):
        law = _law(variance_info=vi)
        cmds, res = law.commands(0.0, 0.0, 0.0, team)
        _check_limits(law.cfg, cmds)
        assert math.isfinite(res.cost)


@pytest.mark.parametrize("circulation", [0.0, 1.0])
def test_vehicle_heading_at_the_source_turns(circulation: float) -> None:
    law = _law(circulation_weight=circulation)
    mate = (0.0, 300.0, 1.0, 1.0, 0.0)
    # exactly at the source (bow endfire): an unstable equilibrium of J in heading for a lone vehicle
    cmds, _ = law.commands(150.0, 0.0, 0.0, [(0.0, 0.0, 0.0, 1.0, 0.0), mate])
    assert abs(cmds[0][1]) > 0.3 * CFG.yaw_rate_max_rad_s
    if circulation > 0.0:
        # the circulation term wants the source to starboard: turn to port (negative yaw rate)
        assert cmds[0][1] < 0.0
    # slightly off the line of sight: turn away from endfire, towards broadside
    for off in (-0.02, 0.02):
        cmds, _ = law.commands(150.0, 0.0, 0.0, [(0.0, 0.0, off, 1.0, 0.0)])
        assert abs(cmds[0][1]) > 0.3 * CFG.yaw_rate_max_rad_s
        if circulation == 0.0:
            assert math.copysign(1.0, cmds[0][1]) == math.copysign(1.0, off)


@pytest.mark.parametrize("src_n", [150.0, -150.0], ids=["bow", "stern"])
def test_lone_vehicle_on_the_array_axis_turns_without_circulation(src_n: float) -> None:
    cmds, _ = _law(circulation_weight=0.0).commands(src_n, 0.0, 0.0, [(0.0, 0.0, 0.0, 1.0, 0.0)])
    assert abs(cmds[0][1]) > 0.1 * CFG.yaw_rate_max_rad_s


def _circle_team(r: float, sep: float, phi1: float = 0.3, v: float = 1.15):
    """Two vehicles circling clockwise at radius r around the origin, the source at starboard broadside."""
    return [(r * math.cos(p), r * math.sin(p), p + math.pi / 2, v, 0.0) for p in (phi1, phi1 + sep)]


def _radial_slope(law: GradientLaw, r: float, sep: float) -> float:
    """d cost/d r of vehicle 0 (the teammate fixed) by central differences of evaluate().cost."""
    objective = replace(law.objective, standoff_m=law.cfg.standoff_m + law.cfg.standoff_margin_m)
    mate = _circle_team(r, sep)[1][:3]

    def cost(rr: float) -> float:
        own = _circle_team(rr, sep)[0][:3]
        return evaluate(0.0, 0.0, [own, mate], objective).cost

    return (cost(r + 1e-4) - cost(r - 1e-4)) / 2e-4


def test_on_the_standoff_circle_at_broadside_the_yaw_rate_is_small() -> None:
    law = _law()
    sep = math.pi / 2
    # the standoff circle: where the standoff term balances J's inward pull (bisection on FD of the cost)
    lo, hi = CFG.standoff_m, CFG.standoff_m + CFG.standoff_margin_m
    assert _radial_slope(law, lo, sep) < 0.0 < _radial_slope(law, hi, sep)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _radial_slope(law, mid, sep) > 0.0 else (mid, hi)
    r_eq = 0.5 * (lo + hi)
    cmds, res = law.commands(0.0, 0.0, 0.0, _circle_team(r_eq, sep))
    for v, w in cmds:
        assert abs(w) < 0.01 * CFG.yaw_rate_max_rad_s
        assert v == pytest.approx(CFG.speed_nominal_mps, abs=1e-3)  # pi/2 apart: no separation gradient
    assert all(abs(g[2]) < 1e-9 for g in res.grads)  # broadside: d cost/d heading = 0
    # restoring: a few metres inside the circle turn out (to port), outside turn in (to starboard)
    assert all(w < 0.0 for _, w in law.commands(0.0, 0.0, 0.0, _circle_team(r_eq - 3.0, sep))[0])
    assert all(w > 0.0 for _, w in law.commands(0.0, 0.0, 0.0, _circle_team(r_eq + 3.0, sep))[0])


def test_speeds_open_a_small_separation() -> None:
    """Clockwise circling: the vehicle ahead (larger angular position) speeds up, the other slows."""
    law = _law()
    cmds, _ = law.commands(0.0, 0.0, 0.0, _circle_team(62.0, math.pi / 4))
    assert cmds[1][0] > CFG.speed_nominal_mps > cmds[0][0]
    cmds, _ = law.commands(0.0, 0.0, 0.0, _circle_team(62.0, 3 * math.pi / 4))
    assert cmds[1][0] < CFG.speed_nominal_mps < cmds[0][0]
