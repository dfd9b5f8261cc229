"""Navigation metrics, read from the run log alone: each vehicle's ``nav`` against its
``vehicle_truth`` (the truth interpolated at the navigation's times).

Per vehicle: ``rms_m`` (the whole mission from the first solution), ``final_m`` (the mean
over the last ``final_window_s``), ``max_m``; ``nees`` (mean over the mission of the
normalized position error e^T P^-1 e, 2 for a consistent filter) and ``within_3sigma``
(the fraction of time the error is inside the filter's own 3-sigma ellipse, e^T P^-1 e <= 9
in 2 dof holds 98.9 % of a Gaussian); the final current estimate and its error against
the scenario's true current, with the filter's current std; the final sound speed; the
number of surfacings for navigation (``mission`` records ``navigation_surface``), the
fraction of the mission spent at GPS depth (``surface_fraction``) and the navigation's
counters from its last ``health`` record.

Two ways in, one computation (:func:`nav_metrics_of` over the records of :data:`NAV_TOPICS`):
:func:`compute_nav_metrics` reads a log file (``cotrack metrics DIR``), and
``sim_backend.metrics.LiveMetrics`` keeps the same records as the log writer writes them, so
``cotrack sim`` gives the summary without reading its log back.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.world.world import GPS_MAX_DEPTH_M
from vehicle.log import Record, read_log

NAV_TOPICS = frozenset({"vehicle_truth", "nav", "health", "mission"})
"""The topics :func:`nav_metrics_of` reads; the others are passed over."""


def compute_nav_metrics(log_path: Path, current_mps: tuple[float, float] = (0.0, 0.0),
                        final_window_s: float = 60.0) -> dict[int, dict[str, Any]]:
    """The navigation metrics of the run logged at ``log_path`` (module docstring)."""
    return nav_metrics_of(read_log(log_path), current_mps, final_window_s)


def nav_metrics_of(records: Iterable[Record], current_mps: tuple[float, float] = (0.0, 0.0),
                   final_window_s: float = 60.0) -> dict[int, dict[str, Any]]:
    """The navigation metrics from a run's records (those of other topics are passed over)."""
    truth: dict[int, list[tuple[float, float, float]]] = defaultdict(list)
    surface: dict[int, list[bool]] = defaultdict(list)
    nav: dict[int, list[tuple[float, ...]]] = defaultdict(list)
    last_nav: dict[int, dict[str, Any]] = {}
    counters: dict[int, dict[str, int]] = {}
    surfacings: dict[int, int] = defaultdict(int)
    for rec in records:
        if rec.topic not in NAV_TOPICS:
            continue
        d = rec.data
        if rec.node == "world":
            if rec.topic == "vehicle_truth":
                truth[d["vehicle_id"]].append((rec.t_s, d["north_m"], d["east_m"]))
                surface[d["vehicle_id"]].append(d["depth_m"] <= GPS_MAX_DEPTH_M)
            continue
        vid = int(rec.node[1:])
        if rec.topic == "nav":
            cov = d.get("pos_cov_m2") or [math.nan] * 3
            nav[vid].append((rec.t_s, d["north_m"], d["east_m"], *map(_num, cov)))
            last_nav[vid] = d
        elif rec.topic == "health" and d["component"] == "navigation":
            counters[vid] = {k: v for k, v in d["counters"]}
        elif rec.topic == "mission" and d["reason"] == "navigation_surface":
            surfacings[vid] += 1
    out: dict[int, dict[str, Any]] = {}
    for vid in sorted(truth):
        tr = np.asarray(truth[vid])
        nv = np.asarray(nav.get(vid, []))
        if len(nv) == 0 or len(tr) == 0:
            continue
        nv = nv[nv[:, 0] >= tr[0, 0]]
        tn = np.interp(nv[:, 0], tr[:, 0], tr[:, 1])
        te = np.interp(nv[:, 0], tr[:, 0], tr[:, 2])
        en, ee = nv[:, 1] - tn, nv[:, 2] - te
        err = np.hypot(en, ee)
        a, b, c = nv[:, 3], nv[:, 4], nv[:, 5]
        det = a * c - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            nees = (c * en * en - 2 * b * en * ee + a * ee * ee) / det
        good = np.isfinite(nees)
        late = nv[:, 0] >= nv[-1, 0] - final_window_s
        last = last_nav[vid]
        cn, ce = last["current_north_mps"], last["current_east_mps"]
        out[vid] = {
            "rms_m": float(np.sqrt(np.mean(err**2))),
            "final_m": float(np.mean(err[late])),
            "max_m": float(err.max()),
            "nees": float(np.mean(nees[good])) if good.any() else math.nan,
            "within_3sigma": float(np.mean(nees[good] <= 9.0)) if good.any() else math.nan,
            "final_pos_std_m": _num(last["pos_std_m"]),
            "current_mps": (cn, ce),
            "current_error_mps": math.hypot(cn - current_mps[0], ce - current_mps[1]),
            "current_std_mps": _num(last.get("current_std_mps", math.nan)),
            "sound_speed_mps": _num(last.get("sound_speed_mps", math.nan)),
            "sound_speed_std_mps": _num(last.get("sound_speed_std_mps", math.nan)),
            "surfacings": surfacings.get(vid, 0),
            "surface_fraction": float(np.mean(surface[vid])),
            "counters": counters.get(vid, {}),
        }
    return out


SUMMARY_KEYS = ("rms_m", "final_m", "max_m", "within_3sigma", "current_error_mps", "surfacings")


def navigation_summary(log_path: Path, current_mps: tuple[float, float]) -> dict[str, dict[str, Any]]:
    """What ``metrics.json`` keeps of :func:`compute_nav_metrics` (``navigation``), per vehicle."""
    return summary_of(compute_nav_metrics(log_path, current_mps))


def summary_of(nav: dict[int, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """What ``metrics.json`` keeps of the navigation metrics ``nav``, per vehicle."""
    return {str(v): {k: d[k] for k in SUMMARY_KEYS} for v, d in nav.items()}


def current_convergence(log_path: Path, vehicle_id: int,
                        current_mps: tuple[float, float]) -> list[tuple[float, float, float]]:
    """(t_s, current error m/s, current std m/s) of one vehicle's ``nav``, every record."""
    rows = []
    node = f"v{vehicle_id}"
    for rec in read_log(log_path):
        if rec.node == node and rec.topic == "nav":
            d = rec.data
            rows.append((rec.t_s, math.hypot(d["current_north_mps"] - current_mps[0],
                                             d["current_east_mps"] - current_mps[1]), _num(d["current_std_mps"])))
    return rows


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan
