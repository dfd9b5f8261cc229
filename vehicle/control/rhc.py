"""Receding-horizon control (paper eqs. 7-8, 10-11; math.md 5): every ``replan_s`` the plan
of H steps for all N vehicles (the centralized law each vehicle runs on its observer's
copies) is solved again by nonmonotone SPG (``vehicle.control.spg``) on the cost of
``vehicle.control.rhc_problem``, warm-started from the previous plan shifted by the steps
since; between solves every vehicle's command is read off the plan.

* Objective: estimation (``rhc.estimation``: the predicted posterior information, or the
  paper's det U^-1 per step) until the phase switch, then formation (math.md 5.1): after
  ``switch_after_s`` of tracking (``rhc.switch: time``), or once the largest position std
  of the estimate is below ``switch_std_m`` (``quality``); the formation needs the line of
  the source's motion, so the switch also waits until every member's estimated speed is at
  least ``MIN_SOURCE_SPEED_MPS`` and the team's estimates of that line (own, and the
  teammates' from their packets) agree within ``LINE_AGREEMENT_RAD``. In formation the line
  and the perpendicular the team moves along (away from the source's path: ``e . (p_mean -
  x) > 0``) are made afresh at every solve from those estimates (``_formation_direction``).
* In formation a teammate's command is predicted with its own law (``command_of``): a shadow
  of this law per teammate, with its own phase and plan, on the estimate the teammate's
  packets carry; its plan is the teammate's path in ``planned_paths``, which the safety
  filter checks. Estimating, a teammate flies this vehicle's plan for it.
* Standoff and clearance are in the objective (``rhc_problem``), with the radii and
  clearances of ``vehicle.control.safety``; the safety filter still checks every command.
* One sense of rotation: with the circulation field (``control.circulation: field``) its
  term is in the cost. On the paper's cost alone (``none``) the estimation cost gets the
  terminal tail of ``vehicle.control.rhc_tail`` (``rhc.tail_s``), and while a vehicle goes
  round against the team, every ``rhc.turn_round_every``-th solve has a second SPG run from
  the plan in which that vehicle turns round (``turn_round_starts``); the lower plan is
  kept and counted (``rhc_turn_rounds``). A gradient step never crosses the endfire headings
  between the two senses; the second start does, and the tail shows whether it pays.
* SPG runs in the diagonally scaled decision of ``Problem.preconditioner``.
* A solve that stops on its iteration budget (``max_iterations``; ``formation_max_iterations``
  in formation) returns its best plan (SPG's iterates are all
  feasible: the box is the projection) and is counted (``rhc_not_converged``); it never
  takes more than its budget (twice it with a turn-round start), so it never blocks the
  control period by more than that.
"""

from __future__ import annotations

import math

import numpy as np

from vehicle.config.control_config import ControlConfig
from vehicle.control import spg
from vehicle.control.interface import CommandPair, LawOutput, Member, SourceBelief
from vehicle.control.law import circulation_weight
from vehicle.control.objective import Information, ObjectiveSettings, sensor_terms
from vehicle.control.rhc_problem import Problem
from vehicle.control.safety import circle_radius_m, required_clearance_m
from vehicle.estimation.bearing_model import NoiseModel

MIN_SOURCE_SPEED_MPS = 0.03
LINE_AGREEMENT_RAD = math.radians(20.0)  # the switch waits until the team's lines of the source's motion agree
LINE_HOLD_RAD = math.radians(45.0)  # in formation, lines further apart than this keep the last one
REPLAN_DEVIATION_M = 5.0  # the own vehicle this far off its plan: solve again now


class RecedingHorizonLaw:
    def __init__(self, cfg: ControlConfig, noise: NoiseModel, process_noise_m2_per_s: float = 0.0) -> None:
        self.cfg = cfg
        self.rc = cfg.rhc
        self.settings = ObjectiveSettings(noise=noise, variance_info=cfg.variance_info,  # type: ignore[arg-type]
                                          prior_std_m=cfg.prior_std_m, standoff_m=cfg.standoff_m,
                                          standoff_weight=cfg.standoff_weight)
        self.q_rw = process_noise_m2_per_s
        self.c_f = circulation_weight(noise) if cfg.circulation == "field" else 0.0
        self.sense = 1 if cfg.rotation == "clockwise" else -1
        # the tail and the turn-round start give the team one sense of rotation on the paper's
        # cost alone; with the circulation field, the field sets the sense (and a second start
        # that a teammate's copy of the plan may not take only makes the plan less predictable)
        self.tail_steps = round(self.rc.tail_s / self.rc.tail_step_s) if self.c_f == 0.0 else 0
        self.t_start: float | None = None
        self.mode = "estimation"
        self.switch_reason = ""
        self.u_form: np.ndarray | None = None  # formation: the source's direction of motion ...
        self.e_perp: np.ndarray | None = None  # ... and the perpendicular the team moves along
        self.plan: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # vehicle id -> (v, omega) over the horizon
        self.plan_t_s = -math.inf
        self.plan_states: dict[int, tuple[float, float]] = {}  # planned own position per step
        self.plan_paths: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # planned positions per vehicle
        self.solves = 0
        self.not_converged = 0
        self.last_result: spg.SpgResult | None = None
        self.last_alpha: float | None = None
        self.turned = 0  # solves won by a turn-round start
        self.last_turned = False
        self.shadows: dict[int, RecedingHorizonLaw] = {}  # teammate id -> its law as it runs it (command_of)
        # the source velocity each vehicle of the team estimates (own, and the teammates' from their
        # packets), with the trace of that estimate's position covariance (m^2)
        self.team_velocity: dict[int, tuple[float, float, float]] = {}
        self.last_commands: dict[int, CommandPair] = {}  # the plan's command per vehicle at the last call

    # ------------------------------------------------------------------ phase
    def _update_mode(self, t_s: float, source: SourceBelief, team: list[Member]) -> None:
        if self.mode == "formation" or self.rc.switch == "none" or self.t_start is None:
            return
        line = self._team_line(team)
        if line is None or line[1] < math.cos(LINE_AGREEMENT_RAD):
            return
        if self.rc.switch == "time" and t_s - self.t_start >= self.rc.switch_after_s:
            reason = "time"
        elif self.rc.switch == "quality" and _largest_std(source.cov) <= self.rc.switch_std_m:
            reason = "quality"
        else:
            return
        self.mode, self.switch_reason, self.u_form = "formation", reason, line[0]

    def _team_line(self, team: list[Member]) -> tuple[np.ndarray, float] | None:
        """The line of the source's motion as the team estimates it: every member's estimated
        velocity (own, and the teammates' from their packets) as a line, averaged as ``arg(sum_k
        w_k v_k e^(2i theta_k)) / 2`` with ``w_k`` the inverse trace of that estimate's position
        covariance (a velocity is as good as the track it comes from; a formation is the same
        for u and -u: the orientation counts |b.u|, and e is taken on the team's side of the
        path), and how well the estimates agree (``|sum w v e^(2i theta)| / sum w v``, the
        cosine of the angle between two equal lines). None while some member's estimated speed
        is below ``MIN_SOURCE_SPEED_MPS`` (a velocity held at 0)."""
        vel = [self.team_velocity[m.vehicle_id] for m in team if m.vehicle_id in self.team_velocity]
        speeds = [math.hypot(vn, ve) for vn, ve, _ in vel]
        if not vel or min(speeds) < MIN_SOURCE_SPEED_MPS:
            return None
        z = sum(complex(vn, ve) ** 2 / (s * tr) for (vn, ve, tr), s in zip(vel, speeds))  # w v e^(2i theta)
        half = 0.5 * math.atan2(z.imag, z.real)
        return np.array([math.cos(half), math.sin(half)]), abs(z) / sum(s / tr for (_n, _e, tr), s in zip(vel, speeds))

    def _formation_direction(self, source: SourceBelief, team: list[Member]) -> tuple[np.ndarray, np.ndarray]:
        """The source's line of motion u (``_team_line``; while some estimated speed is below
        ``MIN_SOURCE_SPEED_MPS``, a velocity held again on a lost estimate, the last one) and the
        perpendicular e the team moves along, on the team's side of the source's path
        (``e . (p_mean - x) >= 0``). Both are made afresh at every solve, from the estimates
        every member of the team has (so a teammate predicting this vehicle's plan, ``command_of``,
        gets the same u and e) and the team's positions, and the formation turns with the source:
        an e frozen at each vehicle's switch on its own estimate pointed the two plans 28 and 175
        degrees apart (``moving-source`` seeds 3 and 2), and the copies parted from their
        vehicles at up to 1.2 m/s."""
        assert self.u_form is not None
        line = self._team_line(team)
        if line is not None and line[1] >= math.cos(LINE_HOLD_RAD):
            self.u_form = line[0]
        u = self.u_form
        e = np.array([-u[1], u[0]])
        mean = np.mean([[m.state[0], m.state[1]] for m in team], axis=0)
        if float(e @ (mean - np.array([source.north_m, source.east_m]))) < 0.0:
            e = -e
        self.e_perp = e
        return u, e

    # ------------------------------------------------------------------ the problem
    def problem(self, source: SourceBelief, team: list[Member]) -> Problem:
        c, rc = self.cfg, self.rc
        N, H, T = len(team), rc.horizon_steps, rc.step_s
        q0 = np.array([list(m.state) for m in team], dtype=float)
        x = np.array([source.north_m, source.east_m])
        w = np.array([source.velocity_north_mps, source.velocity_east_mps])
        P0 = np.array([[source.cov[0], source.cov[1]], [source.cov[1], source.cov[2]]])
        P0 = P0 + 1e-6 * np.eye(2)
        src_radius = np.array([circle_radius_m(c, source, m) for m in team])
        places = [(np.array([p[0], p[1]]), np.array([circle_radius_m(c, source, m, p[2], p[0], p[1]) for m in team]))
                  for p in source.keep_clear[:source.plan_clear]]
        D = np.ones((N, N, H))  # the diagonal is masked out
        # estimating, the vehicles keep half the standoff margin beyond the required clearance,
        # as the gradient law does; in formation the formation distance is the target itself
        extra = 0.5 * c.standoff_margin_m if self.mode == "estimation" else 0.0
        if N > 1:
            for j in range(H):
                t = (j + 1) * T
                for i, mi in enumerate(team):
                    for k, mk in enumerate(team):
                        if k != i:
                            D[i, k, j] = required_clearance_m(c, mi.clearance_std_m(t), mk.clearance_std_m(t)) + extra
        poses = [(m.state[0], m.state[1], m.state[2]) for m in team]
        info = Information(sensor_terms(x[0], x[1], poses, self.settings), c.prior_std_m)
        circ = np.array([rc.circulation_weight * self.c_f * max(info.share(t), 1e-3) for t in info.terms])
        if self.mode == "formation":
            u, e = self._formation_direction(source, team)
        else:
            speed = float(np.hypot(*w))
            u = w / speed if speed > 1e-9 else np.array([1.0, 0.0])
            e = np.array([-u[1], u[0]])
        return Problem(
            T=T, H=H, q0=q0, src=x, src_vel=w, P0=P0, settings=self.settings, v_min=c.speed_min_mps,
            v_max=c.speed_max_mps, w_max=c.yaw_rate_max_rad_s, mode=self.mode, estimation=rc.estimation,
            q_s=self.q_rw * T, c1=rc.c1, c2=rc.c2, circ=circ if self.c_f > 0.0 else None, circ_radius=src_radius,
            sense=self.sense,
            src_radius=src_radius, places=places, standoff_w=rc.standoff_weight, clear_D=D,
            clear_w=rc.clearance_weight, turn_w=rc.turn_weight, form_d=rc.formation_distance_m, form_u=u,
            form_e=e,
            form_w=(rc.formation_distance_weight, rc.formation_orientation_weight, rc.formation_velocity_weight,
                    rc.formation_speed_weight),
            v_nom=c.speed_nominal_mps, tail_steps=self.tail_steps, tail_step_s=rc.tail_step_s)

    def _warm_start(self, t_s: float, p: Problem, team: list[Member]) -> np.ndarray:
        """The previous plan shifted by the steps since it was made (the last step repeated);
        a vehicle without one starts at the nominal speed, not turning."""
        H = p.H
        k = max(0, round((t_s - self.plan_t_s) / p.T)) if self.plan else H
        v = np.full((p.N, H), self.cfg.speed_nominal_mps)
        w = np.zeros((p.N, H))
        for i, m in enumerate(team):
            old = self.plan.get(m.vehicle_id)
            if old is None or k >= H:
                continue
            ov, ow = old
            v[i, : H - k], w[i, : H - k] = ov[k:], ow[k:]
            v[i, H - k:], w[i, H - k:] = ov[-1], ow[-1]
        return p.scaled(v, w)

    def turn_round_starts(self, p: Problem, z: np.ndarray, source: SourceBelief) -> list[np.ndarray]:
        """Besides the warm start, one start per vehicle going round the source against the
        rest of the team (both, for two in opposite senses; none when the team goes round in
        one sense): that vehicle turns outward at the full rate for half a turn, then circles
        the other way, the others keep the warm start. A gradient step never crosses the
        endfire headings in between; from here the solve sees whether the other sense pays
        (over the horizon and its tail)."""
        if self.mode != "estimation" or p.tail_steps <= 0 or p.N < 2:
            return []
        senses, ranges = [], []
        for i in range(p.N):
            dn, de = p.q0[i, 0] - source.north_m, p.q0[i, 1] - source.east_m
            beta = p.q0[i, 2] - math.atan2(de, dn)  # heading from the outward radial
            senses.append(1 if math.sin(beta) >= 0.0 else -1)  # +1: going round clockwise (phi growing)
            ranges.append(max(math.hypot(dn, de), 1.0))
        total = sum(senses)
        odd = [i for i in range(p.N) if total == 0 or senses[i] * total < 0]
        v, w = p.controls(z)
        steps = min(p.H, math.ceil(math.pi / (p.w_max * p.T)))
        out = []
        for i in odd:
            vi, wi = v.copy(), w.copy()
            vi[i, :] = self.cfg.speed_nominal_mps
            wi[i, :steps] = -senses[i] * p.w_max
            wi[i, steps:] = -senses[i] * self.cfg.speed_nominal_mps / ranges[i]
            out.append(p.scaled(vi, wi))
        return out

    def _needs_solve(self, t_s: float, team: list[Member]) -> bool:
        if not self.plan or any(m.vehicle_id not in self.plan for m in team):
            return True
        if t_s - self.plan_t_s >= self.rc.replan_s - 1e-9:
            return True
        k = round((t_s - self.plan_t_s) / self.rc.step_s)
        if k >= self.rc.horizon_steps:
            return True
        planned = self.plan_states.get(k)
        own = team[0].state
        return planned is not None and math.hypot(own[0] - planned[0], own[1] - planned[1]) > REPLAN_DEVIATION_M

    def solve(self, t_s: float, source: SourceBelief, team: list[Member]) -> spg.SpgResult:
        p = self.problem(source, team)
        lo, hi = p.bounds()
        warm = bool(self.plan) and all(m.vehicle_id in self.plan for m in team)
        z0 = self._warm_start(t_s, p, team)
        D = p.preconditioner()
        fun = _scaled(p.evaluate, D)
        budget = self.rc.formation_max_iterations if self.mode == "formation" else self.rc.max_iterations
        res = spg.solve(fun, z0 / D, lo / D, hi / D, tol=self.rc.tolerance,
                        max_iter=budget, alpha0=self.last_alpha if warm else None)
        every = self.rc.turn_round_every
        cands = self.turn_round_starts(p, z0, source) if every > 0 and self.solves % every == 0 else []
        self.last_turned = False
        if cands:
            f = [p.evaluate(c)[0] for c in cands]
            alt = spg.solve(fun, cands[int(np.argmin(f))] / D, lo / D, hi / D, tol=self.rc.tolerance,
                            max_iter=self.rc.max_iterations)
            self.last_turned = alt.f < res.f
            if self.last_turned:
                res = alt
                self.turned += 1
        res.x = res.x * D
        self.last_alpha = res.alpha
        v, w = p.controls(res.x)
        self.plan = {m.vehicle_id: (v[i].copy(), w[i].copy()) for i, m in enumerate(team)}
        qn, qe, _psi = p.rollout(v, w)
        self.plan_states = {j: (float(qn[0, j]), float(qe[0, j])) for j in range(p.H + 1)}
        self.plan_paths = {m.vehicle_id: (qn[i].copy(), qe[i].copy()) for i, m in enumerate(team)}
        self.plan_t_s = t_s
        self.solves += 1
        self.last_result = res
        return res

    def planned_paths(self, t_s: float, team: list[Member], times: list[float]) -> dict[int, list[tuple[float, float]]]:
        """Every member's planned positions ``times`` s from ``t_s`` (index in ``team``), the plan
        moved to where the member is now; beyond the horizon the plan's last leg goes on."""
        out: dict[int, list[tuple[float, float]]] = {}
        T, H = self.rc.step_s, self.rc.horizon_steps
        grid = np.arange(H + 1) * T
        for k, m in enumerate(team):
            # a teammate's path from its own law (command_of) once there is one, else from this plan
            shadow = self.shadows.get(m.vehicle_id) if k > 0 else None
            law = shadow if shadow is not None and m.vehicle_id in shadow.plan_paths else self
            path = law.plan_paths.get(m.vehicle_id)
            if path is None:
                continue
            qn, qe = path
            at = t_s - law.plan_t_s + np.asarray(times)
            vn, ve = (qn[-1] - qn[-2]) / T, (qe[-1] - qe[-2]) / T
            pn = np.interp(at, grid, qn) + np.maximum(0.0, at - grid[-1]) * vn
            pe = np.interp(at, grid, qe) + np.maximum(0.0, at - grid[-1]) * ve
            pn += m.state[0] - pn[0]
            pe += m.state[1] - pe[0]
            out[k] = list(zip(pn.tolist(), pe.tolist()))
        return out

    def command_of(self, t_s: float, source: SourceBelief, team: list[Member], i: int) -> CommandPair:
        """Teammate ``i``'s command as the teammate computes it. In formation: the same law with
        its own formation direction and plan (a shadow of this one per teammate, kept between
        calls), on the teammate's own source estimate (the one its packets carry), with the team
        in the teammate's order (itself first). Without it a teammate's copy moved with this
        vehicle's plan for it, made on this vehicle's estimate: in formation each vehicle's plan
        flew the team along its own perpendicular, and a copy parted from its vehicle at up to
        0.9 m/s (``moving-source`` seed 3: perpendiculars 28 degrees apart, a copy 19 m off, the
        pair 0.3 m apart). Estimating, the teammate flies this vehicle's plan for it, as before:
        the shadow only follows the teammate's phase (it solves nothing), so the estimation
        phase costs no more solves (a shadow solve there doubled the CPU of an RHC mission).
        Call after :meth:`commands` for the same ``t_s``."""
        m = team[i]
        shadow = self.shadows.get(m.vehicle_id)
        if shadow is None:
            shadow = self.shadows[m.vehicle_id] = RecedingHorizonLaw(self.cfg, self.settings.noise, self.q_rw)
        order = [m, *(x for k, x in enumerate(team) if k != i)]
        self.team_velocity[m.vehicle_id] = _velocity_entry(source)
        shadow.team_velocity = dict(self.team_velocity)
        if shadow.mode == "estimation":
            if shadow.t_start is None:
                shadow.t_start = t_s
            shadow._update_mode(t_s, source, order)
            if shadow.mode == "estimation":
                return self.last_commands[m.vehicle_id]
        return shadow.commands(t_s, source, order).commands[0]

    # ------------------------------------------------------------------ the law
    def commands(self, t_s: float, source: SourceBelief, team: list[Member]) -> LawOutput:
        if self.t_start is None:
            self.t_start = t_s
        self.team_velocity[team[0].vehicle_id] = _velocity_entry(source)
        before = self.mode
        self._update_mode(t_s, source, team)
        events: dict[str, int] = {}
        if self.mode != before:
            self.plan = {}  # a new objective: no warm start from the old one
            self.last_alpha = None
        if self._needs_solve(t_s, team):
            res = self.solve(t_s, source, team)
            events["rhc_solves"] = 1
            if not res.converged:
                self.not_converged += 1
                events["rhc_not_converged"] = 1
            if self.last_turned:
                events["rhc_turn_rounds"] = 1
        k = min(self.rc.horizon_steps - 1, max(0, int((t_s - self.plan_t_s) / self.rc.step_s + 1e-9)))
        out: list[CommandPair] = []
        for m in team:
            v, w = self.plan[m.vehicle_id]
            out.append((float(v[k]), float(w[k])))
        self.last_commands = {m.vehicle_id: c for m, c in zip(team, out)}
        poses = [(m.state[0], m.state[1], m.state[2]) for m in team]
        ln_j = Information(sensor_terms(source.north_m, source.east_m, poses, self.settings), self.cfg.prior_std_m).ln_j
        pg = self.last_result.pg_inf if self.last_result is not None else math.nan
        return LawOutput(out, ln_j, 0.0, pg, events, self.mode)


def _scaled(fun: spg.Objective, D: np.ndarray) -> spg.Objective:
    """``fun`` in the variables ``y = z / D`` (the box scales with them)."""
    def f(y: np.ndarray) -> tuple[float, np.ndarray]:
        v, g = fun(y * D)
        return v, g * D
    return f


def _velocity_entry(source: SourceBelief) -> tuple[float, float, float]:
    return (source.velocity_north_mps, source.velocity_east_mps, max(source.cov[0] + source.cov[2], 1e-6))


def _largest_std(cov: tuple[float, float, float]) -> float:
    a, b, d = cov
    return math.sqrt(max(0.0, 0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + b * b)))
