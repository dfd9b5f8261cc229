"""Run figures in the style of the paper (Maczka et al.), drawn from a run log.

``draw_run(run_dir)`` reads ``run_dir/log.jsonl`` in one pass and writes, next to it:

* ``tracks.png`` (paper Fig. 5): true vehicle tracks, start positions (triangles), the
  position where each vehicle entered the ``track`` phase (squares), the source track and
  the circle enclosing it, dotted lines joining same-time vehicle positions every 120 s,
  and (light, dashed) each vehicle's navigation solution;
* ``speeds.png`` (paper Fig. 6): commanded speed against time (the final ``done`` stop
  left out), dots at fusion events;
* ``estimates.png`` (paper Fig. 7): source-estimate error magnitude against time, with
  markers at fusion events.

matplotlib is an optional extra (``pip install cotrack[plots]``) imported only when drawing,
so importing this module stays cheap. A truncated or partial log gives figures with what it
holds; unusable records are skipped.
"""

from __future__ import annotations

import gc
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vehicle.log import LogReport, Record, read_log

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

LOG_NAME = "log.jsonl"  # sim_backend.runner.LOG_NAME; not imported, the runner pulls in the world
LINK_EVERY_S = 120.0
MIN_SOURCE_RADIUS_M = 3.0
SPEED_YLIM_MPS = (0.7, 1.6)
_COLOURS = {1: "tab:blue", 2: "tab:red", 3: "tab:green"}
_MORE_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")

Rows = list[tuple[float, ...]]


def colour(vehicle_id: int) -> str:
    """Vehicle 1 blue, 2 red, 3 green, then the rest of matplotlib's default cycle."""
    return _COLOURS.get(vehicle_id) or _MORE_COLOURS[(vehicle_id - 4) % len(_MORE_COLOURS)]


@dataclass
class RunData:
    """What the figures need, collected in one pass over the log."""

    truth: dict[int, Rows] = field(default_factory=lambda: defaultdict(list))  # t, north, east
    nav: dict[int, Rows] = field(default_factory=lambda: defaultdict(list))  # t, north, east
    speed: dict[int, Rows] = field(default_factory=lambda: defaultdict(list))  # t, speed
    estimate: dict[int, Rows] = field(default_factory=lambda: defaultdict(list))  # t, north, east
    fusion: dict[int, list[float]] = field(default_factory=lambda: defaultdict(list))  # receiver -> t
    track_t: dict[int, float] = field(default_factory=dict)  # first entry into phase 'track'
    source: Rows = field(default_factory=list)  # t, north, east
    skipped: int = 0  # records read_log gave that do not fit a figure
    truncated: bool = False  # the log's last line is torn
    report: LogReport = field(default_factory=lambda: LogReport(LOG_NAME))  # lines read_log skipped

    def vehicles(self) -> list[int]:
        ids = set(self.track_t)
        for d in (self.truth, self.nav, self.speed, self.estimate, self.fusion):
            ids.update(k for k, rows in d.items() if rows)
        return sorted(ids)


def _f(x: Any) -> float:
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite value {x!r}")
    return v


def _pos(t: float, d: dict[str, Any]) -> tuple[float, float, float]:
    return t, _f(d["north_m"]), _f(d["east_m"])


_VEHICLE_TOPICS = frozenset({"nav", "command", "source_estimate", "fusion", "mission"})


def _take(run: RunData, rec: Record) -> None:
    d, topic = rec.data, rec.topic
    if topic not in _VEHICLE_TOPICS and topic not in ("vehicle_truth", "source_truth"):
        return
    t = _f(d.get("t_s", rec.t_s))
    if topic == "vehicle_truth":
        run.truth[int(d["vehicle_id"])].append(_pos(t, d))
    elif topic == "source_truth":
        run.source.append(_pos(t, d))
    elif rec.node.startswith("v"):
        vid = int(rec.node[1:])
        if topic == "nav":
            run.nav[vid].append(_pos(t, d))
        elif topic == "command":
            if d.get("mode") != "done":  # the end-of-mission stop would squash the mission's range
                run.speed[vid].append((t, _f(d["speed_mps"])))
        elif topic == "source_estimate":
            run.estimate[vid].append(_pos(t, d))
        elif topic == "fusion":
            if isinstance(d["senders"], list) and d["senders"]:
                run.fusion[vid].append(t)
        elif topic == "mission" and d["phase"] == "track":
            run.track_t.setdefault(vid, t)


def collect(log_path: Path, report: LogReport | None = None) -> RunData:
    """One pass over the log; a record that does not fit is counted and skipped, and so is
    every line that is not a record (``run.report``, by reason and line)."""
    run = RunData(report=report if report is not None else LogReport(str(log_path)))
    for rec in read_log(log_path, run.report):
        try:
            _take(run, rec)
        except (TypeError, ValueError, KeyError, AttributeError):
            run.skipped += 1
    run.truncated = run.report.torn
    return run


def _arr(rows: Rows | list[float] | None, cols: int) -> np.ndarray:
    """Rows as an (n, cols) array sorted by time (column 0)."""
    a = np.asarray(rows or [], dtype=float).reshape(-1, cols)
    return a[np.argsort(a[:, 0], kind="stable")]


def _interp(t: np.ndarray | float, track: np.ndarray, col: int) -> np.ndarray:
    return np.interp(t, track[:, 0], track[:, col])


def _no_data(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in the log", transform=ax.transAxes, ha="center", va="center",
            color="grey")


def _legend(ax: Axes, **kw: Any) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", **kw)


def _draw_tracks(fig: Figure, run: RunData, name: str) -> None:
    from matplotlib.patches import Circle

    ax = fig.add_subplot()
    truth = {v: _arr(run.truth.get(v), 3) for v in run.vehicles()}
    truth = {v: a for v, a in truth.items() if len(a)}
    if truth:  # same-time links first, so they sit under the tracks
        t0 = min(a[0, 0] for a in truth.values())
        t1 = max(a[-1, 0] for a in truth.values())
        label: str | None = f"same time, every {LINK_EVERY_S:.0f} s"
        for t in np.arange(math.ceil(t0 / LINK_EVERY_S) * LINK_EVERY_S, t1 + 1e-9, LINK_EVERY_S):
            pts = [(_interp(t, a, 2), _interp(t, a, 1)) for a in truth.values() if a[0, 0] <= t <= a[-1, 0]]
            if len(pts) < 2:
                continue
            if len(pts) > 2:
                pts.append(pts[0])
            ax.plot(*zip(*pts), ":", color="grey", lw=0.9, label=label, zorder=1)
            label = None
    nav_label: str | None = "navigation solution"
    for v in run.vehicles():
        c = colour(v)
        nav = _arr(run.nav.get(v), 3)
        if len(nav):
            ax.plot(nav[:, 2], nav[:, 1], "--", color=c, lw=0.8, alpha=0.45, label=nav_label, zorder=2)
            nav_label = None
        a = truth.get(v)
        if a is None:
            continue
        ax.plot(a[:, 2], a[:, 1], "-", color=c, lw=1.4, label=f"vehicle {v}", zorder=3)
        ax.plot(a[0, 2], a[0, 1], "^", color=c, ms=9, mec="k", mew=0.6, zorder=5)
        if v in run.track_t:
            t = run.track_t[v]
            ax.plot(_interp(t, a, 2), _interp(t, a, 1), "s", color=c, ms=8, mec="k", mew=0.6, zorder=5)
    if truth:  # legend proxies for the markers, in black
        ax.plot([], [], "^", color="grey", mec="k", label="start")
        if any(v in run.track_t for v in truth):
            ax.plot([], [], "s", color="grey", mec="k", label="first usable bearing (track)")
    src = _arr(run.source, 3)
    if len(src):
        ax.plot(src[:, 2], src[:, 1], "-", color="k", lw=1.0, label="source (true)", zorder=4)
        cn, ce = float(src[:, 1].mean()), float(src[:, 2].mean())
        r = max(float(np.hypot(src[:, 1] - cn, src[:, 2] - ce).max()), MIN_SOURCE_RADIUS_M)
        ax.add_patch(Circle((ce, cn), r, fill=False, color="k", lw=1.6, zorder=4,
                            label=f"source area (r = {r:.0f} m)"))
    if not truth and not len(src):
        _no_data(ax, "vehicle or source truth")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{name}: vehicle tracks (cf. paper Fig. 5)")
    ax.grid(True, lw=0.3, alpha=0.5)
    _legend(ax, loc="best")


def _fusion_marks(ax: Axes, run: RunData, v: int, curve: np.ndarray, label: str | None) -> str | None:
    """Dots on ``curve`` (t, y) at the fusion events of receiver ``v``; returns the unused label."""
    ft = np.asarray(run.fusion.get(v, []), dtype=float)
    if len(curve) == 0 or len(ft) == 0:
        return label
    ft = ft[(ft >= curve[0, 0]) & (ft <= curve[-1, 0])]
    if len(ft) == 0:
        return label
    ax.plot(ft, np.interp(ft, curve[:, 0], curve[:, 1]), "o", color=colour(v), ms=4.5, mec="k", mew=0.5,
            zorder=4, label=label)
    return None


def _draw_speeds(fig: Figure, run: RunData, name: str) -> None:
    ax = fig.add_subplot()
    lo, hi = SPEED_YLIM_MPS
    label: str | None = "fusion event (receiver's colour)"
    for v in run.vehicles():
        a = _arr(run.speed.get(v), 2)
        if not len(a):
            continue
        ax.plot(a[:, 0], a[:, 1], "-", color=colour(v), lw=1.1, label=f"vehicle {v}", zorder=3)
        label = _fusion_marks(ax, run, v, a, label)
        lo, hi = min(lo, float(a[:, 1].min()) - 0.05), max(hi, float(a[:, 1].max()) + 0.05)
    if not ax.lines:
        _no_data(ax, "commands")
    ax.set_ylim(lo, hi)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("commanded speed (m/s)")
    ax.set_title(f"{name}: commanded speed (cf. paper Fig. 6)")
    ax.grid(True, lw=0.3, alpha=0.5)
    _legend(ax, loc="upper right")


def _draw_estimates(fig: Figure, run: RunData, name: str) -> None:
    ax = fig.add_subplot()
    src = _arr(run.source, 3)
    label: str | None = "fusion event"
    errs: list[np.ndarray] = []
    for v in run.vehicles():
        est = _arr(run.estimate.get(v), 3)
        if not len(est) or not len(src):
            continue
        t = est[:, 0]
        err = np.hypot(est[:, 1] - _interp(t, src, 1), est[:, 2] - _interp(t, src, 2))
        ax.plot(t, err, "-", color=colour(v), lw=1.1, label=f"vehicle {v}", zorder=3)
        label = _fusion_marks(ax, run, v, np.column_stack([t, err]), label)
        errs.append(err)
    if errs:
        e = np.concatenate(errs)
        top = min(float(e.max()) * 1.05, float(np.percentile(e, 99)) * 1.2)
        ax.set_ylim(0.0, top if top > 0 else 1.0)
    else:
        _no_data(ax, "source estimates" if len(src) else "source truth")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|estimate - true source| (m)")
    ax.set_title(f"{name}: source estimate error (cf. paper Fig. 7)")
    ax.grid(True, lw=0.3, alpha=0.5)
    _legend(ax, loc="upper right")


def draw_run(run_dir: Path, report: LogReport | None = None) -> list[Path]:
    """Write tracks.png, speeds.png and estimates.png into ``run_dir``; return their paths.
    ``report`` gets what reading the log skipped."""
    try:
        import matplotlib
    except ImportError as exc:
        raise RuntimeError("plotting needs matplotlib: pip install cotrack[plots]") from exc
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    run_dir = Path(run_dir)
    run = collect(run_dir / LOG_NAME, report)
    name = run_dir.resolve().name or "run"
    out: list[Path] = []
    for fname, draw, size in (("tracks.png", _draw_tracks, (7.5, 7.0)),
                              ("speeds.png", _draw_speeds, (9.0, 4.0)),
                              ("estimates.png", _draw_estimates, (9.0, 4.0))):
        fig = Figure(figsize=size, layout="constrained")
        draw(fig, run, name)
        path = run_dir / fname
        fig.savefig(path, dpi=120)
        out.append(path)
        fig.clear()  # the figure's artists and its canvas go before the next one is drawn (peak memory)
        del fig
        gc.collect()
    return out
