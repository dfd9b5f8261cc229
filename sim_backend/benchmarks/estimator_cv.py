"""``cotrack benchmark estimator``, moving source: the constant-velocity GEKF's consistency (NEES)
and the ``auto`` model selection (issue 8), on a synthetic one-vehicle geometry.

Geometry: one vehicle circles the source's *current* position at ``ORBIT_M`` (70 m) and
1.15 m/s clockwise (source to starboard, at broadside, the orbit the team's law converges
to), starting on the orbit at a random angle; the source moves at ``speed`` m/s on a
random heading (0: static). One bearing per second, the ambiguous model at the true
geometry with the filter's noise law (``ArrayConfig(snr_ref_db=-10)``, the scenarios'
SNR: sigma ~ (1.5 deg)^2 at 70 m broadside), the measured inverse SNR given to the filter.
The tracker starts as cotrack's does (first bearing, 150 m range guess), with the default
config less its allowances for correlated bearings and a sound-speed error, which this
world does not have (``matched_config``).

* NEES: ``constant_velocity`` with the side given at the start (this is about the filter,
  not the mirror logic); ``e^T P^-1 e`` of the 4-state (mean 4 when consistent) and of the
  position (mean 2) at the end of each run, averaged over the runs; for comparison the
  random walk's position NEES on the same bearings.
* Selection: ``auto`` with the full mirror logic; the fraction of runs in which it reports
  CV at the end, for a static and a moving source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vehicle.config.vehicle_config import ArrayConfig, TrackerConfig
from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.estimation.model_selection import ModelSelectingTracker, Tracker, make_tracker

ORBIT_M = 70.0
SPEED_MPS = 1.15
SNR_REF_DB = -10.0

# one bearing: (t_s, z, g, q_n, q_e, psi); truth at that time: (n, e, vn, ve)
Shot = tuple[float, float, float, float, float, float]
Truth = tuple[float, float, float, float]


def noise_model() -> NoiseModel:
    return replace(ArrayConfig(), snr_ref_db=SNR_REF_DB).noise_model()


def matched_config() -> TrackerConfig:
    """The default tracker without its allowances for what this synthetic world does not do
    (bearing errors correlated in time, a sound-speed error): the filter matched to the world."""
    return replace(TrackerConfig(), bearing_correlation_s=0.0, sound_speed_std_mps=0.0)


def bearings(seed: int, speed_mps: float, duration_s: float, model: NoiseModel, orbit_m: float = ORBIT_M,
             phase_rad: float | None = None, heading_rad: float | None = None,
             walk: list[tuple[float, float]] | None = None) -> tuple[list[Shot], list[Truth]]:
    """The synthetic run of the module docstring (orbit radius, start angle on the orbit and
    source heading may be given; drawn from ``seed`` otherwise). ``walk``: offsets (north,
    east) of the source added at each second, for a source that wanders."""
    rng = np.random.default_rng(seed)
    heading = float(rng.uniform(-math.pi, math.pi)) if heading_rad is None else heading_rad
    vn, ve = speed_mps * math.cos(heading), speed_mps * math.sin(heading)
    phase0 = float(rng.uniform(-math.pi, math.pi)) if phase_rad is None else phase_rad
    omega = SPEED_MPS / orbit_m
    shots: list[Shot] = []
    truth: list[Truth] = []
    for k in range(1, int(duration_s) + 1):
        t = float(k)
        sn, se = 300.0 + vn * t, 100.0 + ve * t
        if walk is not None:
            sn, se = sn + walk[k - 1][0], se + walk[k - 1][1]
        th = phase0 + omega * t  # clockwise on the chart (north up, east right): source to starboard
        q_n, q_e = sn + orbit_m * math.cos(th), se + orbit_m * math.sin(th)
        psi = th + 0.5 * math.pi
        geo = geometry(sn, se, q_n, q_e, psi, True)
        g = model.inverse_snr(geo.r)[0]
        z = geo.h + math.sqrt(variance(model, geo.h, g)[0]) * float(rng.standard_normal())
        z = math.pi - z if z > 0.5 * math.pi else (-math.pi - z if z < -0.5 * math.pi else z)
        shots.append((t, z, g, q_n, q_e, psi))
        truth.append((sn, se, vn, ve))
    return shots, truth


def track(tracker: Tracker, shots: list[Shot], truth_side: int | None = None) -> Tracker:
    """Feed every bearing; with ``truth_side`` the side is given at the start."""
    for t, z, g, q_n, q_e, psi in shots:
        if not tracker.started:
            tracker.start(t, z, q_n, q_e, psi)
            if truth_side is not None:
                tracker.set_side(truth_side, "given")
            continue
        tracker.update(t, z, g, q_n, q_e, psi)
        if truth_side is None:
            tracker.try_resolve_by_turns()
    return tracker


def nees(x: list[float], P: list[list[float]], truth: Truth, dim: int) -> float:
    e = np.array(x[:dim]) - np.array(truth[:dim])
    return float(e @ np.linalg.solve(np.array(P)[:dim, :dim], e))


@dataclass(frozen=True, slots=True)
class CvOutcome:
    runs: int
    nees4: float  # mean over runs, 4-state (consistent: 4)
    nees2: float  # mean, position (consistent: 2)
    rw_nees2: float  # the random walk on the same bearings
    rmse_m: float
    rw_rmse_m: float
    vel_rmse_mps: float
    restarts: int
    rw_restarts: int


def cv_consistency(runs: int, speed_mps: float, duration_s: float, seed: int = 1,
                   cfg: TrackerConfig | None = None) -> CvOutcome:
    cfg = cfg or matched_config()
    model = noise_model()
    n4, n2, rw2, sq, rw_sq, vsq = [], [], [], [], [], []
    restarts = rw_restarts = 0
    for i in range(runs):
        shots, truth = bearings(seed * 1000 + i, speed_mps, duration_s, model)
        cv = track(make_tracker(replace(cfg, source_model="constant_velocity"), model, math.radians(75.0)), shots, 1)
        rw = track(make_tracker(replace(cfg, source_model="random_walk"), model, math.radians(75.0)), shots, 1)
        b, r = cv.best(), rw.best()
        assert b is not None and r is not None
        n4.append(nees(b.x, b.P, truth[-1], 4))
        n2.append(nees(b.x, b.P, truth[-1], 2))
        rw2.append(nees(r.x, r.P, truth[-1], 2))
        sq.append((b.x[0] - truth[-1][0]) ** 2 + (b.x[1] - truth[-1][1]) ** 2)
        rw_sq.append((r.x[0] - truth[-1][0]) ** 2 + (r.x[1] - truth[-1][1]) ** 2)
        vsq.append((b.x[2] - truth[-1][2]) ** 2 + (b.x[3] - truth[-1][3]) ** 2)
        restarts += cv.restarts
        rw_restarts += rw.restarts
    return CvOutcome(runs, float(np.mean(n4)), float(np.mean(n2)), float(np.mean(rw2)), math.sqrt(np.mean(sq)),
                     math.sqrt(np.mean(rw_sq)), math.sqrt(np.mean(vsq)), restarts, rw_restarts)


def selection(runs: int, speed_mps: float, duration_s: float, seed: int = 1,
              cfg: TrackerConfig | None = None) -> tuple[float, float]:
    """(fraction of runs reporting CV at the end, mean number of switches) for ``auto``."""
    cfg = replace(cfg or matched_config(), source_model="auto")
    model = noise_model()
    cv_end = switches = 0
    for i in range(runs):
        shots, _ = bearings(seed * 1000 + 500 + i, speed_mps, duration_s, model)
        tr = track(make_tracker(cfg, model, math.radians(75.0)), shots)
        assert isinstance(tr, ModelSelectingTracker)
        cv_end += tr.active_name == "constant_velocity"
        switches += tr.switches
    return cv_end / max(1, runs), switches / max(1, runs)


def table(runs: int = 50, seed: int = 1, duration_s: float = 900.0) -> str:
    lines = [
        f"moving source (issue 8): one vehicle orbiting the source at {ORBIT_M:.0f} m, {SPEED_MPS} m/s, source to "
        f"starboard; {runs} runs x {duration_s:.0f} s, random source heading, seed {seed}",
        "  NEES at the end, mean over runs (consistent: 4 for the 4-state, 2 for the position); side given",
        f"{'speed m/s':>9}{'CV NEES4':>10}{'CV NEES2':>10}{'RW NEES2':>10}{'CV RMSE m':>11}{'RW RMSE m':>11}"
        f"{'CV vel m/s':>11}{'CV rst':>8}{'RW rst':>8}",
    ]
    for speed in (0.0, 0.16, 0.3):
        o = cv_consistency(runs, speed, duration_s, seed)
        lines.append(f"{speed:>9.2f}{o.nees4:>10.2f}{o.nees2:>10.2f}{o.rw_nees2:>10.2f}{o.rmse_m:>11.2f}"
                     f"{o.rw_rmse_m:>11.2f}{o.vel_rmse_mps:>11.3f}{o.restarts:>8d}{o.rw_restarts:>8d}")
    lines += ["", "  auto model selection (mirror logic on): runs reporting CV at the end, switches per run",
              f"{'speed m/s':>9}{'CV at end':>11}{'switches':>10}"]
    for speed in (0.0, 0.16, 0.3):
        frac, sw = selection(runs, speed, duration_s, seed)
        lines.append(f"{speed:>9.2f}{frac:>11.2f}{sw:>10.2f}")
    return "\n".join(lines)
