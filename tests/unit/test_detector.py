"""Usable-signal detector (math.md 7.3): the Gamma threshold, CA-CFAR, the realized false-alarm
rate on noise-only data, detection at moderate SNR, and the M-of-N persistence rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import gamma

from sim_backend.devices.hydrophone_array.signal import (
    ArrayGeometry,
    SignalScene,
    plane_wave_delays_s,
    synthesize,
)
from vehicle.acoustics.detector import (
    DetectorConfig,
    Persistence,
    bin_energy,
    cfar_noise,
    cfar_threshold,
    detect,
    gamma_threshold,
    reference_looks,
)
from vehicle.acoustics.pipeline import BearingPipeline, PipelineConfig
from vehicle.acoustics.spectral import Window, block_spectra, tone_bin, tone_gain_db


@pytest.mark.parametrize("looks", [1, 8, 32, 128, 512])
@pytest.mark.parametrize("pfa", [1e-2, 1e-3, 1e-4])
def test_gamma_threshold_against_scipy_stats(looks: int, pfa: float) -> None:
    eta = gamma_threshold(looks, pfa)
    assert gamma.sf(eta * looks, a=looks) == pytest.approx(pfa, rel=1e-8)


def test_cfar_noise_against_a_loop() -> None:
    e = np.random.default_rng(1).exponential(size=40)
    got = cfar_noise(e, guard_bins=2, reference_bins=3)
    for k in range(40):
        ref = [e[(k + o) % 40] for o in (-5, -4, -3, 3, 4, 5)]
        assert got[k] == pytest.approx(np.mean(ref))
    with pytest.raises(ValueError):
        cfar_noise(np.ones(10), guard_bins=2, reference_bins=3)


def test_bin_energy_is_the_mean_over_blocks_and_elements() -> None:
    rng = np.random.default_rng(2)
    x = (rng.standard_normal((3, 16, 4)) + 1j * rng.standard_normal((3, 16, 4))).astype(np.complex64)
    direct = (np.abs(x.astype(np.complex128)) ** 2).mean(axis=(0, 2))
    np.testing.assert_allclose(bin_energy(x), direct, rtol=1e-5)


def test_cfar_threshold_limits() -> None:
    """One look: math.md 7.3's CA-CFAR alpha; infinitely many reference looks: the Gamma threshold."""
    for n_ref, pfa in [(16, 1e-3), (8, 1e-4), (32, 1e-2)]:
        alpha = n_ref * (pfa ** (-1.0 / n_ref) - 1.0)
        assert cfar_threshold(1, float(n_ref), pfa) == pytest.approx(alpha, rel=1e-9)
    assert cfar_threshold(64, 1e9, 1e-3) == pytest.approx(gamma_threshold(64, 1e-3), rel=1e-5)
    assert reference_looks(256, "rect", 8, 32) == pytest.approx(16 * 32)  # independent bins
    assert reference_looks(256, "hann", 8, 32) < 10 * 32  # adjacent Hann bins: |rho| = 2/3


def _false_alarm_rate(pfa: float, blocks: int, window: Window, threshold: str, expected: float = 150.0) -> float:
    """Noise-only spectra (N = 256 bins, 8 elements) through ``detect``; alarms per bin per decision."""
    n = 256
    decisions = math.ceil(expected / (pfa * n))
    rng = np.random.default_rng(blocks + 10 * len(window))
    z = rng.standard_normal((decisions * blocks, n, 8, 2)).astype(np.float32)
    spectra = block_spectra(z.view(np.complex64)[..., 0], window).reshape(decisions, blocks, n, 8)
    cfg = DetectorConfig(pfa=pfa, threshold=threshold)
    alarms = 0
    for s in spectra:
        d = detect(s, cfg, window=window)
        alarms += int((d.statistic > d.threshold).sum())
    return alarms / (decisions * n)


@pytest.mark.parametrize("pfa,blocks,window", [(1e-3, 4, "hann"), (1e-3, 8, "hann"), (1e-2, 16, "hann"),
                                               (1e-3, 4, "rect")])
def test_false_alarm_rate_on_noise_matches_the_configured_probability(pfa: float, blocks: int,
                                                                      window: Window) -> None:
    """Per bin and decision, 150 expected false alarms: within a factor of 2 (issue 3 acceptance);
    in fact within about 25 % (the Poisson spread of 150 counts is 8 %)."""
    rate = _false_alarm_rate(pfa, blocks, window, "cfar")
    assert pfa / 2 <= rate <= 2 * pfa, rate
    assert abs(rate / pfa - 1.0) < 0.25, rate


def test_the_math_md_gamma_threshold_overshoots_with_an_estimated_noise_level() -> None:
    """Why ``cfar`` is the default: with the CA-CFAR estimate, ``gammainccinv`` gives too many alarms."""
    rate = _false_alarm_rate(1e-2, 4, "hann", "gamma")
    assert 1.2e-2 < rate < 2.5e-2, rate


def test_detection_at_moderate_snr() -> None:
    n, blocks, trials = 256, 16, 20
    scene = SignalScene(snr_db=0.0 - tone_gain_db(n), phase_rad=0.3)  # 0 dB per element in the tone's bin
    rng = np.random.default_rng(4)
    k = tone_bin(scene.tone_hz, n, scene.rate_hz, scene.lo_hz)
    hits, snrs = 0, []
    for t in range(trials):
        x = synthesize(scene, plane_wave_delays_s(0.4, ArrayGeometry()), n * blocks, rng, t0_s=t).iq
        d = detect(block_spectra(x.reshape(blocks, n, 8)), DetectorConfig())
        hits += d.detected and d.best_bin == k
        snrs.append(d.statistic[k] - 1.0)
    assert hits == trials
    assert 10 * math.log10(float(np.mean(snrs))) == pytest.approx(0.0, abs=0.5)


def test_persistence_m_of_n() -> None:
    p = Persistence(3, 4)
    assert [p.update(x) for x in (True, True, False, True)] == [False, False, False, True]
    assert [p.update(x) for x in (False, False, True, True, True)] == [False, False, False, False, True]
    p.reset()
    assert not p.usable and p.update(True) is False
    with pytest.raises(ValueError):
        Persistence(5, 4)
    with pytest.raises(ValueError):
        DetectorConfig(pfa=0.0)


def test_pipeline_declares_a_usable_signal_only_after_three_of_four_decisions() -> None:
    cfg = PipelineConfig(snapshots=16, hop_blocks=4, detect_blocks=4)
    n = 64
    rng = np.random.default_rng(6)
    tone = SignalScene(snr_db=5.0 - tone_gain_db(n))
    noise = SignalScene(snr_db=-200.0)
    tau = plane_wave_delays_s(0.2, ArrayGeometry())
    pipe = BearingPipeline(cfg)
    flags = []
    for i, scene in enumerate([noise] * 4 + [tone] * 6 + [noise] * 6):
        x = synthesize(scene, tau, 4 * n, rng, t0_s=i).iq.reshape(4, n, 8)
        for j, b in enumerate(x):
            res = pipe.process(b, scene.rate_hz, scene.lo_hz, i + j * n / scene.rate_hz)
        flags.append(pipe.usable)
        if res is not None:
            assert res.detected == pipe.usable
    # decisions: 4 noise, 6 tone, 6 noise; usable from the 3rd tone decision until 2 noise ones
    expected = [False] * 4 + [False, False, True, True, True, True] + [True, False, False, False, False, False]
    assert flags == expected
    assert pipe.counters["decisions"] == 16
