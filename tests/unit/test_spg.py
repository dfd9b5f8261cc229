"""Nonmonotone SPG (vehicle/control/spg.py) on standard box-constrained problems, against
scipy's L-BFGS-B from the same start (math.md 5.2)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize, rosen, rosen_der

from vehicle.control import spg


def _rosen(x: np.ndarray) -> tuple[float, np.ndarray]:
    return float(rosen(x)), rosen_der(x)


def _lbfgsb(fun, x0, lo, hi):
    res = minimize(lambda x: fun(x)[0], x0, jac=lambda x: fun(x)[1], method="L-BFGS-B",
                   bounds=list(zip(lo, hi)), options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 20000})
    return res.x, res.fun


@pytest.mark.parametrize("n", [2, 10, 20])
def test_rosenbrock_interior_optimum(n: int) -> None:
    x0 = np.full(n, -1.2)
    x0[1::2] = 1.0
    lo, hi = np.full(n, -2.0), np.full(n, 2.0)
    r = spg.solve(_rosen, x0, lo, hi, tol=1e-8, max_iter=50000)
    xl, fl = _lbfgsb(_rosen, x0, lo, hi)
    assert r.converged and r.reason == "tolerance"
    np.testing.assert_allclose(r.x, xl, atol=1e-5)
    np.testing.assert_allclose(r.x, np.ones(n), atol=1e-5)  # the known optimum
    assert r.f <= fl + 1e-9


def test_rosenbrock_with_active_bounds() -> None:
    """Upper bounds below the unconstrained optimum: part of the solution sits on the box."""
    n = 12
    x0 = np.zeros(n)
    lo, hi = np.full(n, -2.0), np.full(n, 2.0)
    hi[::3] = 0.5
    r = spg.solve(_rosen, x0, lo, hi, tol=1e-8, max_iter=50000)
    xl, fl = _lbfgsb(_rosen, x0, lo, hi)
    assert r.converged
    np.testing.assert_allclose(r.x, xl, atol=1e-5)
    assert abs(r.f - fl) <= 1e-8 * max(1.0, abs(fl))
    assert np.any(np.isclose(r.x, hi)) and np.all(r.x <= hi) and np.all(r.x >= lo)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_convex_quadratic_against_lbfgsb_and_kkt(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 30
    A = rng.normal(size=(n, n))
    Q = A @ A.T / n + 0.05 * np.eye(n)  # condition number in the hundreds
    b = rng.normal(size=n) * 3.0
    lo, hi = -np.ones(n), np.ones(n)

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(0.5 * x @ Q @ x - b @ x), Q @ x - b

    x0 = rng.uniform(-1.0, 1.0, size=n)
    r = spg.solve(fun, x0, lo, hi, tol=1e-9, max_iter=100000)
    xl, fl = _lbfgsb(fun, x0, lo, hi)
    assert r.converged
    np.testing.assert_allclose(r.x, xl, atol=1e-6)
    assert abs(r.f - fl) <= 1e-9 * max(1.0, abs(fl))
    # KKT: zero gradient inside, the right sign on the bounds
    g = Q @ r.x - b
    inside = (r.x > lo + 1e-7) & (r.x < hi - 1e-7)
    assert np.all(np.abs(g[inside]) < 1e-7)
    assert np.all(g[np.isclose(r.x, lo)] >= -1e-7) and np.all(g[np.isclose(r.x, hi)] <= 1e-7)
    assert (~inside).sum() > 0  # the problem does have active bounds


def test_budget_returns_the_best_feasible_point_and_says_so() -> None:
    n = 20
    x0 = np.full(n, -1.2)
    lo, hi = np.full(n, -2.0), np.full(n, 2.0)
    r = spg.solve(_rosen, x0, lo, hi, tol=1e-12, max_iter=15)
    assert not r.converged and r.reason == "max_iter" and r.iterations == 15
    assert np.all(r.x >= lo) and np.all(r.x <= hi)
    assert r.f < _rosen(np.clip(x0, lo, hi))[0]  # it did descend
    assert r.f == pytest.approx(_rosen(r.x)[0])  # and the value is that of the point returned
    r = spg.solve(_rosen, x0, lo, hi, tol=1e-12, max_iter=1000, max_eval=7)
    assert not r.converged and r.reason == "max_eval" and r.evaluations <= 7


def test_infeasible_start_is_projected_and_nonfinite_stops() -> None:
    lo, hi = np.zeros(3), np.ones(3)
    r = spg.solve(lambda x: (float(np.sum((x - 2.0) ** 2)), 2.0 * (x - 2.0)), np.array([5.0, -3.0, 0.5]), lo, hi)
    assert r.converged
    np.testing.assert_allclose(r.x, np.ones(3), atol=1e-9)  # the corner nearest (2, 2, 2)
    r = spg.solve(lambda x: (float("nan"), x), np.zeros(2), -np.ones(2), np.ones(2))
    assert not r.converged and r.reason == "nonfinite"


def test_nonmonotone_line_search_accepts_an_increase() -> None:
    """With M = 10 an accepted f may rise above the previous one, never above the max of the
    last 10: on Rosenbrock from the standard start that happens, and the run still converges."""
    accepted: list[float] = [float(rosen(np.array([-1.2, 1.0])))]
    r = spg.solve(_rosen, np.array([-1.2, 1.0]), np.full(2, -5.0), np.full(2, 5.0), tol=1e-8, max_iter=5000,
                  callback=lambda x, f: accepted.append(f))
    assert r.converged
    assert spg.M_HISTORY == 10 and spg.GAMMA == 1e-4 and (spg.SIGMA1, spg.SIGMA2) == (0.1, 0.9)
    assert any(b > a for a, b in itertools.pairwise(accepted))
    for k in range(1, len(accepted)):
        assert accepted[k] <= max(accepted[max(0, k - 10):k]) + 1e-12
