"""The mirror tracker's bookkeeping, each on a small hand-built situation with a known answer
(issue 7, tests that are missing): the likelihood-ratio cap and the side reversal, the
fusion gate and side resolution by a teammate, adoption (stale and by the own bearings),
covariance inflation and the restart; and the constant-velocity state (start, velocity hold)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vehicle.config.vehicle_config import ArrayConfig, TrackerConfig
from vehicle.estimation.bearing_model import geometry
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.source_model import ConstantVelocitySource, RandomWalkSource
from vehicle.estimation.tracker import Hypothesis, MirrorTracker, StoredBearing

NOISE = ArrayConfig().noise_model()
CFG = TrackerConfig()


def _tracker(cfg: TrackerConfig = CFG, source=None) -> MirrorTracker:
    return MirrorTracker(cfg, NOISE, math.radians(75.0), source or RandomWalkSource(0.0))


def _resolved(x: tuple[float, float], var: float, cfg: TrackerConfig = CFG) -> MirrorTracker:
    """A tracker whose reported (resolved, side +1) hypothesis is N(x, var I), mirror at -x_e."""
    tr = _tracker(cfg)
    tr.hypotheses = [Hypothesis(1, [x[0], x[1]], [[var, 0.0], [0.0, var]]),
                     Hypothesis(-1, [x[0], -x[1]], [[var, 0.0], [0.0, var]])]
    tr.t_s = 0.0
    tr.resolved_side = 1
    return tr


# ------------------------------------------------------------------ start: the mirror pair
def test_start_puts_mirror_images_at_the_range_guess_across_the_array_axis() -> None:
    tr = _tracker()
    h = math.radians(-20.0)  # 20 deg toward the bow from broadside; array at (10, 5) heading north-east
    tr.start(0.0, h, 10.0, 5.0, math.radians(45.0))
    a, b = tr.hypotheses
    assert (a.side, b.side) == (1, -1)
    for hyp in (a, b):
        assert math.hypot(hyp.x[0] - 10.0, hyp.x[1] - 5.0) == pytest.approx(CFG.initial_range_m)
        geo = geometry(hyp.x[0], hyp.x[1], 10.0, 5.0, math.radians(45.0))
        assert geo.h == pytest.approx(h, abs=1e-12)  # both explain the bearing
        assert geo.s == hyp.side
        # covariance: initial_range_std along the line of sight, initial_cross_std across
        ln, le = geo.l_n, geo.l_e
        P = hyp.P
        radial = ln * (P[0][0] * ln + P[0][1] * le) + le * (P[1][0] * ln + P[1][1] * le)
        cross = le * (P[0][0] * le - P[0][1] * ln) - ln * (P[1][0] * le - P[1][1] * ln)
        assert radial == pytest.approx(CFG.initial_range_std_m**2)
        assert cross == pytest.approx(CFG.initial_cross_std_m**2)


# ------------------------------------------------------------------ likelihood ratio: cap, resolution, reversal
def _ready(tr: MirrorTracker, ll_a: float, ll_b: float) -> tuple[Hypothesis, Hypothesis]:
    tr.hypotheses = [Hypothesis(1, [0.0, 100.0], [[4.0, 0.0], [0.0, 4.0]], ll_a, CFG.min_updates_to_resolve),
                     Hypothesis(-1, [0.0, -100.0], [[4.0, 0.0], [0.0, 4.0]], ll_b, CFG.min_updates_to_resolve)]
    tr.turn_span_rad = CFG.resolve_min_turn_rad
    return tr.hypotheses[0], tr.hypotheses[1]


def test_two_images_pulled_onto_one_place_resolve_as_converged() -> None:
    """Circling the source turns the array through every heading: both mirror hypotheses end
    at the source, their likelihoods level (measured: claytor-lake with wire-level navigation,
    v2 unresolved for the whole mission and every teammate estimate dropped)."""
    tr = _tracker()
    a, b = _ready(tr, 10.0, 11.0)
    b.x = [1.0, 101.0]  # 1.4 m apart, std 2.8 m each: within one sigma
    assert tr.try_resolve_by_turns()
    assert (tr.resolved_side, tr.resolved_how) == (-1, "converged")  # the likelier one reported
    far = _tracker()
    a, b = _ready(far, 10.0, 11.0)
    b.x = [0.0, 106.0]  # 6 m apart: two places, still ambiguous on a level likelihood
    assert not far.try_resolve_by_turns() and far.resolved_side == 0
    wide = _tracker()
    a, b = _ready(wide, 10.0, 11.0)
    big = (CFG.converged_max_std_m**2 / 2.0) + 1.0  # std above converged_max_std_m
    a.P = b.P = [[big, 0.0], [0.0, big]]
    b.x = [1.0, 101.0]
    assert not wide.try_resolve_by_turns() and wide.resolved_side == 0


def test_the_cap_bounds_the_lead_and_a_reversal_needs_cap_plus_resolve_llr() -> None:
    tr = _tracker()
    a, b = _ready(tr, 1000.0, 0.0)
    assert tr.try_resolve_by_turns()
    assert b.log_likelihood == 1000.0 - CFG.llr_cap  # the loser is pulled up to the cap
    assert (tr.resolved_side, tr.resolved_how) == (1, "own_turns")
    # the mirror gains cap + resolve_llr - 1 nats: still short of a reversal
    b.log_likelihood = a.log_likelihood + CFG.resolve_llr - 1.0
    assert not tr.try_resolve_by_turns() and tr.resolved_side == 1
    b.log_likelihood = a.log_likelihood + CFG.resolve_llr + 1.0
    assert tr.try_resolve_by_turns()
    assert (tr.resolved_side, tr.resolved_how) == (-1, "own_turns_reversal")
    assert tr.best() is b and tr.other() is a and tr.llr() == pytest.approx(CFG.resolve_llr + 1.0)


def test_no_resolution_without_a_turn_or_enough_updates_or_a_clear_ratio() -> None:
    tr = _tracker()
    _ready(tr, 30.0, 0.0)
    tr.turn_span_rad = CFG.resolve_min_turn_rad - 0.01  # the mirror images predict the same bearings
    assert not tr.try_resolve_by_turns() and tr.resolved_side == 0
    _a, b = _ready(tr, 30.0, 0.0)
    b.updates = CFG.min_updates_to_resolve - 1
    assert not tr.try_resolve_by_turns()
    _ready(tr, CFG.resolve_llr - 0.5, 0.0)
    assert not tr.try_resolve_by_turns()
    _ready(tr, 0.0, CFG.resolve_llr + 0.5)
    assert tr.try_resolve_by_turns() and tr.resolved_side == -1


# ------------------------------------------------------------------ fusion gate and resolution by a teammate
def test_the_gate_keeps_a_near_estimate_and_drops_a_far_one() -> None:
    tr = _resolved((0.0, 100.0), 1.0)
    near = TeammateEstimate(2, [0.0, 102.0], [[1.0, 0.0], [0.0, 1.0]], True)  # 2 m / sqrt(2 m^2) = 1.4 sigma
    far = TeammateEstimate(3, [0.0, 110.0], [[1.0, 0.0], [0.0, 1.0]], True)  # 7.1 sigma > 3
    out = tr.fuse([far, near])
    assert out.senders == (2,) and out.rejected == (3,)
    assert out.shift_m > 0.0 and tr.best().x[1] > 100.0  # type: ignore[union-attr]


def test_an_unresolved_tracker_fuses_nothing_until_a_teammate_resolves_its_side() -> None:
    tr = _resolved((0.0, 100.0), 25.0)
    tr.resolved_side = 0
    unresolved = TeammateEstimate(2, [1.0, 100.0], [[25.0, 0.0], [0.0, 25.0]], False)
    out = tr.fuse([unresolved])
    assert out.senders == () and out.rejected == (2,) and out.resolved_by is None and tr.resolved_side == 0
    # a resolved estimate 0.14 sigma from the starboard hypothesis and 28 sigma from the port one
    resolved = TeammateEstimate(3, [1.0, -100.0], [[25.0, 0.0], [0.0, 25.0]], True)
    out = tr.fuse([resolved])
    assert out.resolved_by == 3 and (tr.resolved_side, tr.resolved_how) == (-1, "teammate")
    assert out.senders == (3,)


@pytest.mark.parametrize(("rule", "shift_m"), [("paper", 4.0), ("information", 8.0 / 26.0), ("ci", 0.0)])
def test_issue_7_item_13_numbers(rule: str, shift_m: float) -> None:
    """Own P = 1 m^2, teammate P = 25 m^2, 8 m apart: inside the 3 sigma gate (8/sqrt(26) = 1.6).
    eq. 5 moves the estimate 4 m (4 own sigma); CI, which the own estimate dominates in every
    direction, keeps it; the information sum moves it 0.31 m (and would double count)."""
    tr = _resolved((0.0, 100.0), 1.0, replace(CFG, fusion=rule))
    out = tr.fuse([TeammateEstimate(2, [8.0, 100.0], [[25.0, 0.0], [0.0, 25.0]], True)])
    assert out.senders == (2,)
    assert out.shift_m == pytest.approx(shift_m, abs=1e-9)
    P = tr.best().P  # type: ignore[union-attr]
    if rule == "ci":
        assert P == [[1.0, 0.0], [0.0, 1.0]]
    elif rule == "paper":
        assert P == [[1.0, 0.0], [0.0, 1.0]]  # eq. 5 leaves P
    else:
        assert P[0][0] == pytest.approx(25.0 / 26.0)


def test_a_stamped_estimate_is_moved_to_now_by_its_velocity() -> None:
    tr = _resolved((0.0, 100.0), 4.0)
    tr.t_s = 50.0
    # sent 10 s ago at (0, 97) moving east at 0.3 m/s: now at (0, 100), on top of the own estimate
    est = TeammateEstimate(2, [0.0, 97.0, 0.0, 0.3], [[4.0, 0.0], [0.0, 4.0]], True, 40.0)
    out = tr.fuse([est])
    assert out.senders == (2,) and out.shift_m == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------------ adoption
def test_a_stale_own_estimate_adopts_a_resolved_teammate_estimate_the_gate_dropped() -> None:
    tr = _resolved((0.0, 100.0), 1.0)
    tr.last_update_t_s, tr.t_s = 0.0, CFG.stale_estimate_s + 1.0
    est = TeammateEstimate(2, [0.0, 150.0], [[4.0, 1.0], [1.0, 9.0]], True)  # 50 m off: gated out
    out = tr.fuse([est])
    assert out.senders == () and out.adopted_from == 2
    own = tr.best()
    assert own is not None and own.x == [0.0, 150.0] and own.P == [[8.0, 2.0], [2.0, 18.0]]
    assert tr.resolved_how == "teammate_reacquired" and tr.adoptions == 1


def _memory(tr: MirrorTracker, src: tuple[float, float], n: int) -> None:
    """n noise-free bearings of a source at ``src`` from an array moving north along east = 0."""
    tr.memory.clear()
    for k in range(n):
        q_n, psi = 5.0 * k, 0.0
        h = geometry(src[0], src[1], q_n, 0.0, psi).h
        tr.memory.append(StoredBearing(h, 1.0, q_n, 0.0, psi))


def test_a_teammate_estimate_that_explains_the_own_bearings_better_is_adopted() -> None:
    tr = _resolved((40.0, 100.0), 1.0)  # own estimate 40 m off along track: the bearings disagree
    tr.last_update_t_s = tr.t_s = 0.0
    _memory(tr, (0.0, 100.0), CFG.bearing_memory)
    wrong = TeammateEstimate(3, [-60.0, 100.0], [[4.0, 0.0], [0.0, 4.0]], True)
    right = TeammateEstimate(2, [0.0, 100.0], [[4.0, 0.0], [0.0, 4.0]], True)
    assert tr.memory_nll([0.0, 100.0]) < tr.memory_nll([40.0, 100.0]) - CFG.adopt_nll_margin
    out = tr.fuse([wrong, right])
    assert out.adopted_from == 2 and tr.best().x == [0.0, 100.0]  # type: ignore[union-attr]
    # with too few own bearings remembered nothing is adopted
    tr2 = _resolved((40.0, 100.0), 1.0)
    tr2.last_update_t_s = tr2.t_s = 0.0
    _memory(tr2, (0.0, 100.0), CFG.bearing_memory // 2 - 1)
    assert tr2.fuse([right]).adopted_from == 0 and tr2.best().x == [40.0, 100.0]  # type: ignore[union-attr]


# ------------------------------------------------------------------ track maintenance: inflation, restart
def test_gated_runs_inflate_then_restart_from_the_bearing_at_the_estimated_range() -> None:
    cfg = replace(CFG, restart_after_resets=1)
    tr = _resolved((0.0, 100.0), 4.0, cfg)  # array at the origin heading north: source at broadside
    z = 1.3  # 74.5 deg off broadside: 40 sigma off, and still gated after one inflation (26 > 10.8)
    reasons = [tr.update(float(k + 1), z, 1.0, 0.0, 0.0, 0.0) for k in range(2 * cfg.gate_reset_count)]
    assert reasons[:-1] == ["gate"] * (2 * cfg.gate_reset_count - 1) and reasons[-1] == "restart"
    assert tr.covariance_resets == 1 and tr.restarts == 1
    add = max(cfg.initial_cross_std_m, 0.25 * 100.0) ** 2
    assert add == 625.0  # what the one inflation added per axis
    for hyp in tr.hypotheses:  # restarted on the last bearing, at the old estimate's range
        assert math.hypot(hyp.x[0], hyp.x[1]) == pytest.approx(100.0, rel=1e-6)
        assert geometry(hyp.x[0], hyp.x[1], 0.0, 0.0, 0.0).h == pytest.approx(z, abs=1e-9)
    assert tr.resolved_side == 0 and tr.gated_in_a_row == cfg.gate_reset_count


def test_one_inflation_adds_the_documented_variance() -> None:
    tr = _resolved((0.0, 100.0), 4.0)
    for k in range(CFG.gate_reset_count):
        assert tr.update(float(k + 1), 1.3, 1.0, 0.0, 0.0, 0.0) == "gate"
    assert tr.covariance_resets == 1 and tr.restarts == 0
    assert tr.best().P[0][0] == pytest.approx(4.0 + 625.0)  # type: ignore[union-attr]


# ------------------------------------------------------------------ the constant-velocity state
def test_constant_velocity_start_hold_and_release() -> None:
    """A CV start holds the velocity at 0 (std ``cv_hold_velocity_std_mps``); it is released,
    with ``initial_velocity_std_mps``, once the side is resolved and the position std is
    below ``cv_release_pos_std_m``, and only then learns from the bearings."""
    cfg = replace(CFG, angular_variance_info=False, bearing_correlation_s=0.0)
    tr = _tracker(cfg, ConstantVelocitySource(1e-4))
    tr.start(0.0, 0.0, 0.0, 0.0, 0.0)
    for hyp in tr.hypotheses:
        assert len(hyp.x) == 4 and hyp.x[2:] == [0.0, 0.0] and not hyp.velocity_free
        assert hyp.P[2][2] == hyp.P[3][3] == cfg.cv_hold_velocity_std_mps**2 and hyp.P[0][2] == 0.0
    # one bearing with the 80 m range prior: held
    assert tr.update(1.0, geometry(0.0, 150.0, 1.0, 0.0, 0.0).h + 0.01, 1.0, 1.0, 0.0, 0.0) == "ok"
    for hyp in tr.hypotheses:
        assert hyp.x[2:] == [0.0, 0.0] and hyp.P[0][2] == hyp.P[1][3] == 0.0
    # a well-known position but the side unresolved: still held
    best = tr.best()
    assert best is not None
    best.x, best.P = [0.0, 150.0, 0.0, 0.0], [[4.0, 0.0, 0.0, 0.0], [0.0, 4.0, 0.0, 0.0],
                                              [0.0, 0.0, 0.01, 0.0], [0.0, 0.0, 0.0, 0.01]]
    assert tr.update(2.0, geometry(0.0, 150.0, 2.0, 0.0, 0.0).h + 0.02, 1.0, 2.0, 0.0, 0.0) == "ok"
    assert best.x[2:] == [0.0, 0.0] and not best.velocity_free
    # resolved: released with the release prior, and the next bearing moves the velocity
    tr.set_side(best.side, "given")
    assert tr.update(3.0, geometry(0.0, 150.0, 3.0, 0.0, 0.0).h + 0.02, 1.0, 3.0, 0.0, 0.0) == "ok"
    assert best.velocity_free and best.P[2][2] == cfg.initial_velocity_std_mps**2  # released after that update
    assert tr.update(4.0, geometry(0.0, 150.0, 4.0, 0.0, 0.0).h + 0.02, 1.0, 4.0, 0.0, 0.0) == "ok"
    assert best.x[2] != 0.0 and best.P[0][2] != 0.0
    # lost (std far beyond 3x the release std): held again
    tr._hold(best, best.x, [[1e4 if i == j else 0.0 for j in range(4)] for i in range(4)])
    assert not best.velocity_free and best.x[2:] == [0.0, 0.0]


def test_an_unresolved_teammate_estimate_is_fused_only_into_a_mature_own_estimate() -> None:
    est = TeammateEstimate(2, [1.0, 100.0], [[4.0, 0.0], [0.0, 4.0]], False)
    young = _resolved((0.0, 100.0), 0.5 * CFG.unresolved_fusion_max_std_m**2 + 1.0)  # std above the limit
    out = young.fuse([est])
    assert out.senders == () and out.rejected == (2,) and young.best().x == [0.0, 100.0]  # type: ignore[union-attr]
    mature = _resolved((0.0, 100.0), 0.5 * CFG.unresolved_fusion_max_std_m**2 - 1.0)
    assert mature.fuse([est]).senders == (2,)


# ------------------------------------------------------------------ model-error terms
def test_correlated_bearings_count_for_less() -> None:
    """``bearing_correlation_s`` tau: a bearing dt after the previous one is inflated by
    (1 + a)/(1 - a), a = exp(-dt/tau); 1 for white bearings or after a long gap."""
    tr = _resolved((0.0, 100.0), 4.0, replace(CFG, bearing_correlation_s=3.0))
    tr.last_bearing_t_s = 10.0
    a = math.exp(-1.0 / 3.0)
    assert tr._correlation_scale(11.0) == pytest.approx((1 + a) / (1 - a))  # 6.05 at 1 Hz
    assert tr._correlation_scale(111.0) == pytest.approx(1.0, abs=1e-12)
    white = _resolved((0.0, 100.0), 4.0, replace(CFG, bearing_correlation_s=0.0))
    white.last_bearing_t_s = 10.0
    assert white._correlation_scale(11.0) == 1.0


def test_the_growth_of_the_own_navigation_variance_widens_the_source() -> None:
    tr = _resolved((0.0, 100.0), 4.0)
    h = geometry(0.0, 100.0, 0.0, 0.0, 0.0).h
    tr.update(1.0, h, 1.0, 0.0, 0.0, 0.0, nav_std_m=3.0)  # the first report only sets the reference
    P1 = tr.best().P  # type: ignore[union-attr]
    probe = _resolved((0.0, 100.0), 4.0)
    probe.update(1.0, h, 1.0, 0.0, 0.0, 0.0)
    assert P1 == probe.best().P  # type: ignore[union-attr]
    # 3 m -> 5 m: 16 m^2 more on each axis before the next bearing's update
    tr2 = _resolved((0.0, 100.0), 4.0)
    tr2.nav_var_m2 = 9.0
    tr2._add_nav_variance(5.0)
    assert tr2.best().P == [[20.0, 0.0], [0.0, 20.0]]  # type: ignore[union-attr]
    tr2._add_nav_variance(1.0)  # a GPS fix: nothing is taken away
    assert tr2.best().P == [[20.0, 0.0], [0.0, 20.0]] and tr2.nav_var_m2 == 1.0  # type: ignore[union-attr]
    off = _resolved((0.0, 100.0), 4.0, replace(CFG, nav_uncertainty=False))
    off.nav_var_m2 = 9.0
    off._add_nav_variance(5.0)
    assert off.best().P == [[4.0, 0.0], [0.0, 4.0]]  # type: ignore[union-attr]


def test_drop_forgets_the_track_and_the_next_bearing_starts_afresh() -> None:
    tr = _resolved((0.0, 100.0), 4.0)
    tr.memory.append(StoredBearing(0.1, 1.0, 0.0, 0.0, 0.0))
    tr.drop()
    assert not tr.started and tr.resolved_side == 0 and not tr.memory and tr.last_bearing_t_s is None
    tr.start(5.0, 0.2, 0.0, 0.0, 0.0)
    assert tr.started and len(tr.hypotheses) == 2 and tr.last_bearing_t_s == 5.0
