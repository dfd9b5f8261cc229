"""Figures of a study (``cotrack study``), from its rows:

* ``pass_rate.png``: pass rate per grid point, with the count of each failure reason;
* ``rmse_bound.png``: each run's source RMSE (last 50 %) against its per-trajectory bound
  (``sim_backend.bounds``), the line RMSE = bound, and per grid point the posterior CRLB
  (the bound of the run-averaged information) as a dashed line;
* ``clearance.png``: the closest approach between vehicles and to the source, per run;
* ``separation.png``: separation (N = 2, 3) and geometry efficiency (every N);
* ``comms.png``: packets received per packet sent.

matplotlib is an optional extra, imported only here.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def _f(r: dict[str, Any], k: str) -> float:
    try:
        return float(r.get(k, math.nan))
    except (TypeError, ValueError):
        return math.nan


def _groups(rows: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(r.get("params", "") or "(base)", []).append(r)
    return out


def pcrlb_m(rows: list[dict[str, Any]]) -> float:
    """sqrt(tr (mean J)^-1) over the runs' averaged information (math.md 6.2)."""
    infos = [(_f(r, "info_nn"), _f(r, "info_ne"), _f(r, "info_ee")) for r in rows]
    infos = [i for i in infos if all(math.isfinite(v) for v in i)]
    if not infos:
        return math.nan
    a, b, c = (float(np.mean([i[k] for i in infos])) for k in range(3))
    det = a * c - b * b
    return math.sqrt((a + c) / det) if det > 0 else math.nan


def draw_study(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    try:
        import matplotlib
    except ImportError as exc:
        raise RuntimeError("plotting needs matplotlib: pip install cotrack[plots]") from exc
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    groups = _groups(rows)
    names = list(groups)
    paths = []

    fig = Figure(figsize=(8.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    rates = [100.0 * sum(bool(r.get("passed")) for r in g) / len(g) for g in groups.values()]
    ax.bar(range(len(names)), rates, color="tab:blue")
    for k, (rate, g) in enumerate(zip(rates, groups.values())):
        reasons: dict[str, int] = {}
        for r in g:
            for x in str(r.get("reasons", "")).split(";"):
                if x:
                    reasons[x] = reasons.get(x, 0) + 1
        note = "\n".join(f"{x} {n}" for x, n in sorted(reasons.items()))
        ax.text(k, min(rate, 90.0) + 2.0, f"{rate:.1f} %\n{note}", ha="center", va="bottom", fontsize=7)
    ax.axhline(97.0, color="k", lw=0.8, ls="--", label="97 %")
    ax.set_xticks(range(len(names)), names, rotation=15, fontsize=7)
    ax.set_ylim(0.0, 115.0)
    ax.set_ylabel("runs passing the core acceptance (%)")
    ax.legend(loc="lower right")
    paths.append(_save(fig, out / "pass_rate.png"))

    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    hi = 1.0
    for k, (name, g) in enumerate(groups.items()):
        b = np.array([_f(r, "bound_m") for r in g])
        e = np.array([_f(r, "rmse_m") for r in g])
        ok = np.isfinite(b) & np.isfinite(e) & (b > 0) & (e > 0)
        ax.scatter(b[ok], e[ok], s=10, label=name, color=f"C{k}")
        if ok.any():
            hi = max(hi, float(np.max(b[ok])), float(np.max(e[ok])))
        p = pcrlb_m(g)
        if math.isfinite(p):
            ax.axvline(p, color=f"C{k}", ls="--", lw=0.8)
    ax.plot([1e-2, hi * 2], [1e-2, hi * 2], "k-", lw=0.8, label="RMSE = bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("per-trajectory bound sqrt(tr J^-1) (m); dashed: posterior CRLB")
    ax.set_ylabel("source RMSE, last 50 % (m)")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "rmse_bound.png"))

    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    for k, (name, g) in enumerate(groups.items()):
        a1.plot([_f(r, "min_vehicle_distance_m") for r in g], "o", ms=3, color=f"C{k}", label=name)
        a2.plot([_f(r, "min_standoff_m") for r in g], "o", ms=3, color=f"C{k}", label=name)
    clear = rows[0].get("clearance_m", 10.0) if rows else 10.0
    a1.axhline(float(clear), color="k", ls="--", lw=0.8)
    a1.set_xlabel("run")
    a1.set_ylabel("closest approach between vehicles (m)")
    stand = _f(rows[0], "standoff_m") if rows else 50.0
    a2.axhline(stand - 5.0, color="k", ls="--", lw=0.8)
    a2.set_xlabel("run")
    a2.set_ylabel("closest approach to the source (m)")
    a1.legend(fontsize=7)
    paths.append(_save(fig, out / "clearance.png"))

    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    for k, (name, g) in enumerate(groups.items()):
        for n, mk in ((2, "o"), (3, "s")):
            sel = [r for r in g if int(_f(r, "vehicles") or 0) == n]
            a1.plot([_f(r, "separation_deg") for r in sel], mk, ms=3, color=f"C{k}", label=f"{name}, N = {n}")
        a2.plot([_f(r, "geometry_efficiency") for r in g], "o", ms=3, color=f"C{k}", label=name)
    a1.axhspan(90 - 17.2, 90 + 17.2, color="0.9")
    a1.axhline(40.0, color="k", ls=":", lw=0.8)
    a1.set_ylabel("separation (deg)")
    a2.axhline(0.9, color="k", ls="--", lw=0.8)
    a2.set_ylabel("geometry efficiency")
    a1.legend(fontsize=6)
    paths.append(_save(fig, out / "separation.png"))

    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for k, (name, g) in enumerate(groups.items()):
        sent = np.array([_f(r, "packets_sent") for r in g])
        recv = np.array([_f(r, "packets_received") for r in g])
        ax.plot(sent, recv, "o", ms=3, color=f"C{k}", label=name)
    ax.set_xlabel("packets sent per run")
    ax.set_ylabel("packet receptions per run")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "comms.png"))
    return paths


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path
