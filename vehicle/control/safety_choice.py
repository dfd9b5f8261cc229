"""How the safety filter (``vehicle.control.safety``) picks among its candidate commands, and the
arcs they fly. Local NED, metres; headings clockwise from north, rad; times s from now.

The rule (that module's doc): the candidate nearest the nominal that keeps every margin; else
the nearest that keeps the standoff and the bare clearance; else the largest worst of those.
Only the last needs the value of every margin; the first two need only whether a candidate keeps
them. So the candidates are tried nearest the nominal first, and each check stops at the first
margin that fails (and the next candidate is tried first where the last one failed); the first
that keeps them is the pick. Every margin is the same plain-float arithmetic as in the last rule, so
the pick is the one the full evaluation makes, bit for bit. (Screening every candidate at once
in numpy cost as much as this at 8 vehicles: the arrays are 30 x 7 x 13.)
"""

from __future__ import annotations

import math

from vehicle.control.interface import CommandPair

OPEN_SIDE_TOLERANCE_M = 5.0  # opening, nothing keeping every margin: the team's side if its standoff is this near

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

    def _turn(self, w: float) -> list[tuple[float, float]] | None:
        return self.turns[w] if w in self.turns else self.turns.setdefault(w, turn_headings(self.psi, w, self.times))

    def __call__(self, v: float, w: float) -> Track:
        return arc_on(self.n, self.e, self.sp, self.cp, self._turn(w), v, w, self.times, self.c_n, self.c_e)

    def fails(self, v: float, w: float, failure: Failure) -> bool:
        """Whether the arc (v, w) fails where another failed (the same arithmetic as :func:`arc_on`,
        at that sample alone)."""
        track, need, k = failure
        t = self.times[k]
        if abs(w) < 1e-6:
            pn, pe = self.n + v * t * self.cp + self.c_n * t, self.e + v * t * self.sp + self.c_e * t
        else:
            turn = self.turns.get(w)
            if turn is not None:
                s1, c1 = turn[k]
            else:  # (as turn_headings, at this sample alone)
                p1 = self.psi + w * t
                s1, c1 = math.sin(p1), math.cos(p1)
            r = v / w
            pn, pe = self.n + r * (s1 - self.sp) + self.c_n * t, self.e + r * (self.cp - c1) + self.c_e * t
        return math.hypot(pn - track[k][0], pe - track[k][1]) - need[k] < 0.0


Failure = tuple[Track, list[float], int]  # a path or point, the range needed from it, the sample that failed


def first_failure(path: Track, places: Places, mates: Mates, bare: bool) -> Failure | None:
    """The first sample at which ``path`` comes nearer a place than the range needed, or a teammate
    than the grown (or the ``bare``) clearance; None if it keeps them all (its worst margins >= 0)."""
    for centre, need in places:
        for k, ((pn, pe), (cn, ce), r) in enumerate(zip(path, centre, need)):
            if math.hypot(pn - cn, pe - ce) - r < 0.0:
                return centre, need, k
    for track, grown, plain in mates:
        needed = plain if bare else grown
        for k, ((pn, pe), (on, oe), D) in enumerate(zip(path, track, needed)):
            if math.hypot(pn - on, pe - oe) - D < 0.0:
                return track, needed, k
    return None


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
        for bare in (False, True):
            last: Failure | None = None  # where the last candidate failed: the next likely fails there too
            for q in order:
                _d, v, w = cands[q]
                if last is not None and arcs.fails(v, w, last):
                    continue
                path = tracks.get(q)
                if path is None:
                    path = tracks[q] = arcs(v, w)
                failure = first_failure(path, places, mates, bare)
                if failure is None:
                    return v, w
                last = failure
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
