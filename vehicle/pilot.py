"""The control half of a vehicle's node, once per control period (math.md 4.2, steps 3-4):
the mission phase, the command for it, the safety filter, and the teammate copies moved
with the commands computed for them (paper eq. 6).

* transit: the transit heading; search: the shared expanding squares; both at transit speed;
* join: the control law on the freshest resolved teammate estimate from the packets;
* track: the control law on the own fused estimate (``vehicle.estimation.tracker``);
* every command, own and predicted for the copies, goes through the safety filter
  (``vehicle.control.safety``): vehicle clearance against the copies and their growing
  uncertainty, and the standoff from the source's relative uncertainty.

**What the team sees of this vehicle.** A teammate steers around its copy of this vehicle,
not around the vehicle itself, and between packets the two part: a first bearing that turns
the vehicle out of its transit, or bearings that move its estimate, are unknown to the team
until its next packet arrives (family seed 3003: a teammate's copy 95 m off after two lost
packets, the pair 2.8 m apart). So the pilot keeps a *self-copy*: its state as its last sent
packet gave it, moved each control period with the command the teammates compute for it from
that packet (its reported phase: the law on the estimate it sent, or its transit or search; then
the safety filter), as the observer moves their copies. The commands predicted for the
teammates (law and filter) see this vehicle where its self-copy is, with the copy's std (for
their safety filters grown as the teammates' observers grow it: at least ``observer.unpredictable_growth_mps`` while the
last packet sent said transit or search, or a track younger than ``observer.young_track_s``):
the teammate swerves from where it believes this vehicle to be, and this vehicle plans against that.

**Frame shifts.** The source estimate and the copies are made in the vehicle's own
navigation frame. When a resurfacing corrects the drift of the navigation solution by Delta
(``Navigator.take_correction``: the fixes after a long dive, not the noise of continuous fixes
and ranges), everything placed from the drifted positions is moved by Delta with it (the
tracker's hypotheses and stored bearings, the copies, which drift like the own vehicle in the
same water, and the teammate estimates being joined). The estimate was made over a stretch of
time in which the drift grew, so part of the shift stays unexplained: the own position std the
laws and the safety filter use grows by ``REFRAME_RESIDUAL`` |Delta|, decaying with
``REFRAME_TAU_S`` as new bearings re-anchor the estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.control.guidance import steer_to
from vehicle.control.interface import CommandPair, ControlLaw, Member, SourceBelief
from vehicle.control.safety import filter_commands, sample_times
from vehicle.dynamics import State, propagate
from vehicle.estimation.fusion import TeammateEstimate
from vehicle.estimation.model_selection import Tracker
from vehicle.geometry import wrap_pi
from vehicle.mission import Mission
from vehicle.observer import TeamObserver, guarded, unpredictable

TRANSIT_HEADING_GAIN = 0.3  # rad/s per rad of heading error while in transit or search
REFRAME_MIN_M = 2.0  # a frame shift this large leaves part of itself as own position uncertainty
REFRAME_RESIDUAL = 0.5  # fraction of a jump that stays uncertain after the shift ...
REFRAME_TAU_S = 120.0  # ... decaying with this time constant


def make_law(cfg: VehicleConfig) -> ControlLaw:
    """The configured law (``control.law``)."""
    noise = cfg.array.noise_model()
    if cfg.control.law == "rhc":
        from vehicle.control.rhc import RecedingHorizonLaw

        return RecedingHorizonLaw(cfg.control, noise, cfg.tracker.process_noise_m2_per_s)
    from vehicle.control.law import GradientLaw

    return GradientLaw(cfg.control, noise)


def _cov(P: list[list[float]]) -> tuple[float, float, float]:
    return (P[0][0], P[0][1], P[1][1])


class Pilot:
    def __init__(self, cfg: VehicleConfig, bus: Bus, tracker: Tracker, observer: TeamObserver,
                 law: ControlLaw | None = None, command_filter: Callable[[T.Command], T.Command] | None = None) -> None:
        self.cfg = cfg
        self.command_filter = command_filter  # the failsafes (vehicle/failsafe.py), last before the command leaves
        self.bus = bus
        self.tracker = tracker
        self.observer = observer
        self.law = law or make_law(cfg)
        self.mission = Mission(cfg.mission, list(cfg.team), cfg.id)
        self.teammate_tracking: dict[int, bool] = {}
        self.join_estimate: TeammateEstimate | None = None
        self.join_estimate_t_s = -math.inf
        self.mate_estimates: dict[int, tuple[float, TeammateEstimate]] = {}
        self.control_mode = ""
        self.shadows: dict[int, Mission] = {}  # teammates' missions replayed on their copies
        self.last_cmd: CommandPair = (0.0, 0.0)
        self.counters: dict[str, int] = {}
        self._jump_m = 0.0
        self._jump_t_s = -math.inf
        self._team_heard = False
        self.self_copy: State | None = None  # this vehicle as the team's copies of it see it (module doc)
        self.self_copy_t_s = -math.inf  # stamp of the last packet sent
        self.sent_estimate: TeammateEstimate | None = None
        self.sent_tracking = False
        self.sent_tracking_since_s = -math.inf  # stamp of the first sent packet of the present track

    def _count(self, key: str, n: int = 1) -> None:
        if n:
            self.counters[key] = self.counters.get(key, 0) + n

    def note_sent(self, t_s: float, state: State, tracking: bool, estimate: TeammateEstimate | None) -> None:
        """A state packet left (``vehicle.node``): the teammates' copies of this vehicle restart from it."""
        self.self_copy = state
        self.self_copy_t_s = t_s
        if tracking and not self.sent_tracking:
            self.sent_tracking_since_s = t_s
        self.sent_tracking = tracking
        self.sent_estimate = estimate

    def range_hint_m(self, q_n: float, q_e: float) -> float | None:
        """Range guess for starting the tracker: the distance to the teammate estimate this
        vehicle is joining (None when it has none)."""
        e = self.join_estimate
        if e is None or self.mission.phase != "join":
            return None
        return max(self.cfg.tracker.min_range_m + 1.0, math.hypot(e.x[0] - q_n, e.x[1] - q_e))

    def _belief(self) -> SourceBelief | None:
        best = self.tracker.best()
        if best is not None:
            vel = (best.x[2], best.x[3]) if len(best.x) >= 4 else (0.0, 0.0)
            clear: tuple[tuple[float, float, tuple[float, float, float], bool], ...] = ()
            mirror = self.tracker.other()
            # the mirror: while the side is unresolved, the source is as likely there (the full,
            # grown standoff, planned around); once resolved the tracker may still switch to it
            # (the bare standoff: a vehicle circling the source sees the mirror at its own range)
            unresolved = not self.tracker.resolved_side
            if mirror is not None:
                clear = ((mirror.x[0], mirror.x[1], _cov(mirror.P), unresolved),)
            plan = len(clear) if unresolved else 0
            return SourceBelief(best.x[0], best.x[1], _cov(best.P), vel[0], vel[1], clear, plan)
        e = self.join_estimate
        if e is not None and self.mission.phase == "join":
            vel = (e.x[2], e.x[3]) if len(e.x) >= 4 else (0.0, 0.0)
            return SourceBelief(e.x[0], e.x[1], _cov(e.P), vel[0], vel[1])
        return None

    def reframe(self, t_s: float, d_n: float, d_e: float) -> None:
        """The navigation moved the own frame by (``d_n``, ``d_e``): move the old frame's beliefs with it."""
        jump = math.hypot(d_n, d_e)
        if not math.isfinite(jump) or jump == 0.0:
            return
        if self.tracker.started:
            self.tracker.shift_frame(d_n, d_e)
        self.observer.shift_frame(d_n, d_e)
        if self.self_copy is not None:  # the teammates' copies of this vehicle drift with it, as its own of them
            s = self.self_copy
            self.self_copy = (s[0] + d_n, s[1] + d_e, s[2], s[3], s[4])
        e = self.join_estimate
        if e is not None:
            self.join_estimate = replace(e, x=[e.x[0] + d_n, e.x[1] + d_e, *e.x[2:]])
        for j, (t_rx, est) in list(self.mate_estimates.items()):
            self.mate_estimates[j] = (t_rx, replace(est, x=[est.x[0] + d_n, est.x[1] + d_e, *est.x[2:]]))
        if jump >= REFRAME_MIN_M:
            self._jump_m = math.hypot(self._jump_std_m(t_s), REFRAME_RESIDUAL * jump)
            self._jump_t_s = t_s
        self._count("frame_jumps")

    def _jump_std_m(self, t_s: float) -> float:
        return self._jump_m * math.exp(-max(0.0, t_s - self._jump_t_s) / REFRAME_TAU_S)

    def step(self, now: float, nav: T.NavState | None, estimates: list[TeammateEstimate]) -> None:
        cfg = self.cfg
        for est in estimates:
            self.mate_estimates[est.sender] = (now, est)
        resolved = [e for e in estimates if e.side_resolved]
        if resolved:
            self.join_estimate = min(resolved, key=lambda e: e.P[0][0] + e.P[1][1])
            self.join_estimate_t_s = now
        n = nav.north_m if nav else 0.0
        e = nav.east_m if nav else 0.0
        heard = self._team_heard = all(j in self.observer.copies for j in cfg.team if j != cfg.id)
        if self.mission.update(now, nav is not None, self.tracker.started, n, e, bool(resolved), heard):
            self.bus.publish(T.MISSION, T.MissionState(now, self.mission.phase, self.mission.reason))
            if self.mission.phase == "track":
                for j in self.observer.copies:
                    self.teammate_tracking.setdefault(j, True)
        # after the phase: the start at the surface begins with the step that leaves wait
        if nav is not None and self.mission.update_navigation(now, nav.pos_std_m, nav.source == "gps"):
            self.bus.publish(T.MISSION, T.MissionState(now, self.mission.phase, self.mission.nav_surfacing.reason))
        phase = self.mission.phase
        ids = [cfg.id, *sorted(self.observer.copies)]
        cur = (nav.current_north_mps, nav.current_east_mps) if nav is not None else (0.0, 0.0)
        team: list[Member] = []
        guard: list[Member] = []
        if nav is not None:
            own: State = (nav.north_m, nav.east_m, nav.heading_rad, nav.speed_mps, nav.yaw_rate_rad_s)
            own_std = math.hypot(nav.pos_std_m, self._jump_std_m(now))
            team = [Member(cfg.id, own, own_std)]
            team += [Member(j, self.observer.copies[j].state, own_std, self.observer.pos_std_m(j, now),
                            self.observer.growth_mps(j)) for j in ids[1:]]
            # the safety filter keeps clear of the copies with the stds that count unpredictable turns
            guard = [team[0], *(replace(m, copy_std_m=self.observer.guard_std_m(m.vehicle_id, now),
                                        copy_growth_mps=self.observer.guard_growth_mps(m.vehicle_id, now))
                                for m in team[1:])]
        cmds: dict[int, CommandPair] = {}
        belief = self._belief()
        which = [0]
        if nav is not None and phase in ("track", "join") and belief is not None:
            out = self.law.commands(now, belief, team)
            for key, n_events in out.events.items():
                self._count(key, n_events)
            law_cmds = out.commands
            if out.mode != self.control_mode:
                self.control_mode = out.mode
                self.bus.publish(T.CONTROL_MODE, T.ControlMode(now, cfg.control.law, out.mode, self.mode_reason()))
            self.bus.publish(T.OBJECTIVE, T.ObjectiveValue(now, out.ln_j, out.standoff_cost, out.grad_norm))
            # teammates the law predicts are filtered as the law's own output (same rule on every vehicle);
            # a teammate not flying the law yet flies its own mission
            which = [0] + [k for k, j in enumerate(ids) if k > 0 and self.teammate_tracking.get(j, False)]
            for k, j in enumerate(ids):
                if k > 0 and k not in which:
                    law_cmds[k] = self._untracked_command(j, now, bool(resolved))
        else:
            own_cmd = self._open_loop(phase, nav)
            law_cmds = [own_cmd] + [self._untracked_command(j, now, bool(resolved)) for j in ids[1:]]
        paths: dict[int, list[tuple[float, float]]] | None = None
        planned = getattr(self.law, "planned_paths", None)
        if planned is not None and phase in ("track", "join") and team:
            paths = planned(now, team, sample_times(cfg.control))
        self_cmd: CommandPair | None = None
        if team:
            # the teammates' commands as they compute them: around this vehicle's self-copy (the
            # module doc; not with a receding-horizon plan, whose paths start at the own state)
            view, view_guard, view_cmds = team, guard, list(law_cmds)
            if paths is None and self.self_copy is not None:
                view, view_guard, self_cmd = self._self_copy_view(now, team, guard, law_cmds, belief, cur,
                                                                  bool(resolved))
                view_cmds[0] = self_cmd
            predicted = list(law_cmds)
            for k in which[1:]:  # a teammate: its law and its filter on its own estimate, where known
                mate_belief = self._mate_belief(ids[k], now) or belief
                if mate_belief is not belief:
                    predict = getattr(self.law, "command_of", None)
                    if predict is not None:
                        view_cmds[k] = predict(now, mate_belief, view, k)
                predicted[k] = filter_commands(cfg.control, mate_belief, view_guard, view_cmds, [k], cur, paths)[0][k]
                view_cmds[k] = predicted[k]
            # the own command is made safe against what the copies will fly
            safe, _changed = filter_commands(cfg.control, belief, guard, predicted, [0], cur, paths, not heard)
            self._count("safety_overrides", 1 if safe[0] != law_cmds[0] else 0)
            cmds = dict(zip(ids, safe))
        own_cmd = cmds.get(cfg.id, (0.0, 0.0)) if phase not in ("wait", "done") else (0.0, 0.0)
        self.last_cmd = own_cmd
        cmd = T.Command(now, own_cmd[0], own_cmd[1], self.mission.depth_m(now), phase)
        self.bus.publish(T.COMMAND, self.command_filter(cmd) if self.command_filter is not None else cmd)
        self._advance_copies(now, cmds, cur)
        if self.self_copy is not None:
            v_s, w_s = self_cmd if self_cmd is not None else (self.self_copy[3], self.self_copy[4])
            self.self_copy = propagate(self.self_copy, v_s, w_s, cfg.control.period_s, self.observer.dyn, *cur)

    def _self_copy_view(self, now: float, team: list[Member], guard: list[Member], law_cmds: list[CommandPair],
                        belief: SourceBelief | None, cur: tuple[float, float],
                        teammate_track: bool) -> tuple[list[Member], list[Member], CommandPair]:
        """The team as the teammates see it (this vehicle at its self-copy, with the std their copies
        of it have: for their laws, and for their safety filters) and the command they compute for the
        self-copy (its reported phase; filtered)."""
        oc = self.cfg.observer
        assert self.self_copy is not None
        age = max(0.0, now - self.self_copy_t_s)
        me = Member(self.cfg.id, self.self_copy, team[0].pos_std_m, oc.copy_std_m + oc.copy_std_growth_mps * age,
                    oc.copy_std_growth_mps)
        # as the teammates' observers grow it for their filters (vehicle.observer)
        std, growth = guarded(oc, me.copy_std_m, me.copy_growth_mps, age,
                              unpredictable(oc, self.sent_tracking, self.sent_tracking_since_s, now))
        view = [me, *team[1:]]
        view_guard = [replace(me, copy_std_m=std, copy_growth_mps=growth), *guard[1:]]
        sent = self._sent_belief(now)
        predict = getattr(self.law, "command_of", None)
        if self.sent_tracking and sent is not None and predict is not None:
            cmd = predict(now, sent, view, 0)
        else:
            cmd = self._mission_command(self.cfg.id, self.self_copy, now, teammate_track)
        cmds = [cmd, *law_cmds[1:]]
        if self.sent_tracking and (sent or belief) is not None:
            cmd = filter_commands(self.cfg.control, sent or belief, view_guard, cmds, [0], cur)[0][0]
        return view, view_guard, cmd

    def _sent_belief(self, now: float) -> SourceBelief | None:
        """The source estimate the last sent packet carried, moved to now by its velocity."""
        e = self.sent_estimate
        if e is None:
            return None
        vel = (e.x[2], e.x[3]) if len(e.x) >= 4 else (0.0, 0.0)
        dt = max(0.0, now - self.self_copy_t_s)
        return SourceBelief(e.x[0] + vel[0] * dt, e.x[1] + vel[1] * dt, _cov(e.P), vel[0], vel[1])

    def mode_reason(self) -> str:
        return str(getattr(self.law, "switch_reason", "") or "start")

    def _mate_belief(self, j: int, now: float) -> SourceBelief | None:
        """Teammate j's own source estimate (its last packet), moved to now by its velocity."""
        got = self.mate_estimates.get(j)
        if got is None:
            return None
        t_rx, e = got
        vel = (e.x[2], e.x[3]) if len(e.x) >= 4 else (0.0, 0.0)
        dt = max(0.0, now - t_rx)
        return SourceBelief(e.x[0] + vel[0] * dt, e.x[1] + vel[1] * dt, _cov(e.P), vel[0], vel[1])

    def _open_loop(self, phase: str, nav: T.NavState | None) -> CommandPair:
        """Transit and search commands (the own vehicle)."""
        if nav is None or phase not in ("transit", "search"):
            return (0.0, 0.0)
        mc, lim = self.cfg.mission, self.cfg.control.yaw_rate_max_rad_s
        if phase == "transit":
            err = wrap_pi(mc.transit_heading_rad - nav.heading_rad)
            return (mc.transit_speed_mps, max(-lim, min(lim, TRANSIT_HEADING_GAIN * err)))
        t_n, t_e = self.mission.search.target(nav.north_m, nav.east_m)
        return (mc.search_speed_mps, steer_to(nav.north_m, nav.east_m, nav.heading_rad, t_n, t_e,
                                               TRANSIT_HEADING_GAIN, lim))

    def _untracked_command(self, j: int, now: float, teammate_track: bool) -> CommandPair:
        """A teammate not flying the law (transit or search): its own mission, replayed here on
        its copy (every vehicle computes the whole team's transit heading and search legs from
        the config); otherwise (join) its reported speed and turn rate."""
        return self._mission_command(j, self.observer.copies[j].state, now, teammate_track)

    def _mission_command(self, j: int, state: State, now: float, teammate_track: bool) -> CommandPair:
        """Vehicle j's transit or search command at ``state`` (its mission replayed here)."""
        n, e, psi, v, w = state
        shadow = self.shadows.get(j)
        if shadow is None:
            shadow = self.shadows[j] = Mission(self.cfg.mission, list(self.cfg.team), j)
            shadow.update(now, True, False, n, e)
            shadow.transit_start_s = self.mission.transit_start_s  # launched with the team
        # the teammate's own wait for the team (mission.team_wait_s) taken as this vehicle's
        shadow.update(now, True, False, n, e, teammate_track, self._team_heard)
        mc, lim = self.cfg.mission, self.cfg.control.yaw_rate_max_rad_s
        if shadow.phase == "transit":  # the team's transit heading, as the teammate steers it (not its last
            # reported yaw rate held for a packet interval: a copy turning for a minute crossed its neighbours)
            err = wrap_pi(mc.transit_heading_rad - psi)
            return (mc.transit_speed_mps, max(-lim, min(lim, TRANSIT_HEADING_GAIN * err)))
        if shadow.phase != "search":
            return (v, w)
        t_n, t_e = shadow.search.target(n, e)
        return (mc.search_speed_mps, steer_to(n, e, psi, t_n, t_e, TRANSIT_HEADING_GAIN, lim))

    def _advance_copies(self, now: float, cmds: dict[int, CommandPair], cur: tuple[float, float]) -> None:
        T_s = self.cfg.control.period_s
        for j, copy in self.observer.copies.items():
            cmd = cmds.get(j)
            if cmd is None:  # dead reckoning at the reported speed and turn rate
                cmd = (copy.state[3], copy.state[4])
            self.observer.advance(j, cmd[0], cmd[1], now, T_s, cur[0], cur[1])
            s = copy.state
            self.bus.publish(T.TEAMMATE, T.TeammateCopy(now, j, s[0], s[1], s[2], s[3],
                                                        now - (copy.last_packet_t_s or now)))
