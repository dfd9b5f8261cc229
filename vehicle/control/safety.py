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
that, the one with the largest worst margin of the two (how the choice is made, and the arcs:
``vehicle.control.safety_choice``). The bare clearance goes first: the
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

import functools
import math

from vehicle.config.control_config import ControlConfig
from vehicle.control.interface import CommandPair, Member, SourceBelief
from vehicle.control.safety_choice import (
    Arcs,
    Mates,
    Places,
    Track,
    arc_on,
    choose,
    first_failure,
    turn_headings,
)

CLOSING_TOLERANCE_M = 1.0  # "not closing" on a teammate already inside the grown clearance, to within this
TURN_FRACTIONS = (0.08, 0.2, 0.5, 1.0)  # candidate yaw rates of the filter, as fractions of the limit
ABEAM_MIN_RAD = math.radians(30.0)  # a teammate more than this off the bow or stern is abeam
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
    return arc_on(n, e, math.sin(psi), math.cos(psi), turn_headings(psi, w, times), v, w, times, c_n, c_e)


# The filter runs for the own command and for every teammate's predicted one, each against the
# same teammates: their arcs and stds are computed once per control period (pure functions of floats)
@functools.lru_cache(maxsize=256)
def _nominal_arc(n: float, e: float, psi: float, v: float, w: float, times: tuple[float, ...], c_n: float,
                 c_e: float) -> Track:
    return arc(n, e, psi, v, w, list(times), c_n, c_e)


@functools.lru_cache(maxsize=256)
def _stds(pos_std_m: float, copy_std_m: float, growth_mps: float, times: tuple[float, ...]) -> list[float]:
    """``Member.clearance_std_m`` at every sample time."""
    p2 = pos_std_m * pos_std_m
    return [math.sqrt(p2 + c * c) for c in (copy_std_m + growth_mps * t for t in times)]


def _mates(cfg: ControlConfig, times: list[float], team: list[Member], i: int, mt: list[int],
           paths: dict[int, Track]) -> Mates:
    """The clearance each teammate in ``mt`` needs from member i at every sample time: the bare
    one plus sigmas of their relative std grown over the horizon (``Member.clearance_std_m``). A
    pair already nearer than that (e.g. a team launched abreast) must not close on it rather than
    break away at once (by ``CLOSING_TOLERANCE_M`` at most, and not at all below the clearance
    needed now: the tolerance alone let a pair close by it at every control period, down to
    9.9 m); the same holds over the horizon: a copy's std growing over 24 s does not by itself
    make a teammate on a parallel course a conflict, only closing on it does."""
    key = tuple(times)
    mi = team[i]
    nav2 = mi.pos_std_m * mi.pos_std_m
    std_i = _stds(mi.pos_std_m, mi.copy_std_m, mi.copy_growth_mps, key)
    base, k = cfg.vehicle_clearance_m, cfg.clearance_sigmas
    out = []
    for j in mt:
        mj = team[j]
        d0 = math.hypot(mi.state[0] - mj.state[0], mi.state[1] - mj.state[1])
        D_bare = base + k * math.sqrt(nav2 + mj.pos_std_m * mj.pos_std_m)
        grown = [base + k * math.sqrt(si * si + sj * sj) for si, sj in zip(std_i, _stds(mj.pos_std_m, mj.copy_std_m,
                                                                                    mj.copy_growth_mps, key))]
        lim = max(d0 - CLOSING_TOLERANCE_M, min(d0, grown[0]))
        lim_b = max(d0 - CLOSING_TOLERANCE_M, min(d0, D_bare))
        plain = lim_b if D_bare > lim_b else D_bare
        out.append((paths[j], [lim if D > lim else D for D in grown], [plain] * len(times)))
    return out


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
    key = tuple(times)
    nominal_paths = {k: planned[k] if k in planned else _nominal_arc(team[k].state[0], team[k].state[1],
                                                                      team[k].state[2], *nominal[k], key, cn, ce)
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
        clear_now = first_failure(nominal_paths[i], [], mates_i, False) is None
        if clear_now and first_failure(nominal_paths[i], [(centres[c], [radii[c][i]] * len(times)) for c in pl],
                                       [], False) is None:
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
        prefer = 1.0 if clear_now else _preferred_turn(m, [team[j] for j in mt])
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
        pick = choose(cands, Arcs(n, e, psi, times, cn, ce), need, mates_i, open_side, (v0, w0))
        if pick != (v0, w0):
            changed += 1
        out[i] = pick
    return out, changed
