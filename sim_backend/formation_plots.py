"""Figures of a receding-horizon run in the style of the paper's Figs. 8-9, from its log:

* ``rhc_tracks.png`` (Fig. 8a): the vehicles' and the source's true tracks, the start
  positions and where the law switched from estimation to formation;
* ``rhc_detp.png`` (Fig. 8b): det P of every vehicle's source estimate (position block,
  m^4, log scale) against time, the switch marked;
* ``rhc_snapshots.png`` (Fig. 9): the tracks up to 60, 90, 120 and 150 s (or the times
  given), with the vehicles' headings, the source and its estimated velocity.

matplotlib is an optional extra, imported only when drawing.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.plots import colour
from vehicle.log import read_log

SNAPSHOTS_S = (60.0, 90.0, 120.0, 150.0)


def collect(log_path: Path) -> dict[str, Any]:
    truth: dict[int, list[tuple[float, float, float, float]]] = defaultdict(list)
    src: list[tuple[float, float, float]] = []
    detp: dict[int, list[tuple[float, float]]] = defaultdict(list)
    est: dict[int, list[tuple[float, float, float, float, float]]] = defaultdict(list)
    switch: dict[int, float] = {}
    for rec in read_log(log_path):
        d = rec.data
        if rec.node == "world":
            if rec.topic == "vehicle_truth":
                truth[d["vehicle_id"]].append((rec.t_s, d["north_m"], d["east_m"], d["heading_rad"]))
            elif rec.topic == "source_truth":
                src.append((rec.t_s, d["north_m"], d["east_m"]))
            continue
        vid = int(rec.node[1:])
        if rec.topic == "source_estimate":
            c = d["cov"]
            k = round(math.sqrt(len(c)))
            det = c[0] * c[k + 1] - c[1] * c[k]
            detp[vid].append((rec.t_s, det))
            st = d["state"]
            vel = (st[2], st[3]) if len(st) >= 4 else (0.0, 0.0)
            est[vid].append((rec.t_s, d["north_m"], d["east_m"], vel[0], vel[1]))
        elif rec.topic == "control_mode" and d["mode"] == "formation" and vid not in switch:
            switch[vid] = rec.t_s
    return {"truth": {k: np.array(v) for k, v in truth.items()}, "src": np.array(src),
            "detp": {k: np.array(v) for k, v in detp.items()}, "est": {k: np.array(v) for k, v in est.items()},
            "switch": switch}


def draw_formation_run(run_dir: Path, snapshots: tuple[float, ...] = SNAPSHOTS_S) -> list[Path]:
    try:
        import matplotlib
    except ImportError as exc:
        raise RuntimeError("plotting needs matplotlib: pip install cotrack[plots]") from exc
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    run_dir = Path(run_dir)
    r = collect(run_dir / "log.jsonl")
    name = run_dir.resolve().name or "run"
    t_switch = min(r["switch"].values()) if r["switch"] else None
    out = []

    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.add_subplot()
    _tracks(ax, r, math.inf, t_switch)
    ax.set_title(f"{name}: tracks (cf. paper Fig. 8a)")
    out.append(_save(fig, run_dir / "rhc_tracks.png"))

    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    ax = fig.add_subplot()
    for vid, a in sorted(r["detp"].items()):
        ok = a[:, 1] > 0
        ax.semilogy(a[ok, 0], a[ok, 1], color=colour(vid), label=f"vehicle {vid}")
    if t_switch is not None:
        ax.axvline(t_switch, color="k", ls="--", lw=0.8, label="estimation -> formation")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("det P (m^4)")
    ax.set_title(f"{name}: determinant of the estimate's covariance (cf. paper Fig. 8b)")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    out.append(_save(fig, run_dir / "rhc_detp.png"))

    fig = Figure(figsize=(10.0, 9.0), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, t in zip(axes, snapshots):
        _tracks(ax, r, t, t_switch)
        ax.set_title(f"t = {t:.0f} s")
    fig.suptitle(f"{name}: formation relative to the source (cf. paper Fig. 9)")
    out.append(_save(fig, run_dir / "rhc_snapshots.png"))
    return out


def _tracks(ax: Any, r: dict[str, Any], t_end: float, t_switch: float | None) -> None:
    src = r["src"]
    if len(src):
        s = src[src[:, 0] <= t_end]
        ax.plot(s[:, 2], s[:, 1], "k-", lw=1.2, label="source (true)")
        if len(s):
            ax.plot(s[-1, 2], s[-1, 1], "k*", ms=10)
    for vid, a in sorted(r["truth"].items()):
        p = a[a[:, 0] <= t_end]
        if not len(p):
            continue
        c = colour(vid)
        ax.plot(p[:, 2], p[:, 1], color=c, lw=1.0, label=f"vehicle {vid}")
        ax.plot(p[0, 2], p[0, 1], "^", color=c, ms=7)
        ax.annotate("", xy=(p[-1, 2] + 12 * math.sin(p[-1, 3]), p[-1, 1] + 12 * math.cos(p[-1, 3])),
                    xytext=(p[-1, 2], p[-1, 1]), arrowprops={"arrowstyle": "->", "color": c})
        if t_switch is not None and p[-1, 0] >= t_switch:
            k = int(np.searchsorted(p[:, 0], t_switch))
            ax.plot(p[k, 2], p[k, 1], "s", color=c, mfc="none", ms=7)
        e = r["est"].get(vid)
        if e is not None and len(e) and math.isfinite(t_end):
            e = e[e[:, 0] <= t_end]
            if len(e):
                last = e[-1]
                ax.plot(last[2], last[1], "x", color=c, ms=7)
                ax.annotate("", xy=(last[2] + 60 * last[4], last[1] + 60 * last[3]), xytext=(last[2], last[1]),
                            arrowprops={"arrowstyle": "->", "color": c, "ls": ":"})
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="best")


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path
