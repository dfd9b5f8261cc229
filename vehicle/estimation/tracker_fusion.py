"""Fusion of teammates' estimates into a :class:`~vehicle.estimation.tracker.MirrorTracker`
(paper eq. 5; the rules are ``fusion.py``): time alignment, the side resolved by a teammate,
the gate, and re-acquisition from a teammate's estimate. Functions of the tracker, which
calls them from ``MirrorTracker.fuse``; the tracker's module docstring says what arrives."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vehicle.estimation import fusion as fu
from vehicle.estimation.fusion import TeammateEstimate

if TYPE_CHECKING:
    from vehicle.estimation.tracker import Hypothesis, MirrorTracker


@dataclass(frozen=True, slots=True)
class FusionOutcome:
    senders: tuple[int, ...]
    rejected: tuple[int, ...]
    shift_m: float
    resolved_by: int | None
    adopted_from: int = 0


def _distance(hyp: Hypothesis, est: TeammateEstimate) -> float:
    return fu.distance(hyp.x, hyp.P, est)


def fuse(tr: MirrorTracker, estimates: list[TeammateEstimate]) -> FusionOutcome:
    """Fuse every gated teammate estimate into the reported hypothesis (``cfg.fusion``:
    covariance intersection, the paper's mean, or the information sum). A resolved
    teammate estimate consistent with one mirror hypothesis only resolves the side
    first; then the estimates within the gate are fused, an unresolved one (the likelier
    of two mirror images) only into an own estimate whose position std is below
    ``unresolved_fusion_max_std_m`` (measured, claytor-lake at 0.3 m/s seed 5: a 128 m
    pull of a 70 m-std estimate that lost the source)."""
    reported = tr.best()
    own_P = reported.P if reported is not None else None
    estimates = sorted((fu.align(e, tr.source, tr.t_s, own_P) for e in estimates), key=lambda e: e.sender)
    resolved_by: int | None = None
    if len(tr.hypotheses) == 2 and not tr.resolved_side:
        for est in estimates:
            if not est.side_resolved:
                continue
            d = [_distance(h, est) for h in tr.hypotheses]
            gate = tr.cfg.fusion_gate_sigma
            i_best = 0 if d[0] <= d[1] else 1
            if d[i_best] <= gate < d[1 - i_best]:
                tr._keep(tr.hypotheses[i_best], "teammate")
                resolved_by = est.sender
                break
    own = tr.best()
    if own is None or not estimates:
        return FusionOutcome((), tuple(e.sender for e in estimates), 0.0, resolved_by)
    used, dropped = [], []
    # a teammate's unresolved estimate may be the mirror image: only into a mature own estimate
    mature = own.P[0][0] + own.P[1][1] <= tr.cfg.unresolved_fusion_max_std_m ** 2
    for est in estimates:
        if (not tr.resolved_side or not (est.side_resolved or mature)
                or _distance(own, est) > tr.cfg.fusion_gate_sigma):
            dropped.append(est.sender)
        else:
            used.append(est)
    if not used:
        adopted = _maybe_adopt(tr, [e for e in estimates if e.side_resolved])
        if adopted and resolved_by is None and tr.resolved_how == "teammate":
            resolved_by = adopted
        return FusionOutcome((), tuple(dropped), 0.0, resolved_by, adopted)
    x0, x1 = own.x[0], own.x[1]
    _combine(tr, own, used)
    return FusionOutcome(tuple(e.sender for e in used), tuple(dropped),
                         math.hypot(own.x[0] - x0, own.x[1] - x1), resolved_by)


def _combine(tr: MirrorTracker, own: Hypothesis, used: list[TeammateEstimate]) -> None:
    x, P = fu.combine(tr.cfg.fusion, own.x, own.P, used, tr.cfg.ci_criterion)  # type: ignore[arg-type]
    tr._hold(own, x, P)


def _maybe_adopt(tr: MirrorTracker, candidates: list[TeammateEstimate]) -> int:
    """Re-acquisition: a teammate's estimate that the gate dropped replaces the own one
    if it explains this vehicle's own recent bearings much better (by
    ``adopt_nll_margin``). Returns the teammate's id, or 0."""
    own = tr.best()
    if own is None or not candidates:
        return 0
    best_id, best_est = 0, None
    now = tr.t_s if tr.t_s is not None else -math.inf
    if now - tr.last_update_t_s > tr.cfg.stale_estimate_s:
        # no own bearing for a while (out of detection range): the own estimate has no
        # support left, a teammate's resolved one has; take the most certain of them
        best_est = min(candidates, key=lambda e: e.P[0][0] + e.P[1][1])
        best_id = best_est.sender
    elif len(tr.memory) >= tr.cfg.bearing_memory // 2:
        best_nll = tr.memory_nll(own.x) - tr.cfg.adopt_nll_margin
        for est in candidates:
            nll = tr.memory_nll(est.x)
            if nll < best_nll:
                best_id, best_nll, best_est = est.sender, nll, est
    if best_est is None:
        return 0
    tr._hold(own, *fu.adopted(own.x, own.P, best_est))
    if not tr.resolved_side:
        tr._keep(own, "teammate")
    else:
        tr.resolved_how = "teammate_reacquired"
    tr.adoptions += 1
    return best_id
