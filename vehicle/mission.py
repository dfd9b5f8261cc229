"""Mission phases and the depth schedule.

    wait --(navigation)--> transit --(own first usable bearing)--------------> track
                              |  \\--(a teammate's resolved track, none own)--> join --> track
                              \\--(nobody detects for transit_max_s)--> search --> join | track
    any --(time up, outside the operating region, or aborted by a ground station)--> done

* **wait**: until navigation is ready (and, with ``wait_for_start``, a ground station's
  mission start).
* **transit**: a straight line on the transit heading (the operator's plan), until
  ``transit_max_s`` or until the line runs away from the search datum (the region's centre).
  Whatever happens, transit lasts until a packet has come from every teammate (or
  ``team_wait_s``): the team launched abreast keeps its spacing on parallel lines, and a
  vehicle turns for its first bearing only once it has a copy of every neighbour to keep
  clear of (family seeds 5 and 29: neighbours that had not heard from each other yet turned
  into each other, 4.7 m and 0.6 m).
* **search**: nobody in the team has a detection: expanding squares shared out between the
  vehicles (``vehicle.control.search``).
* **join** (recruitment): no detection of its own, but a teammate's resolved track arrived
  in a packet: the control law runs on that estimate, which brings the vehicle to the
  circle; its first own bearing starts its tracker (``track``). With no resolved teammate
  estimate for ``join_stale_s`` it searches again.
* **track**: the control law on the own (fused) estimate. With no usable own bearing for
  ``tracker.lost_after_s`` the track is lost: the estimate is dropped and the vehicle joins a
  teammate's resolved track if one arrives, else searches again.
* **done**: the vehicle stops and surfaces.

Also the depth schedule: periodic surfacing for GPS fixes, and surfacing when the
navigation is unsure of itself (:class:`NavSurfacing`).
"""

from __future__ import annotations

import math

from vehicle.config.vehicle_config import MissionConfig
from vehicle.control.search import SearchPattern

CPA_MARGIN_M = 20.0  # transit has passed the datum once it is this much farther than at its closest


class NavSurfacing:
    """Stay at the surface for the first ``surface_start_s`` of the mission (GPS while moving:
    the position, and the current from the track); then surface for GPS whenever the
    navigation std (``NavState.pos_std_m``, major axis) exceeds ``surface_nav_std_m``, and stay
    up until ``surface_gps_s`` of fixes have brought it below half of that (hysteresis, so one
    fix does not send the vehicle straight down again), or give up after
    ``surface_timeout_s`` without and dive for as long before trying again. The vehicle
    keeps tracking at the surface; only the depth setpoint changes."""

    def __init__(self, cfg: MissionConfig) -> None:
        self.cfg = cfg
        self.start_s: float | None = None
        self.up_since_s: float | None = None
        self.gps_s = 0.0
        self.last_t_s: float | None = None
        self.retry_after_s = -math.inf
        self.reason = ""
        self.surfacings = 0
        self.at_start = False

    def update(self, t_s: float, pos_std_m: float, gps_now: bool) -> bool:
        """Returns True when the decision changed; :attr:`surfacing` holds it."""
        c = self.cfg
        dt = 0.0 if self.last_t_s is None else max(0.0, t_s - self.last_t_s)
        self.last_t_s = t_s
        before = self.surfacing
        if self.start_s is None:
            self.start_s = t_s
            self.reason = "navigation_start"
        was_start, self.at_start = self.at_start, t_s < self.start_s + c.surface_start_s
        if was_start and not self.at_start:
            self.reason = "navigation_start_done"
        if self.at_start or c.surface_nav_std_m <= 0.0:
            self.up_since_s = None
        elif self.up_since_s is None:
            if t_s >= self.retry_after_s and not pos_std_m <= c.surface_nav_std_m:
                self.up_since_s, self.gps_s, self.reason = t_s, 0.0, "navigation_surface"
                self.surfacings += 1
        else:
            self.gps_s += dt if gps_now else 0.0
            if self.gps_s >= c.surface_gps_s and pos_std_m <= 0.5 * c.surface_nav_std_m:
                self.up_since_s, self.reason = None, "navigation_fixed"
            elif t_s - self.up_since_s > c.surface_timeout_s:
                self.up_since_s, self.reason = None, "navigation_no_fix"
                self.retry_after_s = t_s + c.surface_timeout_s
        return self.surfacing != before

    @property
    def surfacing(self) -> bool:
        return self.at_start or self.up_since_s is not None


class Mission:
    def __init__(self, cfg: MissionConfig, team: list[int] | None = None, own_id: int = 1) -> None:
        self.cfg = cfg
        self.phase = "wait"
        self.reason = "start"
        self.track_start_s: float | None = None
        self.nav_surfacing = NavSurfacing(cfg)
        self.transit_start_s: float | None = None
        self.last_teammate_track_s: float | None = None
        self.closest_to_datum_m = math.inf
        self.start_commanded = False
        ids = sorted(team) if team else [own_id]
        index = ids.index(own_id) if own_id in ids else 0
        # the search stays inside the operating region
        half = 0.5 * cfg.search_spacing_m
        radius = min(cfg.search_radius_m, max(cfg.region_radius_m - half, half))
        self.search = SearchPattern(cfg.region_center_n_m, cfg.region_center_e_m, cfg.search_spacing_m, radius,
                                    index, len(ids))

    def update_navigation(self, t_s: float, pos_std_m: float, gps_now: bool) -> bool:
        """Feed the navigation's std to :class:`NavSurfacing` once the mission runs (its start at
        the surface counts from leaving ``wait``); True when it changed its mind."""
        if self.phase in ("wait", "done"):
            return False
        return self.nav_surfacing.update(t_s, pos_std_m, gps_now)

    def start(self) -> None:
        """A ground station's mission start: with ``wait_for_start`` the vehicle may leave ``wait``
        (at the next :meth:`update` with navigation); otherwise it changes nothing."""
        self.start_commanded = True

    def abort(self, reason: str = "abort") -> bool:
        """End the mission now (``done``: stop and surface); True when that changed the phase."""
        if self.phase == "done":
            return False
        self.phase, self.reason = "done", reason
        return True

    def update(self, t_s: float, nav_ok: bool, tracker_started: bool, north_m: float, east_m: float,
               teammate_track: bool = False, team_heard: bool = True) -> bool:
        """Advance the phase; returns True when it changed. ``teammate_track``: a resolved
        teammate estimate arrived this period; ``team_heard``: a packet has come from every
        teammate (transit holds until then, or ``team_wait_s`` after its start)."""
        c = self.cfg
        old = self.phase
        if teammate_track:
            self.last_teammate_track_s = t_s
        if self.phase == "done":
            return False
        if t_s >= c.max_duration_s:
            self.phase, self.reason = "done", "max_duration"
        elif nav_ok and math.hypot(north_m - c.region_center_n_m, east_m - c.region_center_e_m) > c.region_radius_m:
            self.phase, self.reason = "done", "left_operating_region"
        elif self.phase == "wait":
            if nav_ok and (self.start_commanded or not c.wait_for_start):
                self.phase, self.reason = "transit", "mission_start" if c.wait_for_start else "navigation_ready"
                self.transit_start_s = t_s
        elif self.phase == "transit" and not (team_heard or self.transit_start_s is None
                                              or t_s - self.transit_start_s >= c.team_wait_s):
            pass  # the team on its parallel transit lines until every teammate is known (see the module)
        elif tracker_started:
            if self.phase != "track":
                self.phase, self.reason = "track", "first_usable_bearing"
                self.track_start_s = t_s
        elif self.phase in ("transit", "search", "track") and teammate_track:
            self.phase, self.reason = "join", "teammate_track"
        elif self.phase == "track":  # the tracker dropped a lost track (no own bearing for lost_after_s)
            self.phase, self.reason = "search", "track_lost"
        elif self.phase == "join" and (self.last_teammate_track_s is None
                                       or t_s - self.last_teammate_track_s > c.join_stale_s):
            self.phase, self.reason = "search", "teammate_track_stale"
        elif self.phase == "transit" and self._transit_over(t_s, north_m, east_m):
            self.phase, self.reason = "search", "no_detection"
        return self.phase != old

    def _transit_over(self, t_s: float, north_m: float, east_m: float) -> bool:
        """Transit gives way to the search after ``transit_max_s``, or once the transit line
        has passed its closest point to the search datum and runs away from it, farther
        out than the first square."""
        c = self.cfg
        if c.transit_max_s <= 0.0 or self.transit_start_s is None:
            return False
        if t_s - self.transit_start_s >= c.transit_max_s:
            return True
        d = math.hypot(north_m - c.region_center_n_m, east_m - c.region_center_e_m)
        self.closest_to_datum_m = min(self.closest_to_datum_m, d)
        return d > self.closest_to_datum_m + CPA_MARGIN_M and d > c.search_spacing_m

    def depth_m(self, t_s: float) -> float:
        c = self.cfg
        if self.phase in ("wait", "done") or self.nav_surfacing.surfacing:
            return 0.0
        if c.surface_every_s > 0.0 and t_s % c.surface_every_s >= c.surface_every_s - c.surface_for_s:
            return 0.0
        return c.operating_depth_m
