"""``cotrack benchmark estimator``, the angular variance information (issue 7 item 14): the GEKF
with ``b = sigma_v tau a`` kept (the paper's eq. 4) and with ``b = 0``
(``tracker.angular_variance_info: false``), on the same bearings, at bearing and at signal
fidelity, on a pass that sees the source from near bow endfire to near stern endfire.

Geometry ("pass"): two sensors 40 m apart in trail run east at 1 m/s along north = 0 for
``DURATION_S``; the static source sits at north = d, east = 0, d drawn per run in
[``D_MIN_M``, ``D_MAX_M``], so the first bearings come from about 220 m ahead, 56-77 deg off
broadside. As on a vehicle, bearings are used within the detection range (220 m) and
within 75 deg of broadside (``array.max_abs_bearing_rad``); the table states the share
beyond 60 deg.

* bearing fidelity: the world's model (``World.bearings``): ``z = h + v``,
  ``v ~ N(0, sigma(x_true))`` with the scenarios' SNR law (-10 dB per element at 100 m),
  folded at endfire; the reported SNR is off by N(0, 0.5 dB).
* signal fidelity: the TWA1 emulator (``ArrayEmulator``, world truth in, datagrams out, the
  level calibrated as in a ``--fidelity signal`` mission: ``sim_setup.emulator_config``)
  through the real decoder, reassembler and ``BearingPipeline`` with the driver's settings
  (``ArrayDriverConfig().pipeline``: 512 S/s, 32-sample blocks, K = 16, Bartlett, CFAR
  detector with 3-of-4 persistence); only detected bearings, with the SNR they measured.

The filter: robust GEKF, measured SNR, started as the tracker starts it (first bearing, 150 m
range guess, the cross-range std from that bearing's std) on the true side, both sensors
into one filter, with no process noise (the source is static, as the bound assumes) and
with the tracker's random walk (``tracker.process_noise_m2_per_s``). Reported: divergences (final
error > ``DIVERGED_M``), RMSE of the final error over the rest, the per-trajectory bound
``sqrt(mean tr J^-1)``, ``J = P0^-1 + sum a a^T / var``, with ``var = sigma(x_true)`` at
bearing fidelity and the raw-data CRB_sto at the true per-snapshot SNR at signal fidelity
(a bound on any estimator from those snapshots; math.md 3.3, 6.1), and the median and mean
NEES (consistent: 1.39 and 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from drivers.hydrophone_array.config import ArrayDriverConfig
from drivers.hydrophone_array.protocol import decode_datagram
from drivers.hydrophone_array.reassembly import Reassembler
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, Truth
from sim_backend.devices.hydrophone_array.sim_setup import emulator_config
from vehicle.acoustics.beamformer import crb_stochastic_rad2
from vehicle.acoustics.pipeline import BearingPipeline
from vehicle.acoustics.spectral import tone_gain_db
from vehicle.config.vehicle_config import ArrayConfig, TrackerConfig
from vehicle.estimation.bearing_model import NoiseModel, geometry, variance
from vehicle.estimation.gekf import GekfSettings, update
from vehicle.estimation.tracker import MirrorTracker
from vehicle.geometry import wrap_pi

SNR_REF_DB = -10.0  # the scenarios' acoustics.snr_ref_db
DETECTION_M = 220.0
MAX_ABS_H = math.radians(75.0)
D_MIN_M, D_MAX_M = 50.0, 150.0
START_E_M = -220.0
BASELINE_M = 40.0
DURATION_S = 480
DIVERGED_M = 10.0
Q_TRACKER = TrackerConfig().process_noise_m2_per_s
HALF_PI = 0.5 * math.pi

# one bearing: (t, z, g_measured, q_n, q_e, psi, var_bound)
Shot = tuple[float, float, float, float, float, float, float]


def array_config() -> ArrayConfig:
    return replace(ArrayConfig(), snr_ref_db=SNR_REF_DB)


def pose(t: float, i: int) -> tuple[float, float, float]:
    """Sensor i at time t: (north, east, heading)."""
    return 0.0, START_E_M + t - BASELINE_M * i, HALF_PI


def _usable(x: tuple[float, float], q_n: float, q_e: float, psi: float) -> bool:
    geo = geometry(x[0], x[1], q_n, q_e, psi, True)
    return geo.r <= DETECTION_M and abs(geo.h) <= MAX_ABS_H


def bearing_shots(x: tuple[float, float], rng: np.random.Generator, model: NoiseModel) -> list[Shot]:
    out = []
    for k in range(1, DURATION_S + 1):
        for i in range(2):
            q_n, q_e, psi = pose(float(k), i)
            geo = geometry(x[0], x[1], q_n, q_e, psi, True)
            g = model.inverse_snr(geo.r)[0]
            sig = variance(model, geo.h, g)[0]
            z = geo.h + math.sqrt(sig) * float(rng.standard_normal())
            z = math.pi - z if z > HALF_PI else (-math.pi - z if z < -HALF_PI else z)
            g_meas = g * 10.0 ** (0.05 * float(rng.standard_normal()))  # 0.5 dB error in the reported SNR
            if geo.r <= DETECTION_M and abs(z) <= MAX_ABS_H:
                out.append((float(k), z, g_meas, q_n, q_e, psi, sig))
    return out


class _Collector:
    """The emulator's data endpoint: keeps what it sends."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sent.append(data)


class _Clock:
    def now_s(self) -> float:
        return 0.0

    def utc_s(self) -> float:
        return 1.7e9


def signal_shots(x: tuple[float, float], rng: np.random.Generator, model: NoiseModel) -> list[Shot]:
    """Bearings of both sensors through emulator -> TWA1 -> reassembly -> pipeline (module docstring)."""
    a = array_config()
    drv = ArrayDriverConfig()
    pcfg = drv.pipeline(a)
    lam = a.sound_speed_mps / a.design_freq_hz
    gain_db = tone_gain_db(drv.block_samples, "hann")
    out: list[Shot] = []
    for i in range(2):
        link = _Collector()
        emu = ArrayEmulator(replace(emulator_config(a, 0.0), tow_length_m=0.0), link, _Clock(), rng,  # type: ignore[arg-type]
                            model.snr_db, dest=("host", 5601), streaming=True)
        reasm = Reassembler(block_samples=drv.block_samples)
        pipe = BearingPipeline(pcfg)
        t0_utc = _Clock().utc_s()
        step = 0.25
        for k in range(1, int(DURATION_S / step) + 1):
            t = k * step
            n, e, psi = pose(t, i)
            emu.observe(Truth(t, n, e, psi, x[0], x[1]))
            emu.step(t)
            for raw in link.sent:
                for b in reasm.feed(decode_datagram(raw)):
                    res = pipe.process(b.iq, b.rate_hz, b.lo_hz, b.t_ns * 1e-9 - t0_utc)
                    if res is None or not res.detected or abs(res.h_rad) > MAX_ABS_H:
                        continue
                    q_n, q_e, psi_r = pose(res.t_s, i)
                    geo = geometry(x[0], x[1], q_n, q_e, psi_r, True)
                    if geo.r > DETECTION_M:
                        continue
                    snr_bin = 10.0 ** ((model.snr_db(geo.r) + gain_db) / 10.0)
                    crb = crb_stochastic_rad2(geo.h, snr_bin, pcfg.snapshots, a.elements, a.spacing_m, lam)
                    out.append((res.t_s, res.h_rad, 10.0 ** (-res.snr_db / 10.0), q_n, q_e, psi_r, crb))
            link.sent.clear()
    out.sort(key=lambda s: s[0])
    return out


def prior(shot: Shot, x: tuple[float, float]) -> tuple[list[float], list[list[float]]]:
    """``MirrorTracker.start`` from this bearing, on the true side."""
    t, z, g, q_n, q_e, psi, _ = shot
    side = 1 if wrap_pi(math.atan2(x[1] - q_e, x[0] - q_n) - psi) >= 0.0 else -1
    tr = MirrorTracker(TrackerConfig(), array_config().noise_model(), MAX_ABS_H)
    tr.start(t, z, q_n, q_e, psi, g_measured=g)
    tr.set_side(side, "given")
    best = tr.best()
    assert best is not None
    return best.x, best.P


def bound_trace(x: tuple[float, float], shots: list[Shot], P0: list[list[float]]) -> float:
    J = np.linalg.inv(np.array(P0))
    for _, _, _, q_n, q_e, psi, var in shots[1:]:
        geo = geometry(x[0], x[1], q_n, q_e, psi, True)
        a = np.array([geo.a_n, geo.a_e])
        J += np.outer(a, a) / var
    return float(np.trace(np.linalg.inv(J)))


def run_filter(x_true: tuple[float, float], shots: list[Shot], model: NoiseModel,
               settings: GekfSettings, q_m2_per_s: float = 0.0) -> tuple[float, float]:
    """(final error m, final NEES); the filter starts at the first bearing; random-walk
    process noise ``q_m2_per_s`` (0: a static filter for the static source, as the bound)."""
    x, P = prior(shots[0], x_true)
    t_last = shots[0][0]
    for t, z, g, q_n, q_e, psi, _ in shots[1:]:
        if q_m2_per_s > 0.0 and t > t_last:
            q = q_m2_per_s * (t - t_last)
            P = [[P[0][0] + q, P[0][1]], [P[1][0], P[1][1] + q]]
        t_last = max(t_last, t)
        res = update(x, P, z, q_n, q_e, psi, model, settings, g)
        if res.accepted:
            x, P = res.x, res.P
    e = np.array([x[0] - x_true[0], x[1] - x_true[1]])
    return float(np.hypot(*e)), float(e @ np.linalg.solve(np.array(P), e))


@dataclass(frozen=True, slots=True)
class Row:
    fidelity: str
    angular: bool
    q_m2_per_s: float
    diverged: int
    runs: int
    rmse_m: float
    bound_m: float
    median_nees: float
    mean_nees: float
    beyond_60: float
    bearings: float


def rows(runs: int, seed: int, fidelities: tuple[str, ...] = ("bearing", "signal"),
         signal_runs: int | None = None) -> list[Row]:
    model = array_config().noise_model()
    out = []
    for fid in fidelities:
        rng = np.random.default_rng(seed + (0 if fid == "bearing" else 7919))
        drawn = []
        for _ in range(runs if fid == "bearing" or signal_runs is None else signal_runs):
            x = (float(rng.uniform(D_MIN_M, D_MAX_M)), 0.0)
            shots = bearing_shots(x, rng, model) if fid == "bearing" else signal_shots(x, rng, model)
            drawn.append((x, shots))
        bound = math.sqrt(np.mean([bound_trace(x, s, prior(s[0], x)[1]) for x, s in drawn]))
        beyond = float(np.mean([abs(s[1]) > math.radians(60.0) for _, shots in drawn for s in shots]))
        n_b = float(np.mean([len(s) for _, s in drawn]))
        for q, angular in ((0.0, True), (0.0, False), (Q_TRACKER, True), (Q_TRACKER, False)):
            st = GekfSettings(angular_info=angular)
            res = [run_filter(x, s, model, st, q) for x, s in drawn]
            ok = [(e, n) for e, n in res if e <= DIVERGED_M]
            rmse = math.sqrt(np.mean([e * e for e, _ in ok])) if ok else math.nan
            nees = [n for _, n in ok]
            out.append(Row(fid, angular, q, len(res) - len(ok), len(res), rmse, bound,
                           float(np.median(nees)) if nees else math.nan,
                           float(np.mean(nees)) if nees else math.nan, beyond, n_b))
    return out


def table(runs: int = 50, seed: int = 1, fidelities: tuple[str, ...] = ("bearing", "signal"),
          signal_runs: int | None = None) -> str:
    n_sig = runs if signal_runs is None else signal_runs
    lines = [
        f"angular variance information (issue 7 item 14): a pass from near bow endfire to near stern endfire, "
        f"{runs} runs (signal fidelity: {n_sig}) x {DURATION_S} s, seed {seed}",
        f"  2 sensors {BASELINE_M:.0f} m in trail at 1 m/s; static source abeam at d in [{D_MIN_M:.0f}, "
        f"{D_MAX_M:.0f}] m; bearings within {DETECTION_M:.0f} m and 75 deg of broadside; SNR law "
        f"{SNR_REF_DB:g} dB at 100 m",
        "  robust GEKF, measured SNR, tracker start; b kept: b = sigma_v tau a (paper eq. 4), b = 0: "
        "angular_variance_info false",
        "  bound: bearing: sigma(x_true); signal: the raw-snapshot CRB_sto at the true SNR per snapshot",
        f"{'fidelity':<10}{'b':<6}{'q m2/s':>7}{'bearings':>9}{'>60deg':>8}{'diverged':>10}{'RMSE m':>9}{'bound m':>9}"
        f"{'RMSE/bound':>11}{'med NEES':>10}{'mean NEES':>11}",
    ]
    for r in rows(runs, seed, fidelities, signal_runs):
        lines.append(f"{r.fidelity:<10}{'kept' if r.angular else '0':<6}{r.q_m2_per_s:>7.2f}{r.bearings:>9.0f}"
                     f"{100 * r.beyond_60:>7.0f}%{f'{r.diverged}/{r.runs}':>10}{r.rmse_m:>9.3f}{r.bound_m:>9.3f}"
                     f"{r.rmse_m / r.bound_m:>11.2f}"
                     f"{r.median_nees:>10.2f}{r.mean_nees:>11.2f}")
    return "\n".join(lines)
