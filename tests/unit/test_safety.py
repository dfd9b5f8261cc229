"""Safety margins and the safety filter (vehicle/control/safety.py): the standoff grows
with the relative uncertainty, uncapped; a vehicle that cannot be sure it is outside slows
and turns away; two vehicles meeting head-on both turn to starboard and keep the clearance."""

from __future__ import annotations

import math

import pytest

from vehicle.config.control_config import ControlConfig
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.safety import (
    CLOSING_TOLERANCE_M,
    arc,
    circle_radius_m,
    filter_commands,
    hard_radius_m,
    required_clearance_m,
    sample_times,
    sigma_rel_m,
)
from vehicle.dynamics import Dynamics, propagate

CFG = ControlConfig()


def test_standoff_grows_with_estimate_and_navigation_uncertainty_uncapped() -> None:
    # covariance 400 m^2 along north, 4 m^2 along east; the vehicle due south of the source
    belief = SourceBelief(0.0, 0.0, (400.0, 0.0, 4.0))
    south = Member(1, (-100.0, 0.0, 0.0, 1.0, 0.0), 15.0)
    east = Member(1, (0.0, 100.0, 0.0, 1.0, 0.0), 15.0)
    assert sigma_rel_m(belief, south) == pytest.approx(math.sqrt(400.0 + 225.0))  # along the line of sight
    assert sigma_rel_m(belief, east) == pytest.approx(math.sqrt(4.0 + 225.0))
    assert hard_radius_m(CFG, belief, south) == pytest.approx(CFG.standoff_m + 2.0 * 25.0)
    huge = SourceBelief(0.0, 0.0, (1e6, 0.0, 1e6))  # 1 km std: no cap
    assert hard_radius_m(CFG, huge, Member(1, (-100.0, 0.0, 0.0, 1.0, 0.0), 100.0)) > 2000.0


def test_circle_radius_holds_the_range_while_the_uncertainty_is_large() -> None:
    tight = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
    loose = SourceBelief(0.0, 0.0, (80.0**2, 0.0, 80.0**2))
    near = Member(1, (-150.0, 0.0, 0.0, 1.0, 0.0), 3.0)
    soft_tight = hard_radius_m(CFG, tight, near) + CFG.standoff_margin_m
    assert circle_radius_m(CFG, tight, near) == pytest.approx(soft_tight)
    # 80 m std: the soft radius is ~225 m; the vehicle at 150 m is not pushed out, it holds 150 m
    assert hard_radius_m(CFG, loose, near) + CFG.standoff_margin_m > 200.0
    assert circle_radius_m(CFG, loose, near) == pytest.approx(150.0)
    far = Member(1, (-400.0, 0.0, 0.0, 1.0, 0.0), 3.0)
    assert circle_radius_m(CFG, loose, far) == pytest.approx(hard_radius_m(CFG, loose, far) + CFG.standoff_margin_m)


def test_required_clearance() -> None:
    assert required_clearance_m(CFG, 0.0, 0.0) == CFG.vehicle_clearance_m
    assert required_clearance_m(CFG, 3.0, 4.0) == pytest.approx(CFG.vehicle_clearance_m + 2.0 * 5.0)


def test_arc_positions_are_the_constant_rate_unicycle() -> None:
    pts = arc(0.0, 0.0, 0.3, 1.2, 0.05, [0.0, 10.0, 20.0])
    state = (0.0, 0.0, 0.3, 1.2, 0.05)
    dyn = Dynamics(speed_tau_s=1e-6, yaw_tau_s=1e-6, substep_s=0.01)
    for t, p in zip([0.0, 10.0, 20.0], pts):
        s = propagate(state, 1.2, 0.05, t, dyn)
        assert p == pytest.approx((s[0], s[1]), abs=0.02)


def test_a_safe_command_passes_unchanged() -> None:
    belief = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
    team = [Member(1, (80.0, 0.0, math.pi / 2, 1.15, 0.0), 3.0)]
    cmds, changed = filter_commands(CFG, belief, team, [(1.15, 1.15 / 80.0)], [0])
    assert cmds == [(1.15, 1.15 / 80.0)] and changed == 0


def test_inside_the_grown_standoff_the_vehicle_slows_and_turns_away() -> None:
    """The estimate says 70 m, but with 20 m of range std it cannot be sure it is outside
    50 + 2*20: whatever the law asks, it slows to v_min and turns away. Heading straight at
    the source it turns at the full rate (the tightest circle); heading across, it does not
    close while turning a quarter and opens the range at standoff_open_mps or more after."""
    belief = SourceBelief(0.0, 0.0, (400.0, 0.0, 400.0))
    times = sample_times(CFG)
    me = Member(1, (-70.0, 0.0, 0.0, 1.2, 0.0), 3.0)  # heading north, at the source
    cmds, changed = filter_commands(CFG, belief, [me], [(1.5, 0.0)], [0])
    v, w = cmds[0]
    assert changed == 1 and v == CFG.speed_min_mps and abs(w) == pytest.approx(CFG.yaw_rate_max_rad_s)
    path = arc(-70.0, 0.0, 0.0, v, w, times)
    assert min(math.hypot(n, e) for n, e in path) >= 70.0 - v / abs(w) - 1e-6
    across = Member(1, (-70.0, 0.0, math.pi / 2, 1.2, 0.0), 3.0)  # heading east, the source abeam to port
    cmds, changed = filter_commands(CFG, belief, [across], [(1.5, -0.05)], [0])
    v, w = cmds[0]
    assert changed == 1 and v == CFG.speed_min_mps
    path = arc(-70.0, 0.0, math.pi / 2, v, w, times)
    t_turn = 0.5 * math.pi / CFG.yaw_rate_max_rad_s
    for t, (n, e) in zip(times, path):
        need = min(hard_radius_m(CFG, belief, across), 70.0 + CFG.standoff_open_mps * max(0.0, t - t_turn))
        assert math.hypot(n, e) >= need - 1e-6
    assert w > 0.0  # away from the source (to starboard: the source is to port)


def test_head_on_encounter_both_turn_to_starboard_and_keep_the_clearance() -> None:
    """Two vehicles nose to nose 120 m apart, each filtering on its own copy of the other
    (fresh copies): both turn starboard, and in closed loop they never come within the
    clearance."""
    dyn = Dynamics()
    a = (0.0, -60.0, math.pi / 2, 1.5, 0.0)  # heading east
    b = (0.0, 60.0, -math.pi / 2, 1.5, 0.0)  # heading west
    closest = math.inf
    first = None
    for _ in range(120):
        ta = [Member(1, a, 2.0), Member(2, b, 2.0, 3.0, 0.1)]
        tb = [Member(2, b, 2.0), Member(1, a, 2.0, 3.0, 0.1)]
        ca, _ = filter_commands(CFG, None, ta, [(1.5, 0.0), (1.5, 0.0)], [0])
        cb, _ = filter_commands(CFG, None, tb, [(1.5, 0.0), (1.5, 0.0)], [0])
        if first is None and (ca[0] != (1.5, 0.0) or cb[0] != (1.5, 0.0)):
            first = (ca[0], cb[0])
        a = propagate(a, *ca[0], 1.0, dyn)
        b = propagate(b, *cb[0], 1.0, dyn)
        closest = min(closest, math.hypot(a[0] - b[0], a[1] - b[1]))
    assert first is not None and first[0][1] > 0.0 and first[1][1] > 0.0  # both to starboard
    assert closest >= CFG.vehicle_clearance_m


def test_copies_uncertainty_widens_the_clearance_over_the_horizon() -> None:
    """A teammate 45 m to starboard on a slowly converging course (it would pass 36 m off):
    safe against a fresh copy, not against one 60 s old, whose std grows over the horizon."""
    me = Member(1, (0.0, 0.0, 0.0, 1.2, 0.0), 2.0)
    fresh = Member(2, (0.0, 45.0, -0.3, 1.2, 0.0), 2.0, 2.0, 0.2)
    stale = Member(2, (0.0, 45.0, -0.3, 1.2, 0.0), 2.0, 2.0 + 0.2 * 60.0, 0.2)
    _, changed = filter_commands(CFG, None, [me, fresh], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 0
    cmds, changed = filter_commands(CFG, None, [me, stale], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 1 and cmds[0][1] < 0.0  # turns away from the teammate on its starboard side


def test_a_team_launched_abreast_inside_the_grown_clearance_holds_its_course() -> None:
    """Abreast 15 m apart on parallel courses, nearer than 10 m plus two sigmas: not closing is
    enough, so nobody swerves (a swerve toward a teammate not yet heard from is the danger);
    a teammate converging on it is turned from."""
    me = Member(1, (0.0, 0.0, 0.0, 1.2, 0.0), 3.0)
    mate = Member(2, (0.0, 15.0, 0.0, 1.2, 0.0), 3.0, 3.0, 0.15)
    cmds, changed = filter_commands(CFG, None, [me, mate], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 0 and cmds[0] == (1.2, 0.0)
    closing = Member(2, (0.0, 15.0, -0.4, 1.2, 0.0), 3.0, 3.0, 0.15)
    cmds, changed = filter_commands(CFG, None, [me, closing], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 1 and cmds[0][1] < 0.0


def test_not_closing_is_no_ratchet_through_the_clearance() -> None:
    """Two vehicles 16 m apart on courses converging by 1.6 deg (closing 0.8 m over the 24 s
    horizon: within the "not closing" tolerance), each filtering on a fresh copy of the other,
    in closed loop for 400 s: the tolerance never takes the pair below the clearance. Granted
    afresh at every control period it let the pair close by it period after period (family
    seeds 3003 and 3018 came to 2.8 and 4.8 m; here 2.6 m)."""
    dyn = Dynamics()
    a = (0.0, 0.0, math.radians(0.8), 1.2, 0.0)
    b = (0.0, 16.0, math.radians(-0.8), 1.2, 0.0)
    bare = required_clearance_m(CFG, 1.0, 1.0)
    closest = math.inf
    for _ in range(400):
        ta = [Member(1, a, 1.0), Member(2, b, 1.0, 1.0, 0.0)]
        tb = [Member(2, b, 1.0), Member(1, a, 1.0, 1.0, 0.0)]
        ca, _ = filter_commands(CFG, None, ta, [(1.2, 0.0), (1.2, 0.0)], [0])
        cb, _ = filter_commands(CFG, None, tb, [(1.2, 0.0), (1.2, 0.0)], [0])
        a = propagate(a, *ca[0], 1.0, dyn)
        b = propagate(b, *cb[0], 1.0, dyn)
        closest = min(closest, math.hypot(a[0] - b[0], a[1] - b[1]))
    assert closest >= bare - 0.5 * CLOSING_TOLERANCE_M, closest


def test_a_parallel_neighbour_with_a_growing_copy_std_is_no_conflict() -> None:
    """30 m abeam on a parallel course, the copy 40 s old: its std grown over the 24 s horizon
    asks for more than 30 m, but a teammate that does not close is not turned from (every
    such swerve had carried a vehicle toward another, family seed 5)."""
    me = Member(1, (0.0, 0.0, 0.0, 1.2, 0.0), 2.0)
    mate = Member(2, (0.0, 30.0, 0.0, 1.2, 0.0), 2.0, 3.0 + 0.15 * 40.0, 0.15)
    assert required_clearance_m(CFG, me.clearance_std_m(24.0), mate.clearance_std_m(24.0)) > 30.0
    assert required_clearance_m(CFG, me.clearance_std_m(), mate.clearance_std_m()) < 30.0
    cmds, changed = filter_commands(CFG, None, [me, mate], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 0 and cmds[0] == (1.2, 0.0)


def test_a_slow_drift_onto_a_neighbour_gets_a_gentle_correction_away_from_it() -> None:
    """A teammate 20 m to port converging by 2 deg: the filter turns away from it (to
    starboard) at a fraction of the turn-rate limit, not hard over."""
    me = Member(1, (0.0, 0.0, 0.0, 1.2, 0.0), 1.0)
    mate = Member(2, (0.0, -20.0, math.radians(2.0), 1.2, 0.0), 1.0, 3.0, 0.15)
    cmds, changed = filter_commands(CFG, None, [me, mate], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 1
    assert 0.0 < cmds[0][1] <= 0.25 * CFG.yaw_rate_max_rad_s


def test_the_standoff_is_not_traded_for_a_stale_copys_grown_clearance() -> None:
    """Heading at the source 70 m out (hard radius 56 m), a teammate 60 m to starboard whose
    copy is 100 s old (std 43 m: a grown clearance of ~96 m that nothing can keep): the
    filter keeps the standoff and the bare clearance (10 m plus the navigation stds) rather
    than hold the range to the copy and run in on the source (family seed 45: 44.9 m)."""
    belief = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
    me = Member(1, (-70.0, 0.0, 0.0, 1.2, 0.0), 2.0)
    mate = Member(2, (-70.0, 60.0, math.pi, 1.2, 0.0), 2.0, 3.0 + 0.4 * 100.0, 0.4)
    times = sample_times(CFG)
    cmds, changed = filter_commands(CFG, belief, [me, mate], [(1.2, 0.0), (1.2, 0.0)], [0])
    assert changed == 1
    path = arc(-70.0, 0.0, 0.0, cmds[0][0], cmds[0][1], times)
    mate_path = arc(-70.0, 60.0, math.pi, 1.2, 0.0, times)
    assert min(math.hypot(n, e) for n, e in path) >= hard_radius_m(CFG, belief, me) - 1e-6
    bare = required_clearance_m(CFG, 2.0, 2.0)
    assert min(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(path, mate_path)) >= bare


def test_opening_from_inside_the_standoff_every_vehicle_turns_the_teams_way() -> None:
    """Four vehicles abreast heading at the source 110 m out with a 60 m range std (inside
    the grown standoff, no copies of each other yet): each turns the way that leaves the source
    on the team's side (port for clockwise), so they turn together and keep their spacing."""
    belief = SourceBelief(0.0, 0.0, (3600.0, 0.0, 3600.0))
    turns = []
    for east in (-25.0, -8.0, 8.0, 25.0):
        me = Member(1, (-110.0, east, 0.0, 1.2, 0.0), 1.0)
        cmds, changed = filter_commands(CFG, belief, [me], [(1.2, 0.0)], [0], blind=True)
        assert changed == 1 and cmds[0][0] == CFG.speed_min_mps
        turns.append(cmds[0][1])
    assert all(w < 0.0 for w in turns), turns


def test_with_nothing_keeping_the_standoff_and_the_clearance_the_bare_clearance_goes_first() -> None:
    """A vehicle 'inside' a standoff grown by a first bearing's uncertain range (120 m from the
    estimate, range std 60 m: hard radius 170 m) must open, away from the source (to port), but a
    teammate runs 12 m to port on a parallel course, inside the bare clearance (12.8 m): no
    candidate opens the range without closing on it. Not closing on the teammate wins (the
    grown standoff is the one the uncertainty made); the worst of the two margins turned into it."""
    src = SourceBelief(0.0, 120.0, (100.0, 0.0, 3600.0))  # due east, std 60 m along the line of sight
    me = Member(1, (0.0, 0.0, 0.0, 1.0, 0.0), 1.0)
    mate = Member(2, (0.0, -12.0, 0.0, 1.0, 0.0), 1.0, 3.0, 0.15)
    assert required_clearance_m(CFG, 1.0, 1.0) > 12.0
    assert hard_radius_m(CFG, src, me) > 120.0  # inside
    times = sample_times(CFG)
    out, changed = filter_commands(CFG, src, [me, mate], [(1.0, -CFG.yaw_rate_max_rad_s), (1.0, 0.0)], [0])
    v, w = out[0]
    assert changed == 1
    mine = arc(0.0, 0.0, 0.0, v, w, times)
    theirs = arc(0.0, -12.0, 0.0, 1.0, 0.0, times)
    assert min(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(mine, theirs)) >= 12.0 - 1e-9
