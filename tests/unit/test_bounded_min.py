"""Brent's bounded minimization (vehicle/navigation/bounded_min.py) against scipy's bounded
minimize_scalar, which takes the same steps: the same minimizer to the last bit, on the
split-CI trace of random covariances and on a few plain functions; and its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from vehicle.navigation.bounded_min import minimize_bounded
from vehicle.navigation.ekf import split_ci_trace, split_ci_weight


def _scipy(f, lo: float, hi: float, xatol: float = 1e-5) -> tuple[float, float, int]:  # type: ignore[no-untyped-def]
    r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    return float(r.x), float(r.fun), int(r.nfev)


@pytest.mark.parametrize("seed", range(4))
def test_split_ci_weight_is_scipys_to_the_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(200):
        A = rng.normal(size=(5, 5)) * rng.uniform(0.1, 10.0)
        P = A @ A.T + np.eye(5) * 1e-3
        h = rng.normal(size=5)
        r_ind, r_dep = float(rng.uniform(0.01, 5.0)), float(rng.uniform(0.01, 50.0))
        def trace(w: float, P: np.ndarray = P, h: np.ndarray = h, r_ind: float = r_ind, r_dep: float = r_dep) -> float:
            return split_ci_trace(w, P, h, r_ind, r_dep)

        ours = minimize_bounded(trace, 1e-4, 1.0 - 1e-6)
        theirs = _scipy(trace, 1e-4, 1.0 - 1e-6)
        assert ours == theirs
        assert 0.0 < split_ci_weight(P, h, r_ind, r_dep) <= 1.0


@pytest.mark.parametrize(("f", "lo", "hi"), [
    (lambda x: (x - 0.3) ** 2, 0.0, 1.0),
    (lambda x: math.cos(x), 0.0, 6.0),  # minimum at pi
    (lambda x: abs(x - 2.0), -5.0, 5.0),  # a kink: golden steps
    (lambda x: x, 1.0, 3.0),  # at the lower bound
    (lambda x: -x * x * x, -1.0, 2.0),  # at the upper bound
    (lambda x: 1.0, 0.0, 1.0),  # flat
])
def test_plain_functions_like_scipy(f, lo: float, hi: float) -> None:  # type: ignore[no-untyped-def]
    for xatol in (1e-5, 1e-8):
        assert minimize_bounded(f, lo, hi, xatol) == _scipy(f, lo, hi, xatol)
    x, fx, _ = minimize_bounded(lambda x: (x - 0.3) ** 2, 0.0, 1.0, 1e-8)
    assert abs(x - 0.3) < 1e-7 and fx < 1e-13


def test_evaluations_are_bounded() -> None:
    assert minimize_bounded(math.sin, 0.0, 100.0, 1e-12, max_evals=7)[2] == 7


@pytest.mark.parametrize(("lo", "hi"), [(1.0, 0.0), (0.0, math.inf), (math.nan, 1.0)])
def test_refuses_bad_bounds(lo: float, hi: float) -> None:
    with pytest.raises(ValueError):
        minimize_bounded(math.sin, lo, hi)
