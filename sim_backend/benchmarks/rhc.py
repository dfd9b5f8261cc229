"""``cotrack benchmark rhc``: what a receding-horizon solve costs, and SPG against L-BFGS-B.

Problems: N = 2 and 4 vehicles on and around their circles, all going round one way (the
estimation objective, predicted information, H = 30 steps of 1 s, the default weights and
the circulation field), a sequence of solves
``replan_s`` apart where each one starts from the previous plan shifted (warm), the team
moved along the plan in between. For each solve: CPU time (``HostStopwatch.process_cpu_s``; the
machine may be shared) and wall time, SPG iterations and evaluations, and the objective
reached. The same problems, from the same warm starts, go to scipy's L-BFGS-B twice: with
the same iteration budget, and to convergence; the objective column is the gap to the
lowest value any of them reached, relative to the decrease from the warm start. Then the
SPG solves alone on the paper's cost without the field (``control.circulation: none``),
where the estimation cost has its terminal tail: for the same team, and for one whose last
vehicle goes round the other way, where every ``rhc.turn_round_every``-th solve is two
(the second from a turn-round start).

Then the cost of one evaluation of the objective and its adjoint gradient for N = 2, 4, 8
and H = 15, 30, 60 (per N H it should be about flat: linear in N H), and one
``GradientLaw.commands`` call for N = 2, 4, 8 (its cost per vehicle should be about flat:
O(N) per vehicle), each best of interleaved repeats, with its ratio to the N = 2 figure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from hal.linux.clock import HostStopwatch
from vehicle.config.control_config import ControlConfig
from vehicle.control import spg
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.law import GradientLaw
from vehicle.control.rhc import RecedingHorizonLaw
from vehicle.estimation.bearing_model import NoiseModel

TARGET_MEDIAN_MS = {2: 10.0, 4: 40.0}
NOISE = NoiseModel(snr_ref_db=-10.0)
BELIEF = SourceBelief(0.0, 0.0, (16.0, 2.0, 9.0))


def team(n: int, seed: int, opposite: bool = False) -> list[Member]:
    """N vehicles 55-110 m from the source, spread around, headings near their circle's (all
    going round clockwise; ``opposite``: the last one counter-clockwise)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        phi = 2.0 * math.pi * k / n + rng.uniform(-0.4, 0.4)
        r = rng.uniform(55.0, 110.0)
        psi = phi + (-1.0 if opposite and k == n - 1 else 1.0) * math.pi / 2 + rng.uniform(-0.6, 0.6)
        out.append(Member(k + 1, (r * math.cos(phi), r * math.sin(phi), psi, 1.1, 0.0), 3.0,
                          0.0 if k == 0 else 4.0, 0.0 if k == 0 else 0.15))
    return out


def _cpu(fn: Callable[[], object], repeats: int = 5, calls: int = 200) -> float:
    """Best of interleaved batches, CPU microseconds per call."""
    best = math.inf
    for _ in range(repeats):
        t0 = HostStopwatch.process_cpu_s()
        for _ in range(calls):
            fn()
        best = min(best, (HostStopwatch.process_cpu_s() - t0) / calls)
    return 1e6 * best


def _bind(fn: Callable[..., object], *args: object) -> Callable[[], object]:
    return lambda: fn(*args)


def solve_sequence(n: int, seed: int, solves: int, cfg: ControlConfig, opposite: bool = False,
                   compare: bool = True) -> list[dict[str, float]]:
    """The warm SPG solves first, timed; then L-BFGS-B on the same problems and starts (its
    BLAS threads would otherwise spin during the SPG solves and be counted as their CPU)."""
    law = RecedingHorizonLaw(cfg, NOISE, 0.02)
    members = team(n, seed, opposite)
    rows = []
    problems = []
    dt = cfg.rhc.replan_s
    for k in range(solves + 1):
        t = k * dt
        p = law.problem(BELIEF, members)
        z0 = law._warm_start(t, p, members)
        f0 = p.evaluate(z0)[0]
        c0, watch = HostStopwatch.process_cpu_s(), HostStopwatch()
        res = law.solve(t, BELIEF, members)
        cpu, wall = HostStopwatch.process_cpu_s() - c0, watch.elapsed_s()
        if k > 0:  # the first solve is cold
            rows.append({"cpu_ms": 1e3 * cpu, "wall_ms": 1e3 * wall, "iters": res.iterations,
                         "evals": res.evaluations, "f": res.f, "f0": f0, "converged": res.converged})
            problems.append((p, z0))
        # move the team along the plan to the next solve (the vehicles do what was planned)
        idx = round(dt / cfg.rhc.step_s)
        members = [replace(m, state=_advance(law, m, idx)) for m in members]
    if not compare:
        return rows
    for row, (p, z0) in zip(rows, problems):
        lo, hi = p.bounds()
        row.update(_lbfgsb(p.evaluate, z0, lo, hi, cfg.rhc.max_iterations))
    return rows


def _advance(law: RecedingHorizonLaw, m: Member, steps: int) -> tuple[float, float, float, float, float]:
    qn, qe = law.plan_paths[m.vehicle_id]
    v, w = law.plan[m.vehicle_id]
    psi = m.state[2] + law.rc.step_s * float(np.sum(w[:steps]))
    return (float(qn[steps]), float(qe[steps]), psi, float(v[steps - 1]), float(w[steps - 1]))


def _lbfgsb(fun: spg.Objective, z0: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, maxiter in (("lb", budget), ("lbc", 2000)):
        c0 = HostStopwatch.process_cpu_s()
        r = minimize(lambda z: fun(z), z0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                     options={"maxiter": maxiter, "gtol": 1e-8, "ftol": 1e-12})
        out[f"{key}_ms"] = 1e3 * (HostStopwatch.process_cpu_s() - c0)
        out[f"{key}_iters"] = float(r.nit)
        out[f"{key}_f"] = float(r.fun)
    return out


def eval_cost_table(cfg: ControlConfig, calls: int = 100, repeats: int = 5) -> list[str]:
    lines = [f"{'N':>3}{'H':>5}{'us/eval':>10}{'us/(N H)':>10}{'ratio to N=2, H=30':>20}"]
    ref = None
    rows = []
    for n in (2, 4, 8):
        for h in (15, 30, 60):
            c = replace(cfg, rhc=replace(cfg.rhc, horizon_steps=h, replan_s=min(cfg.rhc.replan_s, float(h))))
            law = RecedingHorizonLaw(c, NOISE, 0.02)
            members = team(n, 1)
            p = law.problem(BELIEF, members)
            z = law._warm_start(0.0, p, members)
            us = _cpu(_bind(p.evaluate, z), repeats, calls)
            rows.append((n, h, us))
            if n == 2 and h == 30:
                ref = us
    for n, h, us in rows:
        lines.append(f"{n:>3}{h:>5}{us:>10.0f}{us / (n * h):>10.2f}{us / ref if ref else math.nan:>20.2f}")
    return lines


def law_cost_table(cfg: ControlConfig, calls: int = 500, repeats: int = 5) -> list[str]:
    lines = [f"{'N':>3}{'us/call':>10}{'us/vehicle':>12}{'ratio to N=2':>14}"]
    law = GradientLaw(cfg, NOISE)
    ref = None
    for n in (2, 4, 8):
        members = team(n, 2)
        us = _cpu(_bind(law.commands, 0.0, BELIEF, members), repeats, calls)
        ref = ref or us
        lines.append(f"{n:>3}{us:>10.1f}{us / n:>12.1f}{us / ref:>14.2f}")
    return lines


def run(solves: int = 30, seed: int = 1, calls: int = 100, repeats: int = 5) -> str:
    cfg = ControlConfig(law="rhc")
    rc = cfg.rhc
    lines = [f"benchmark rhc: H = {rc.horizon_steps} steps of {rc.step_s:g} s, replan every {rc.replan_s:g} s, "
             f"SPG budget {rc.max_iterations} iterations, tolerance {rc.tolerance:g}; {solves} warm solves per "
             "team (CPU time, process_time; wall time beside it)", ""]
    head = (f"{'N':>3} {'solver':<22}{'median ms':>10}{'p95 ms':>8}{'wall med':>9}{'iters':>7}{'evals':>7}"
            f"{'conv':>6}{'obj gap':>10}")
    lines.append(head)
    verdicts = []
    for n in (2, 4):
        rows = solve_sequence(n, seed, solves, cfg)
        best = np.array([min(r["f"], r["lb_f"], r["lbc_f"]) for r in rows])
        drop = np.array([max(r["f0"] - b, 1e-12) for r, b in zip(rows, best)])

        def gap(key: str, rows: list = rows, best: np.ndarray = best, drop: np.ndarray = drop) -> float:
            return float(np.median((np.array([r[key] for r in rows]) - best) / drop))

        cpu = np.array([r["cpu_ms"] for r in rows])
        med = float(np.median(cpu))
        lines.append(f"{n:>3} {'SPG (cotrack)':<22}{med:>10.1f}{np.percentile(cpu, 95):>8.1f}"
                     f"{np.median([r['wall_ms'] for r in rows]):>9.1f}{np.median([r['iters'] for r in rows]):>7.0f}"
                     f"{np.median([r['evals'] for r in rows]):>7.0f}{np.mean([r['converged'] for r in rows]):>6.2f}"
                     f"{gap('f'):>10.3f}")
        for key, label in (("lb", f"L-BFGS-B, {rc.max_iterations} iters"), ("lbc", "L-BFGS-B, converged")):
            t = np.array([r[f"{key}_ms"] for r in rows])
            lines.append(f"{n:>3} {label:<22}{np.median(t):>10.1f}{np.percentile(t, 95):>8.1f}{'':>9}"
                         f"{np.median([r[f'{key}_iters'] for r in rows]):>7.0f}{'':>7}{'':>6}{gap(key + '_f'):>10.3f}")
        bare = replace(cfg, circulation="none")
        for label, opposite in (("SPG, no field", False), ("SPG, no field, 1 against", True)):
            rs = solve_sequence(n, seed, solves, bare, opposite=opposite, compare=False)
            t = np.array([r["cpu_ms"] for r in rs])
            lines.append(f"{n:>3} {label:<22}{np.median(t):>10.1f}{np.percentile(t, 95):>8.1f}"
                         f"{np.median([r['wall_ms'] for r in rs]):>9.1f}{np.median([r['iters'] for r in rs]):>7.0f}"
                         f"{np.median([r['evals'] for r in rs]):>7.0f}{np.mean([r['converged'] for r in rs]):>6.2f}")
        target = TARGET_MEDIAN_MS[n]
        verdicts.append(f"target median <= {target:.0f} ms at N = {n}, warm: {'met' if med <= target else 'NOT met'} "
                        f"({med:.1f} ms CPU)")
    lines += ["", "obj gap: (f - lowest f any solver reached) / (f at the warm start - that), median over the solves",
              "SPG, no field: control.circulation none, where the estimation cost has the terminal tail "
              f"(rhc.tail_s = {rc.tail_s:g} s); 1 against: the last vehicle going round the other way, so that "
              f"every {rc.turn_round_every}. solve is two (the second from a turn-round start)",
              *verdicts, "", "one evaluation of the objective and its adjoint gradient (CPU, best of 5)",
              *eval_cost_table(cfg, calls, repeats), "",
              "GradientLaw.commands for the whole team (CPU, best of 5; O(N) per vehicle)",
              *law_cost_table(ControlConfig(), 5 * calls, repeats)]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
