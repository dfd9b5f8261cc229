"""Which source motion model the tracker runs (``tracker.source_model``), and the motion test
of ``auto``.

``random_walk`` and ``constant_velocity`` are one ``MirrorTracker`` on that model.
``auto`` runs both on every bearing and every teammate estimate (a two-model bank, an
interacting-multiple-model filter without the mixing) and reports the one whose recent
bearings are likelier. The test statistic is the windowed log Bayes factor of the two
models on the bearings themselves,

    L_k = 2^(-(t_k - t_{k-1}) / window) L_{k-1} + ln p_CV(z_k | z_1..k-1) - ln p_RW(z_k | z_1..k-1),

each predictive density that of the model's reported hypothesis with an outlier floor
(``tracker.OUTLIER_WEIGHT``). A moving source leaves the random walk behind: its bearing
residuals grow with the lag (measured in claytor-lake at 0.16 m/s: L = 50-170 once
tracking). A static one costs the constant-velocity filter only the spread of its velocity
uncertainty, so L settles slightly negative (triad: -3 to -6), after start-up transients
either way. The reported model switches to CV when L exceeds ``model_switch_llr`` and back
to the random walk, the simpler model (smaller error on a static source), once the
evidence for CV is gone (L < 0): the band between is the hysteresis, against chattering;
the window (``model_window_s``, a half-life) lets it follow a source that starts or stops
moving.
Why not a test on the CV velocity (``v^T P_vv^-1 v`` against chi-square): it asks whether
the velocity is non-zero, not whether modelling it predicts the bearings better, and its
statistic is correlated over time and with the position error of an unresolved geometry;
the likelihood asks the question the filter's output depends on, with both filters already
running. The cost is a second filter: about 3 us (2 states) + 6 us (4 states) per
hypothesis and bearing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from vehicle.config.vehicle_config import TrackerConfig
from vehicle.estimation.bearing_model import NoiseModel
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.source_model import ConstantVelocitySource, RandomWalkSource
from vehicle.estimation.tracker import Hypothesis, MirrorTracker
from vehicle.estimation.tracker_fusion import FusionOutcome

MODELS = ("random_walk", "constant_velocity", "auto")


def source_model(cfg: TrackerConfig, name: str) -> RandomWalkSource | ConstantVelocitySource:
    if name == "constant_velocity":
        return ConstantVelocitySource(cfg.cv_process_noise_m2_per_s3)
    return RandomWalkSource(cfg.process_noise_m2_per_s)


@dataclass
class ModelSelectingTracker:
    """``auto`` (module docstring): the interface of ``MirrorTracker``, answered by the
    reported model's tracker; both are fed."""

    cfg: TrackerConfig
    noise: NoiseModel
    max_abs_h_rad: float
    score: float = 0.0  # L: windowed ln Bayes factor, CV over RW
    active_name: str = "random_walk"
    switches: int = 0
    restarts: int = 0  # restarts of the reported estimate
    trackers: dict[str, MirrorTracker] = field(default_factory=dict)
    _t_score: float | None = None

    def __post_init__(self) -> None:
        self.trackers = {name: MirrorTracker(self.cfg, self.noise, self.max_abs_h_rad, source_model(self.cfg, name))
                         for name in ("random_walk", "constant_velocity")}

    @property
    def active(self) -> MirrorTracker:
        return self.trackers[self.active_name]

    @property
    def model_name(self) -> str:
        return self.active_name

    # ------------------------------------------------------------------ the reported tracker's state
    @property
    def started(self) -> bool:
        return self.active.started

    @property
    def hypotheses(self) -> list[Hypothesis]:
        return self.active.hypotheses

    @property
    def resolved_side(self) -> int:
        return self.active.resolved_side

    @property
    def resolved_how(self) -> str:
        return self.active.resolved_how

    @property
    def updates(self) -> int:
        return self.active.updates

    @property
    def rejected(self) -> int:
        return self.active.rejected

    @property
    def adoptions(self) -> int:
        return self.active.adoptions

    @property
    def t_s(self) -> float | None:
        return self.active.t_s

    def best(self) -> Hypothesis | None:
        return self.active.best()

    def other(self) -> Hypothesis | None:
        return self.active.other()

    def llr(self) -> float:
        return self.active.llr()

    # ------------------------------------------------------------------ both trackers
    def predict(self, t_s: float) -> None:
        for tr in self.trackers.values():
            tr.predict(t_s)

    def start(self, t_s: float, h: float, q_n: float, q_e: float, psi: float, range_m: float | None = None,
              g_measured: float | None = None) -> None:
        for tr in self.trackers.values():
            tr.start(t_s, h, q_n, q_e, psi, range_m, g_measured)

    @property
    def last_bearing_t_s(self) -> float | None:
        return self.active.last_bearing_t_s

    def drop(self) -> None:
        for tr in self.trackers.values():
            tr.drop()
        self.score, self.active_name, self._t_score = 0.0, "random_walk", None

    def shift_frame(self, d_north_m: float, d_east_m: float) -> None:
        for tr in self.trackers.values():
            tr.shift_frame(d_north_m, d_east_m)

    def set_side(self, side: int, how: str) -> None:
        for tr in self.trackers.values():
            tr.set_side(side, how)

    def update(self, t_s: float, z: float, g_measured: float, q_n: float, q_e: float, psi: float,
               nav_std_m: float | None = None) -> str:
        reasons = {name: tr.update(t_s, z, g_measured, q_n, q_e, psi, nav_std_m) for name, tr in self.trackers.items()}
        l_rw = self.trackers["random_walk"].last_loglik
        l_cv = self.trackers["constant_velocity"].last_loglik
        if l_rw is not None and l_cv is not None:
            if self._t_score is not None:
                self.score *= 0.5 ** (max(0.0, t_s - self._t_score) / self.cfg.model_window_s)
            self._t_score = t_s
            self.score += l_cv - l_rw
        reason = reasons[self.active_name]
        if reason == "restart":
            self.restarts += 1
        if (self.active_name == "random_walk" and self.score > self.cfg.model_switch_llr) or (
                self.active_name == "constant_velocity" and self.score < 0.0):
            self.active_name = "constant_velocity" if self.active_name == "random_walk" else "random_walk"
            self.switches += 1
        return reason

    def try_resolve_by_turns(self) -> bool:
        done = {name: tr.try_resolve_by_turns() for name, tr in self.trackers.items()}
        return done[self.active_name]

    def fuse(self, estimates: list[TeammateEstimate]) -> FusionOutcome:
        outs = {name: tr.fuse(estimates) for name, tr in self.trackers.items()}
        return outs[self.active_name]


Tracker = MirrorTracker | ModelSelectingTracker


def make_tracker(cfg: TrackerConfig, noise: NoiseModel, max_abs_h_rad: float) -> Tracker:
    """The tracker ``cfg.source_model`` asks for."""
    if cfg.source_model == "auto":
        return ModelSelectingTracker(cfg, noise, max_abs_h_rad)
    return MirrorTracker(cfg, noise, max_abs_h_rad, source_model(cfg, cfg.source_model))
