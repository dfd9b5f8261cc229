"""The navigation filter on the bus (``vehicle/navigation/navigator.py``): dead reckoning,
GPS and range updates placed at their time, the chi-square gates, and bad input counted by
reason, never raised (hypothesis fuzz)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from sim_backend.clock import SimClock
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.comms.state_packet import FLAG_AT_SURFACE, FLAG_TOPSIDE
from vehicle.config.vehicle_config import NavigationConfig
from vehicle.geo import to_latlon
from vehicle.navigation.navigator import Navigator

DATUM = (37.0622, -80.6190)
C = 1480.0


class Rig:
    """A navigator on its own bus, driven by hand: compass and speed every 0.5 s."""

    def __init__(self, cfg: NavigationConfig | None = None, heading: float = 0.0, speed: float = 1.0) -> None:
        self.clock = SimClock(1.2e9)
        self.bus = Bus("v1", self.clock)
        self.nav = Navigator(self.bus, cfg or NavigationConfig(), DATUM, 1, (1, 2, 9), C)
        self.heading, self.speed = heading, speed

    def fix(self, t: float, n: float, e: float, hdop: float = 1.0) -> None:
        lat, lon = to_latlon(n, e, *DATUM)
        self.nav.on_gps(T.GpsFix(t, lat, lon, hdop, True))

    def run_to(self, t_end: float) -> None:
        t = self.clock.now_s()
        while t < t_end - 1e-9:
            t = round(t + 0.5, 9)
            self.clock.set(t)
            self.bus.publish(T.COMPASS, T.CompassReading(t, self.heading))
            self.bus.publish(T.SPEED, T.SpeedReading(t, self.speed))
            self.nav.step()

    def state(self) -> T.NavState:
        nav = self.bus.latest(T.NAV)
        assert nav is not None
        return nav


def _range(t_rx: float, sender: int, owtt: float, sn: float, se: float, std: float = 1.5,
           flags: int = FLAG_TOPSIDE | FLAG_AT_SURFACE, tx: float | None = None) -> T.Range:
    return T.Range(t_rx, sender, owtt * C, 0.1, "owtt", owtt, t_rx - owtt if tx is None else tx, sn, se, std, flags)


def test_dead_reckoning_follows_heading_and_speed_and_the_uncertainty_grows() -> None:
    rig = Rig(heading=math.radians(30.0), speed=1.2)
    rig.fix(0.0, 10.0, 20.0)
    rig.run_to(100.0)
    nav = rig.state()
    assert nav.north_m == pytest.approx(10.0 + 120.0 * math.cos(math.radians(30.0)), abs=1e-6)
    assert nav.east_m == pytest.approx(20.0 + 120.0 * math.sin(math.radians(30.0)), abs=1e-6)
    cfg = NavigationConfig()
    # the current's prior alone: std cfg.current_prior_std * t along each axis, at least
    assert nav.pos_std_m > cfg.current_prior_std_mps * 100.0
    var_n, cov, var_e = nav.pos_cov_m2
    assert nav.pos_std_m**2 == pytest.approx(0.5 * (var_n + var_e) + math.hypot(0.5 * (var_n - var_e), cov))
    assert nav.source == "dr" and nav.current_std_mps == pytest.approx(cfg.current_prior_std_mps, rel=0.01)


def test_gps_fixes_on_a_straight_run_learn_the_current() -> None:
    rig = Rig(heading=0.0, speed=1.0)
    cur = (0.1, -0.2)
    for k in range(121):
        t = float(k)
        rig.run_to(t)
        rig.fix(t, t * (1.0 + cur[0]), t * cur[1])  # truth: water speed 1 m/s north plus the current
    nav = rig.state()
    assert nav.current_north_mps == pytest.approx(cur[0], abs=0.01)
    assert nav.current_east_mps == pytest.approx(cur[1], abs=0.01)
    assert nav.source == "gps" and nav.current_std_mps < 0.05


def test_a_range_applied_late_equals_one_applied_when_it_arrived() -> None:
    """The range measured at t_rx but handled 3.5 s later (the packet's airtime) is placed at
    t_rx through the own dead reckoning: the same correction, to centimetres."""
    cfg = replace(NavigationConfig(), speed_std_mps=1e-4, heading_std_rad=1e-5, current_change_mps_per_h=1e-4)
    sender = (300.0, 50.0)
    out = []
    for delay in (0.0, 3.5):
        rig = Rig(cfg, heading=math.radians(80.0), speed=1.0)
        rig.fix(0.0, 0.0, 0.0)
        rig.run_to(20.0)
        truth = rig.state()
        true_range = math.hypot(truth.north_m + 6.0 - sender[0], truth.east_m - 4.0 - sender[1])
        rig.run_to(20.0 + delay)
        rig.nav.on_range(_range(20.0, 9, true_range / C, *sender))
        rig.run_to(30.0)
        out.append(rig.state())
    assert out[0].north_m == pytest.approx(out[1].north_m, abs=0.02)
    assert out[0].east_m == pytest.approx(out[1].east_m, abs=0.02)
    assert out[0].pos_std_m == pytest.approx(out[1].pos_std_m, rel=1e-3)


def _gate_rig() -> tuple[Rig, float]:
    rig = Rig(heading=0.0, speed=0.0)
    rig.fix(0.0, 0.0, 0.0)
    rig.run_to(10.0)
    return rig, rig.nav.range_gate


@pytest.mark.parametrize(("factor", "used"), [(0.95, True), (1.05, False)])
def test_range_gate_is_the_chi_square_quantile(factor: float, used: bool) -> None:
    rig, gate = _gate_rig()
    assert gate == pytest.approx(chi2.ppf(0.999, 1))
    ekf = rig.nav.ekf
    assert ekf is not None
    sender = (400.0, 0.0)
    pred = math.hypot(ekf.x[0] - sender[0], ekf.x[1] - sender[1])
    # innovation variance of this range, from the filter's own P (position along the LOS)
    u = np.array([ekf.x[0] - sender[0], ekf.x[1] - sender[1]]) / pred
    s = float(u @ ekf.P[:2, :2] @ u) + C**2 * rig.nav.timing_var_s2 + 1.5**2
    s += (pred / ekf.x[4]) ** 2 * ekf.P[4, 4]  # the sound speed's share (d range / d c = -range / c)
    nu = factor * math.sqrt(gate * s)
    rig.nav.on_range(_range(10.0, 9, (pred + nu) / C, *sender, tx=10.0 - pred / C))
    assert (rig.nav.counters["range_used_topside"] == 1) is used
    assert (rig.nav.counters["range_gated"] == 1) is not used


def test_a_gps_jump_is_gated_and_a_lasting_one_resets_the_position() -> None:
    rig = Rig(heading=0.0, speed=0.0)
    rig.fix(0.0, 0.0, 0.0)
    for k in range(1, 10):
        rig.run_to(float(k))
        rig.fix(float(k), 0.0, 0.0)
    rig.run_to(10.0)
    rig.fix(10.0, 500.0, 0.0)  # one wild fix
    assert rig.nav.counters["gps_gated"] == 1 and abs(rig.state().north_m) < 1.0
    rig.fix(10.0, 0.0, 0.0)
    for k in range(11, 11 + rig.nav.cfg.gps_reset_after):  # the GPS moved for good (a datum change...)
        rig.run_to(float(k))
        rig.fix(float(k), 200.0, 0.0)
    rig.run_to(20.0)
    assert rig.nav.counters["gps_reset"] == 1
    assert rig.state().north_m == pytest.approx(200.0, abs=3.0)


def test_bad_input_is_counted_by_reason() -> None:
    rig = Rig()
    rig.nav.on_range(_range(0.0, 9, 0.2, 100.0, 0.0))  # before any fix
    rig.fix(0.0, 0.0, 0.0)
    rig.run_to(5.0)
    nav = rig.nav
    lat, lon = to_latlon(0.0, 0.0, *DATUM)
    nav.on_gps(T.GpsFix(5.0, math.nan, lon, 1.0, True))
    nav.on_gps(T.GpsFix(5.0, 95.0, lon, 1.0, True))
    nav.on_gps(T.GpsFix(5.0, lat, lon, 1.0, False))
    nav.on_gps(T.GpsFix(5.0, lat, lon, 0.0, True))
    nav.on_gps(T.GpsFix(5.0, lat, lon, 99.0, True))
    nav.on_gps(T.GpsFix(-1000.0, lat, lon, 1.0, True))
    bad_ranges = [
        _range(5.0, 9, math.nan, 100.0, 0.0),
        _range(5.0, 9, 0.1, math.inf, 0.0),
        _range(5.0, 9, 0.1, 100.0, 0.0, std=math.nan),
        _range(5.0, 1, 0.1, 100.0, 0.0),  # own id
        _range(5.0, 7, 0.1, 100.0, 0.0),  # not in the team
        _range(5.0, 9, -0.1, 100.0, 0.0),
        _range(5.0, 9, 100.0, 100.0, 0.0),  # 148 km
        _range(5.0, 9, 0.1, 100.0, 0.0, std=0.0),
        _range(5.0, 9, 0.1, 100.0, 0.0, std=1e4),
        _range(5.0, 9, 0.1, 1e7, 0.0),  # a teammate reporting an absurd position
        _range(-500.0, 9, 0.1, 100.0, 0.0),  # older than the history
        _range(5.0, 9, 0.1, 100.0, 0.0, tx=math.nan),  # the modem's clock was not set
        _range(5.0, 9, 0.5 / C, nav.ekf.x[0] if nav.ekf else 0.0, nav.ekf.x[1] if nav.ekf else 0.0),
        T.Range(5.0, 9, 100.0, 1.0, "twoway"),
    ]
    for r in bad_ranges:
        nav.on_range(r)
    rig.bus.publish(T.COMPASS, T.CompassReading(5.5, math.nan))
    rig.clock.set(5.5)
    nav.step()
    c = nav.counters
    assert {k: c[k] for k in c if k not in ("initialized", "gps_used")} == {
        "range_no_fix": 1, "gps_bad_value": 2, "gps_not_valid": 1, "gps_hdop": 2, "gps_stale": 1,
        "range_bad_value": 3, "range_self": 1, "range_unknown_sender": 1, "range_absurd": 2,
        "range_sender_uncertain": 2, "range_sender_position": 1, "range_stale": 1, "range_time_unknown": 1,
        "range_geometry": 1, "range_method": 1, "dr_bad_value": 1}
    rejected = rig.bus.drain(T.REJECTED)
    assert len(rejected) == sum(c.values()) - c["initialized"] - c["gps_used"] - c["dr_bad_value"] - c["gps_not_valid"]
    assert all(r.reason.startswith("nav_") and math.isfinite(r.value) for r in rejected)
    assert nav.ekf is not None and nav.ekf.finite()


def test_submerged_teammate_ranges_use_split_ci_and_surfaced_ones_a_plain_update() -> None:
    weights = {}
    for flags in (0, FLAG_AT_SURFACE):
        rig = Rig(heading=0.0, speed=0.0)
        rig.fix(0.0, 0.0, 0.0)
        rig.run_to(60.0)
        before = rig.state().pos_std_m
        ekf = rig.nav.ekf
        assert ekf is not None
        rig.nav.on_range(_range(60.0, 2, math.hypot(ekf.x[0] - 100.0, ekf.x[1]) / C, 100.0, 0.0, std=5.0,
                                flags=flags))
        rig.run_to(60.5)
        weights[flags] = (before, rig.state().pos_std_m)
        assert rig.nav.counters["range_used_teammate" if flags == 0 else "range_used_surfaced"] == 1
    # the conservative update gains less than the plain one
    assert weights[0][1] > weights[FLAG_AT_SURFACE][1]


finite = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(
    st.builds(T.GpsFix, finite, st.floats(-100.0, 100.0) | finite, finite, finite, st.booleans()),
    st.builds(T.Range, finite, st.integers(-5, 40), finite, finite, st.sampled_from(["owtt", "twoway", ""]),
              finite, finite, finite, finite, finite, st.integers(0, 255)),
    st.builds(T.CompassReading, finite, finite),
    st.builds(T.SpeedReading, finite, finite),
), max_size=25))
def test_any_input_is_counted_never_raised(msgs: list[object]) -> None:
    rig = Rig()
    rig.fix(0.0, 0.0, 0.0)
    rig.run_to(2.0)
    for i, m in enumerate(msgs):
        if isinstance(m, T.GpsFix):
            rig.nav.on_gps(m)
        elif isinstance(m, T.Range):
            rig.nav.on_range(m)
        elif isinstance(m, T.CompassReading):
            rig.bus.publish(T.COMPASS, m)
        elif isinstance(m, T.SpeedReading):
            rig.bus.publish(T.SPEED, m)
        rig.clock.set(2.0 + 0.5 * (i + 1))
        rig.nav.step()
    ekf = rig.nav.ekf
    assert ekf is not None and ekf.finite()
    nav = rig.state()
    assert all(math.isfinite(v) for v in (nav.north_m, nav.east_m, nav.pos_std_m, *nav.pos_cov_m2))


def test_only_a_resurfacing_moves_the_navigation_frame() -> None:
    """take_correction reports the drift a resurfacing corrects (fixes after a dive), not the
    small corrections of continuous fixes (GPS noise)."""
    rig = Rig(heading=0.0, speed=1.0)
    for k in range(31):  # at the surface: the fixes say 0.3 m east of the dead reckoning, every second
        rig.run_to(float(k))
        rig.fix(float(k), float(k), 0.3 * (k % 2))
    assert rig.nav.take_correction() == (0.0, 0.0)
    rig.run_to(200.0)  # a dive, in a current the filter does not know: 20 m of drift to the east
    before = rig.state()
    for k in range(200, 211):
        rig.run_to(float(k))
        rig.fix(float(k), float(k), 20.0)
    dn, de = rig.nav.take_correction()
    after = rig.state()
    assert de == pytest.approx(after.east_m - (before.east_m + 10.0 * after.current_east_mps), abs=2.0)
    assert 15.0 < de < 25.0 and abs(dn) < 3.0
    for k in range(250, 260):  # later fixes of the same surfacing are past the window
        rig.run_to(float(k))
        rig.fix(float(k), float(k), 20.0)
    assert math.hypot(*rig.nav.take_correction()) < 1e-9


def test_the_tracker_moves_with_the_frame() -> None:
    from vehicle.config.vehicle_config import VehicleConfig
    from vehicle.estimation.tracker import MirrorTracker

    cfg = VehicleConfig()
    tr = MirrorTracker(cfg.tracker, cfg.array.noise_model(), cfg.array.max_abs_bearing_rad)
    tr.start(0.0, 0.2, 10.0, 20.0, 0.5)
    tr.update(1.0, 0.21, 0.1, 10.5, 20.2, 0.5)
    before = [list(h.x) for h in tr.hypotheses]
    memory = [(b.q_n, b.q_e) for b in tr.memory]
    tr.shift_frame(3.0, -4.0)
    assert [h.x for h in tr.hypotheses] == [[x[0] + 3.0, x[1] - 4.0] for x in before]
    assert [(b.q_n, b.q_e) for b in tr.memory] == [(n + 3.0, e - 4.0) for n, e in memory]
