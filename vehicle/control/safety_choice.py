"""How the safety filter (``vehicle.control.safety``) picks among its candidate commands, and the
arcs they fly. Local NED, metres; headings clockwise from north, rad; times s from now.

The rule (that module's doc): the candidate nearest the nominal that keeps every margin; else
the nearest that keeps the standoff and the bare clearance; else the largest worst of those.
Only the last needs the value of every margin; the first two need only whether a candidate keeps
them. So the candidates are screened all at once with numpy (every candidate against every
place and teammate at every sample time), and then tried nearest first. A screen margin farther
than ``SCREEN_GUARD_M`` from zero decides; a nearer one (or NaN) is checked again in plain floats,
the arithmetic of the last rule, so that the pick is the one the plain-float rule makes, bit for
bit (numpy's sine and hypot may differ from ``math``'s in the last bits; positions of kilometres
and arcs of k = v / w up to 3e6 m keep that below 1e-8 m).
"""

from __future__ import annotations

import math

import numpy as np

from vehicle.control.interface import CommandPair

OPEN_SIDE_TOLERANCE_M = 5.0  # opening, nothing keeping every margin: the team's side if its standoff is this near
SCREEN_GUARD_M = 1e-4  # a screened margin nearer zero than this is checked again in plain floats

Track = list[tuple[float, float]]
# what one filtered member is checked against: every place the source may be (its path, the range
# needed at every sample time) and every teammate that can come near (its path, the grown and the
# bare clearance needed at every sample time, both already capped by "do not close further")
Places = list[tuple[Track, list[float]]]
Mates = list[tuple[Track, list[float], list[float]]]


def turn_headings(psi: float, w: float, times: list[float]) -> list[tuple[float, float]] | None:
    """(sin, cos) of the heading at ``times`` on an arc of yaw rate w; None on a straight line.
    The same for every speed: the filter's candidates share it."""
    if abs(w) < 1e-6:
        return None
    return [(math.sin(p1), math.cos(p1)) for p1 in (psi + w * t for t in times)]


def arc_on(n: float, e: float, sp: float, cp: float, turn: list[tuple[float, float]] | None, v: float, w: float,
           times: list[float], c_n: float, c_e: float) -> Track:
    """Positions at ``times`` on the arc of speed v, yaw rate w from (n, e) at heading (sin sp,
    cos cp), plus the current (c_n, c_e), m/s; ``turn`` from :func:`turn_headings`."""
    if turn is None:
        return [(n + v * t * cp + c_n * t, e + v * t * sp + c_e * t) for t in times]
    k = v / w
    return [(n + k * (s1 - sp) + c_n * t, e + k * (cp - c1) + c_e * t) for t, (s1, c1) in zip(times, turn)]


class Arcs:
    """The candidate arcs from one state: the headings of a yaw rate computed once for every speed."""

    def __init__(self, n: float, e: float, psi: float, times: list[float], c_n: float, c_e: float) -> None:
        self.n, self.e, self.psi, self.times, self.c_n, self.c_e = n, e, psi, times, c_n, c_e
        self.sp, self.cp = math.sin(psi), math.cos(psi)
        self.turns: dict[float, list[tuple[float, float]] | None] = {}

    def __call__(self, v: float, w: float) -> Track:
        turn = self.turns[w] if w in self.turns else self.turns.setdefault(w, turn_headings(self.psi, w, self.times))
        return arc_on(self.n, self.e, self.sp, self.cp, turn, v, w, self.times, self.c_n, self.c_e)

    def screen(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """North and east of every candidate (v[c], w[c]) at every sample time after the first, (C, T - 1),
        in numpy (to within SCREEN_GUARD_M)."""
        t = np.asarray(self.times[1:])
        straight = np.abs(w) < 1e-6
        k = (v / np.where(straight, 1.0, w))[:, None]
        heading = self.psi + w[:, None] * t
        vt = v[:, None] * t
        s = straight[:, None]
        pn = self.n + np.where(s, vt * self.cp, k * (np.sin(heading) - self.sp)) + self.c_n * t
        pe = self.e + np.where(s, vt * self.sp, k * (self.cp - np.cos(heading))) + self.c_e * t
        return pn, pe


def keeps_standoff(path: Track, places: Places) -> bool:
    """Whether ``path`` keeps every range needed (its worst standoff margin is >= 0; stops at the first that fails)."""
    for centre, need in places:
        for (pn, pe), (cn, ce), r in zip(path, centre, need):
            if math.hypot(pn - cn, pe - ce) - r < 0.0:
                return False
    return True


def keeps_clear(path: Track, mates: Mates, bare: bool) -> bool:
    """Whether ``path`` keeps the grown (or the ``bare``) clearance from every teammate. The
    teammate it fails first goes to the front of ``mates``: the next candidate likely fails it too."""
    for q, (track, grown, plain) in enumerate(mates):
        for (pn, pe), (on, oe), D in zip(path, track, plain if bare else grown):
            if math.hypot(pn - on, pe - oe) - D < 0.0:
                if q:
                    mates.insert(0, mates.pop(q))
                return False
    return True


def margins(path: Track, places: Places, mates: Mates) -> tuple[float, float, float]:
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


def _screened(cands: list[tuple[float, float, float]], arcs: Arcs, places: Places,
              mates: Mates) -> tuple[np.ndarray, np.ndarray]:
    """The worst margin of every candidate, in numpy: (standoff and grown clearance, standoff and
    bare clearance). At t = 0 every candidate is at the vehicle's position (n, e), and a pair
    nearer than its clearance is held to exactly its range now (a margin of exactly 0): that
    sample is checked once in plain floats, and a failure there fails every candidate (-inf)."""
    n, e = arcs.n, arcs.e
    fails = [False, False]  # at t = 0 (a sample time of 0 is the first: ``sample_times``)
    for centre, need in places:
        if math.hypot(n - centre[0][0], e - centre[0][1]) - need[0] < 0.0:
            fails = [True, True]
    for track, grown, plain in mates:
        d = math.hypot(n - track[0][0], e - track[0][1])
        fails = [fails[0] or d - grown[0] < 0.0, fails[1] or d - plain[0] < 0.0]
    pn, pe = arcs.screen(np.array([c[1] for c in cands]), np.array([c[2] for c in cands]))
    worst = np.full(len(cands), np.inf)
    worst_bare = worst
    if places:
        c = np.array([p[0] for p in places])[:, 1:]  # (K, T - 1, 2)
        d = np.hypot(pn[:, None, :] - c[None, :, :, 0], pe[:, None, :] - c[None, :, :, 1])
        worst = worst_bare = (d - np.array([p[1] for p in places])[None, :, 1:]).min(axis=(1, 2))
    if mates:
        o = np.array([m[0] for m in mates])[:, 1:]  # (J, T - 1, 2)
        d = np.hypot(pn[:, None, :] - o[None, :, :, 0], pe[:, None, :] - o[None, :, :, 1])
        worst = np.minimum(worst, (d - np.array([m[1] for m in mates])[None, :, 1:]).min(axis=(1, 2)))
        worst_bare = np.minimum(worst_bare, (d - np.array([m[2] for m in mates])[None, :, 1:]).min(axis=(1, 2)))
    return (np.full(len(cands), -np.inf) if fails[0] else worst,
            np.full(len(cands), -np.inf) if fails[1] else worst_bare)


def choose(cands: list[tuple[float, float, float]], arcs: Arcs, places: Places, mates: Mates, open_side: float,
           nominal: CommandPair) -> CommandPair:
    """The candidate (distance from the nominal, v, w) nearest the nominal that keeps every margin;
    else the nearest that keeps the standoff and the bare clearance (a stale copy's grown std is no
    reason to give up the standoff: family seed 45 drove 45 m from the source holding 80 m from a
    teammate last heard 100 s before); else the largest worst of those. A tie goes to the first in
    ``cands``. ``open_side``: the side (+1 starboard) that lifts the standoff margin by
    ``OPEN_SIDE_TOLERANCE_M`` in the last rule (0: none)."""
    tracks: dict[int, Track] = {}
    if all(d == d for d, _v, _w in cands):  # (no NaN: the order is a total one)
        order = sorted(range(len(cands)), key=lambda q: cands[q][0])
        for bare, worst in zip((False, True), _screened(cands, arcs, places, mates)):
            for q in order:
                x = worst[q]
                if x < -SCREEN_GUARD_M:
                    continue
                _d, v, w = cands[q]
                if x >= SCREEN_GUARD_M:
                    return v, w
                path = tracks.get(q)
                if path is None:
                    path = tracks[q] = arcs(v, w)
                if keeps_clear(path, mates, bare) and keeps_standoff(path, places):
                    return v, w
    best_ok: tuple[float, CommandPair] | None = None
    best_bare: tuple[float, CommandPair] | None = None
    best_any: tuple[tuple[bool, float], CommandPair] = ((False, -math.inf), nominal)
    for q, (dist, v, w) in enumerate(cands):
        s_m, c_m, b_m = margins(tracks.get(q) or arcs(v, w), places, mates)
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
