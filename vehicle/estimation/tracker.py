"""Source tracker: the GEKF (paper eq. 4) on two mirror hypotheses until the side is known,
and fusion of teammates' estimates (paper eq. 5; ``fusion.py`` for the rules).

A straight ULA cannot tell port from starboard (math.md 2.2). At the first usable bearing
the tracker starts one hypothesis on each side, at the configured range guess; both are
updated with every bearing and their predictive log-likelihoods accumulate. The side is
resolved when the log-likelihood ratio passes ``resolve_llr`` (the vehicle's own turns
separate the mirror images), or when a teammate's resolved estimate is consistent with
one hypothesis only. Until then the more likely hypothesis is reported.

The state is the source model's (``source_model.py``): position (north_m, east_m), and
for the constant-velocity model the velocity (m/s) in components 2 and 3, which a start
or restart sets to 0 with ``initial_velocity_std_mps``.

Teammates' estimates arrive as position, position covariance and (when the sender's
model has one) velocity, stamped with the sender's time. They are time-aligned to the own
filter time with the source model (the position moved on by the sent velocity; the
position covariance grown by the model's process noise and, for a sent velocity, by
dt^2 times the own velocity covariance, since the packet carries no velocity covariance),
gated, and fused by ``tracker.fusion``. The position is what CI and the information sum
fuse (``H = [I 0]``, ``fusion.covariance_intersection``): a velocity without covariance
cannot be fused consistently; it enters the own velocity through the own position-velocity
cross-covariance, and the mean of ``paper`` averages it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from vehicle.config.vehicle_config import TrackerConfig
from vehicle.estimation import fusion as fu
from vehicle.estimation import model_error as me
from vehicle.estimation import tracker_fusion
from vehicle.estimation.bearing_model import NoiseModel, variance
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.gekf import GekfSettings, UpdateResult, negative_log_likelihood, update
from vehicle.estimation.source_model import RandomWalkSource, SourceModel
from vehicle.estimation.tracker_fusion import FusionOutcome
from vehicle.geometry import wrap_pi

HOLD_AGAIN = 3.0  # a released velocity is held again when the position std exceeds this times the release std
OUTLIER_WEIGHT = 0.01  # predictive density of a bearing: (1 - w) N(zeta; 0, S) + w / pi (an outlier floor)


@dataclass
class Hypothesis:
    side: int  # +1: starboard of the array at the first bearing, -1: port
    x: list[float]
    P: list[list[float]]
    log_likelihood: float = 0.0
    updates: int = 0
    velocity_free: bool = False  # constant velocity: the velocity is no longer held (MirrorTracker._hold)


@dataclass(frozen=True, slots=True)
class StoredBearing:
    z: float
    g: float
    q_n: float
    q_e: float
    psi: float


@dataclass
class MirrorTracker:
    cfg: TrackerConfig
    noise: NoiseModel
    max_abs_h_rad: float
    source: SourceModel = field(default_factory=RandomWalkSource)
    hypotheses: list[Hypothesis] = field(default_factory=list)
    t_s: float | None = None
    resolved_side: int = 0
    resolved_how: str = ""
    rejected: int = 0
    updates: int = 0
    gated_in_a_row: int = 0
    covariance_resets: int = 0
    resets_since_start: int = 0
    restarts: int = 0
    psi_start: float = 0.0
    turn_span_rad: float = 0.0
    last_update_t_s: float = -math.inf
    adoptions: int = 0
    memory: deque[StoredBearing] = field(default_factory=deque)
    last_loglik: float | None = None  # robust predictive log-likelihood of the last bearing (reported hypothesis)
    last_bearing_t_s: float | None = None
    nav_var_m2: float | None = None

    def __post_init__(self) -> None:
        rel = self.cfg.sound_speed_std_mps / self.cfg.sound_speed_nominal_mps
        self.settings = GekfSettings(variant=self.cfg.variant, noise_source=self.cfg.noise_source,  # type: ignore[arg-type]
                                     angular_info=self.cfg.angular_variance_info, sine_scale_var=rel * rel)

    # ------------------------------------------------------------------ state
    @property
    def started(self) -> bool:
        return bool(self.hypotheses)

    @property
    def model_name(self) -> str:
        return self.source.name

    def drop(self) -> None:
        """Forget the track (lost: no own bearing for ``lost_after_s``); the next usable bearing starts afresh."""
        self.hypotheses = []
        self.memory.clear()
        self.resolved_side = 0
        self.resolved_how = ""
        self.last_bearing_t_s = None

    def best(self) -> Hypothesis | None:
        """The resolved side's hypothesis, or the more likely one while unresolved."""
        if not self.hypotheses:
            return None
        if self.resolved_side:
            for hyp in self.hypotheses:
                if hyp.side == self.resolved_side:
                    return hyp
        return max(self.hypotheses, key=lambda hyp: hyp.log_likelihood)

    def other(self) -> Hypothesis | None:
        best = self.best()
        rest = [h for h in self.hypotheses if h is not best]
        return rest[0] if rest else None

    def llr(self) -> float:
        """Log-likelihood ratio of the reported hypothesis over its mirror (inf if none)."""
        best, other = self.best(), self.other()
        if best is None or other is None:
            return math.inf
        return best.log_likelihood - other.log_likelihood

    def shift_frame(self, d_north_m: float, d_east_m: float) -> None:
        """The own navigation was corrected by (``d_north_m``, ``d_east_m``): the bearings were
        taken from positions off by about as much, so the estimates (and the stored bearing
        positions) move with it (``vehicle/navigation/navigator.py``, ``take_correction``)."""
        for hyp in self.hypotheses:
            hyp.x = [hyp.x[0] + d_north_m, hyp.x[1] + d_east_m, *hyp.x[2:]]
        self.memory = deque((StoredBearing(b.z, b.g, b.q_n + d_north_m, b.q_e + d_east_m, b.psi)
                             for b in self.memory), maxlen=self.memory.maxlen)

    # ------------------------------------------------------------------ filter
    def predict(self, t_s: float) -> None:
        if self.t_s is not None and t_s > self.t_s:
            dt = t_s - self.t_s
            for hyp in self.hypotheses:
                hyp.x, hyp.P = self.source.predict(hyp.x, hyp.P, dt)
        self.t_s = t_s if self.t_s is None else max(self.t_s, t_s)

    def start(self, t_s: float, h: float, q_n: float, q_e: float, psi: float, range_m: float | None = None,
              g_measured: float | None = None) -> None:
        """Two mirror hypotheses from the first usable bearing (math.md 2.2), ``initial_range_std_m``
        along the line of sight and across it ``initial_cross_std_m`` or, with the bearing's
        measured inverse SNR, the range guess times the bearing's std if that is more (a
        bearing at the detection edge near endfire has a std of 20-30 deg)."""
        r0 = self.cfg.initial_range_m if range_m is None else range_m
        sr, sc = self.cfg.initial_range_std_m, self.cfg.initial_cross_std_m
        if g_measured is not None and g_measured > 0.0 and math.isfinite(g_measured):
            sc = max(sc, r0 * math.sqrt(variance(self.noise, h, g_measured)[0]))
        self.hypotheses = []
        for side in (1, -1):
            beta = psi + side * (h + 0.5 * math.pi)
            ln, le = math.cos(beta), math.sin(beta)
            x = [q_n + r0 * ln, q_e + r0 * le]
            # covariance: sr along the line of sight, sc across it
            P = [[sr * sr * ln * ln + sc * sc * le * le, (sr * sr - sc * sc) * ln * le],
                 [(sr * sr - sc * sc) * ln * le, sr * sr * le * le + sc * sc * ln * ln]]
            x, P = self._widen(x, P)
            self.hypotheses.append(Hypothesis(side, x, P))
        self.t_s = t_s
        self.last_bearing_t_s = t_s
        self.psi_start = psi
        self.turn_span_rad = 0.0
        self.resets_since_start = 0
        self.resolved_side = 0
        self.resolved_how = ""

    def _widen(self, x: list[float], P: list[list[float]]) -> tuple[list[float], list[list[float]]]:
        """A start: held velocity (``_hold``)."""
        return me.widen(x, P, self.source.dim, self.cfg.cv_hold_velocity_std_mps)

    def _hold(self, hyp: Hypothesis, x: list[float], P: list[list[float]]) -> None:
        """Set ``hyp``'s state, the velocity held at 0 (``cv_hold_velocity_std_mps``) while the
        hypothesis is not released (``model_error``, the CV start-up rule): released once the
        side is resolved and the position std falls below ``cv_release_pos_std_m``, when
        the velocity gets its prior ``initial_velocity_std_mps`` (with the velocity free, the
        mirror hypothesis can follow the vehicle's turns and the side is never resolved:
        measured at 0.16 m/s, claytor-lake seed 1); held again only if the std grows past
        ``HOLD_AGAIN`` times the release std (a lost estimate), so the rule does not flap."""
        release = self.cfg.cv_release_pos_std_m
        if len(x) >= 4:
            var = P[0][0] + P[1][1]
            if not hyp.velocity_free and var <= release**2 and self.resolved_side:
                hyp.velocity_free = True
                x, P = me.widen(x[:2], [row[:2] for row in P[:2]], len(x), self.cfg.initial_velocity_std_mps)
            elif hyp.velocity_free and var > (HOLD_AGAIN * release) ** 2:
                hyp.velocity_free = False
            if not hyp.velocity_free:
                x, P = me.widen(x[:2], [row[:2] for row in P[:2]], len(x), self.cfg.cv_hold_velocity_std_mps)
        hyp.x, hyp.P = x, P

    def set_side(self, side: int, how: str) -> None:
        """Report the hypothesis on ``side`` from now on (a side known by other means)."""
        for hyp in self.hypotheses:
            if hyp.side == side:
                self._keep(hyp, how)

    def update(self, t_s: float, z: float, g_measured: float, q_n: float, q_e: float, psi: float,
               nav_std_m: float | None = None) -> str:
        """One bearing. Returns "ok" or the reason it was rejected. ``nav_std_m``: the own
        position's std (``NavState.pos_std_m``), whose growth widens the source
        (``cfg.nav_uncertainty``); the bearing counts for less when bearing errors are
        correlated (``cfg.bearing_correlation_s``; both in ``model_error``)."""
        scale = self._correlation_scale(t_s)
        self.predict(t_s)
        self._add_nav_variance(nav_std_m)
        accepted = 0
        reason = "ok"
        reported = self.best()
        self.last_loglik = None
        for hyp in self.hypotheses:
            res: UpdateResult = update(hyp.x, hyp.P, z, q_n, q_e, psi, self.noise, self.settings, g_measured,
                                       True, scale)
            if res.log_likelihood != 0.0 or res.accepted:
                hyp.log_likelihood += res.log_likelihood
                if hyp is reported:
                    self.last_loglik = float(np.logaddexp(math.log1p(-OUTLIER_WEIGHT) + res.log_likelihood,
                                                          math.log(OUTLIER_WEIGHT / math.pi)))
            if res.accepted and math.hypot(res.x[0] - q_n, res.x[1] - q_e) < self.cfg.min_range_m:
                res = UpdateResult(hyp.x, hyp.P, False, "too_close", 0.0, 0.0, 0.0, 0.0, "none")
            if res.accepted:
                self._hold(hyp, res.x, res.P)
                hyp.updates += 1
                accepted += 1
            elif reason == "ok":
                reason = res.reason
        if reason == "nonfinite_prior":  # cannot happen by arithmetic; recover rather than stay stuck
            self.start(t_s, z, q_n, q_e, psi, g_measured=g_measured)
            self.restarts += 1
            return "restart"
        if accepted:
            self.turn_span_rad = max(self.turn_span_rad, abs(wrap_pi(psi - self.psi_start)))
        self.memory.append(StoredBearing(z, g_measured, q_n, q_e, psi))
        while len(self.memory) > self.cfg.bearing_memory:
            self.memory.popleft()
        if accepted:
            self.updates += 1
            self.last_update_t_s = t_s
            self.gated_in_a_row = 0
            reason = "ok"
        else:
            self.rejected += 1
            if reason == "gate":
                self.gated_in_a_row += 1
                if self.gated_in_a_row >= self.cfg.gate_reset_count:
                    if self.resets_since_start >= self.cfg.restart_after_resets:
                        # the estimate stays inconsistent with the bearings after repeated
                        # widening (a wrong side, a wrong range): start over from this bearing
                        best = self.best()
                        r = math.hypot(best.x[0] - q_n, best.x[1] - q_e) if best else self.cfg.initial_range_m
                        self.start(t_s, z, q_n, q_e, psi, r, g_measured)
                        self.restarts += 1
                        return "restart"
                    self._inflate(q_n, q_e)
        return reason

    def _add_nav_variance(self, nav_std_m: float | None) -> None:
        """The growth of the own navigation variance since the last bearing (``model_error``)."""
        if nav_std_m is None or not self.cfg.nav_uncertainty or not math.isfinite(nav_std_m):
            return
        last, self.nav_var_m2 = self.nav_var_m2, nav_std_m * nav_std_m
        if last is not None and self.nav_var_m2 > last:  # a fix (the variance falls) moves nothing
            for hyp in self.hypotheses:
                hyp.P = me.add_position_variance(hyp.P, self.nav_var_m2 - last)

    def _correlation_scale(self, t_s: float) -> float:
        """The variance inflation of this bearing for correlated bearing errors (``model_error``)."""
        last, self.last_bearing_t_s = self.last_bearing_t_s, t_s
        return 1.0 if last is None else me.correlation_scale(t_s - last, self.cfg.bearing_correlation_s)

    def _inflate(self, q_n: float, q_e: float) -> None:
        """Track maintenance: a run of gated bearings means the estimate is confidently
        wrong; widen its covariance so that bearings are taken again."""
        add_v = (0.5 * self.cfg.initial_velocity_std_mps) ** 2
        for hyp in self.hypotheses:
            r = math.hypot(hyp.x[0] - q_n, hyp.x[1] - q_e)
            add = max(self.cfg.initial_cross_std_m, 0.25 * r) ** 2
            P = [list(row) for row in hyp.P]
            for i in range(len(P)):
                P[i][i] += add if i < 2 else add_v
            hyp.P = P
        self.gated_in_a_row = 0
        self.covariance_resets += 1
        self.resets_since_start += 1

    def memory_nll(self, x: list[float]) -> float:
        """Negative log-likelihood of the recent own bearings at source position x."""
        return sum(negative_log_likelihood(x, b.z, b.q_n, b.q_e, b.psi, self.noise, b.g) for b in self.memory)

    def try_resolve_by_turns(self) -> bool:
        """Resolve the side, or reverse an earlier decision, by the likelihood ratio.

        The mirror hypothesis is kept after a decision (a two-component Gaussian sum): a
        side picked early on a poor range guess is reversed when the mirror's likelihood
        overtakes it by the same ratio. The ratio is capped so that a reversal never has
        to overcome an unbounded lead."""
        if len(self.hypotheses) < 2:
            return False
        a, b = self.hypotheses
        cap = self.cfg.llr_cap
        if a.log_likelihood - b.log_likelihood > cap:
            b.log_likelihood = a.log_likelihood - cap
        elif b.log_likelihood - a.log_likelihood > cap:
            a.log_likelihood = b.log_likelihood - cap
        if min(h.updates for h in self.hypotheses) < self.cfg.min_updates_to_resolve:
            return False
        if self.turn_span_rad < self.cfg.resolve_min_turn_rad:
            return False  # without a turn the mirror images predict the same bearings
        if self.resolved_side:
            if self.llr() > -self.cfg.resolve_llr:
                return False
            other = self.other()
            assert other is not None
            self._keep(other, "own_turns_reversal")
            return True
        if self._converged(a, b):
            # the turns have pulled both images onto one place: there is no ambiguity left
            self._keep(max(self.hypotheses, key=lambda h: h.log_likelihood), "converged")
            return True
        if abs(a.log_likelihood - b.log_likelihood) < self.cfg.resolve_llr:
            return False
        self._keep(max(self.hypotheses, key=lambda h: h.log_likelihood), "own_turns")
        return True

    def _converged(self, a: Hypothesis, b: Hypothesis) -> bool:
        """Both hypotheses within ``converged_max_std_m`` (position std) and within one sigma of
        each other (Mahalanobis distance under the sum of their covariances)."""
        lim = self.cfg.converged_max_std_m
        if lim <= 0.0 or not all(h.P[0][0] + h.P[1][1] <= lim * lim for h in (a, b)):
            return False
        return fu.position_distance(a.x, a.P, b.x, b.P) <= 1.0

    def _keep(self, hyp: Hypothesis, how: str) -> None:
        """Report ``hyp``'s side from now on (the mirror stays as a shadow hypothesis)."""
        other = [h for h in self.hypotheses if h is not hyp]
        if other and other[0].log_likelihood > hyp.log_likelihood:
            hyp.log_likelihood = other[0].log_likelihood  # a teammate's word: start level
        self.resolved_side = hyp.side
        self.resolved_how = how

    # ------------------------------------------------------------------ fusion (eq. 5): tracker_fusion.py
    def fuse(self, estimates: list[TeammateEstimate]) -> FusionOutcome:
        """Fuse the teammates' estimates (:func:`vehicle.estimation.tracker_fusion.fuse`)."""
        return tracker_fusion.fuse(self, estimates)
