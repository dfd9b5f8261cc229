"""The safety filter (vehicle/control/safety.py) tries its candidates nearest the nominal first
and stops each check at the first margin that fails; that must pick exactly the command the rule
picks when every margin of every candidate is computed. The reference below is that rule written
out in full (the module doc), on crowded random teams near the source, so that every fallback
(standoff and bare clearance; the largest worst margin) is reached."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle.config.control_config import ControlConfig
from vehicle.control import safety_choice
from vehicle.control.interface import CommandPair, Member, SourceBelief
from vehicle.control.safety import (
    CLOSING_TOLERANCE_M,
    NEAR_MIN_M,
    TURN_FRACTIONS,
    _preferred_turn,
    arc,
    filter_commands,
    hard_radius_m,
    required_clearance_m,
    sample_times,
    sigma_rel_m,
)

CFG = ControlConfig()


def _reference(cfg: ControlConfig, source: SourceBelief | None, team: list[Member], nominal: list[CommandPair],
               which: list[int], current: tuple[float, float], blind: bool) -> tuple[list[CommandPair], int]:
    """Every candidate against every place and teammate that can come near, at every sample time."""
    times = sample_times(cfg)
    paths = [arc(m.state[0], m.state[1], m.state[2], c[0], c[1], times, *current) for m, c in zip(team, nominal)]
    out, changed = list(nominal), 0
    for i in which:
        pick = _pick(cfg, source, team, nominal, i, current, blind, times, paths)
        changed += pick != nominal[i]
        out[i] = pick
    return out, changed


def _pick(cfg: ControlConfig, source: SourceBelief | None, team: list[Member], nominal: list[CommandPair], i: int,
          current: tuple[float, float], blind: bool, times: list[float],
          paths: list[list[tuple[float, float]]]) -> CommandPair:
    cn, ce = current
    vmin, vmax, wmax = cfg.speed_min_mps, cfg.speed_max_mps, cfg.yaw_rate_max_rad_s
    places = [] if source is None else [(source.north_m, source.east_m, source.cov, True), *source.keep_clear]
    wn, we = (source.velocity_north_mps, source.velocity_east_mps) if source is not None else (0.0, 0.0)
    centres = [[(pn + wn * t, pe + we * t) for t in times] for pn, pe, _c, _g in places]
    t_turn = 0.5 * math.pi / max(cfg.yaw_rate_max_rad_s, 1e-6)
    opened = [cfg.standoff_open_mps * max(0.0, t - t_turn) for t in times]
    m = team[i]
    n, e, psi = m.state[0], m.state[1], m.state[2]
    radius = [hard_radius_m(cfg, source, m, pc, pn, pe) if g and source is not None else cfg.standoff_m
              for pn, pe, pc, g in places]
    # what can come near within the horizon (the filter's bounds: a place or a teammate beyond
    # them has a positive margin, and an unknown one; the standoff margin's value is scored)
    H, reach = times[-1], vmax + math.hypot(cn, ce) + 1e-6
    w_src = math.hypot(wn, we)
    pl = [k for k, (pn, pe, _c, _g) in enumerate(places)
          if math.hypot(n - pn, e - pe) - radius[k] <= (reach + w_src) * H]
    mates = [j for j in range(len(team)) if j != i and math.hypot(n - team[j].state[0], e - team[j].state[1])
             - required_clearance_m(cfg, m.clearance_std_m(H), team[j].clearance_std_m(H)) <= 2.0 * reach * H]
    if not pl and not mates:
        return nominal[i]

    def need(j: int, t: int, bare: bool) -> float:
        mj, d0 = team[j], math.hypot(n - team[j].state[0], e - team[j].state[1])
        si, sj = (m.pos_std_m, mj.pos_std_m) if bare else (m.clearance_std_m(times[t]), mj.clearance_std_m(times[t]))
        now = (m.pos_std_m, mj.pos_std_m) if bare else (m.clearance_std_m(0.0), mj.clearance_std_m(0.0))
        D = cfg.vehicle_clearance_m + cfg.clearance_sigmas * math.sqrt(si * si + sj * sj)
        D_now = cfg.vehicle_clearance_m + cfg.clearance_sigmas * math.sqrt(now[0] ** 2 + now[1] ** 2)
        return min(D, max(d0 - CLOSING_TOLERANCE_M, min(d0, D_now)))

    def margins(path: list[tuple[float, float]], opening: dict[int, float],
                near: list[tuple[float, float, float]]) -> tuple[float, float, float]:
        stand = min([math.hypot(p[0] - c[0], p[1] - c[1])
                     - (radius[k] if k not in opening else min(radius[k], opening[k] + o))
                     for k in pl for p, c, o in zip(path, centres[k], opened)]
                    + [math.hypot(p[0] - a, p[1] - b) - (d0 + o) for a, b, d0 in near
                       for p, o in zip(path, opened)], default=math.inf)
        d = [[math.hypot(p[0] - q[0], p[1] - q[1]) for p, q in zip(path, paths[j])] for j in mates]
        clear = min((d[k][t] - need(j, t, False) for k, j in enumerate(mates) for t in range(len(times))),
                    default=math.inf)
        bare = min((d[k][t] - need(j, t, True) for k, j in enumerate(mates) for t in range(len(times))),
                   default=math.inf)
        return stand, clear, bare

    stand, clear, _b = margins(paths[i], {}, [])
    if stand >= 0.0 and clear >= 0.0:
        return nominal[i]
    v0, w0 = nominal[i]
    opening = {k: r for k, r in ((k, math.hypot(n - centres[k][0][0], e - centres[k][0][1])) for k in pl)
               if r < radius[k]}
    near = []
    for k, r in opening.items():
        pn, pe, pc, grow = places[k]
        if grow and r >= 1e-6 and source is not None:
            r_near = max(NEAR_MIN_M, r - cfg.standoff_uncertainty_sigmas * sigma_rel_m(source, m, pc, pn, pe))
            if r_near < r:
                f = r_near / r
                near.append((n + f * (centres[k][0][0] - n), e + f * (centres[k][0][1] - e), r_near))
    speeds = [vmin] if opening else [vmin, min(vmax, max(vmin, v0)), vmax]
    rates = [w0, 0.0, *(f * wmax for f in TURN_FRACTIONS), *(-f * wmax for f in TURN_FRACTIONS)]
    prefer = _preferred_turn(m, [team[j] for j in mates]) if clear < 0.0 else 1.0
    side = (-1.0 if cfg.rotation == "clockwise" else 1.0) if opening and blind else 0.0
    scored = []
    for v in speeds:
        for w in rates:
            s_m, c_m, b_m = margins(arc(n, e, psi, v, w, times, cn, ce), opening, near)
            dist = abs(w - w0) / wmax + 0.5 * abs(v - v0) / max(vmax - vmin, 1e-6) \
                - 1e-3 * (prefer * (w - w0) > 0.0) + 3.0 * (side * w < 0.0)
            s_side = s_m + safety_choice.OPEN_SIDE_TOLERANCE_M * (side * w > 0.0)
            score = (b_m >= 0.0, (s_side if b_m >= 0.0 else min(s_side, b_m)) + 1e-3 * (w > 0.0))
            scored.append((dist, min(s_m, c_m) >= 0.0, min(s_m, b_m) >= 0.0, score, (v, w)))
    ok = [x for x in scored if x[1]] or [x for x in scored if x[2]]
    if ok:
        return min(ok, key=lambda x: x[0])[4]  # (min and max keep the first of equals)
    best = max(scored, key=lambda x: x[3])
    return best[4] if best[3] > (False, -math.inf) else (v0, w0)


coord = st.floats(-60.0, 60.0)
member = st.tuples(coord, coord, st.floats(-math.pi, math.pi), st.floats(0.5, 3.0), st.floats(0.0, 8.0),
                   st.floats(0.0, 1.0))
command = st.tuples(st.floats(0.0, 2.5), st.floats(-0.06, 0.06))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(member, command), min_size=1, max_size=5), st.booleans(), st.booleans(),
       st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0), st.floats(1.0, 900.0)), st.booleans(),
       st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), st.booleans())
def test_the_lazy_filter_picks_what_every_margin_of_every_candidate_picks(
        crew: list, has_source: bool, mirror: bool, src: tuple[float, float, float], all_filtered: bool,
        current: tuple[float, float], blind: bool) -> None:
    team = [Member(k, (n, e, psi, 1.0, 0.0), s, c if k else 0.0, g if k else 0.0)
            for k, ((n, e, psi, s, c, g), _cmd) in enumerate(crew)]
    nominal = [cmd for _m, cmd in crew]
    keep = ((src[1], src[0], (src[2], 0.0, src[2]), True),) if mirror else ()
    cov = (src[2], 0.3 * src[2], 0.5 * src[2])
    source = SourceBelief(src[0], src[1], cov, 0.1, -0.05, keep) if has_source else None
    which = list(range(len(team))) if all_filtered else [0]
    expected = _reference(CFG, source, team, nominal, which, current, blind)
    assert filter_commands(CFG, source, team, nominal, which, current, None, blind) == expected
