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


def _turn(psi: float, w: float, times: list[float]) -> list[tuple[float, float]] | None:
    """(sin, cos) of the heading at ``times`` on an arc of yaw rate w; None on a straight line.
    The same for every speed: the filter's candidates share it."""
    if abs(w) < 1e-6:
        return None
    return [(math.sin(p1), math.cos(p1)) for p1 in (psi + w * t for t in times)]


def _arc_on(n: float, e: float, sp: float, cp: float, turn: list[tuple[float, float]] | None, v: float, w: float,
            times: list[float], c_n: float, c_e: float) -> list[tuple[float, float]]:
    if turn is None:
        return [(n + v * t * cp + c_n * t, e + v * t * sp + c_e * t) for t in times]
    k = v / w
    return [(n + k * (s1 - sp) + c_n * t, e + k * (cp - c1) + c_e * t) for t, (s1, c1) in zip(times, turn)]


def arc(n: float, e: float, psi: float, v: float, w: float, times: list[float], c_n: float = 0.0,
        c_e: float = 0.0) -> list[tuple[float, float]]:
    """Positions at ``times`` (s) on the arc of constant speed v and yaw rate w, plus the current."""
    return _arc_on(n, e, math.sin(psi), math.cos(psi), _turn(psi, w, times), v, w, times, c_n, c_e)


Track = list[tuple[float, float]]
# what one filtered member is checked against: every place the source may be (its path, the range
# needed at every sample time) and every teammate that can come near (its path, the grown and the
# bare clearance needed at every sample time, both already capped by "do not close further")
Places = list[tuple[Track, list[float]]]
Mates = list[tuple[Track, list[float], list[float]]]


def _mates(cfg: ControlConfig, times: list[float], team: list[Member], i: int, mt: list[int],
           paths: dict[int, Track]) -> Mates:
    """The clearance each teammate in ``mt`` needs from member i at every sample time: the bare
    one plus sigmas of their relative std grown over the horizon (``Member.clearance_std_m``). A
    pair already nearer than that (e.g. a team launched abreast) must not close on it rather than
    break away at once (by ``CLOSING_TOLERANCE_M`` at most, and not at all below the clearance
    needed now: the tolerance alone let a pair close by it at every control period, down to
    9.9 m); the same holds over the horizon: a copy's std growing over 24 s does not by itself
    make a teammate on a parallel course a conflict, only closing on it does."""

    def stds(m: Member) -> list[float]:  # Member.clearance_std_m at every sample time
        p2, c0, g = m.pos_std_m * m.pos_std_m, m.copy_std_m, m.copy_growth_mps
        return [math.sqrt(p2 + c * c) for c in (c0 + g * t for t in times)]

    mi = team[i]
    nav2 = mi.pos_std_m * mi.pos_std_m
    std_i = stds(mi)
    base, k = cfg.vehicle_clearance_m, cfg.clearance_sigmas
    out = []
    for j in mt:
        mj = team[j]
        d0 = math.hypot(mi.state[0] - mj.state[0], mi.state[1] - mj.state[1])
        D_bare = base + k * math.sqrt(nav2 + mj.pos_std_m * mj.pos_std_m)
        grown = [base + k * math.sqrt(si * si + sj * sj) for si, sj in zip(std_i, stds(mj))]
        lim = max(d0 - CLOSING_TOLERANCE_M, min(d0, grown[0]))
        lim_b = max(d0 - CLOSING_TOLERANCE_M, min(d0, D_bare))
        plain = lim_b if D_bare > lim_b else D_bare
        out.append((paths[j], [lim if D > lim else D for D in grown], [plain] * len(times)))
    return out


def _keeps_standoff(path: Track, places: Places) -> bool:
    """Whether ``path`` keeps every range needed (its worst standoff margin is >= 0; stops at the first that fails)."""
    for centre, need in places:
        for (pn, pe), (cn, ce), r in zip(path, centre, need):
            if math.hypot(pn - cn, pe - ce) - r < 0.0:
                return False
    return True


def _keeps_clear(path: Track, mates: Mates, bare: bool) -> bool:
    """Whether ``path`` keeps the grown (or the ``bare``) clearance from every teammate. The
    teammate it fails first goes to the front of ``mates``: the next candidate likely fails it too."""
    for q, (track, grown, plain) in enumerate(mates):
        for (pn, pe), (on, oe), D in zip(path, track, plain if bare else grown):
            if math.hypot(pn - on, pe - oe) - D < 0.0:
                if q:
                    mates.insert(0, mates.pop(q))
                return False
    return True


def _margins(path: Track, places: Places, mates: Mates) -> tuple[float, float, float]:
    """(worst standoff margin, worst clearance margin, worst bare clearance margin: the clearance
    with the navigation stds alone, not the copy's) over the horizon on ``path``."""
    stand = clear = bare = math.inf
    for centre, need in places:
        for (pn, pe), (cn, ce), r in zip(path, centre, need):
            d = math.hypot(pn - cn, pe - ce) - r
            if d < stand:
                stand = d
    for track, grown, plain in mates:
        for (pn, pe), (on, oe), D, Db in zip(path, track, grown, plain):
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
    rate = cfg.standoff_open_mps
    t_turn = 0.5 * math.pi / max(cfg.yaw_rate_max_rad_s, 1e-6)  # time to turn a quarter
    opened = [rate * max(0.0, t - t_turn) for t in times]
    changed = 0
    for i in which:
        pl, mt = near_places[i], near_mates[i]
        if not pl and not mt:
            continue
        m = team[i]
        v0, w0 = nominal[i]
        mates_i = _mates(cfg, times, team, i, mt, nominal_paths)
        keeps_clear = _keeps_clear(nominal_paths[i], mates_i, False)
        if keeps_clear and _keeps_standoff(nominal_paths[i], [(centres[c], [radii[c][i]] * len(times)) for c in pl]):
            continue
        n, e, psi = m.state[0], m.state[1], m.state[2]
        now_r = {c: math.hypot(n - centres[c][0][0], e - centres[c][0][1]) for c in pl}
        opening = {c: r for c, r in now_r.items() if r < radii[c][i]}
        inside_now = bool(opening)
        # a place the vehicle is inside of: the range must not close while it turns a quarter, and
        # then open at standoff_open_mps until it reaches the hard radius
        need: Places = [(centres[c], [radii[c][i]] * len(times) if c not in opening
                         else [min(radii[c][i], opening[c] + o) for o in opened]) for c in pl]
        # the range may be much shorter than estimated: the nearest place on the line of sight
        # the uncertainty allows (never nearer than NEAR_MIN_M) is opened from as well
        for c, r in opening.items():
            pn, pe, pc, grow = places[c]
            if not grow or r < 1e-6 or source is None:
                continue
            r_near = max(NEAR_MIN_M, r - cfg.standoff_uncertainty_sigmas * sigma_rel_m(source, m, pc, pn, pe))
            if r_near < r:
                k_ = r_near / r
                at = (n + k_ * (centres[c][0][0] - n), e + k_ * (centres[c][0][1] - e))
                need.append(([at] * len(times), [r_near + o for o in opened]))
        speeds = [vmin] if inside_now else [vmin, min(vmax, max(vmin, v0)), vmax]
        # fine rates too: a slow predicted drift onto a teammate is met by a gentle correction, not a
        # hard turn that carries the vehicle into another (a copy it may not even have yet)
        rates = [w0, 0.0, *(f * wmax for f in TURN_FRACTIONS), *(-f * wmax for f in TURN_FRACTIONS)]
        prefer = 1.0 if keeps_clear else _preferred_turn(m, [team[j] for j in mt])
        # opening from inside the standoff before every teammate has been heard from, every
        # vehicle turns the team's way where it can (the way that leaves the source on the side
        # the team circles it): a team launched abreast and close then turns together and keeps
        # its spacing; left to each vehicle's nominal, neighbours that had no copies of each other
        # turned into each other (family seed 29: 0.6 m). Once the copies exist, the clearance
        # decides (with the team's way forced, claytor-lake and triad at half loss came to 1.3 m)
        open_side = (-1.0 if cfg.rotation == "clockwise" else 1.0) if inside_now and blind else 0.0
        # nearest the nominal; a starboard turn wins a tie
        cands = [(abs(w - w0) / wmax + 0.5 * abs(v - v0) / max(vmax - vmin, 1e-6)
                  - 1e-3 * (prefer * (w - w0) > 0.0) + 3.0 * (open_side * w < 0.0), v, w)
                 for v in speeds for w in rates]
        pick = _choose(cands, _Arcs(n, e, psi, times, cn, ce), need, mates_i, open_side, (v0, w0))
        if pick != (v0, w0):
            changed += 1
        out[i] = pick
    return out, changed


class _Arcs:
    """The candidate arcs from one state: the headings of a yaw rate computed once for every speed."""

    def __init__(self, n: float, e: float, psi: float, times: list[float], c_n: float, c_e: float) -> None:
        self.n, self.e, self.psi, self.times, self.c_n, self.c_e = n, e, psi, times, c_n, c_e
        self.sp, self.cp = math.sin(psi), math.cos(psi)
        self.turns: dict[float, list[tuple[float, float]] | None] = {}

    def __call__(self, v: float, w: float) -> Track:
        turn = self.turns[w] if w in self.turns else self.turns.setdefault(w, _turn(self.psi, w, self.times))
        return _arc_on(self.n, self.e, self.sp, self.cp, turn, v, w, self.times, self.c_n, self.c_e)


def _choose(cands: list[tuple[float, float, float]], path_of: _Arcs, places: Places,
            mates: Mates, open_side: float, nominal: CommandPair) -> CommandPair:
    """The candidate (distance from the nominal, v, w) nearest the nominal that keeps every margin;
    else the nearest that keeps the standoff and the bare clearance (a stale copy's grown std is no
    reason to give up the standoff: family seed 45 drove 45 m from the source holding 80 m from a
    teammate last heard 100 s before); else the largest worst of those. A tie goes to the first in
    ``cands``. The candidates are tried nearest first and each check stops at the first margin that
    fails, so that only the last rule needs every margin of every candidate."""
    tracks: dict[int, Track] = {}
    if all(d == d for d, _v, _w in cands):  # (no NaN: the order is a total one)
        order = sorted(range(len(cands)), key=lambda q: cands[q][0])
        for bare in (False, True):
            for q in order:
                _d, v, w = cands[q]
                path = tracks.get(q)
                if path is None:
                    path = tracks[q] = path_of(v, w)
                if _keeps_clear(path, mates, bare) and _keeps_standoff(path, places):
                    return v, w
    best_ok: tuple[float, CommandPair] | None = None
    best_bare: tuple[float, CommandPair] | None = None
    best_any: tuple[tuple[bool, float], CommandPair] = ((False, -math.inf), nominal)
    for q, (dist, v, w) in enumerate(cands):
        path = tracks.get(q) or path_of(v, w)
        s_m, c_m, b_m = _margins(path, places, mates)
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
    return best_ok[1] if best_ok is not None else best_bare[1] if best_bare is not None else best_any[1]
