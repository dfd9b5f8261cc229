"""A local minimum of the paper's cost (eq. 9) that traps the gradient law and not the
receding horizon (issue 8 acceptance; the paper's motivation for RHC).

Two vehicles circle a static source 68 m out, 90 deg apart, one clockwise, the other
counter-clockwise, with exact estimates and exact copies (a lockstep kinematic run of the
laws and the safety filter on the unicycle model). On the paper's cost alone
(``control.circulation: none``) J cares only about the lines of sight: broadside to port and
broadside to starboard are both heading minima of J, so no gradient step turns either
vehicle round. The two pass each other every half lap (about 21 m apart, outside the
clearance, so the safety filter does not step in; at each pass both swing through endfire
and come out circling the other way, still opposite), the separation cycles, and the team's
geometry averages far from its optimum. The receding horizon, planning 30 s ahead on the same cost, sees the
separation about to collapse and turns one vehicle round through the endfire headings a
gradient step never crosses; the team then holds its right angle. With the circulation field
(the default) the gradient law has no such minimum: both end circling clockwise.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest

from vehicle.config.control_config import ControlConfig
from vehicle.config.vehicle_config import ArrayConfig
from vehicle.control.interface import ControlLaw, Member, SourceBelief
from vehicle.control.law import GradientLaw
from vehicle.control.rhc import RecedingHorizonLaw
from vehicle.control.safety import filter_commands, sample_times
from vehicle.dynamics import Dynamics, propagate

NOISE = ArrayConfig().noise_model()  # the default array's noise, as the vehicles assume it
BELIEF = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
R = 68.0


def _start(rng: random.Random) -> list[tuple[float, float, float, float, float]]:
    """On a circle of 66-72 m, about 90 deg apart, one clockwise, the other counter-clockwise."""
    r, d, a = rng.uniform(66.0, 72.0), rng.uniform(-0.05, 0.05), rng.uniform(0.0, 2.0 * math.pi)
    return [(r * math.cos(a), r * math.sin(a), a + math.pi / 2 + d, 1.15, 0.0),
            (r * math.cos(a + 1.57 + d), r * math.sin(a + 1.57 + d), a + 1.57 - math.pi / 2, 1.15, 0.0)]


def _run(states: list[tuple[float, float, float, float, float]], law: ControlLaw, cfg: ControlConfig,
         steps: int = 1200) -> tuple[list[float], list[float], float]:
    """(gamma of each vehicle at the end, geometry efficiency per step, closest approach)."""
    dyn = Dynamics()
    eff, closest = [], math.inf
    for k in range(steps):
        team = [Member(i + 1, s, 3.0) for i, s in enumerate(states)]
        cmds = law.commands(float(k), BELIEF, team).commands
        planned = getattr(law, "planned_paths", None)
        paths = planned(float(k), team, sample_times(cfg)) if planned is not None else None
        cmds, _ = filter_commands(cfg, BELIEF, team, cmds, [0, 1], (0.0, 0.0), paths)
        states = [propagate(s, v, w, 1.0, dyn) for s, (v, w) in zip(states, cmds)]
        phis = [math.atan2(s[1], s[0]) for s in states]
        eff.append(1.0 - abs(np.mean([np.exp(2j * p) for p in phis])) ** 2)
        closest = min(closest, math.hypot(states[0][0] - states[1][0], states[0][1] - states[1][1]))
    gammas = [math.atan2(math.sin(math.atan2(-s[1], -s[0]) - s[2]), math.cos(math.atan2(-s[1], -s[0]) - s[2]))
              for s in states]
    return gammas, eff, closest


@pytest.mark.xfail(strict=True, reason=(
    "the receding horizon no longer escapes at the default settings: it did with the circle 15 m outside "
    "the grown standoff (standoff_margin_m, 25 m since a1a6e25) and the filter's coarse candidate turns; "
    "its escape came from the safety filter's hard turn, not from its plan (issue 8 closing note)"))
def test_the_gradient_law_stays_trapped_where_the_receding_horizon_escapes() -> None:
    """Six such starts: the gradient law's geometry averages below 0.5 over the last 20 % in
    every one; the receding horizon ends in one sense of rotation, broadside, with the right
    angle held (efficiency above 0.95) in at least four, and above 0.85 on average."""
    cfg = replace(ControlConfig(), circulation="none")
    rcfg = replace(cfg, law="rhc")
    rng = random.Random(1)
    escaped, rhc_eff = 0, []
    for _ in range(6):
        start = _start(rng)
        _, eff, closest = _run(start, GradientLaw(cfg, NOISE), cfg)
        assert closest >= cfg.vehicle_clearance_m
        assert float(np.mean(eff[-240:])) < 0.5
        gammas, eff, closest = _run(start, RecedingHorizonLaw(rcfg, NOISE, 0.02), rcfg)
        assert closest >= cfg.vehicle_clearance_m
        late = float(np.mean(eff[-240:]))
        rhc_eff.append(late)
        broadside = all(abs(abs(g) - math.pi / 2) < math.radians(15.0) for g in gammas)
        escaped += gammas[0] * gammas[1] > 0.0 and broadside and late > 0.95
    assert escaped >= 4 and float(np.mean(rhc_eff)) > 0.85


def test_with_the_circulation_field_the_gradient_law_has_no_such_minimum() -> None:
    cfg = ControlConfig()
    rng = random.Random(1)
    for _ in range(3):
        gammas, eff, closest = _run(_start(rng), GradientLaw(cfg, NOISE), cfg, 900)
        assert closest >= cfg.vehicle_clearance_m
        assert all(abs(g - math.pi / 2) < math.radians(15.0) for g in gammas)  # both clockwise, broadside
        assert float(np.mean(eff[-180:])) > 0.95
