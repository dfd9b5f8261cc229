"""A local minimum of the paper's cost (eq. 9) that traps the gradient law and not the
receding horizon (issue 8 acceptance; the paper's motivation for RHC).

Two vehicles circle a static source 68 m out, 90 deg apart, one clockwise, the other
counter-clockwise, with exact estimates and exact copies (a lockstep kinematic run of the
laws and the safety filter on the unicycle model). On the paper's cost alone
(``control.circulation: none``) J cares only about the lines of sight: broadside to port and
broadside to starboard are both heading minima of J, so no gradient step turns either
vehicle round: between the two lies endfire, where J is largest. The two pass each other
every half lap (closest 17.8 m; the safety filter steers them apart there, and each swings
through endfire and comes out circling the other way, still opposite), so the separation
sweeps through 0 and pi and the geometry efficiency averages about 0.46.

The receding horizon plans 30 s ahead on the same information, and cannot see the cost of
opposite senses within 30 s either (a turn round at 6 deg/s takes the whole horizon, through
endfire). Two things let it escape: the terminal tail (``vehicle.control.rhc_tail``: 60 s
beyond the horizon with each vehicle holding its range and heading to the line of sight,
where opposite senses lose the right angle and one sense keeps it), and, while a vehicle
goes round against the other, a second start for every solve in which it turns round
(``rhc.turn_round_every``), the lower plan kept. It turns one vehicle round within the
first minute, on its own plan (the safety filter changes none of its commands), and the
team then holds its right angle. (Every second solve was not enough: a last-bit change
in the cost could leave one start of six without a winning turn-round start for 1200 s.)
Both apply on the paper's cost alone (``control.circulation: none``, as here); with the
circulation field (the default) the field sets the sense, for both laws, and the gradient
law has no such minimum: both end circling clockwise.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

import numpy as np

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


@dataclass
class Log:
    """One lockstep run, per 1 s step: each vehicle's heading to the line of sight (gamma, rad;
    +pi/2: the source abeam to port... either side is broadside), the team's geometry
    efficiency, the pair distance (m), and how many commands the safety filter changed."""

    gamma: list[list[float]] = field(default_factory=list)
    eff: list[float] = field(default_factory=list)
    dist_m: list[float] = field(default_factory=list)
    filtered: list[int] = field(default_factory=list)

    def late(self, key: str) -> list:  # the last 20 %
        v = getattr(self, key)
        return v[len(v) * 4 // 5:]


def _run(states: list[tuple[float, float, float, float, float]], law: ControlLaw, cfg: ControlConfig,
         steps: int = 1200) -> Log:
    dyn = Dynamics()
    log = Log()
    for k in range(steps):
        team = [Member(i + 1, s, 3.0) for i, s in enumerate(states)]
        cmds = law.commands(float(k), BELIEF, team).commands
        planned = getattr(law, "planned_paths", None)
        paths = planned(float(k), team, sample_times(cfg)) if planned is not None else None
        cmds, changed = filter_commands(cfg, BELIEF, team, cmds, [0, 1], (0.0, 0.0), paths)
        states = [propagate(s, v, w, 1.0, dyn) for s, (v, w) in zip(states, cmds)]
        phis = [math.atan2(s[1], s[0]) for s in states]
        log.eff.append(1.0 - abs(np.mean([np.exp(2j * p) for p in phis])) ** 2)
        log.dist_m.append(math.hypot(states[0][0] - states[1][0], states[0][1] - states[1][1]))
        log.gamma.append([math.remainder(math.atan2(-s[1], -s[0]) - s[2], 2.0 * math.pi) for s in states])
        log.filtered.append(changed)
    return log


def _broadside(g: float) -> bool:
    return abs(abs(g) - math.pi / 2) < math.radians(15.0)


def test_the_gradient_law_stays_trapped_where_the_receding_horizon_escapes() -> None:
    """Three such starts, 1200 s each. The gradient law: the two vehicles in opposite senses for
    the whole last 20 %, both broadside (each at a heading minimum of J) most of it (they swing
    through endfire as they pass, helped by the safety filter), while the separation
    sweeps through 0 and pi (efficiency from below 0.1 to above 0.9, mean below 0.5): the
    local minimum. The receding horizon: one sense of rotation, both broadside, efficiency
    above 0.95 over the last 20 %, the clearance kept, and the turn is its own (a turn-round
    start won a solve; the safety filter changed no command of the run)."""
    cfg = replace(ControlConfig(), circulation="none")
    rcfg = replace(cfg, law="rhc")
    rng = random.Random(1)
    for _ in range(3):
        start = _start(rng)
        g = _run(start, GradientLaw(cfg, NOISE), cfg)
        assert min(g.dist_m) >= cfg.vehicle_clearance_m
        assert all(a * b < 0.0 for a, b in g.late("gamma"))
        assert np.mean([_broadside(a) and _broadside(b) for a, b in g.late("gamma")]) > 0.6
        assert min(g.late("eff")) < 0.1 and max(g.late("eff")) > 0.9 and float(np.mean(g.late("eff"))) < 0.5
        law = RecedingHorizonLaw(rcfg, NOISE, 0.02)
        r = _run(start, law, rcfg)
        assert min(r.dist_m) >= cfg.vehicle_clearance_m
        assert all(a * b > 0.0 for a, b in r.late("gamma"))
        assert all(_broadside(a) and _broadside(b) for a, b in r.gamma[-60:])
        assert float(np.mean(r.late("eff"))) > 0.95
        assert law.turned >= 1 and sum(r.filtered) == 0


def test_with_the_circulation_field_the_gradient_law_has_no_such_minimum() -> None:
    cfg = ControlConfig()
    rng = random.Random(1)
    for _ in range(3):
        log = _run(_start(rng), GradientLaw(cfg, NOISE), cfg, 900)
        assert min(log.dist_m) >= cfg.vehicle_clearance_m
        assert all(abs(g - math.pi / 2) < math.radians(15.0) for g in log.gamma[-1])  # both clockwise, broadside
        assert float(np.mean(log.late("eff"))) > 0.95
