"""Fault injection through the emulators (issue 10), in lockstep: for each fault, what must
happen, checked in the log. Faults are set on the emulators' typed ``faults`` objects (and
the world's GPS) at simulated times; the modems run at wire level, the array at signal level."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from missionkit import Mission, keep_state, kill, restart, scenario

from sim_backend.devices.hydrophone_array.signal import ArrayFaults


def _states(m: Mission, node: str, component: str) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    for r in m.records(node, "health"):
        if r.data["component"] == component and (not out or out[-1][1] != r.data["state"]):
            out.append((r.t_s, r.data["state"]))
    return out


def _accepted(m: Mission, node: str, sender: int) -> list[float]:
    return [r.t_s for r in m.records(node, "packet_rx") if r.data["accepted"] and r.data["sender"] == sender]


def _counters(m: Mission, node: str, component: str) -> dict[str, int]:
    last = [r for r in m.records(node, "health") if r.data["component"] == component][-1]
    return dict(last.data["counters"])


def _kept_tracking(m: Mission, node: str) -> bool:
    """Once tracking, the vehicle tracks until the mission's time limit (nothing else ends it)."""
    phases = [r.data for r in m.records(node, "mission")]
    k = next(i for i, d in enumerate(phases) if d["phase"] == "track")
    rest = phases[k:]
    return all(d["phase"] == "track" for d in rest[:-1]) and (
        rest[-1]["phase"] == "track" or rest[-1]["reason"] == "max_duration")


def _modem(m: Mission, vid: int):  # type: ignore[no-untyped-def]
    return m.sim.attachments["micromodem"].emulators[vid]


def test_a_modem_silent_for_120_s_goes_stale_recovers_and_the_team_carries_on(tmp_path: Path) -> None:
    m = Mission(scenario(duration_s=800), tmp_path, comms="modem")
    m.at(400, lambda: setattr(_modem(m, 1).faults, "silent", True))
    m.at(520, lambda: setattr(_modem(m, 1).faults, "silent", False))
    m.run()
    states = _states(m, "v1", "modem")
    stale = next(t for t, s in states if s == "stale")
    assert 420.0 <= stale <= 435.0  # nothing heard for stale_after_s = 30 s (the last $CAREV came before 400 s)
    assert any(s == "recover" for t, s in states if t > stale)
    back = next(t for t, s in states if s == "run" and t > 520.0)
    assert back <= 560.0  # speaks again: handshake, run (within the back-off)
    for node, sender in (("v2", 1), ("v1", 2)):
        rx = _accepted(m, node, sender)
        assert not [t for t in rx if 410.0 < t < 520.0]
        assert [t for t in rx if t > back], f"{node} hears {sender} again"
    for node in ("v1", "v2"):  # 120 s without packets: the observer carries on, nobody loiters or surfaces
        ev = [r.data for r in m.records(node, "failsafe") if r.data["name"] == "comms"]
        assert all(e["action"] == "log" for e in ev)
        assert _kept_tracking(m, node)


def test_array_dropout_and_garbage_are_counted_and_a_total_dropout_holds_course(tmp_path: Path) -> None:
    """The faults come while both vehicles hear the source. In seed 1 that is from about 1020 s: v2's
    first bearings put its estimate on the mirror side and it circles out of hearing until v1
    resolves the side (issue 8's mirror start; before the safety filter's not-closing tolerance
    stopped ratcheting, both heard it from about 400 s). The premise is checked first, so that a
    change in the paths reads as that, not as a fault-handling failure."""
    t0 = 1140.0
    m = Mission(scenario(duration_s=t0 + 280.0), tmp_path, comms="fast", fidelity="signal")

    def faults(**kw: float) -> None:
        for emu in m.sim.attachments["hydrophone_array"].values():
            emu.with_faults(stream=ArrayFaults(**kw))

    m.at(t0, lambda: faults(dropout_prob=0.15, garbage_prob=0.3))
    m.at(t0 + 120, lambda: faults(dropout_prob=1.0))
    m.at(t0 + 180, lambda: faults())
    m.run()
    for node in ("v1", "v2"):
        bearings = [r.t_s for r in m.records(node, "bearing")]
        before = [t for t in bearings if t0 - 60 < t < t0]
        assert len(before) > 20, f"premise: {node} hears the source before the faults"
        assert len([t for t in bearings if t0 + 10 < t < t0 + 120]) > 20, "bearings still come through the bad stream"
        assert not [t for t in bearings if t0 + 122 < t < t0 + 180]
        assert [t for t in bearings if t > t0 + 190], "and again after the dropout"
        c = _counters(m, node, "array")
        assert c["bad_datagrams"] > 50 and c["reasm_gaps"] > 10  # garbage counted, dropouts bridged
        states = _states(m, node, "array")
        assert any(s == "stale" and t0 + 120 < t < t0 + 130 for t, s in states)
        assert any(s == "run" and t >= t0 + 180 for t, s in states)
        stale = next(t for t, s in states if s == "stale" and t0 + 120 < t < t0 + 130)
        ev = [r for r in m.records(node, "failsafe") if r.data["name"] == "array_stale"]
        assert ev and ev[0].data["action"] == "hold_course" and stale + 30 <= ev[0].t_s <= stale + 31.5
        assert not ev[-1].data["active"] and ev[-1].t_s > t0 + 180


def test_gps_loss_dead_reckons_surfaces_for_a_fix_and_dives_when_it_returns(tmp_path: Path) -> None:
    """v1's GPS receiver (the twin, through the real GPS driver) has no fix from 100 s to 500 s.
    Dead reckoning alone (no ranges: a teammate's ranges hold the std down, and a plain update
    on a surfaced teammate's shrinks it; that is tests/sim/test_navigation.py): its std grows
    from 0.6 m by about 1 m per 50 s, past the 5 m limit at about 340 s, the surfacing
    there finds no fix, and the first fixes after the outage clear it."""
    sc = scenario(duration_s=700, failsafe={"nav_max_std_m": 5.0, "nav_recovered_std_m": 3.0},
                  navigation={"use_ranges": False})
    m = Mission(sc, tmp_path, nav="wire")
    gps = m.sim.attachments["gps_nmea"][1]

    def outage() -> None:
        gps.faults.dropout_rate_per_s, gps.faults.dropout_s = 1e9, 400.0  # starts at the next epoch

    m.at(100, outage)
    m.at(102, lambda: setattr(gps.faults, "dropout_rate_per_s", 0.0))  # and lasts its 400 s
    m.run()
    fixes = [r.t_s for r in m.records("v1", "gps") if r.data["valid"]]
    assert fixes and not [t for t in fixes if 102 < t < 500]
    nav = [(r.t_s, r.data) for r in m.records("v1", "nav")]
    assert all(d["source"] != "gps" for t, d in nav if 105 < t < 500)
    std = [d["pos_std_m"] for t, d in nav if 105 < t < 500]
    assert all(b >= a for a, b in itertools.pairwise(std)), "the position std only grows without GPS"
    ev = [r for r in m.records("v1", "failsafe") if r.data["name"] == "navigation"]
    assert ev[0].data["active"] and 100 < ev[0].t_s < 500
    surfaced = [r.data for r in m.records("v1", "command") if ev[0].t_s <= r.t_s < 500]
    assert surfaced and all(c["depth_m"] == 0.0 for c in surfaced)
    assert not ev[-1].data["active"] and 500 <= ev[-1].t_s <= 515  # the first fixes after the outage
    assert any(r.data["depth_m"] > 0.0 for r in m.records("v1", "command") if r.t_s > 520)
    assert not [r for r in m.records("v2", "failsafe") if r.data["name"] == "navigation"]


def test_an_unplugged_modem_is_reported_and_reconnects_when_plugged_back(tmp_path: Path) -> None:
    m = Mission(scenario(duration_s=700), tmp_path, comms="modem")
    net = m.sim.attachments["micromodem"]

    def unplug() -> None:
        net.host_ends[1].close()
        net.emulators[1].attach(None)

    def replug() -> None:
        host, _modem = net.replug(1, "sim://v1/modem")
        m.sim.devices.register_stream("v1/modem", host)

    m.at(300, unplug)
    m.at(360, replug)
    m.run()
    states = _states(m, "v1", "modem")
    assert any(s == "recover" and 300 <= t <= 300.2 for t, s in states)
    back = next(t for t, s in states if s == "run" and t > 360)
    assert back <= 395.0
    ev = [r for r in m.records("v1", "failsafe") if r.data["name"] == "device_lost:modem"]
    assert ev and ev[0].data["active"] and ev[0].t_s <= 307 and not ev[-1].data["active"]
    assert [t for t in _accepted(m, "v2", 1) if t > back]
    assert [t for t in _accepted(m, "v1", 2) if t > back]
    assert _counters(m, "v1", "modem")["recover"] >= 3  # it kept trying while unplugged


def test_garbage_bytes_after_every_modem_line_are_counted_and_packets_still_flow(tmp_path: Path) -> None:
    m = Mission(scenario(duration_s=600), tmp_path, comms="modem")
    for vid in (1, 2):
        _modem(m, vid).faults.garbage_every = 1
    m.run()
    for node, sender in (("v1", 2), ("v2", 1)):
        c = _counters(m, node, "modem")
        assert c["bad_lines"] > 50
        assert len(_accepted(m, node, sender)) >= 10  # of 15 sent: the 30 % channel loss, nothing more
        assert _kept_tracking(m, node)


def test_a_clock_step_leaves_mission_time_alone_and_the_modem_clock_is_reset(tmp_path: Path) -> None:
    """v1's system clock runs 3 s slow until t = 500 s, then steps to the right time (NTP, GPS).
    The mission clock never notices (one command every second, none skipped or doubled); the
    modem driver sees its modem's clock 3 s off and sets it again; packets stay accepted both
    ways, and the latency v1 measures on v2's packets jumps by the step."""
    m = Mission(scenario(duration_s=900), tmp_path, comms="modem")
    base = m.sim.clock

    class Stepped:
        def now_s(self) -> float:
            return base.now_s()

        def utc_s(self) -> float:
            return base.utc_s() - (3.0 if base.now_s() < 500.0 else 0.0)

    m.sim.buses[1].clock = Stepped()  # type: ignore[assignment]
    m.run()
    t = [r.t_s for r in m.records("v1", "command")]
    assert all(b - a == pytest.approx(1.0) for a, b in itertools.pairwise(t))  # nothing skipped or doubled
    assert _counters(m, "v1", "modem").get("clock_mismatch", 0) >= 1
    lat = [(r.t_s, r.data["latency_s"]) for r in m.records("v1", "packet_rx") if r.data["accepted"]]
    before = [x for t, x in lat if t < 500]
    after = [x for t, x in lat if t > 500]
    assert before and after and min(after) - max(before) == pytest.approx(3.0, abs=0.2)
    assert [x for x in _accepted(m, "v2", 1) if x > 520] and [x for x in _accepted(m, "v1", 2) if x > 520]
    assert _kept_tracking(m, "v1") and _kept_tracking(m, "v2")


def test_a_killed_process_restarts_and_resumes_the_mission(tmp_path: Path) -> None:
    m = Mission(scenario(duration_s=1200), tmp_path, comms="modem")
    state = tmp_path / "state-v1.json"
    keep_state(m, 1, state, period_s=20.0)  # the last save before the kill: 680 s
    notes: list[str] = []
    m.at(700, lambda: kill(m, 1))
    m.at(760, lambda: notes.append(restart(m, 1, state)))
    m.run()
    assert notes and notes[0].startswith("resumed")
    phases = [(r.t_s, r.data) for r in m.records("v1", "mission")]
    resumed = [(t, d) for t, d in phases if d["reason"] == "resumed"]
    assert resumed and resumed[0][0] == pytest.approx(760.0) and resumed[0][1]["phase"] == "track"
    assert all(d["phase"] == "track" or d["reason"] == "max_duration" for t, d in phases if t >= 760)  # no transit
    est = [(r.t_s, r.data) for r in m.records("v1", "source_estimate")]
    saved = [d for t, d in est if t <= 680.0][-1]  # the state the restart resumed from
    after = next(d for t, d in est if t >= 760)
    assert after["updates"] >= saved["updates"]  # the saved track resumed: not a fresh start from one bearing
    assert est[-1][1]["updates"] > saved["updates"]  # and the same track went on
    # within the teammates' disagreement: the first step after 60 s down fuses the teammate's estimate
    assert math.hypot(after["north_m"] - saved["north_m"], after["east_m"] - saved["east_m"]) < 15.0
    src = [r.data for r in m.records("world", "source_truth") if r.t_s > 1000]
    late = [d for t, d in est if t > 1000]
    err = [min(math.hypot(e["north_m"] - s["north_m"], e["east_m"] - s["east_m"]) for s in src[-5:]) for e in late]
    assert late and max(err) < 15.0
    mates = [r for r in m.records("v1", "teammate") if 760 <= r.t_s <= 762]
    assert mates and mates[0].data["vehicle_id"] == 2  # the observer's copy survived the restart
    assert [t for t in _accepted(m, "v2", 1) if t > 780] and [t for t in _accepted(m, "v1", 2) if t > 780]
