"""The receding horizon's escape from the opposite-senses minimum (vehicle/control/rhc_tail.py,
rhc_information.py, the turn-round starts of rhc.py): the tail's poses against their
definition, its gradient against finite differences, the predicted information against a
direct matrix computation, which vehicles get a turn-round start, and the tail's config."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tests.unit.test_rhc import NOISE, _problem
from vehicle.config.control_config import ControlConfig
from vehicle.config.schema import ConfigError, load_mapping
from vehicle.control import rhc_information, rhc_tail
from vehicle.control.interface import Member, SourceBelief
from vehicle.control.rhc import RecedingHorizonLaw


def test_tail_holds_range_heading_to_the_line_of_sight_and_speed_about_the_moving_source() -> None:
    n, e, psi, v = np.array([60.0, -30.0]), np.array([10.0, 80.0]), np.array([2.0, -0.5]), np.array([1.2, 0.9])
    t = np.array([10.0, 20.0, 30.0])
    path_n, path_e = 5.0 + 0.1 * t, -2.0 - 0.2 * t  # the source moves from (5, -2) at (0.1, -0.2) m/s
    tl = rhc_tail.extrapolate(n, e, psi, v, 5.0, -2.0, path_n, path_e, t)
    for i in range(2):
        r0 = math.hypot(n[i] - 5.0, e[i] + 2.0)
        phi0 = math.atan2(e[i] + 2.0, n[i] - 5.0)
        for k in range(3):
            dn, de = tl.n[i, k] - path_n[k], tl.e[i, k] - path_e[k]
            assert math.hypot(dn, de) == pytest.approx(r0, rel=1e-12)
            phi = math.atan2(de, dn)
            assert math.remainder(tl.psi[i, k] - phi - (psi[i] - phi0), 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
            # arc length along the circle = speed x time x the tangential part of the heading
            assert math.remainder(phi - phi0, 2 * math.pi) * r0 == pytest.approx(
                v[i] * math.sin(psi[i] - phi0) * t[k], rel=1e-9)


@pytest.mark.parametrize("estimation", ["information", "paper"])
def test_adjoint_gradient_with_the_tail_matches_finite_differences(estimation: str) -> None:
    p = replace(_problem("estimation", estimation), tail_steps=4, tail_step_s=8.0,
                src_radius=np.array([75.0, 150.0, 90.0]))  # one vehicle's tail inside its circle
    lo, hi = p.bounds()
    rng = np.random.default_rng(3)
    z = lo + rng.uniform(0.05, 0.95, lo.size) * (hi - lo)
    f, g = p.evaluate(z)
    fd = np.array([(p.evaluate(z + h)[0] - p.evaluate(z - h)[0]) / 2e-6 for h in np.eye(z.size) * 1e-6])
    assert np.max(np.abs(g - fd)) <= 2e-6 * np.max(np.abs(fd))
    assert f != replace(p, tail_steps=0, _est=None).evaluate(z)[0]  # the tail is in the cost


def test_predicted_information_matches_the_matrix_recursion() -> None:
    rng = np.random.default_rng(8)
    M = 12
    S = rng.uniform(0.0, 0.3, (M + 1, 2, 2))
    S = S @ S.transpose(0, 2, 1)  # symmetric, positive semidefinite
    q = rng.uniform(0.0, 0.5, M + 1)
    c = rng.uniform(0.1, 1.0, M + 1)
    P0 = np.array([[20.0, 4.0], [4.0, 10.0]])
    V, L11, L12, L22 = rhc_information.predicted(P0, S[:, 0, 0], S[:, 0, 1], S[:, 1, 1], q, c)
    info = np.linalg.inv(P0)
    want = 0.0
    for j in range(1, M + 1):
        info = np.linalg.inv(np.linalg.inv(info) + q[j] * np.eye(2)) + S[j]
        want -= c[j] * math.log(np.linalg.det(info))
    assert V == pytest.approx(want, rel=1e-12)
    # the adjoint is dV/dS[j]: a finite difference in S[j]_11, S[j]_12 (both off-diagonals), S[j]_22
    for j in (1, 5, M):
        for a, b, lam in ((0, 0, L11[j]), (0, 1, 2.0 * L12[j]), (1, 1, L22[j])):
            Sp, Sm = S.copy(), S.copy()
            Sp[j, a, b] += 1e-7
            Sm[j, a, b] -= 1e-7
            if a != b:
                Sp[j, b, a] += 1e-7
                Sm[j, b, a] -= 1e-7
            fp = rhc_information.predicted(P0, Sp[:, 0, 0], Sp[:, 0, 1], Sp[:, 1, 1], q, c)[0]
            fm = rhc_information.predicted(P0, Sm[:, 0, 0], Sm[:, 0, 1], Sm[:, 1, 1], q, c)[0]
            assert (fp - fm) / 2e-7 == pytest.approx(lam, rel=1e-5)


def _circling(senses: list[int], r: float = 70.0) -> list[Member]:
    out = []
    for k, s in enumerate(senses):
        phi = 2.0 * math.pi * k / len(senses)
        out.append(Member(k + 1, (r * math.cos(phi), r * math.sin(phi), phi + s * math.pi / 2, 1.15, 0.0), 3.0))
    return out


@pytest.mark.parametrize(("senses", "turning"), [([1, -1], [0, 1]), ([1, 1, -1], [2]), ([1, 1], []),
                                                 ([-1, -1, -1, -1], [])])
def test_turn_round_starts_for_the_vehicles_going_round_against_the_team(senses: list[int],
                                                                          turning: list[int]) -> None:
    belief = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
    team = _circling(senses)
    field = RecedingHorizonLaw(ControlConfig(law="rhc"), NOISE, 0.02)  # the field sets the sense: no tail
    p = field.problem(belief, team)
    assert p.tail_steps == 0 and field.turn_round_starts(p, field._warm_start(0.0, p, team), belief) == []
    law = RecedingHorizonLaw(ControlConfig(law="rhc", circulation="none"), NOISE, 0.02)
    p = law.problem(belief, team)
    assert p.tail_steps == 6
    z = law._warm_start(0.0, p, team)
    starts = law.turn_round_starts(p, z, belief)
    assert len(starts) == len(turning)
    for i, start in zip(turning, starts):
        v, w = p.controls(start)
        qn, qe, psi = p.rollout(v, w)
        beta_end = psi[i, -1] - math.atan2(qe[i, -1], qn[i, -1])
        assert math.sin(beta_end) * senses[i] < 0.0  # it ends going round the other way
        others = [k for k in range(len(senses)) if k != i]
        _v0, w0 = p.controls(z)
        np.testing.assert_array_equal(w[others], w0[others])  # the others keep the warm start


@pytest.mark.parametrize(("rhc", "key"), [({"tail_s": -1.0}, "tail_s"), ({"tail_s": 5000.0}, "tail_s"),
                                          ({"tail_step_s": 0.0}, "tail_step_s"),
                                          ({"tail_s": 20.0, "tail_step_s": 30.0}, "tail_step_s"),
                                          ({"turn_round_every": -1}, "turn_round_every")])
def test_tail_out_of_range_is_a_config_error(rhc: dict[str, float], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_mapping(ControlConfig, {"rhc": rhc}, "vehicle.yaml", "control")
    assert f"rhc.{key}" in str(err.value) and "vehicle.yaml" in str(err.value)


def test_a_solve_won_by_the_turn_round_start_is_counted() -> None:
    belief = SourceBelief(0.0, 0.0, (4.0, 0.0, 4.0))
    law = RecedingHorizonLaw(ControlConfig(law="rhc", circulation="none"), NOISE, 0.02)
    team = _circling([1, -1])
    out = law.commands(0.0, belief, team)
    assert out.events.get("rhc_turn_rounds", 0) == int(law.last_turned) == law.turned
    assert law.last_result is not None and law.last_result.iterations <= law.rc.max_iterations

