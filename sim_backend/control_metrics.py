"""Control metrics of a mission, from the truth in its log (``compute_metrics`` calls these).

* ``min_vehicle_distance_m``: the smallest distance between two vehicles over the whole
  mission after launch (the first ``transit``), in truth; between two truth samples the
  motion is taken as linear, so a pass between samples is not missed.
* ``geometry_efficiency`` = ``1 - |mean_i exp(2 i theta_i)|^2`` over the lines of sight from
  the true source, averaged over the last 20 %: 1 at the optimum for any N >= 2 (det U is
  maximal exactly when the sum vanishes, math.md 3.2), 0 when all lines coincide.
* for a formation phase (the RHC after its switch, ``control_mode`` topic): the mean after
  the switch of ``formation_distance_m`` (consecutive vehicles by id), ``formation_orientation_rad``
  (their baseline against the true source velocity, folded to [0, pi/2]) and
  ``velocity_angle_rad`` (the team's mean velocity over ground against the true source
  velocity, in [0, pi]); and ``switch_time_s``, the first vehicle's switch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def min_vehicle_distance(times: dict[int, np.ndarray], xy: dict[int, np.ndarray], t_from: float) -> float:
    """Smallest pairwise distance after ``t_from``, linear motion between samples (a common grid)."""
    ids = sorted(times)
    best = math.inf
    for a_i, a in enumerate(ids):
        for b in ids[a_i + 1:]:
            ta, tb = times[a], times[b]
            n = min(len(ta), len(tb))
            if n == 0:
                continue
            mask = ta[:n] >= t_from
            d = xy[a][:n, :2] - xy[b][:n, :2]
            d = d[mask]
            if len(d) == 0:
                continue
            best = min(best, float(np.min(np.hypot(d[:, 0], d[:, 1]))))
            if len(d) >= 2:
                p0, p1 = d[:-1], d[1:]
                v = p1 - p0
                vv = np.einsum("ij,ij->i", v, v)
                s = np.where(vv > 0, -np.einsum("ij,ij->i", p0, v) / np.where(vv > 0, vv, 1.0), 0.0)
                s = np.clip(s, 0.0, 1.0)
                c = p0 + s[:, None] * v
                best = min(best, float(np.min(np.hypot(c[:, 0], c[:, 1]))))
    return best


def geometry_efficiency(los: dict[int, tuple[np.ndarray, np.ndarray]], t_from: float) -> float:
    """Mean over the window of ``1 - |mean_i exp(2 i theta_i)|^2`` (lines of sight from the source)."""
    ids = sorted(los)
    if len(ids) < 2:
        return math.nan
    t0 = los[ids[0]][0]
    mask = t0 >= t_from
    if not mask.any():
        return math.nan
    acc = np.zeros(int(mask.sum()), dtype=complex)
    for vid in ids:
        t, theta = los[vid]
        th = np.interp(t0[mask], t, np.unwrap(theta))
        acc += np.exp(2j * th)
    m = acc / len(ids)
    return float(np.mean(1.0 - np.abs(m) ** 2))


def formation(times: dict[int, np.ndarray], xy: dict[int, np.ndarray], src_t: np.ndarray, src_v: np.ndarray,
              switch_t: float | None) -> dict[str, Any]:
    """Formation metrics after ``switch_t`` (see the module); NaN without a switch."""
    out: dict[str, Any] = {"switch_time_s": switch_t if switch_t is not None else math.nan,
                           "formation_distance_m": math.nan, "formation_orientation_rad": math.nan,
                           "velocity_angle_rad": math.nan}
    ids = sorted(times)
    if switch_t is None or len(ids) < 2 or len(src_t) == 0:
        return out
    t = times[ids[0]]
    n = min(len(times[v]) for v in ids)
    t = t[:n]
    mask = t >= switch_t
    if mask.sum() < 3:
        return out
    P = np.stack([xy[v][:n, :2] for v in ids])  # (N, T, 2)
    wn = np.interp(t, src_t, src_v[:, 0])
    we = np.interp(t, src_t, src_v[:, 1])
    w = np.stack([wn, we], axis=1)
    wnorm = np.hypot(w[:, 0], w[:, 1])
    base = P[1:] - P[:-1]  # consecutive pairs
    dist = np.hypot(base[..., 0], base[..., 1])
    out["formation_distance_m"] = float(np.mean(dist[:, mask]))
    ok = mask & (wnorm > 1e-6)
    if ok.sum() >= 3:
        cosang = np.abs(np.einsum("ptk,tk->pt", base, w)) / np.maximum(dist * wnorm, 1e-12)
        out["formation_orientation_rad"] = float(np.mean(np.arccos(np.clip(cosang[:, ok], 0.0, 1.0))))
        # the team's mean velocity over ground, differenced within the window only
        mean_p = P.mean(axis=0)[mask]
        tw = t[mask]
        vel = np.gradient(mean_p, axis=0) / np.gradient(tw)[:, None]
        ww = w[mask]
        vn = np.hypot(vel[:, 0], vel[:, 1])
        c = np.einsum("tk,tk->t", vel, ww) / np.maximum(vn * np.hypot(ww[:, 0], ww[:, 1]), 1e-12)
        keep = wnorm[mask] > 1e-6
        out["velocity_angle_rad"] = float(np.mean(np.arccos(np.clip(c[keep], -1.0, 1.0))))
    return out
