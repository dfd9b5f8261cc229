"""Mission metrics, read from the run log alone (design.md, Tests: pass/fail read from the log).

Two ways in, one computation (:func:`metrics_of` over the records of :data:`METRIC_TOPICS`):
:func:`compute_metrics` reads a finished or torn log file (``cotrack metrics DIR``), and
:class:`LiveMetrics` takes the same records as the log writer writes them (``LogWriter.tap``), so
``cotrack sim`` scores a run without reading its log back. A metric that reads another topic adds
it to :data:`METRIC_TOPICS` (a test checks that every topic :func:`metrics_of` compares is there).

Windows: ``separation_rad`` and ``broadside_error_rad`` average over the last 20 % of the
mission, ``speed_range_mps`` is the range of the true speeds through the water there
(``commanded_speed_range_mps``: of the commands while tracking, whole mission);
``source_error_m`` and ``estimate_disagreement_m`` average over the last 50 %.
``separation_rad`` is the smallest angle between any two vehicles' lines of sight from
the true source (lines, so in [0, pi/2]: det U depends on sin^2 of it, math.md 3.2).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend import control_metrics as cm
from sim_backend.nav_metrics import NAV_TOPICS, nav_metrics_of
from vehicle.comms.state_packet import PACKET_BYTES
from vehicle.log import LogReport, LogWriter, Record, read_log

METRIC_TOPICS = frozenset({"vehicle_truth", "source_truth", "source_estimate", "command", "fusion", "modem_tx",
                           "packet_rx", "mission", "control_mode"})
"""The topics :func:`metrics_of` reads; the others are passed over."""


def compute_metrics(log_path: Path, duration_s: float, standoff_m: float,
                    report: LogReport | None = None) -> dict[str, Any]:
    """The metrics of the run logged at ``log_path``; ``report`` gets what the reading skipped."""
    return metrics_of(read_log(log_path, report), duration_s, standoff_m)


Row = tuple[float, str, str, tuple[str, ...], tuple[Any, ...]]


class LiveMetrics:
    """The records of :data:`METRIC_TOPICS` and of ``nav_metrics.NAV_TOPICS`` kept as ``log``
    writes them (its values as logged), for :func:`metrics_of` and ``nav_metrics.nav_metrics_of``
    at the end of the run: the numbers :func:`compute_metrics` and ``compute_nav_metrics`` give
    for the log."""

    def __init__(self, log: LogWriter) -> None:
        self._rows: list[Row] = []
        self._nav_rows: list[Row] = []  # those of NAV_TOPICS that METRIC_TOPICS leaves out
        log.tap(METRIC_TOPICS, self._add)
        log.tap(NAV_TOPICS - METRIC_TOPICS, self._add_nav)

    def _add(self, t_s: float, node: str, topic: str, names: tuple[str, ...], values: tuple[Any, ...]) -> None:
        self._rows.append((t_s, node, topic, names, values))

    def _add_nav(self, t_s: float, node: str, topic: str, names: tuple[str, ...], values: tuple[Any, ...]) -> None:
        self._nav_rows.append((t_s, node, topic, names, values))

    def records(self) -> Iterator[Record]:
        for t_s, node, topic, names, values in self._rows:
            yield Record(t_s, node, topic, dict(zip(names, values)))

    def nav_records(self) -> Iterator[Record]:
        """The records of ``NAV_TOPICS``, each topic's in the order written (the navigation
        metrics read no order across topics)."""
        for rows in (self._rows, self._nav_rows):
            for t_s, node, topic, names, values in rows:
                if topic in NAV_TOPICS:
                    yield Record(t_s, node, topic, dict(zip(names, values)))

    def metrics(self, duration_s: float, standoff_m: float) -> dict[str, Any]:
        return metrics_of(self.records(), duration_s, standoff_m)

    def navigation(self, current_mps: tuple[float, float]) -> dict[int, dict[str, Any]]:
        """``nav_metrics.compute_nav_metrics`` of the run, from the records kept."""
        return nav_metrics_of(self.nav_records(), current_mps)


def metrics_of(records: Iterable[Record], duration_s: float, standoff_m: float) -> dict[str, Any]:
    """The metrics of a run from its log records (those of other topics are passed over)."""
    truth_t: dict[int, list[float]] = defaultdict(list)
    truth_xy: dict[int, list[tuple[float, float, float]]] = defaultdict(list)
    truth_speed: dict[int, list[float]] = defaultdict(list)
    src_t: list[float] = []
    src_xy: list[tuple[float, float]] = []
    src_v: list[tuple[float, float]] = []
    switches: dict[int, float] = {}
    est: dict[int, list[tuple[float, float, float]]] = defaultdict(list)
    speeds: dict[int, list[float]] = defaultdict(list)
    fusion: dict[int, int] = defaultdict(int)
    sent_by: dict[int, int] = defaultdict(int)
    received_by: dict[tuple[int, int], int] = defaultdict(int)  # (receiver, sender)
    wire_bytes = 0
    phases: dict[int, list[tuple[float, str]]] = defaultdict(list)
    for rec in records:
        if rec.topic not in METRIC_TOPICS:
            continue
        d = rec.data
        if rec.node == "world":
            if rec.topic == "vehicle_truth":
                vid = d["vehicle_id"]
                truth_t[vid].append(rec.t_s)
                truth_xy[vid].append((d["north_m"], d["east_m"], d["heading_rad"]))
                truth_speed[vid].append(d["speed_mps"])
            elif rec.topic == "source_truth":
                src_t.append(rec.t_s)
                src_xy.append((d["north_m"], d["east_m"]))
                src_v.append((d["velocity_north_mps"], d["velocity_east_mps"]))
            continue
        vid = int(rec.node[1:])
        if rec.topic == "source_estimate":
            est[vid].append((rec.t_s, d["north_m"], d["east_m"]))
        elif rec.topic == "command" and d["mode"] == "track":
            speeds[vid].append(d["speed_mps"])
        elif rec.topic == "fusion" and d["senders"]:
            fusion[vid] += 1
        elif rec.topic == "modem_tx":
            sent_by[vid] += 1
            wire_bytes = max(wire_bytes, len(d["payload_hex"]) // 2)
        elif rec.topic == "packet_rx" and d["accepted"]:
            received_by[(vid, d["sender"])] += 1
        elif rec.topic == "mission":
            phases[vid].append((rec.t_s, d["phase"]))
        elif rec.topic == "control_mode" and d["mode"] == "formation" and vid not in switches:
            switches[vid] = rec.t_s
    ids = sorted(truth_t)
    # packets between the AUVs (a topside node's are its own business: it has no truth record)
    sent = sum(sent_by[v] for v in ids)
    received = sum(n for (rx, tx), n in received_by.items() if rx in truth_t and tx in truth_t)
    st = np.asarray(src_t)
    sxy = np.asarray(src_xy) if src_xy else np.zeros((0, 2))
    t_sep = 0.8 * duration_s
    t_est = 0.5 * duration_s

    # lines of sight from the true source, on the truth time grid
    los, broadside, min_range = {}, {}, math.inf
    for vid in ids:
        t = np.asarray(truth_t[vid])
        q = np.asarray(truth_xy[vid])
        sn = np.interp(t, st, sxy[:, 0]) if len(st) else np.zeros_like(t)
        se = np.interp(t, st, sxy[:, 1]) if len(st) else np.zeros_like(t)
        dn, de = q[:, 0] - sn, q[:, 1] - se
        rng = np.hypot(dn, de)
        if len(rng):
            min_range = min(min_range, float(rng.min()))
        los[vid] = (t, np.arctan2(de, dn))
        # true ambiguous bearing h = |wrap(beta - psi)| - pi/2, beta from vehicle to source
        beta = np.arctan2(-de, -dn)
        gamma = np.angle(np.exp(1j * (beta - q[:, 2])))
        h = np.abs(gamma) - 0.5 * np.pi
        mask = t >= t_sep
        broadside[vid] = float(np.mean(np.abs(h[mask]))) if mask.any() else math.nan

    separation = math.nan
    if len(ids) >= 2:
        t0 = los[ids[0]][0]
        mask = t0 >= t_sep
        smallest = np.full(int(mask.sum()), np.pi)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                ta, pa = los[a]
                tb, pb = los[b]
                pbi = np.interp(ta[mask], tb, np.unwrap(pb))
                dphi = np.abs(np.angle(np.exp(1j * (pa[mask] - pbi))))
                smallest = np.minimum(smallest, np.minimum(dphi, np.pi - dphi))
        separation = float(np.mean(smallest)) if len(smallest) else math.nan

    source_error: dict[str, float] = {}
    est_late: dict[int, np.ndarray] = {}
    for vid in ids:
        e = np.asarray(est.get(vid, []))
        if len(e) == 0 or not len(st):
            source_error[str(vid)] = math.nan
            continue
        e = e[e[:, 0] >= t_est]
        if len(e) == 0:
            source_error[str(vid)] = math.nan
            continue
        sn = np.interp(e[:, 0], st, sxy[:, 0])
        se = np.interp(e[:, 0], st, sxy[:, 1])
        source_error[str(vid)] = float(np.mean(np.hypot(e[:, 1] - sn, e[:, 2] - se)))
        est_late[vid] = e

    disagreement = math.nan
    if len(est_late) >= 2:
        vals = []
        keys = sorted(est_late)
        for i, a in enumerate(keys):
            for b in keys[i + 1:]:
                ea, eb = est_late[a], est_late[b]
                bn = np.interp(ea[:, 0], eb[:, 0], eb[:, 1])
                be = np.interp(ea[:, 0], eb[:, 0], eb[:, 2])
                vals.append(float(np.mean(np.hypot(ea[:, 1] - bn, ea[:, 2] - be))))
        disagreement = float(np.mean(vals))

    all_speeds = [v for s in speeds.values() for v in s]
    tt = {v: np.asarray(truth_t[v]) for v in ids}
    txy = {v: np.asarray(truth_xy[v]) for v in ids}
    launch = min((t for v in ids for t, p in phases[v] if p == "transit"), default=0.0)
    sv = np.asarray(src_v) if src_v else np.zeros((0, 2))
    control = cm.formation(tt, txy, st, sv, min(switches.values()) if switches else None)
    # true speeds through the water over the last 20 % (the commanded ones are clamped to the
    # law's limits by construction, so they cannot show a speed problem)
    late_speeds = [v for vid in ids for t, v in zip(truth_t[vid], truth_speed[vid]) if t >= t_sep]
    first_track = {str(v): next((t for t, p in phases[v] if p == "track"), None) for v in ids}
    return {
        "vehicles": ids,
        "separation_rad": separation,
        "separation_deg": math.degrees(separation) if math.isfinite(separation) else math.nan,
        "broadside_error_rad": {str(v): broadside[v] for v in ids},
        "source_error_m": source_error,
        "estimate_disagreement_m": disagreement,
        "speed_range_mps": [min(late_speeds), max(late_speeds)] if late_speeds else [math.nan, math.nan],
        "commanded_speed_range_mps": [min(all_speeds), max(all_speeds)] if all_speeds else [math.nan, math.nan],
        "min_standoff_m": min_range,
        "standoff_m": standoff_m,
        "packets_sent": sent,
        "packets_received": received,  # receptions: a broadcast packet can be received by every teammate
        "packet_delivery_ratio": received / (sent * (len(ids) - 1)) if sent and len(ids) > 1 else math.nan,
        "fusion_events": {str(v): fusion.get(v, 0) for v in ids},
        "packet_bytes": wire_bytes or PACKET_BYTES,  # on the wire: state packet + authentication tag
        "track_start_s": first_track,
        "min_vehicle_distance_m": cm.min_vehicle_distance(tt, txy, launch) if len(ids) > 1 else math.nan,
        "geometry_efficiency": cm.geometry_efficiency(los, t_sep),
        **control,
    }


def acceptance(m: dict[str, Any], min_separation_rad: float | None = None,
               target_separation_rad: float | None = math.pi / 2, tol_rad: float = 0.3) -> list[str]:
    """The core issue's acceptance as a list of failures (empty: pass)."""
    fails = []
    sep = m["separation_rad"]
    if target_separation_rad is not None and not abs(sep - target_separation_rad) <= tol_rad:
        fails.append(f"separation {sep:.3f} rad not within {target_separation_rad:.3f} +- {tol_rad}")
    if min_separation_rad is not None and not sep >= min_separation_rad:
        fails.append(f"separation {sep:.3f} rad below {min_separation_rad:.3f}")
    for v, b in m["broadside_error_rad"].items():
        if not b <= math.radians(15.0):
            fails.append(f"vehicle {v}: broadside error {math.degrees(b):.1f} deg > 15")
    for v, e in m["source_error_m"].items():
        if not e <= 10.0:
            fails.append(f"vehicle {v}: source error {e:.1f} m > 10")
    lo, hi = m["speed_range_mps"]
    if not (lo >= 0.8 - 1e-9 and hi <= 1.5 + 1e-9):
        fails.append(f"true speeds [{lo:.2f}, {hi:.2f}] outside [0.8, 1.5] m/s")
    if not m["min_standoff_m"] >= m["standoff_m"] - 5.0:
        fails.append(f"closest approach {m['min_standoff_m']:.1f} m inside standoff {m['standoff_m']} - 5 m")
    return fails


def core_acceptance(m: dict[str, Any], clearance_m: float = 10.0) -> list[tuple[str, str]]:
    """Issue 8's acceptance of one mission as (reason, message) pairs (empty: pass):
    geometry efficiency >= 0.9 for every N; separation pi/2 +- 0.3 rad for N = 2 and at least
    40 deg for N = 3; broadside <= 15 deg and source error <= 10 m for every vehicle; the
    vehicle clearance and the standoff - 5 m kept in truth; true speeds in [0.8, 1.5] m/s."""
    out: list[tuple[str, str]] = []
    n = len(m["vehicles"])
    eff = m.get("geometry_efficiency", math.nan)
    if n >= 2 and not eff >= 0.9:
        out.append(("geometry", f"geometry efficiency {eff:.3f} < 0.9"))
    sep = m["separation_rad"]
    if n == 2 and not abs(sep - math.pi / 2) <= 0.3:
        out.append(("separation", f"separation {math.degrees(sep):.1f} deg not within 90 +- 17.2"))
    if n == 3 and not sep >= math.radians(40.0):
        out.append(("separation", f"separation {math.degrees(sep):.1f} deg below 40"))
    worst_b = max(m["broadside_error_rad"].values(), default=math.nan)
    if not worst_b <= math.radians(15.0):
        out.append(("broadside", f"broadside error {math.degrees(worst_b):.1f} deg > 15"))
    worst_e = max((e if e is not None and math.isfinite(e) else math.inf for e in m["source_error_m"].values()),
                  default=math.inf)
    if not worst_e <= 10.0:
        out.append(("source_error", f"source error {worst_e:.1f} m > 10"))
    dmin = m.get("min_vehicle_distance_m", math.nan)
    if n >= 2 and not dmin >= clearance_m:
        out.append(("clearance", f"vehicles {dmin:.1f} m apart < {clearance_m:g} m"))
    if not m["min_standoff_m"] >= m["standoff_m"] - 5.0:
        out.append(("standoff", f"closest approach {m['min_standoff_m']:.1f} m inside standoff - 5 m"))
    lo, hi = m["speed_range_mps"]
    if not (lo >= 0.8 - 1e-9 and hi <= 1.5 + 1e-9):
        out.append(("speed", f"true speeds [{lo:.2f}, {hi:.2f}] outside [0.8, 1.5] m/s"))
    return out
