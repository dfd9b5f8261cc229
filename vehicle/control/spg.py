"""Nonmonotone spectral projected gradient (SPG2) for box constraints, after Birgin,
Martinez and Raydan, "Nonmonotone spectral projected gradient methods on convex sets",
SIAM J. Optim. 10(4), 2000, with the parameters and the line-search safeguard of the
authors' Fortran (ACM TOMS Algorithm 813, ``spg``/``ls``; math.md 5.2):

    M = 10, gamma = 1e-4, sigma1 = 0.1, sigma2 = 0.9, alpha_min = 1e-30, alpha_max = 1e30,
    alpha_0 = 1/||P(x0 - g0) - x0||_inf

    d = P(x - alpha g) - x;  accept x + lam d once f <= max(last M f) + gamma lam g.d,
    else lam = lam/2 when lam <= sigma1, or the safeguarded quadratic step
    lam_t = -g.d lam^2 / (2 (f(x + lam d) - f(x) - lam g.d)) if sigma1 <= lam_t <= sigma2 lam, else lam/2;
    alpha = s.s/s.y (the spectral step, clipped; alpha_max if s.y <= 0).

Stops when ``||P(x - g) - x||_inf <= tol``, or after ``max_iter`` iterations or ``max_eval``
evaluations; every iterate is feasible (projected), and the best point seen is returned
with how the run ended. The projection onto the box is a clip. numpy arrays throughout;
``fun(x) -> (f, g)`` evaluates the objective and its gradient together.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

M_HISTORY = 10
GAMMA = 1e-4
SIGMA1 = 0.1
SIGMA2 = 0.9
ALPHA_MIN = 1e-30
ALPHA_MAX = 1e30

Objective = Callable[[np.ndarray], tuple[float, np.ndarray]]


@dataclass
class SpgResult:
    x: np.ndarray
    f: float
    iterations: int
    evaluations: int
    pg_inf: float  # ||P(x - g) - x||_inf at x
    converged: bool
    reason: str  # "tolerance", "max_iter", "max_eval", "nonfinite"
    alpha: float = 1.0  # the last spectral step


def solve(fun: Objective, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-6,
          max_iter: int = 1000, max_eval: int | None = None,
          callback: Callable[[np.ndarray, float], None] | None = None, alpha0: float | None = None) -> SpgResult:
    """Minimize ``fun`` over the box [lower, upper] from ``x0`` (projected first);
    ``callback(x, f)`` sees every accepted iterate. ``alpha0``: the first spectral step, for a
    warm start the last one of the previous solve (default: the published
    ``1/||P(x0 - g0) - x0||_inf``)."""
    max_eval = max_eval if max_eval is not None else 10 * max_iter + 10
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    x = np.clip(np.asarray(x0, dtype=float), lo, hi)
    f, g = fun(x)
    evals = 1
    if not (math.isfinite(f) and np.all(np.isfinite(g))):
        return SpgResult(x, f, 0, evals, math.inf, False, "nonfinite")
    best_x, best_f, best_g = x.copy(), f, g
    pg = float(np.max(np.abs(np.clip(x - g, lo, hi) - x))) if x.size else 0.0
    alpha = alpha0 if alpha0 is not None else (1.0 / pg if pg > 0.0 else 1.0)
    alpha = min(ALPHA_MAX, max(ALPHA_MIN, alpha))
    history: deque[float] = deque([f], maxlen=M_HISTORY)
    it = 0
    while True:
        if pg <= tol:
            return SpgResult(best_x, best_f, it, evals, pg, True, "tolerance", alpha)
        if it >= max_iter:
            return SpgResult(best_x, best_f, it, evals, _pg(best_x, best_g, lo, hi), False, "max_iter", alpha)
        if evals >= max_eval:
            return SpgResult(best_x, best_f, it, evals, _pg(best_x, best_g, lo, hi), False, "max_eval", alpha)
        it += 1
        d = np.clip(x - alpha * g, lo, hi) - x
        gtd = float(g @ d)
        fmax = max(history)
        lam = 1.0
        x_t = x + d
        f_t, g_t = fun(x_t)
        evals += 1
        while not (math.isfinite(f_t) and f_t <= fmax + GAMMA * lam * gtd):
            if evals >= max_eval:
                return SpgResult(best_x, best_f, it, evals, pg, False, "max_eval", alpha)
            if lam <= SIGMA1 or not math.isfinite(f_t):
                lam = 0.5 * lam
            else:
                den = 2.0 * (f_t - f - lam * gtd)
                lt = -gtd * lam * lam / den if den > 0.0 else -1.0
                lam = lt if SIGMA1 <= lt <= SIGMA2 * lam else 0.5 * lam
            x_t = x + lam * d
            f_t, g_t = fun(x_t)
            evals += 1
        if not np.all(np.isfinite(g_t)):
            return SpgResult(best_x, best_f, it, evals, pg, False, "nonfinite", alpha)
        s = x_t - x
        y = g_t - g
        sy = float(s @ y)
        alpha = ALPHA_MAX if sy <= 0.0 else min(ALPHA_MAX, max(ALPHA_MIN, float(s @ s) / sy))
        x, f, g = x_t, f_t, g_t
        history.append(f)
        if callback is not None:
            callback(x, f)
        if f < best_f:
            best_x, best_f, best_g = x.copy(), f, g
        pg = float(np.max(np.abs(np.clip(x - g, lo, hi) - x)))


def _pg(x: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The projected-gradient norm at x, from the gradient kept with it (no evaluation)."""
    return float(np.max(np.abs(np.clip(x - g, lo, hi) - x))) if x.size else 0.0
