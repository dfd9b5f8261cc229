"""Error bounds of one mission, from the truth in its log (math.md 6.2), for ``cotrack study``.

The per-trajectory (conditional) bound: the information recursion of math.md 6.2 run on
this mission's true source and vehicle tracks,

    J_0 = I / s0^2,    J_{k+1} = (J_k^-1 + q dt I)^-1 + sum_i U_i(x_k+1; q_i,k+1, psi_i,k+1)

with the tracker's own random-walk motion model (``tracker.process_noise_m2_per_s`` = q),
``s0`` its initial range std, one bearing per vehicle per truth sample (1 Hz) from every
vehicle within the detection range and within the array's usable sector, and the
bearing-only U (no variance information: the filter takes sigma from the measured SNR,
math.md 2.5) with the world's true noise. The bound is ``sqrt(tr J^-1)``, averaged over the
last 50 % (the window of ``source_error_m``), next to the RMSE of every vehicle's estimate
over the same window. It is the bound for one team that shares every bearing at once, so
the decentralized filters sit above it. Across a study, the averaged-information bound
(the posterior CRLB) is ``sqrt(tr (mean_runs J)^-1)``, from each run's ``info``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from vehicle.control.objective import ObjectiveSettings, one_sensor
from vehicle.estimation.bearing_model import NoiseModel, geometry
from vehicle.log import read_log


def trajectory_bound(log_path: Path, sc: Any) -> dict[str, Any]:
    truth: dict[int, dict[float, tuple[float, float, float]]] = defaultdict(dict)
    src: dict[float, tuple[float, float]] = {}
    est: list[tuple[float, float, float]] = []
    for rec in read_log(log_path):
        d = rec.data
        if rec.node == "world":
            if rec.topic == "vehicle_truth":
                truth[d["vehicle_id"]][round(rec.t_s, 3)] = (d["north_m"], d["east_m"], d["heading_rad"])
            elif rec.topic == "source_truth":
                src[round(rec.t_s, 3)] = (d["north_m"], d["east_m"])
        elif rec.topic == "source_estimate":
            est.append((rec.t_s, d["north_m"], d["east_m"]))
    ac, v = sc.acoustics, sc.vehicle
    base = v.array.noise_model()
    noise = NoiseModel(base.sigma0_rad2, base.kappa_rad2, base.eps, ac.snr_ref_db, ac.r_ref_m,
                       base.absorption_db_per_m, base.elements, base.low_snr_correction)
    st = ObjectiveSettings(noise=noise, variance_info="none")
    q = v.tracker.process_noise_m2_per_s
    s0 = v.tracker.initial_range_std_m
    J = np.eye(2) / (s0 * s0)
    times = sorted(src)
    t_win = 0.5 * sc.duration_s
    traces: list[float] = []
    infos: list[np.ndarray] = []
    last = None
    for t in times:
        if last is not None:
            J = np.linalg.inv(np.linalg.inv(J) + q * (t - last) * np.eye(2))
        last = t
        x_n, x_e = src[t]
        for track in truth.values():
            p = track.get(t)
            if p is None:
                continue
            geo = geometry(x_n, x_e, p[0], p[1], p[2], True)
            if geo.r > ac.detection_range_m or abs(geo.h) > v.array.max_abs_bearing_rad:
                continue
            U = one_sensor(x_n, x_e, p[0], p[1], p[2], st).U
            J = J + np.array([[U[0], U[1]], [U[1], U[2]]])
        if t >= t_win:
            traces.append(float(np.trace(np.linalg.inv(J))))
            infos.append(J.copy())
    sq = []
    for t_s, n, e in est:
        if t_s < t_win:
            continue
        key = round(round(t_s), 3)
        if key in src:
            sq.append((n - src[key][0]) ** 2 + (e - src[key][1]) ** 2)
    info = np.mean(infos, axis=0) if infos else np.full((2, 2), math.nan)
    return {"rmse_m": math.sqrt(float(np.mean(sq))) if sq else math.nan,
            "bound_m": math.sqrt(float(np.mean(traces))) if traces else math.nan,
            "info": (float(info[0, 0]), float(info[0, 1]), float(info[1, 1]))}
