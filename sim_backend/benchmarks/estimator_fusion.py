"""``cotrack benchmark estimator``, fusion rules (issue 7 item 13): the paper's mean (eq. 5),
covariance intersection and the information sum, side by side on the same bearings.

Two vehicles orbit a wandering source (a random walk of the filter's own process noise,
``tracker.process_noise_m2_per_s``, so that without fusion the filter is consistent)
clockwise (``estimator_cv.bearings``), a quarter of an orbit apart, vehicle 1 at 60 m and
vehicle 2 at 200 m (its bearings are about 40 times noisier in variance, and each carries
1/r^2 of the cross-range information: 400 times less information per bearing; the
teammate is the much weaker estimate, as in the issue's example). Each runs its own
tracker (random walk, side given at the start; ``estimator_cv.matched_config``) on its own
bearings and sends its estimate every ``INTERVAL_S`` (staggered by half an interval); a
packet arrives ``DELAY_S`` later unless lost (``LOSS``), is time-aligned and fused by the
rule. Every rule sees the same bearings and the same losses (common random numbers);
``none`` does not fuse.

Per rule, over both vehicles and all runs: divergences (final error > ``DIVERGED_M``),
RMSE of the final error over the rest (both, and per vehicle), the position NEES ``e^T P^-1 e`` sampled every
10 s over the second half of each run (mean and median; consistent: mean 2, median 1.39)
and the fraction of those samples above the chi-square 99.9 % point (13.8; consistent:
0.1 %).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim_backend.benchmarks.estimator_cv import Shot, bearings, matched_config, noise_model
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.source_model import RandomWalkSource
from vehicle.estimation.tracker import MirrorTracker

RULES = ("none", "paper", "ci", "information")
ORBITS_M = (60.0, 200.0)
INTERVAL_S = 20.0
DELAY_S = 3.0
LOSS = 0.3
DIVERGED_M = 10.0
CHI2_2_999 = 13.82


def _run(seed: int, rule: str, duration_s: float) -> list[tuple[float, list[float]]]:
    """One run: per vehicle (final error m, NEES samples of the second half)."""
    model = noise_model()
    rng = np.random.default_rng(seed)
    phase = float(rng.uniform(-math.pi, math.pi))
    cfg = replace(matched_config(), fusion="ci" if rule == "none" else rule)
    # the source wanders as the filter's random walk says (q per axis per second)
    walk = np.cumsum(rng.normal(0.0, math.sqrt(cfg.process_noise_m2_per_s), (int(duration_s), 2)), axis=0)
    shots: list[list[Shot]] = []
    truths: list[tuple[float, float, float, float]] = []
    for i, orbit in enumerate(ORBITS_M):
        s, truths = bearings(seed * 10 + i, 0.0, duration_s, model, orbit, phase + 0.5 * math.pi * i,
                         walk=[(float(a), float(b)) for a, b in walk])
        shots.append(s)
    trackers = [MirrorTracker(cfg, model, math.radians(75.0), RandomWalkSource(cfg.process_noise_m2_per_s))
                for _ in ORBITS_M]
    lost = rng.random(int(duration_s // INTERVAL_S) * 2 + 4) < LOSS
    in_flight: list[tuple[float, int, TeammateEstimate]] = []
    samples: list[list[float]] = [[], []]
    packets = 0
    for k in range(len(shots[0])):
        t = shots[0][k][0]
        for i, tr in enumerate(trackers):
            _, z, g, q_n, q_e, psi = shots[i][k]
            if not tr.started:
                tr.start(t, z, q_n, q_e, psi)
                tr.set_side(1, "given")
            else:
                tr.update(t, z, g, q_n, q_e, psi)
        for i, tr in enumerate(trackers):  # sends, staggered by half an interval
            best = tr.best()
            if rule != "none" and best is not None and (t + 0.5 * INTERVAL_S * i) % INTERVAL_S == 0.0:
                if not lost[packets]:
                    est = TeammateEstimate(i + 1, best.x[:2], [row[:2] for row in best.P[:2]], True, t)
                    in_flight.append((t + DELAY_S, 1 - i, est))
                packets += 1
        for _arrival, dest, est in [f for f in in_flight if f[0] <= t]:
            trackers[dest].predict(t)
            trackers[dest].fuse([est])
        in_flight = [f for f in in_flight if f[0] > t]
        truth = truths[k]
        if t >= 0.5 * duration_s and t % 10.0 == 0.0:
            for i, tr in enumerate(trackers):
                b = tr.best()
                assert b is not None
                e = np.array([b.x[0] - truth[0], b.x[1] - truth[1]])
                samples[i].append(float(e @ np.linalg.solve(np.array(b.P)[:2, :2], e)))
    out = []
    for i, tr in enumerate(trackers):
        b = tr.best()
        assert b is not None
        out.append((math.hypot(b.x[0] - truth[0], b.x[1] - truth[1]), samples[i]))
    return out


def table(runs: int = 50, seed: int = 1, duration_s: float = 600.0) -> str:
    lines = [
        f"fusion rules (issue 7 item 13): 2 vehicles orbiting a wandering source at {ORBITS_M[0]:.0f} m and "
        f"{ORBITS_M[1]:.0f} m, pi/2 apart; {runs} runs x {duration_s:.0f} s, seed {seed}",
        f"  estimates sent every {INTERVAL_S:.0f} s, {100 * LOSS:.0f} % lost, {DELAY_S:.0f} s late, time-aligned; "
        "same bearings and losses for every rule",
        f"  diverged: final error > {DIVERGED_M:.0f} m; NEES every 10 s over the second half "
        "(consistent: mean 2, median 1.39, 0.1 % above 13.8)",
        f"{'rule':<13}{'diverged':>9}{'RMSE m':>9}{'v1 m':>7}{'v2 m':>7}{'mean NEES':>11}{'med NEES':>10}"
        f"{'NEES>13.8':>11}",
    ]

    def rmse(errs: list[float]) -> float:
        ok = [e for e in errs if e <= DIVERGED_M]
        return math.sqrt(sum(e * e for e in ok) / len(ok)) if ok else math.nan

    for rule in RULES:
        finals: list[list[float]] = [[], []]
        nees: list[float] = []
        for r in range(runs):
            for i, (err, s) in enumerate(_run(seed * 100_000 + r, rule, duration_s)):
                finals[i].append(err)
                nees += s
        both = finals[0] + finals[1]
        div = sum(e > DIVERGED_M for e in both)
        arr = np.array(nees)
        lines.append(f"{rule:<13}{f'{div}/{len(both)}':>9}{rmse(both):>9.2f}{rmse(finals[0]):>7.2f}"
                     f"{rmse(finals[1]):>7.2f}{arr.mean():>11.2f}{float(np.median(arr)):>10.2f}"
                     f"{100 * float(np.mean(arr > CHI2_2_999)):>10.1f}%")
    return "\n".join(lines)
