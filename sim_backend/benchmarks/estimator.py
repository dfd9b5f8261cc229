"""``cotrack benchmark estimator``: GEKF accuracy against the per-trajectory Cramer-Rao bound,
and the cost of one GEKF predict + update (math.md 1.4, 2 and 6.2).

Accuracy (the static-source Monte Carlo of math.md 1.4): a static source at about 144 m
closest-approach range, two sensors 40 m apart in trail on one track at 1 m/s (straight
legs heading east, or a gentle constant starboard turn with ``path="turn"``), one bearing per
sensor every second. The source's along-track position is drawn per run, so every run
has its own geometry. Bearings follow the ambiguous model (math.md 2.1) at the TRUE
geometry, ``z = h(x) + v``, ``v ~ N(0, sigma(x))`` with the filter's own noise law
(``ArrayConfig(snr_ref_db=0).noise_model()``: sigma ~ (0.9 deg)^2 at 144 m broadside);
a value beyond endfire is folded back as the world does. The filter starts as cotrack's
tracker does (``MirrorTracker.start`` with the default ``TrackerConfig``; the side is given,
since this benchmark is about the update, not the mirror logic): at the first bearing of
the lead sensor, on the range guess (150 m) along it, with 80 m of range and 10 m of
cross-range standard deviation. A diagnosis row starts it instead from math.md 1.4's
``N(x + e0, (60 m)^2 I)``, ``e0 ~ N(0, (60 m)^2 I)``. Both sensors' bearings go
sequentially into ONE filter (a centralized estimate) for every variant (robust, newton,
paper_literal, ekf) and every noise source: ``measured`` gives the filter the true inverse
SNR of each bearing, ``range_model`` lets it use g(r) at its own estimate. All eight
configurations see the same random numbers (common random numbers).

Reported per configuration: divergences (final error > 5 m), RMSE of the final error over
the other runs, the median NEES ``e^T P^-1 e`` over those runs (2-D: 1.39 when consistent),
and the per-trajectory bound of math.md 6.2 for a static source (F = I, Q = 0):
``J_K = P0^-1 + sum_k sum_i U_i(x_true)``, bound = ``sqrt(mean_runs tr J_K^-1)``. With
``measured`` the variance carries no information about x, so ``U = a a^T/sigma``; with
``range_model`` the full ``U = a a^T/sigma + b b^T/(2 sigma^2)`` (``objective.information``
with variance_info "none" / "full"). The gate is on the innovation, ``zeta^2/(a^T P a +
sigma)``; math.md 1.4's pseudo-code gates on ``zeta^2/sigma``, which with a weak prior
rejects most bearings until the prior happens to line up (an earlier version of this
benchmark measured 51/100 robust divergences that way).

The other sections live in their own modules: the angular variance information at
bearing and signal fidelity (``estimator_angular``), the fusion rules (``estimator_fusion``),
the constant-velocity source and model selection (``estimator_cv``), and the cost of one
predict + update against a plain-float EKF in the same run (``estimator_cost``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from hal.linux.clock import HostStopwatch
from sim_backend.benchmarks import estimator_angular, estimator_cost, estimator_cv, estimator_fusion
from vehicle.config.vehicle_config import ArrayConfig, TrackerConfig
from vehicle.control.objective import ObjectiveSettings, information
from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.estimation.gekf import GekfSettings, NoiseSource, Variant, update
from vehicle.estimation.source_model import RandomWalkSource
from vehicle.geometry import wrap_pi

Path = Literal["straight", "turn"]
VARIANTS: tuple[Variant, ...] = ("robust", "newton", "paper_literal", "ekf")
NOISE_SOURCES: tuple[NoiseSource, ...] = ("measured", "range_model")
SNR_REF_DB = 0.0  # sigma ~ (0.9 deg)^2 at 144 m broadside with the default array
RANGE_M = 144.0
BASELINE_M = 40.0
SPEED_MPS = 1.0
TURN_RADIUS_M = 1000.0  # path="turn": starboard turn, 0.057 deg/s, 11 deg over 200 s
PRIOR_STD_M = 60.0
DIVERGED_M = 5.0
TARGET_RATIO = 1.5
HALF_PI = 0.5 * math.pi

# one bearing: (z, q_n, q_e, psi, g_true)
Shot = tuple[float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class Run:
    x_true: tuple[float, float]
    x0: tuple[float, float]
    P0: tuple[float, float, float]  # (p_NN, p_NE, p_EE)
    shots: list[list[Shot]]  # per step, per sensor


def noise_model() -> NoiseModel:
    return replace(ArrayConfig(), snr_ref_db=SNR_REF_DB).noise_model()


def sensor_poses(steps: int, path: Path) -> list[list[tuple[float, float, float]]]:
    """Per step (1 s), per sensor: (north, east, heading). Both on one track, 40 m in trail."""
    out = []
    for k in range(steps):
        poses = []
        for lag in (0.0, BASELINE_M):
            s = k * SPEED_MPS - lag  # arc length along the track
            if path == "straight":
                poses.append((0.0, s, HALF_PI))
            else:  # start heading east, turn to starboard about a centre to the south
                th = s / TURN_RADIUS_M
                poses.append((-TURN_RADIUS_M * (1.0 - math.cos(th)), TURN_RADIUS_M * math.sin(th), HALF_PI + th))
        out.append(poses)
    return out


def tracker_prior(shot: Shot, x_true: tuple[float, float]) -> tuple[tuple[float, float], tuple[float, float, float]]:
    """The prior ``MirrorTracker.start`` builds from a first bearing, on the true side."""
    z, q_n, q_e, psi, _g = shot
    side = 1.0 if wrap_pi(math.atan2(x_true[1] - q_e, x_true[0] - q_n) - psi) >= 0.0 else -1.0
    tc = TrackerConfig()
    beta = psi + side * (z + HALF_PI)
    ln, le = math.cos(beta), math.sin(beta)
    sr, sc = tc.initial_range_std_m, tc.initial_cross_std_m
    x0 = (q_n + tc.initial_range_m * ln, q_e + tc.initial_range_m * le)
    p_nn = sr * sr * ln * ln + sc * sc * le * le
    p_ee = sr * sr * le * le + sc * sc * ln * ln
    return x0, (p_nn, (sr * sr - sc * sc) * ln * le, p_ee)


def draw_runs(runs: int, seed: int, steps: int, path: Path, model: NoiseModel, prior: str = "tracker") -> list[Run]:
    rng = np.random.default_rng(seed)
    poses = sensor_poses(steps, path)
    leg = steps * SPEED_MPS
    out = []
    for _ in range(runs):
        x_true = (RANGE_M, float(rng.uniform(0.3 * leg, 0.7 * leg)))
        e0 = rng.normal(0.0, PRIOR_STD_M, 2)
        v = rng.standard_normal((steps, 2))
        shots: list[list[Shot]] = []
        for k, step_poses in enumerate(poses):
            row = []
            for i, (q_n, q_e, psi) in enumerate(step_poses):
                geo = geometry(x_true[0], x_true[1], q_n, q_e, psi, True)
                g = model.inverse_snr(geo.r)[0]
                z = geo.h + math.sqrt(variance(model, geo.h, g)[0]) * float(v[k, i])
                if z > HALF_PI:  # the cone angle cannot exceed endfire: fold back
                    z = math.pi - z
                elif z < -HALF_PI:
                    z = -math.pi - z
                row.append((z, q_n, q_e, psi, g))
            shots.append(row)
        if prior == "tracker":
            x0, P0 = tracker_prior(shots[0][0], x_true)
        else:
            x0, P0 = (x_true[0] + float(e0[0]), x_true[1] + float(e0[1])), (PRIOR_STD_M**2, 0.0, PRIOR_STD_M**2)
        out.append(Run(x_true, x0, P0, shots))
    return out


def trace_bound(run: Run, model: NoiseModel, full: bool) -> float:
    """tr J_K^-1, J_K = P0^-1 + sum_k sum_i U_i(x_true) (math.md 6.2, static source)."""
    st = ObjectiveSettings(noise=model, variance_info="full" if full else "none", prior_std_m=PRIOR_STD_M)
    p11, p12, p22 = run.P0
    pdet = p11 * p22 - p12 * p12
    j11, j12, j22 = p22 / pdet, -p12 / pdet, p11 / pdet
    for row in run.shots:
        u = information(run.x_true[0], run.x_true[1], [(s[1], s[2], s[3]) for s in row], st, with_prior=False)
        j11 += u[0]
        j12 += u[1]
        j22 += u[2]
    return (j11 + j22) / (j11 * j22 - j12 * j12)


@dataclass(frozen=True, slots=True)
class Outcome:
    diverged: int
    rmse_m: float
    median_nees: float
    gated_per_run: float


def filter_runs(runs: list[Run], model: NoiseModel, settings: GekfSettings) -> Outcome:
    """Every run through one filter, from its own prior."""
    src = RandomWalkSource(q_m2_per_s=0.0)
    measured = settings.noise_source == "measured"
    sq: list[float] = []
    nees: list[float] = []
    diverged = gated = 0
    for run in runs:
        x = list(run.x0)
        P = [[run.P0[0], run.P0[1]], [run.P0[1], run.P0[2]]]
        for row in run.shots:
            x, P = src.predict(x, P, 1.0)
            for z, q_n, q_e, psi, g in row:
                res = update(x, P, z, q_n, q_e, psi, model, settings, g if measured else None)
                if res.accepted:
                    x, P = res.x, res.P
                elif res.reason == "gate":
                    gated += 1
        e_n, e_e = x[0] - run.x_true[0], x[1] - run.x_true[1]
        e2 = e_n * e_n + e_e * e_e
        if not e2 <= DIVERGED_M**2:
            diverged += 1
            continue
        sq.append(e2)
        det = P[0][0] * P[1][1] - P[0][1] * P[1][0]
        nees.append((P[1][1] * e_n * e_n - 2.0 * P[0][1] * e_n * e_e + P[0][0] * e_e * e_e) / det)
    rmse = math.sqrt(sum(sq) / len(sq)) if sq else math.nan
    med = float(np.median(nees)) if nees else math.nan
    return Outcome(diverged, rmse, med, gated / max(1, len(runs)))


# ----------------------------------------------------------------------------- cost
def time_predict_update_us(calls: int = 20000) -> tuple[float, float]:
    """(GEKF 2-state predict + update as the vehicles run it, inline plain-float EKF) in CPU
    microseconds per call, best of interleaved batches (``estimator_cost``)."""
    res = estimator_cost.measure(calls, repeats=3)
    return res["GEKF 2-state, b = 0 (vehicle code)"][0], res["plain-float 2-state EKF (inline)"][0]


# ----------------------------------------------------------------------------- table
def _row(label: str, ns: str, out: Outcome, bound: float, runs: int) -> str:
    return (f"{label:<16}{ns:<13}{f'{out.diverged}/{runs}':>9}{out.rmse_m:>9.3f}{bound:>9.3f}"
            f"{out.rmse_m / bound:>12.2f}{out.median_nees:>10.2f}{out.gated_per_run:>11.1f}")


SECTIONS = ("variants", "angular", "fusion", "cv", "cost")


def variants_table(runs: int, seed: int, steps: int, path: Path) -> str:
    """The GEKF variants on the static-source Monte Carlo (module docstring)."""
    watch = HostStopwatch()
    model = noise_model()
    geo = geometry(RANGE_M, 0.0, 0.0, 0.0, HALF_PI, True)
    sigma_b = variance(model, geo.h, model.inverse_snr(RANGE_M)[0])[0]
    drawn = draw_runs(runs, seed, steps, path, model)
    bounds = {full: math.sqrt(sum(trace_bound(r, model, full) for r in drawn) / max(1, len(drawn)))
              for full in (False, True)}
    how = ("straight legs heading east" if path == "straight"
           else f"a constant starboard turn of radius {TURN_RADIUS_M:.0f} m")
    lines = [
        f"GEKF static-source Monte Carlo (math.md 1.4, 6.2): {runs} runs x {steps} s, seed {seed}",
        f"  geometry: 2 sensors 40 m apart in trail, {SPEED_MPS:.0f} m/s on {how}; source at "
        f"{RANGE_M:.0f} m closest approach, along-track position drawn per run in [0.3, 0.7] x leg",
        f"  bearings 1 Hz per sensor, ambiguous model at the true geometry, sigma(x_true) = "
        f"({math.degrees(math.sqrt(sigma_b)):.2f} deg)^2 at {RANGE_M:.0f} m broadside (snr_ref_db = "
        f"{SNR_REF_DB:g}, eps = {model.eps:g}, floor {math.degrees(math.sqrt(model.sigma0_rad2)):.1f} deg)",
        "  prior: cotrack's tracker start (first bearing, 150 m range guess, std 80 m range x 10 m cross);"
        " both sensors fed sequentially into one centralized filter",
        f"  diverged: final error > {DIVERGED_M:.0f} m; RMSE, median NEES (consistent: 1.39) over the others",
        "  bound: sqrt(mean_runs tr J_K^-1), J_K = P0^-1 + sum_k sum_i U_i(x_true); U = a a^T/sigma for "
        "measured, full U = a a^T/sigma + b b^T/(2 sigma^2) for range_model",
        "  b kept (angular_variance_info true) unless the label says b = 0",
        "",
        f"{'variant':<16}{'sigma from':<13}{'diverged':>9}{'RMSE m':>9}{'bound m':>9}{'RMSE/bound':>12}"
        f"{'med NEES':>10}{'gated/run':>11}",
    ]
    robust_ok: list[bool] = []
    for ns in NOISE_SOURCES:
        bound = bounds[ns == "range_model"]
        for variant in VARIANTS:
            out = filter_runs(drawn, model, GekfSettings(variant=variant, noise_source=ns))
            if variant == "robust":
                robust_ok.append(out.diverged == 0 and out.rmse_m <= TARGET_RATIO * bound)
            lines.append(_row(variant, ns, out, bound, runs))
        b0 = filter_runs(drawn, model, GekfSettings(variant="robust", noise_source=ns, angular_info=False))
        lines.append(_row("robust b = 0", ns, b0, bound, runs))
    verdict = "met" if robust_ok and all(robust_ok) else "NOT met"
    lines += [f"target: robust has 0 divergences and RMSE <= {TARGET_RATIO} x bound (both noise sources): "
              f"{verdict}",
              "",
              f"diagnosis: math.md 1.4's prior N(x_true + e0, ({PRIOR_STD_M:.0f} m)^2 I), e0 ~ N(0, (60 m)^2 I);"
              " and robust without its gate"]
    gaussian = draw_runs(runs, seed, steps, path, model, prior="gaussian")
    for ns in NOISE_SOURCES:
        gb = math.sqrt(sum(trace_bound(r, model, ns == "range_model") for r in gaussian) / max(1, len(gaussian)))
        for variant in ("robust", "paper_literal"):
            out = filter_runs(gaussian, model, GekfSettings(variant=variant, noise_source=ns))
            lines.append(_row(f"{variant[:9]} N(60m)", ns, out, gb, runs))
        ungated = GekfSettings(variant="robust", noise_source=ns, gate_chi2=math.inf)
        lines.append(_row("robust no gate", ns, filter_runs(drawn, model, ungated), bounds[ns == "range_model"], runs))
    mc_s = watch.elapsed_s()
    updates = (2 * len(VARIANTS) + 4) * len(NOISE_SOURCES) * runs * steps
    lines.append(f"Monte Carlo wall time {mc_s:.1f} s for {updates} updates "
                 f"({1e6 * mc_s / max(1, updates):.1f} us per update, bearing synthesis and bounds included)")
    return "\n".join(lines)


def run(runs: int = 100, seed: int = 1, steps: int = 200, path: Path = "straight",
        timing_calls: int = 20000, sections: tuple[str, ...] = SECTIONS) -> str:
    """The tables of ``sections`` as one printable string: the GEKF variants, the angular
    variance information at bearing and signal fidelity (``estimator_angular``; signal
    runs: half of ``runs``), the fusion rules (``estimator_fusion``), the moving source
    (``estimator_cv``) and the cost (``estimator_cost``)."""
    parts = []
    for name in sections:
        watch = HostStopwatch()
        cpu0 = watch.process_cpu_s()
        if name == "variants":
            text = variants_table(runs, seed, steps, path)
        elif name == "angular":
            text = estimator_angular.table(runs, seed, signal_runs=max(1, runs // 2))
        elif name == "fusion":
            text = estimator_fusion.table(max(1, runs // 2), seed)
        elif name == "cv":
            text = estimator_cv.table(max(1, runs // 2), seed)
        elif name == "cost":
            text = estimator_cost.table(timing_calls)
        else:
            raise ValueError(f"unknown section {name!r}; have {SECTIONS}")
        parts.append(text + f"\n[{name}: {watch.elapsed_s():.1f} s wall, {watch.process_cpu_s() - cpu0:.1f} s CPU]")
    return "\n\n".join(parts)


if __name__ == "__main__":
    print(run())
