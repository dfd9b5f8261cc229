"""Settings of the towed-array driver (``driver.py``): what it asks the array for over the
control channel, how it cuts and analyses the data stream, and its link timing.

All durations are **sim-domain** seconds (mission clock, design.md Time). The geometry
of the array (elements, spacing, sound speed, design frequency, bearing floor) is not
repeated here: it comes from the vehicle's ``ArrayConfig``, so the tracker's noise model
and the driver's beamformer describe the same array. ``snapshots = 0`` takes
``ArrayConfig.snapshots``, so that the K in the driver's bearing variance and the K in
the tracker's ``kappa`` (math.md 2.4) are the same number by construction.

Defaults follow math.md 7.4 for a decimated complex baseband: 512 S/s complex, the LO a
quarter of the rate below the design frequency (the tonal at +rate/4), analysis blocks of
32 samples (62.5 ms, 16 Hz bins) and K = 16 of them per bearing: one bearing per second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vehicle.acoustics.beamformer import METHODS
from vehicle.config.schema import param
from vehicle.config.sections import DriverSpec
from vehicle.config.vehicle_config import ArrayConfig

if TYPE_CHECKING:  # the pipeline (scipy's detector thresholds) is imported when a driver is built
    from vehicle.acoustics.pipeline import PipelineConfig

DEG = math.pi / 180.0


@dataclass(frozen=True)
class ArrayDriverConfig:
    rate_hz: int = param(512, unit="Hz", lo=1, hi=10_000_000, help="complex sample rate per channel asked for")
    lo_hz: float = param(0.0, unit="Hz", lo=0.0, hi=1e7,
                         help="mixing frequency asked for (0: design frequency - rate/4, the tonal at +rate/4)")
    gain_db: float = param(20.0, unit="dB", lo=-327.68, hi=327.67, help="analog gain asked for")
    datagram_samples: int = param(128, lo=1, hi=65535, help="samples per channel per datagram (SET BLOCK)")
    dest_host: str = param("", help="host address the array sends data to (SET DEST); empty: the data "
                                    "endpoint's own address when it is not a wildcard, else SET DEST is skipped")
    source_host: str = param("", help="the array's address: data from any other sender is dropped and counted "
                                      "(foreign_datagrams); empty: the control channel's host, or in data-only "
                                      "mode the first sender (TWA1 has no authentication: PROTOCOL.md)")
    source_port: int = param(0, lo=0, hi=65535, help="the array's data source port (0: any)")
    block_samples: int = param(32, lo=21, hi=65536, help="analysis block N (FFT length), samples per channel")
    snapshots: int = param(0, lo=0, hi=4096, help="blocks per bearing K (0: the vehicle's array.snapshots)")
    detect_blocks: int = param(16, lo=1, hi=4096, help="blocks per detector decision (made a divisor of K)")
    method: str = param("bartlett", choices=METHODS, help="beamformer (math.md 7.2)")
    pfa: float = param(1e-3, lo=1e-12, hi=0.5, help="detector false-alarm probability per bin and decision")
    band_halfwidth_hz: float = param(50.0, unit="Hz", lo=0.0, hi=1e6,
                                     help="search the tonal within design frequency +- this (0: the whole band)")
    publish_undetected: bool = param(False, help="publish bearings before the M-of-N usable-signal rule holds")
    require_heading: bool = param(True, help="drop bearings while no compass or nav heading is known")
    drop_clipped: bool = param(True, help="leave clipped blocks out of the analysis")
    turning_rate_rad_s: float = param(3.0 * DEG, unit="rad/s", lo=0.0, hi=2.0,
                                      help="bearings are flagged 'turning' above this yaw rate")
    turning_window_s: float = param(3.0, unit="s", lo=0.5, hi=60.0,
                                    help="compass history the yaw rate is fitted over (least squares)")
    poll_period_s: float = param(0.1, unit="s", lo=0.005, hi=5.0, help="driver poll period")
    reply_timeout_s: float = param(2.0, unit="s", lo=0.05, hi=60.0, help="control reply timeout")
    stale_after_s: float = param(3.0, unit="s", lo=0.1, hi=600.0, help="no data for this long: stale")
    status_period_s: float = param(10.0, unit="s", lo=0.5, hi=3600.0,
                                   help="STATUS keep-alive while streaming (detects a dead control link)")
    backoff_min_s: float = param(1.0, unit="s", lo=0.01, hi=600.0, help="first reconnect delay")
    backoff_max_s: float = param(30.0, unit="s", lo=0.01, hi=3600.0, help="longest reconnect delay")
    health_period_s: float = param(5.0, unit="s", lo=0.1, hi=3600.0, help="health topic period")
    clock_tolerance_s: float = param(5.0, unit="s", lo=0.01, hi=1e6,
                                     help="array time stamps further than this from arrival time are not trusted")
    reorder_depth: int = param(4, lo=0, hi=63, help="datagrams held waiting for a missing one")
    max_datagrams_per_poll: int = param(2000, lo=1, hi=1_000_000, help="bound on the work of one poll")
    batch_max_wait_s: float = param(1.0, unit="s", lo=0.0, hi=60.0,
                                    help="longest a datagram waits to be decoded with the rest of its decision "
                                         "span (0: decode every datagram as it arrives)")
    log_datagrams: bool = param(False, help="log every good datagram's bytes too (field capture; large)")
    raw_log_bytes: int = param(256, lo=16, hi=65535, help="bytes of a bad datagram kept in the raw log")

    def validate(self) -> tuple[str, str, object] | None:
        if self.backoff_min_s > self.backoff_max_s:
            return ("backoff_min_s", f"at most backoff_max_s = {self.backoff_max_s}", self.backoff_min_s)
        return None

    def lo_for(self, design_freq_hz: float) -> float:
        """The LO to ask for, Hz: ``lo_hz``, or ``design - rate/4`` when it is 0 (math.md 7.4)."""
        return self.lo_hz if self.lo_hz > 0.0 else max(0.0, design_freq_hz - self.rate_hz / 4.0)

    def pipeline(self, array: ArrayConfig) -> PipelineConfig:
        """The ``BearingPipeline`` for the vehicle's array: K = ``snapshots or array.snapshots``
        blocks per bearing, one bearing every K blocks; steering geometry, floor and eps from
        ``array``; the tonal searched within ``band_halfwidth_hz`` of the design frequency."""
        from vehicle.acoustics.pipeline import PipelineConfig

        k = self.snapshots or array.snapshots
        hw, f = self.band_halfwidth_hz, array.design_freq_hz
        return PipelineConfig(
            elements=array.elements, spacing_m=array.spacing_m, sound_speed_mps=array.sound_speed_mps,
            method=self.method, snapshots=k, hop_blocks=k, detect_blocks=math.gcd(k, self.detect_blocks),
            pfa=self.pfa, eps=array.eps, sigma_floor_rad2=array.floor_std_rad ** 2,
            band_min_hz=max(f - hw, 0.0) if hw > 0 else 0.0, band_max_hz=f + hw if hw > 0 else 0.0)


SPEC = DriverSpec("array", ArrayDriverConfig, "drivers.hydrophone_array.driver",
                  "towed hydrophone array driver (TWA1 protocol, drivers/hydrophone_array/PROTOCOL.md)")
