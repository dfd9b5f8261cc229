"""TeamObserver (paper eq. 6, math.md 4.2): teammate copies propagated with the vehicle model,
replay of delayed packets with the stored commands, and the Luenberger correction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.config.vehicle_config import ObserverConfig
from vehicle.dynamics import Dynamics, State, step
from vehicle.observer import TeamObserver

DYN = Dynamics(speed_tau_s=3.0, yaw_tau_s=1.5, substep_s=0.2)
T = 1.0  # control period
SUB = 5  # substeps of 0.2 s per period


def _err(a: State, b: State) -> float:
    d = [a[i] - b[i] for i in range(5)]
    d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
    return max(abs(v) for v in d)


def _commands(seed: int, n: int) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(0.5, 1.8)), float(rng.uniform(-0.12, 0.12))) for _ in range(n)]


def _truth(state: State, cmds, current=(0.0, 0.0)) -> list[State]:
    """The "true" vehicle: dynamics.step in 0.2 s substeps; returns the state at every substep."""
    out = [state]
    for v, w in cmds:
        for _ in range(SUB):
            state = step(state, v, w, T / SUB, DYN, *current)
            out.append(state)
    return out


def _observer(gain: float = 1.0) -> TeamObserver:
    return TeamObserver(ObserverConfig(gain=gain, history_s=600.0), DYN)


def test_copy_propagation_matches_the_true_vehicle() -> None:
    x0: State = (12.0, -30.0, 3.0, 1.1, 0.05)  # heading near pi: the copy crosses the wrap
    cmds = _commands(1, 120)
    truth = _truth(x0, cmds)
    obs = _observer()
    obs.init_copy(7, x0, 0.0)
    for k, (v, w) in enumerate(cmds):
        obs.advance(7, v, w, k * T, T)
        assert _err(obs.copies[7].state, truth[(k + 1) * SUB]) < 1e-9
        assert obs.copies[7].t_s == pytest.approx((k + 1) * T)
    # the trajectory really turned and changed speed (the test is not trivial)
    assert np.ptp([s[3] for s in truth]) > 0.5
    psi = np.unwrap([s[2] for s in truth])
    assert np.ptp(psi) > 0.5 and psi.max() > math.pi  # turned, and across the wrap


def test_dynamics_step_has_exact_first_order_responses() -> None:
    """Independent of the substep: speed, yaw rate and heading are the closed-form responses."""
    s0: State = (0.0, 0.0, 0.2, 0.4, -0.05)
    v_c, w_c, t = 1.5, 0.08, 3.7
    s = s0
    for _ in range(37):
        s = step(s, v_c, w_c, 0.1, DYN)
    s1 = step(s0, v_c, w_c, t, DYN)
    v_exact = v_c + (0.4 - v_c) * math.exp(-t / 3.0)
    w_exact = w_c + (-0.05 - w_c) * math.exp(-t / 1.5)
    psi_exact = 0.2 + w_c * t + (-0.05 - w_c) * 1.5 * (1 - math.exp(-t / 1.5))
    for st in (s, s1):
        assert st[3] == pytest.approx(v_exact, abs=1e-12)
        assert st[4] == pytest.approx(w_exact, abs=1e-12)
        assert st[2] == pytest.approx(psi_exact, abs=1e-12)


@pytest.mark.parametrize("stamp", [20.0, 20.4, 37.0, 0.0])
def test_reset_replays_a_delayed_packet_to_the_true_present_state(stamp: float) -> None:
    x0: State = (0.0, 0.0, -0.4, 1.0, 0.0)
    cmds = _commands(2, 45)
    truth = _truth(x0, cmds)
    obs = _observer(gain=1.0)
    wrong: State = (25.0, -40.0, 1.9, 0.3, -0.1)  # the copy starts far off
    obs.init_copy(3, wrong, 0.0)
    for k, (v, w) in enumerate(cmds):
        obs.advance(3, v, w, k * T, T)
    now = len(cmds) * T
    assert _err(obs.copies[3].state, truth[-1]) > 1.0
    reported = truth[round(stamp / (T / SUB))]  # the packet: the true state at its stamp
    y = obs.replay(3, reported, stamp, now)
    assert _err(y, truth[-1]) < 1e-9
    out = obs.correct(3, reported, stamp, now)
    assert out == obs.copies[3].state
    assert _err(out, y) < 1e-12  # gain 1: reset to the replayed state
    assert obs.copies[3].last_packet_t_s == stamp and obs.copies[3].t_s == now
    assert obs.corrections == 1
    # after the reset the copy keeps following the truth exactly
    more = _commands(3, 10)
    truth2 = _truth(truth[-1], more)
    for k, (v, w) in enumerate(more):
        obs.advance(3, v, w, now + k * T, T)
    assert _err(obs.copies[3].state, truth2[-1]) < 1e-9


def test_replay_with_mismatched_commands_is_not_exact() -> None:
    """Sanity check of the test above: the replay really uses the stored commands."""
    x0: State = (0.0, 0.0, 0.0, 1.0, 0.0)
    cmds = _commands(4, 30)
    truth = _truth(x0, [(v + 0.2, -w) for v, w in cmds])  # the teammate did something else
    obs = _observer()
    obs.init_copy(1, x0, 0.0)
    for k, (v, w) in enumerate(cmds):
        obs.advance(1, v, w, k * T, T)
    y = obs.replay(1, truth[10 * SUB], 10.0, 30.0)
    assert _err(y, truth[-1]) > 0.5


@pytest.mark.parametrize(("old_psi", "rep_psi", "half_psi"), [
    (0.3, 0.5, 0.4),
    (math.pi - 0.1, -math.pi + 0.1, math.pi),  # across the wrap: the short way round
    (-math.pi + 0.05, math.pi - 0.25, -math.pi - 0.1),
])
def test_gain_one_half_moves_halfway(old_psi: float, rep_psi: float, half_psi: float) -> None:
    obs = _observer(gain=0.5)
    old: State = (10.0, 20.0, old_psi, 1.0, 0.02)
    obs.init_copy(2, old, 50.0)
    reported: State = (20.0, 0.0, rep_psi, 1.4, -0.04)
    out = obs.correct(2, reported, 50.0, 50.0)  # stamped now: nothing to replay
    assert _err(out, (15.0, 10.0, half_psi, 1.2, -0.01)) < 1e-12
    assert -math.pi < out[2] <= math.pi
    # a second identical packet halves the remaining error again (contraction, 0 < gain < 2)
    out2 = obs.correct(2, reported, 50.0, 50.0)
    assert _err(out2, reported) == pytest.approx(0.25 * _err(old, reported), rel=1e-9)


def test_gain_one_half_with_a_delayed_packet_moves_halfway_to_the_replayed_state() -> None:
    x0: State = (5.0, 5.0, 1.0, 1.2, 0.0)
    cmds = _commands(5, 20)
    truth = _truth(x0, cmds)
    obs = _observer(gain=0.5)
    off: State = (9.0, 1.0, 1.3, 1.0, 0.01)
    obs.init_copy(4, off, 0.0)
    for k, (v, w) in enumerate(cmds):
        obs.advance(4, v, w, k * T, T)
    copy = obs.copies[4].state
    out = obs.correct(4, truth[12 * SUB], 12.0, 20.0)
    dpsi = (copy[2] - truth[-1][2] + math.pi) % (2 * math.pi) - math.pi
    m = [0.5 * (copy[i] + truth[-1][i]) for i in range(5)]
    mid: State = (m[0], m[1], copy[2] - 0.5 * dpsi, m[3], m[4])
    assert _err(out, mid) < 1e-9


def test_copy_std_grows_with_the_age_of_its_packet_and_resets_on_one() -> None:
    cfg = ObserverConfig(copy_std_m=3.0, copy_std_growth_mps=0.2, copy_std_growth_max_mps=0.6,
                         unpredictable_growth_mps=0.0)  # the learnt rate alone
    obs = TeamObserver(cfg, DYN)
    x0: State = (0.0, 0.0, 0.5, 1.0, 0.0)
    obs.init_copy(2, x0, 0.0)
    assert obs.pos_std_m(2, 0.0) == pytest.approx(3.0)
    assert obs.pos_std_m(2, 30.0) == pytest.approx(3.0 + 0.2 * 30.0)
    truth = _truth(x0, [(1.0, 0.0)] * 40)
    for k in range(40):
        obs.advance(2, 1.0, 0.0, float(k), T)
    # a packet stamped at 38 s, received at 40 s, agreeing with the copy: the std starts again
    obs.correct(2, truth[38 * SUB], 38.0, 40.0)
    assert obs.pos_std_m(2, 40.0) == pytest.approx(3.0 + 0.2 * 2.0)
    assert obs.growth_mps(2) == pytest.approx(0.2)  # the copy was right: no faster drift learnt


def _straight_copy_for_20_s(cfg: ObserverConfig) -> TeamObserver:
    """An observer with teammate 2's copy from a packet at 0 s, run straight at 1 m/s for 20 s."""
    obs = TeamObserver(cfg, DYN)
    x0: State = (0.0, 0.0, 0.0, 1.0, 0.0)
    obs.init_copy(2, x0, 0.0)
    obs.correct(2, x0, 0.0, 0.0)
    for k in range(20):
        obs.advance(2, 1.0, 0.0, float(k), T)
    return obs


def test_a_mispredicted_teammate_gets_a_faster_bounded_std_growth() -> None:
    cfg = ObserverConfig(copy_std_m=3.0, copy_std_growth_mps=0.2, copy_std_growth_max_mps=0.6,
                         unpredictable_growth_mps=0.0)  # the learnt rate alone
    obs = _straight_copy_for_20_s(cfg)
    # the teammate really turned away: 20 s later it is 15 m off the copy
    copy = obs.copies[2].state
    off: State = (copy[0] - 9.0, copy[1] + 12.0, copy[2], copy[3], copy[4])
    obs.correct(2, off, 20.0, 20.0)
    rate = obs.growth_mps(2)
    assert rate == pytest.approx(0.8 * 0.2 + 0.2 * 15.0 / 20.0)  # a running mean of the drift rates
    t = 20
    for _ in range(20):  # large misses keep coming, a packet every 10 s: the rate saturates at the bound
        for k in range(t, t + 10):
            obs.advance(2, 1.0, 0.0, float(k), T)
        t += 10
        c = obs.copies[2].state
        obs.correct(2, (c[0] + 50.0, c[1], c[2], c[3], c[4]), float(t), float(t))
    assert obs.growth_mps(2) == pytest.approx(0.6)


def test_a_frame_jump_moves_every_copy() -> None:
    obs = _observer()
    obs.init_copy(2, (10.0, 20.0, 1.0, 1.0, 0.0), 0.0)
    obs.init_copy(3, (-5.0, 0.0, 2.0, 1.2, 0.01), 0.0)
    obs.shift_frame(4.0, -7.0)
    assert obs.copies[2].state == (14.0, 13.0, 1.0, 1.0, 0.0)
    assert obs.copies[3].state == (-1.0, -7.0, 2.0, 1.2, 0.01)


def test_the_filter_guards_an_unpredictable_teammate_copy_with_the_unpredictable_rate() -> None:
    """A teammate last heard in transit or search, or on a young track, may have turned onto its
    circle since (family seeds 5005-5087: copies 30-200 m off, all within 100 s of a first bearing)."""
    cfg = ObserverConfig(copy_std_m=3.0, copy_std_growth_mps=0.2, copy_std_growth_max_mps=0.6,
                         unpredictable_growth_mps=1.5, young_track_s=120.0)
    obs = TeamObserver(cfg, DYN)
    x0: State = (0.0, 0.0, 0.5, 1.0, 0.0)
    obs.init_copy(2, x0, 0.0)
    obs.correct(2, x0, 0.0, 0.0)  # a packet at 0 s: in transit (not tracking)
    obs.note_tracking(2, False, 0.0)
    assert obs.unpredictable(2, 10.0)
    assert obs.guard_std_m(2, 40.0) == pytest.approx(3.0 + 1.5 * 40.0)
    assert obs.guard_growth_mps(2, 40.0) == pytest.approx(1.5)
    assert obs.growth_mps(2) == pytest.approx(0.2)  # the learnt rate the laws plan with, unchanged
    assert obs.pos_std_m(2, 40.0) == pytest.approx(3.0 + 0.2 * 40.0)
    # a packet at 50 s says it tracks: unpredictable for young_track_s from that stamp, then the learnt rate
    for k in range(50):
        obs.advance(2, 1.0, 0.0, float(k), T)
    obs.correct(2, obs.copies[2].state, 50.0, 50.0)
    obs.note_tracking(2, True, 50.0)
    assert obs.guard_std_m(2, 60.0) == pytest.approx(3.0 + 1.5 * 10.0)
    assert obs.unpredictable(2, 169.0) and not obs.unpredictable(2, 170.0)
    obs.note_tracking(2, True, 160.0)  # a later packet of the same track does not restart it
    assert not obs.unpredictable(2, 171.0)
    assert obs.guard_std_m(2, 171.0) == pytest.approx(3.0 + 0.2 * 121.0)
    assert obs.guard_growth_mps(2, 171.0) == pytest.approx(0.2)
    # the track is lost (search again) and found again: unpredictable again from the new track's stamp
    obs.note_tracking(2, False, 200.0)
    assert obs.unpredictable(2, 201.0)
    obs.note_tracking(2, True, 300.0)
    assert obs.unpredictable(2, 419.0) and not obs.unpredictable(2, 421.0)


def test_the_unpredictable_rate_never_lowers_a_larger_learnt_std() -> None:
    cfg = ObserverConfig(copy_std_m=3.0, copy_std_growth_mps=0.2, copy_std_growth_max_mps=3.0,
                         unpredictable_growth_mps=0.5)
    obs = _straight_copy_for_20_s(cfg)
    c = obs.copies[2].state
    obs.correct(2, (c[0] + 60.0, c[1], c[2], c[3], c[4]), 20.0, 20.0)  # 60 m off after 20 s: learnt 0.76 m/s
    learnt = 0.8 * 0.2 + 0.2 * 60.0 / 20.0
    assert obs.guard_growth_mps(2, 30.0) == pytest.approx(learnt)
    assert obs.guard_std_m(2, 30.0) == pytest.approx(obs.pos_std_m(2, 30.0))
    assert obs.pos_std_m(2, 30.0) == pytest.approx(obs.copies[2].std_m + learnt * 10.0)
