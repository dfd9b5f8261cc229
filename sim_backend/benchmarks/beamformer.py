"""``cotrack benchmark beamformer``: bearing accuracy against the stochastic CRB and the
processing cost of the towed-array signal chain (issue 3, math.md 6.1 and 7).

Accuracy: for each method (Bartlett, MVDR, MUSIC), SNR and true bearing, ``trials``
Monte Carlo runs of one bearing each. A tone at 10 kHz (d = lambda/2) from bearing h is
synthesized at baseband (LO 9 kHz, 8 kS/s complex), quantized to int16 TWA1 datagrams by
the real encoder, decoded, reassembled into 64-sample blocks and fed to the real
``BearingPipeline`` (Hann FFT per block, snapshot = the tonal's bin of each block,
``snapshots`` = K blocks). The SNR is per element per snapshot, i.e. in the FFT bin
(the per-sample SNR is ``tone_gain_db`` = 16.3 dB lower), which is the SNR of the CRB.
The table gives RMSE(h) / sqrt(CRB_sto(h)); the bound only holds above the threshold
(math.md 6.1: ``M K SNR ~ 10-20``). That rule is the high-SNR form of the information SNR
``xi = K (M SNR)^2 / (1 + M SNR)`` of CRB_sto; at low SNR ``xi ~ K (M SNR)^2`` and
covariance-based estimators break down once ``xi`` falls below about 20-30 (at K = 64:
about -10 dB per element), which is where this table draws the line.

Cost: a stream at the default data rate (8 channels x 8 kS/s complex, int16 datagrams
and analysis blocks of 256 samples, K = 64, a decision every 16 blocks) through decode,
reassembly and the pipeline, timed with ``hal.linux.HostStopwatch`` (``time.perf_counter``
underneath): a host-domain measurement; only ``hal/linux`` touches the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drivers.hydrophone_array.protocol import decode_datagram
from drivers.hydrophone_array.reassembly import AnalysisBlock, Reassembler
from hal.linux.clock import HostStopwatch
from sim_backend.devices.hydrophone_array.signal import (
    ArrayGeometry,
    SignalScene,
    pack_datagrams,
    plane_wave_delays_s,
    synthesize,
)
from vehicle.acoustics.beamformer import METHODS, crb_stochastic_rad2
from vehicle.acoustics.pipeline import BearingPipeline, PipelineConfig
from vehicle.acoustics.spectral import tone_gain_db

SNRS_DB = (-15.0, -10.0, -5.0, 0.0, 10.0)
BEARINGS_DEG = (0.0, 30.0, 60.0)
TARGET_RATIO = 1.2
TARGET_REALTIME = 500.0
XI_BELOW = 20.0  # below: outliers dominate (measured: -10 dB at K = 64, xi = 23, breaks down)
XI_ABOVE = 30.0  # above: the CRB is reached (measured: -9 dB, xi = 32, within 13 %)


@dataclass(frozen=True, slots=True)
class Setup:
    """The simulated array and signal (defaults of the probe: d = 0.074 m, c = 1480 m/s)."""

    geometry: ArrayGeometry = field(default_factory=ArrayGeometry)
    tone_hz: float = 10_000.0
    lo_hz: float = 9_000.0
    rate_hz: int = 8_000
    noise_rms_fs: float = 0.01
    t0_ns: int = 1_700_000_000 * 1_000_000_000

    @property
    def wavelength_m(self) -> float:
        return self.geometry.sound_speed_mps / self.tone_hz


def _blocks(setup: Setup, h_rad: float, snr_sample_db: float, n_samples: int, block: int, datagram: int,
            rng: np.random.Generator) -> list[AnalysisBlock]:
    """Synthesize -> int16 datagrams -> decode -> reassemble."""
    scene = SignalScene(tone_hz=setup.tone_hz, lo_hz=setup.lo_hz, rate_hz=setup.rate_hz, snr_db=snr_sample_db,
                        noise_rms_fs=setup.noise_rms_fs, phase_rad=float(rng.uniform(0.0, 2.0 * math.pi)))
    iq = synthesize(scene, plane_wave_delays_s(h_rad, setup.geometry), n_samples, rng).iq
    raw = pack_datagrams(iq, rate_hz=setup.rate_hz, lo_hz=setup.lo_hz, t0_ns=setup.t0_ns,
                         samples_per_datagram=datagram)
    reasm = Reassembler(block_samples=block)
    return [b for d in raw for b in reasm.feed(decode_datagram(d))]


def accuracy_table(trials: int, snapshots: int, seed: int, setup: Setup | None = None) -> str:
    """RMSE / sqrt(CRB_sto) and detection rate per method, SNR and bearing. The tonal's
    frequency is known (the band searched is its FFT bin), as when tracking a known source."""
    setup = setup or Setup()
    block = 64
    detect_blocks = math.gcd(snapshots, 16)
    m = setup.geometry.elements
    half_bin = 0.5 * setup.rate_hz / block
    configs = {meth: PipelineConfig(method=meth, snapshots=snapshots, hop_blocks=snapshots,
                                    detect_blocks=detect_blocks, spacing_m=setup.geometry.spacing_m,
                                    sound_speed_mps=setup.geometry.sound_speed_mps, elements=m,
                                    band_min_hz=setup.tone_hz - half_bin,
                                    band_max_hz=setup.tone_hz + half_bin)
               for meth in METHODS}
    gain_db = tone_gain_db(block, "hann")
    rng = np.random.default_rng(seed)
    head = (f"{'SNR dB':>6} {'MKSNR':>7} {'xi':>6} {'h deg':>5} | " + " | ".join(f"{x:>15}" for x in METHODS)
            + " | regime")
    lines = [
        f"RMSE / sqrt(CRB_sto), {trials} trials, K = {snapshots} snapshots (FFT bins of {block}-sample Hann"
        f" blocks), M = {m}, d/lambda = {setup.geometry.spacing_m / setup.wavelength_m:.3f};",
        "SNR per element per snapshot; (Pd) = fraction of bearings flagged detected (M-of-N persistence);",
        "xi = K (M SNR)^2 / (1 + M SNR), the information SNR of CRB_sto (-> M K SNR at high SNR)",
        head, "-" * len(head),
    ]
    worst_above = dict.fromkeys(METHODS, 0.0)
    for snr_db in SNRS_DB:
        snr = 10.0 ** (snr_db / 10.0)
        mksnr = m * snapshots * snr
        xi = information_snr(snr, snapshots, m)
        for h_deg in BEARINGS_DEG:
            h = math.radians(h_deg)
            err = {meth: np.empty(trials) for meth in METHODS}
            det = dict.fromkeys(METHODS, 0)
            for t in range(trials):
                blocks = _blocks(setup, h, snr_db - gain_db, snapshots * block, block, 256, rng)
                for meth in METHODS:
                    pipe = BearingPipeline(configs[meth])
                    res = [pipe.process(b.iq, b.rate_hz, b.lo_hz, b.t_s) for b in blocks][-1]
                    assert res is not None
                    err[meth][t] = res.h_rad - h
                    det[meth] += res.detected
            crb = crb_stochastic_rad2(h, snr, snapshots, m, setup.geometry.spacing_m, setup.wavelength_m)
            ratios = {meth: math.sqrt(float(np.mean(err[meth] ** 2)) / crb) for meth in METHODS}
            regime = "above" if xi >= XI_ABOVE else "threshold" if xi >= XI_BELOW else "below"
            if regime == "above":
                worst_above = {x: max(worst_above[x], ratios[x]) for x in METHODS}
            cells = " | ".join(f"{ratios[x]:6.3f} ({det[x] / trials:4.2f})" for x in METHODS)
            lines.append(f"{snr_db:6.1f} {mksnr:7.1f} {xi:6.1f} {h_deg:5.0f} | {cells} | {regime}")
    lo_db, hi_db = (10.0 * math.log10(threshold_snr(x, snapshots, m)) for x in (XI_BELOW, XI_ABOVE))
    verdict = ", ".join(f"{x} {worst_above[x]:.3f} {'PASS' if worst_above[x] <= TARGET_RATIO else 'FAIL'}"
                        for x in METHODS)
    spread = 1.96 / math.sqrt(2.0 * trials)
    lines += [
        f"threshold: xi ~ {XI_BELOW:.0f}-{XI_ABOVE:.0f} (math.md 6.1: M K SNR ~ 10-20, its high-SNR form),",
        f"  i.e. SNR ~ {lo_db:.1f} to {hi_db:.1f} dB per element per snapshot at K = {snapshots}, M = {m};",
        "  below it outliers (sidelobe / noise peaks) dominate and no estimator reaches the CRB",
        f"worst ratio above threshold (xi >= {XI_ABOVE:.0f}), target <= {TARGET_RATIO}: {verdict}",
        f"  (each ratio is an estimate from {trials} trials: 95 % sampling band about +-{100 * spread:.0f} %)",
    ]
    return "\n".join(lines)


def information_snr(snr: float, snapshots: int, elements: int) -> float:
    """``xi = K (M SNR)^2 / (1 + M SNR)``: ``CRB_sto = 6 / ((M^2 - 1) (2 pi d/lambda)^2 cos^2 h xi)``."""
    ms = elements * snr
    return snapshots * ms * ms / (1.0 + ms)


def threshold_snr(xi: float, snapshots: int, elements: int) -> float:
    """The per-element SNR (linear) at which ``information_snr`` equals ``xi``."""
    return (xi + math.sqrt(xi * xi + 4.0 * snapshots * xi)) / (2.0 * snapshots * elements)


def cost_table(seed: int, duration_s: float = 64.0, repeats: int = 5, setup: Setup | None = None) -> str:
    """Real-time factor of decode, reassembly and detector + beamformer at the default rate
    (best of ``repeats`` wall-clock runs, so that other load on the host counts least)."""
    setup = setup or Setup()
    block = 256
    rng = np.random.default_rng(seed + 1)
    n = int(duration_s * setup.rate_hz) // block * block
    scene = SignalScene(tone_hz=setup.tone_hz, lo_hz=setup.lo_hz, rate_hz=setup.rate_hz, snr_db=-15.0,
                        noise_rms_fs=setup.noise_rms_fs)
    iq = synthesize(scene, plane_wave_delays_s(math.radians(30.0), setup.geometry), n, rng).iq
    raw = pack_datagrams(iq, rate_hz=setup.rate_hz, lo_hz=setup.lo_hz, t0_ns=setup.t0_ns,
                         samples_per_datagram=block)
    data_s = n / setup.rate_hz
    best: dict[str, float] = {}

    def keep(name: str, seconds: float) -> None:
        best[name] = min(best.get(name, math.inf), seconds)

    watch = HostStopwatch()  # host-domain durations (design.md, Time)
    for _ in range(repeats):
        watch.restart()
        decoded = [decode_datagram(d) for d in raw]
        keep("decode", watch.elapsed_s())
        reasm = Reassembler(block_samples=block)
        watch.restart()
        blocks = [b for d in decoded for b in reasm.feed(d)]
        keep("reassembly", watch.elapsed_s())
        for meth in METHODS:
            pipe = BearingPipeline(PipelineConfig(method=meth))
            watch.restart()
            for b in blocks:
                pipe.process(b.iq, b.rate_hz, b.lo_hz, b.t_s)
            keep(meth, watch.elapsed_s())
    per = len(raw)
    head = f"{'stage':<34} {'us/datagram':>11} {'x real time':>12}"
    lines = [
        f"processing cost, one core: {setup.geometry.elements} ch x {setup.rate_hz} S/s complex,"
        f" {block}-sample int16 datagrams and blocks, K = 64, {data_s:.0f} s of data, best of {repeats}",
        head, "-" * len(head),
    ]

    def row(name: str, seconds: float) -> str:
        return f"{name:<34} {seconds / per * 1e6:11.1f} {data_s / seconds:12.0f}"

    lines += [row("decode", best["decode"]), row("reassembly", best["reassembly"])]
    worst = math.inf
    for meth in METHODS:
        lines.append(row(f"detector + {meth}", best[meth]))
    for meth in METHODS:
        total = best["decode"] + best["reassembly"] + best[meth]
        worst = min(worst, data_s / total)
        lines.append(row(f"total: decode + reasm + {meth}", total))
    verdict = "PASS" if worst >= TARGET_REALTIME else "FAIL"
    lines.append(f"slowest total: {worst:.0f} x real time (target >= {TARGET_REALTIME:.0f} x): {verdict}")
    return "\n".join(lines)


def run(trials: int = 300, snapshots: int = 64, seed: int = 1) -> str:
    """Both tables as printable text."""
    return accuracy_table(trials, snapshots, seed) + "\n\n" + cost_table(seed)


if __name__ == "__main__":
    print(run())
