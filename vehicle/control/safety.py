"""Safety margins every law keeps, and the filter that enforces them on every command.

**Standoff.** The source's range from vehicle i is uncertain by
``sigma_rel = sqrt(l^T P l + s_i^2)``: the estimate's covariance along the line of sight
plus the vehicle's own navigation std ``s_i`` (``nav.pos_std_m``), uncapped. The vehicle
must stay outside the *hard* radius ``R_hard = standoff_m + k sigma_rel`` (``k =
standoff_uncertainty_sigmas``); the laws circle at ``R_soft = R_hard + standoff_margin_m``.
The same holds around every other place the source may be (the mirror hypothesis while
the array's side is unresolved), with that place's covariance.

**Clearance.** Two vehicles i, j must stay ``D_req = vehicle_clearance_m + k_c
sqrt(s_i^2 + s_j^2)`` apart (``k_c = clearance_sigmas``), where ``s_i^2`` is a vehicle's
navigation variance plus, for a copy, the copy's variance, which grows with the time since
its last packet (``vehicle.observer``; ``Member.clearance_std_m``). A teammate's own
decisions (its standoff) are predicted with its navigation std, not with this vehicle's
uncertainty about it: that is what the teammate itself uses.

A pair nearer than its grown clearance, now or at any time over the horizon, must not
close further (to within ``CLOSING_TOLERANCE_M``) rather than break away at once: a team
launched abreast 15 m apart, or a neighbour on a parallel course whose copy's std grows
past its distance over the horizon, keeps its course, and a closing one turns or slows.
The tolerance never takes the pair below the clearance it needs now (the grown one at the
present std; the bare one for the fallback), and a pair already below that must not close
at all: granted afresh at every control period, the tolerance alone let a pair close by
it period after period, through the bare clearance (family seeds 3003, 3018: 2.8, 4.8 m).

**The filter** (:func:`filter_commands`) checks each command ``safety_horizon_s`` ahead:
the vehicle on the arc of its command, every teammate on the arc of the command predicted
for it, the source moving with its estimated velocity, and the stds growing over the
horizon. A command that keeps every margin passes unchanged. Otherwise the filter picks,
from a fixed set of candidate commands (three speeds times the nominal, straight and
``TURN_FRACTIONS`` of the turn-rate limit each way: a slow predicted drift gets a gentle
correction, not a hard turn into another teammate), the one nearest the nominal that keeps
every margin. A tie goes away from the nearest teammate when it is abeam, to starboard when
it is ahead or astern (both vehicles of a head-on encounter then turn the same way). If
none keeps every margin, the nearest that keeps the standoff and the *bare* clearance
(``vehicle_clearance_m`` plus the navigation stds, without the copies' grown std: a copy
last heard from minutes ago is no reason to run in on the source); if none keeps those,
the one that keeps the bare clearance with the best standoff margin, and if none keeps even
that, the one with the largest worst margin of the two. The bare clearance goes first: the
standoff is grown by the source's uncertainty, and at the first bearings (a range of 150 +-
80 m) a vehicle 150-220 m from the source is "inside" it; trading the clearance for that
margin was what the filter did for most of the 40 s before each clearance miss of family
seeds 5005-5087 (0.1-9.6 m).

A vehicle already inside its hard standoff radius cannot be sure it is outside: it slows
to ``v_min`` and turns away, whatever the law asked for: the command nearest the law's
among those that do not close the range while turning a quarter and open it at
``standoff_open_mps`` after (until the hard radius), so that an unknown current or a
drifting estimate does not carry it in; if none does, the one that opens it most. While
some teammate has not been heard from (``blind``), it turns the team's way where it can
(within ``OPEN_SIDE_TOLERANCE_M`` of standoff margin when nothing keeps every margin),
leaving the source on the side the team circles it: a team launched abreast near the
source, before its vehicles have heard from each other, turns together and keeps its
spacing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vehicle.config.control_config import ControlConfig
from vehicle.control.interface import CommandPair, Member, SourceBelief

CLOSING_TOLERANCE_M = 1.0  # "not closing" on a teammate already inside the grown clearance, to within this
TURN_FRACTIONS = (0.08, 0.2, 0.5, 1.0)  # candidate yaw rates of the filter, as fractions of the limit
ABEAM_MIN_RAD = math.radians(30.0)  # a teammate more than this off the bow or stern is abeam
OPEN_SIDE_TOLERANCE_M = 5.0  # opening, nothing keeping every margin: the team's side if its standoff is this near
NEAR_MIN_M = 10.0  # the nearest the source is assumed on the line of sight, when the range is that uncertain


def sigma_rel_m(source: SourceBelief, m: Member, cov: tuple[float, float, float] | None = None,
                c_n: float | None = None, c_e: float | None = None) -> float:
    """std of the range from ``m`` to the source (or to the point c with covariance cov)."""
    s = source.std_along_m(m.state[0], m.state[1], cov, c_n, c_e)
    return math.sqrt(s * s + m.pos_std_m * m.pos_std_m)


def hard_radius_m(cfg: ControlConfig, source: SourceBelief, m: Member, cov: tuple[float, float, float] | None = None,
                  c_n: float | None = None, c_e: float | None = None) -> float:
    return cfg.standoff_m + cfg.standoff_uncertainty_sigmas * sigma_rel_m(source, m, cov, c_n, c_e)


def soft_radius_m(cfg: ControlConfig, source: SourceBelief, m: Member) -> float:
    return hard_radius_m(cfg, source, m) + cfg.standoff_margin_m


def circle_radius_m(cfg: ControlConfig, source: SourceBelief, m: Member, cov: tuple[float, float, float] | None = None,
                    c_n: float | None = None, c_e: float | None = None) -> float:
    """The radius the laws circle at around the source (or the point c): the soft radius
    ``R_hard + margin``, except that the part of the uncertainty beyond ``margin/k`` does
    not push a vehicle out beyond its present range (it holds the range and gathers the
    bearings that shrink the uncertainty; the hard radius, uncapped, still bounds it)."""
    k = cfg.standoff_uncertainty_sigmas
    sig = sigma_rel_m(source, m, cov, c_n, c_e)
    soft = cfg.standoff_m + k * sig + cfg.standoff_margin_m
    cap = cfg.standoff_margin_m / k if k > 0.0 else 0.0
    base = cfg.standoff_m + k * min(sig, cap) + cfg.standoff_margin_m
    cn = source.north_m if c_n is None else c_n
    ce = source.east_m if c_e is None else c_e
    r = math.hypot(cn - m.state[0], ce - m.state[1])
    return min(soft, max(r, base))


def required_clearance_m(cfg: ControlConfig, std_a_m: float, std_b_m: float) -> float:
    return cfg.vehicle_clearance_m + cfg.clearance_sigmas * math.sqrt(std_a_m * std_a_m + std_b_m * std_b_m)


def arc(n: float, e: float, psi: float, v: float, w: float, times: list[float], c_n: float = 0.0,
        c_e: float = 0.0) -> list[tuple[float, float]]:
    """Positions at ``times`` (s) on the arc of constant speed v and yaw rate w, plus the current."""
    out = []
    sp, cp = math.sin(psi), math.cos(psi)
    for t in times:
        if abs(w) < 1e-6:
            dn, de = v * t * cp, v * t * sp
        else:
            k = v / w
            p1 = psi + w * t
            dn, de = k * (math.sin(p1) - sp), k * (cp - math.cos(p1))
        out.append((n + dn + c_n * t, e + de + c_e * t))
    return out


@dataclass
class _Context:
    times: list[float]
    paths: dict[int, list[tuple[float, float]]]  # nominal path of every member that can come near
    centres: list[list[tuple[float, float]]]  # path of every place the source may be
    radii: list[dict[int, float]]  # hard radius of every place, per filtered member
    # grown clearance of a pair (i, j) at every sample time: the same for every candidate of i
    clearance: dict[tuple[int, int], list[float]] = field(default_factory=dict)


def _grown_clearance_m(cfg: ControlConfig, mi: Member, mj: Member, t: float) -> float:
    """The clearance a pair needs ``t`` ahead: the bare one plus sigmas of their relative std."""
    si, sj = mi.clearance_std_m(t), mj.clearance_std_m(t)
    return cfg.vehicle_clearance_m + cfg.clearance_sigmas * math.sqrt(si * si + sj * sj)


def _margins(cfg: ControlConfig, ctx: _Context, i: int, path: list[tuple[float, float]], team: list[Member],
             places: list[int], mates: list[int], opening: dict[int, float] | None = None,
             near: list[tuple[float, float, float]] | None = None,
             t_now_inside: dict[int, float] | None = None) -> tuple[float, float, float]:
    """(worst standoff margin, worst clearance margin, worst bare clearance margin: the
    clearance with the navigation stds alone, not the copy's) over the horizon for member i on ``path``,
    against the places and teammates that can come near within the horizon. For a place in
    ``opening`` (range now, m) the vehicle is inside: the range must not close while it
    turns a quarter, and then open at ``standoff_open_mps`` until it reaches the hard radius."""
    stand = math.inf
    rate = cfg.standoff_open_mps
    t_turn = 0.5 * math.pi / max(cfg.yaw_rate_max_rad_s, 1e-6)  # time to turn a quarter
    for c in places:
        R = ctx.radii[c][i]
        d0 = opening.get(c) if opening else None
        for t, (pn, pe), (cn, ce) in zip(ctx.times, path, ctx.centres[c]):
            need = R if d0 is None else min(R, d0 + rate * max(0.0, t - t_turn))
            d = math.hypot(pn - cn, pe - ce) - need
            if d < stand:
                stand = d
    for cn, ce, d0 in near or ():  # the nearest place the source may be on the line of sight: open from it too
        for t, (pn, pe) in zip(ctx.times, path):
            d = math.hypot(pn - cn, pe - ce) - (d0 + rate * max(0.0, t - t_turn))
            if d < stand:
                stand = d
    clear = bare = math.inf
    mi = team[i]
    nav2 = mi.pos_std_m * mi.pos_std_m
    for j in mates:
        mj = team[j]
        d0 = None
        if t_now_inside is not None:
            d0 = t_now_inside.get(j)
        D_bare = cfg.vehicle_clearance_m + cfg.clearance_sigmas * math.sqrt(nav2 + mj.pos_std_m * mj.pos_std_m)
        grown = ctx.clearance.get((i, j))
        if grown is None:
            grown = ctx.clearance[(i, j)] = [_grown_clearance_m(cfg, mi, mj, t) for t in ctx.times]
        lim = lim_b = math.inf
        if d0 is not None:  # already nearer than the grown clearance: do not close further
            # (by CLOSING_TOLERANCE_M at most, and not at all below the clearance needed now: the
            # tolerance alone let a pair close by it at every control period, down to 9.9 m)
            lim = max(d0 - CLOSING_TOLERANCE_M, min(d0, grown[0]))
            lim_b = max(d0 - CLOSING_TOLERANCE_M, min(d0, D_bare))
        for D, (pn, pe), (on, oe) in zip(grown, path, ctx.paths[j]):
            Db = D_bare
            if D > lim:
                D = lim
            if Db > lim_b:
                Db = lim_b
            d = math.hypot(pn - on, pe - oe)
            if d - D < clear:
                clear = d - D
            if d - Db < bare:
                bare = d - Db
    return stand, clear, bare


def _preferred_turn(m: Member, mates: list[Member]) -> float:
    """+1 (starboard) or -1 (port): the side a tie between two equally near candidates goes to,
    in a clearance conflict. Away from the nearest teammate when it is abeam (two abreast
    vehicles that both turned to starboard stayed side by side), to starboard when it is ahead
    or astern (both vehicles of a head-on encounter then turn the same way, COLREGs rule 14)."""
    if not mates:
        return 1.0
    n, e, psi = m.state[0], m.state[1], m.state[2]
    o = min(mates, key=lambda x: math.hypot(x.state[0] - n, x.state[1] - e))
    rel = math.atan2(o.state[1] - e, o.state[0] - n) - psi
    rel = math.atan2(math.sin(rel), math.cos(rel))
    if abs(rel) < ABEAM_MIN_RAD or abs(rel) > math.pi - ABEAM_MIN_RAD:
        return 1.0
    return -1.0 if rel > 0.0 else 1.0


def sample_times(cfg: ControlConfig) -> list[float]:
    """The times (s from now) at which the filter checks the margins."""
    k = max(1, int(cfg.safety_horizon_s / cfg.safety_step_s))
    return [0.0] + [cfg.safety_step_s * (j + 1) for j in range(k)]


def filter_commands(cfg: ControlConfig, source: SourceBelief | None, team: list[Member],
                    nominal: list[CommandPair], which: list[int], current: tuple[float, float] = (0.0, 0.0),
                    paths: dict[int, list[tuple[float, float]]] | None = None,
                    blind: bool = False) -> tuple[list[CommandPair], int]:
    """The commands of ``team`` with those of the members ``which`` made safe (see the module);
    every copy's std grows over the horizon at its ``copy_growth_mps``. ``paths``: a member's
    planned positions at ``sample_times`` where its law has a plan (the receding horizon),
    used for it instead of the arc of its command. ``blind``: some teammate has not been
    heard from yet (no copy to keep clear of): opening from inside the standoff then turns
    the team's way. Returns the commands and how many of ``which`` were changed."""
    times = sample_times(cfg)
    H = times[-1]
    cn, ce = current
    vmin, vmax, wmax = cfg.speed_min_mps, cfg.speed_max_mps, cfg.yaw_rate_max_rad_s
    places = []
    if source is not None:
        places = [(source.north_m, source.east_m, source.cov, True), *source.keep_clear]
    wn, we = (source.velocity_north_mps, source.velocity_east_mps) if source is not None else (0.0, 0.0)
    w_src = math.hypot(wn, we)
    # what can come near whom within the horizon (cheap bounds first: most steps end here)
    reach = [vmax + math.hypot(cn, ce) + 1e-6 for _ in team]
    # (only what the filtered members need: the cost stays O(N) per filtered member)
    radii = [{i: hard_radius_m(cfg, source, team[i], pc, pn, pe) if grow and source is not None else cfg.standoff_m
              for i in which} for pn, pe, pc, grow in places]
    near_places: dict[int, list[int]] = {}
    near_mates: dict[int, list[int]] = {}
    for i in which:
        n, e = team[i].state[0], team[i].state[1]
        near_places[i] = [c for c, (pn, pe, _pc, _g) in enumerate(places)
                          if math.hypot(n - pn, e - pe) - radii[c][i] <= (reach[i] + w_src) * H]
        mates = []
        for j, o in enumerate(team):
            if j == i:
                continue
            D = required_clearance_m(cfg, team[i].clearance_std_m(H), o.clearance_std_m(H))
            if math.hypot(n - o.state[0], e - o.state[1]) - D <= (reach[i] + reach[j]) * H:
                mates.append(j)
        near_mates[i] = mates
    out = list(nominal)
    if not any(near_places[i] or near_mates[i] for i in which):
        return out, 0
    planned = paths or {}
    needed = sorted({k for i in which if near_places[i] or near_mates[i] for k in (i, *near_mates[i])})
    nominal_paths = {k: planned[k] if k in planned else arc(team[k].state[0], team[k].state[1], team[k].state[2],
                                                             nominal[k][0], nominal[k][1], times, cn, ce)
                     for k in needed}
    centres = [[(pn + wn * t, pe + we * t) for t in times] for pn, pe, _pc, _g in places]
    ctx = _Context(times, nominal_paths, centres, radii)
    changed = 0
    for i in which:
        pl, mt = near_places[i], near_mates[i]
        if not pl and not mt:
            continue
        m = team[i]
        v0, w0 = nominal[i]
        # teammates already nearer than the grown clearance (e.g. a team launched abreast): the
        # requirement is not to close on them, not to break away at once
        # (and the same over the horizon: a copy's std growing over 24 s does not by itself make
        # a teammate on a parallel course a conflict, only closing on it does)
        close = {j: math.hypot(m.state[0] - team[j].state[0], m.state[1] - team[j].state[1]) for j in mt}
        stand, clear, _bare = _margins(cfg, ctx, i, nominal_paths[i], team, pl, mt, None, None, close)
        if stand >= 0.0 and clear >= 0.0:
            continue
        n, e, psi = m.state[0], m.state[1], m.state[2]
        now_r = {c: math.hypot(n - centres[c][0][0], e - centres[c][0][1]) for c in pl}
        opening = {c: r for c, r in now_r.items() if r < radii[c][i]}
        inside_now = bool(opening)
        # the range may be much shorter than estimated: the nearest place on the line of sight
        # the uncertainty allows (never nearer than NEAR_MIN_M) is opened from as well
        near = []
        for c, r in opening.items():
            pn, pe, pc, grow = places[c]
            if not grow or r < 1e-6 or source is None:
                continue
            r_near = max(NEAR_MIN_M, r - cfg.standoff_uncertainty_sigmas * sigma_rel_m(source, m, pc, pn, pe))
            if r_near < r:
                k_ = r_near / r
                near.append((n + k_ * (centres[c][0][0] - n), e + k_ * (centres[c][0][1] - e), r_near))
        speeds = [vmin] if inside_now else [vmin, min(vmax, max(vmin, v0)), vmax]
        # fine rates too: a slow predicted drift onto a teammate is met by a gentle correction, not a
        # hard turn that carries the vehicle into another (a copy it may not even have yet)
        rates = [w0, 0.0, *(f * wmax for f in TURN_FRACTIONS), *(-f * wmax for f in TURN_FRACTIONS)]
        prefer = _preferred_turn(m, [team[j] for j in mt]) if clear < 0.0 else 1.0
        # opening from inside the standoff before every teammate has been heard from, every
        # vehicle turns the team's way where it can (the way that leaves the source on the side
        # the team circles it): a team launched abreast and close then turns together and keeps
        # its spacing; left to each vehicle's nominal, neighbours that had no copies of each other
        # turned into each other (family seed 29: 0.6 m). Once the copies exist, the clearance
        # decides (with the team's way forced, claytor-lake and triad at half loss came to 1.3 m)
        open_side = (-1.0 if cfg.rotation == "clockwise" else 1.0) if inside_now and blind else 0.0
        best_ok: tuple[float, CommandPair] | None = None
        best_bare: tuple[float, CommandPair] | None = None
        best_any: tuple[tuple[bool, float], CommandPair] = ((False, -math.inf), (v0, w0))
        for v in speeds:
            for w in rates:
                path = arc(n, e, psi, v, w, times, cn, ce)
                s_m, c_m, b_m = _margins(cfg, ctx, i, path, team, pl, mt, opening, near, close)
                # nearest the nominal; a starboard turn wins a tie
                dist = abs(w - w0) / wmax + 0.5 * abs(v - v0) / max(vmax - vmin, 1e-6) \
                    - 1e-3 * (prefer * (w - w0) > 0.0) + 3.0 * (open_side * w < 0.0)
                if min(s_m, c_m) >= 0.0 and (best_ok is None or dist < best_ok[0]):
                    best_ok = (dist, (v, w))
                if min(s_m, b_m) >= 0.0 and (best_bare is None or dist < best_bare[0]):
                    best_bare = (dist, (v, w))
                # the team's side lifts the standoff margin only, never the clearance; one that keeps the
                # bare clearance beats one that does not (module doc)
                s_side = s_m + OPEN_SIDE_TOLERANCE_M * (open_side * w > 0.0)
                score = (b_m >= 0.0, (s_side if b_m >= 0.0 else min(s_side, b_m)) + 1e-3 * (w > 0.0))
                if score > best_any[0]:
                    best_any = (score, (v, w))
        # every margin; else the standoff and the bare clearance (a stale copy's grown std is no
        # reason to give up the standoff: family seed 45 drove 45 m from the source holding 80 m
        # from a teammate last heard 100 s before); else the largest worst of those
        pick = best_ok[1] if best_ok is not None else best_bare[1] if best_bare is not None else best_any[1]
        if pick != (v0, w0):
            changed += 1
        out[i] = pick
    return out, changed
