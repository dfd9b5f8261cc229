"""Usable-signal detector before beamforming (math.md 7.3).

* Energy per FFT bin, incoherent over the M elements and K blocks:
  ``E(f) = (1/(M K)) sum_m sum_b |X_m(f, b)|^2``.
* Noise level per bin by cell-averaging CFAR: the mean of ``E`` over ``reference_bins``
  bins on each side, beyond ``guard_bins`` guard bins (circular in frequency).
* Test ``T(f) = E(f) / sigma_hat^2(f) > eta``, ``eta = gammainccinv(M K, P_FA) / (M K)``:
  under H0 with a known noise level ``M K T ~ Gamma(M K, 1)``. The CA-CFAR estimate
  averages ``2 N_ref`` times more looks than the cell, so the realized P_FA is only
  slightly above the nominal one (``tests/unit/test_detector.py`` measures it).
* Persistence: a usable signal is declared after ``m`` detections in the last ``n``
  decisions (M-of-N, e.g. 3 of 4).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from scipy.special import gammainccinv

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class DetectorConfig:
    """``pfa``: false-alarm probability per bin and decision; bins are counted per side."""

    pfa: float = 1e-3
    guard_bins: int = 2
    reference_bins: int = 8
    persistence_m: int = 3
    persistence_n: int = 4

    def __post_init__(self) -> None:
        if not 0.0 < self.pfa < 1.0:
            raise ValueError(f"pfa must be in (0, 1), got {self.pfa}")
        if self.guard_bins < 0 or self.reference_bins < 1:
            raise ValueError("need guard_bins >= 0 and reference_bins >= 1")
        if not 1 <= self.persistence_m <= self.persistence_n:
            raise ValueError(f"need 1 <= m <= n, got {self.persistence_m} of {self.persistence_n}")


@dataclass(frozen=True, slots=True, eq=False)
class Detection:
    """One decision. ``statistic``: T(f) per bin; ``noise``: CA-CFAR sigma_hat^2(f) (same
    units as ``|X|^2``); ``looks`` = M K; ``best_bin``: the tested bin with the largest T;
    ``detected``: whether ``statistic[best_bin] > threshold``."""

    statistic: FloatArray
    noise: FloatArray
    threshold: float
    looks: int
    best_bin: int
    detected: bool

    @property
    def snr_db(self) -> float:
        """Per-element per-block SNR in the best bin, ``10 log10(T - 1)``, dB (-inf if T <= 1)."""
        excess = float(self.statistic[self.best_bin]) - 1.0
        return 10.0 * np.log10(excess) if excess > 0.0 else -np.inf


def bin_energy(spectra: npt.NDArray[np.complexfloating]) -> FloatArray:
    """``E(f)``: mean of ``|X|^2`` over blocks and elements of ``(B, N, C)`` spectra -> ``(N,)``."""
    x = np.asarray(spectra)
    if x.ndim != 3 or not np.iscomplexobj(x):
        raise ValueError(f"spectra must be complex (B, N, C), got {x.dtype} {x.shape}")
    v: npt.NDArray[np.floating]
    if x.dtype == np.complex64:
        v = np.ascontiguousarray(x).view(np.float32)
    else:
        v = np.ascontiguousarray(x, dtype=np.complex128).view(np.float64)
    return np.einsum("bnk,bnk->n", v, v).astype(np.float64) / (x.shape[0] * x.shape[2])


@lru_cache(maxsize=16)
def _reference_index(n: int, guard: int, ref: int) -> npt.NDArray[np.intp]:
    if 2 * (guard + ref) + 1 > n:
        raise ValueError(f"{n} bins cannot hold 2 x ({guard} guard + {ref} reference) + 1 bins")
    offsets = np.concatenate([np.arange(-(guard + ref), -guard), np.arange(guard + 1, guard + ref + 1)])
    idx = (np.arange(n)[:, None] + offsets[None, :]) % n
    idx.setflags(write=False)
    return idx


def cfar_noise(energy: FloatArray, guard_bins: int, reference_bins: int) -> FloatArray:
    """CA-CFAR noise level per bin: mean of ``energy`` over the reference bins (circular)."""
    e = np.asarray(energy, dtype=np.float64)
    return e[_reference_index(e.shape[0], guard_bins, reference_bins)].mean(axis=1)


@lru_cache(maxsize=64)
def gamma_threshold(looks: int, pfa: float) -> float:
    """``eta = gammainccinv(looks, P_FA) / looks`` (math.md 7.3): P(Gamma(looks,1)/looks > eta) = P_FA."""
    if looks < 1 or not 0.0 < pfa < 1.0:
        raise ValueError(f"need looks >= 1 and 0 < pfa < 1, got {looks}, {pfa}")
    return float(gammainccinv(looks, pfa)) / looks


def detect(spectra: npt.NDArray[np.complexfloating], config: DetectorConfig,
           tested: npt.NDArray[np.bool_] | None = None) -> Detection:
    """Energy detector with CA-CFAR on ``(B, N, C)`` spectra; ``tested`` (``(N,)`` bool)
    restricts the bins that may declare a detection (all by default)."""
    x = np.asarray(spectra)
    return detect_energy(bin_energy(x), x.shape[0] * x.shape[2], config, tested)


def detect_energy(energy: FloatArray, looks: int, config: DetectorConfig,
                  tested: npt.NDArray[np.bool_] | None = None) -> Detection:
    """``detect`` from a precomputed ``E(f)`` averaged over ``looks`` = M K values per bin
    (lets a caller combine the energies of consecutive decisions)."""
    noise = cfar_noise(energy, config.guard_bins, config.reference_bins)
    statistic = energy / np.maximum(noise, np.finfo(np.float64).tiny)
    eta = gamma_threshold(looks, config.pfa)
    masked = statistic if tested is None else np.where(tested, statistic, -np.inf)
    best = int(np.argmax(masked))
    return Detection(statistic=statistic, noise=noise, threshold=eta, looks=looks, best_bin=best,
                     detected=bool(masked[best] > eta))


class Persistence:
    """M-of-N rule over consecutive decisions: usable once ``m`` of the last ``n`` detected."""

    def __init__(self, m: int = 3, n: int = 4) -> None:
        if not 1 <= m <= n:
            raise ValueError(f"need 1 <= m <= n, got {m} of {n}")
        self.m, self.n = m, n
        self._history: deque[bool] = deque(maxlen=n)

    @property
    def usable(self) -> bool:
        return sum(self._history) >= self.m

    def update(self, detected: bool) -> bool:
        """Record one decision; return whether the signal is usable now."""
        self._history.append(bool(detected))
        return self.usable

    def reset(self) -> None:
        self._history.clear()
