"""Bounded minimization of a function of one variable: Brent's method (golden-section search
with parabolic interpolation; R. P. Brent, *Algorithms for Minimization without Derivatives*,
1973, ch. 5; Forsythe, Malcolm and Moler's FMIN), for the split-CI weight of a range update
(``ekf.split_ci_weight``).

Why not ``scipy.optimize.minimize_scalar(method="bounded")``, which is the same algorithm:
importing ``scipy.optimize`` costs about 0.5 s CPU and 25 MB, a third of the CPU of a whole
2-AUV mission and a quarter of the memory target of issue 11, for a routine of thirty lines.
This one takes the same steps in the same floating-point order as scipy's (1.17) bounded method
(the test compares the two to the last bit), so the navigation's numbers do not change.
"""

from __future__ import annotations

import math
from collections.abc import Callable

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


def _sign1(v: float) -> float:
    """+1 for v >= 0, -1 below (a zero step goes up)."""
    return -1.0 if v < 0.0 else 1.0


def minimize_bounded(f: Callable[[float], float], lo: float, hi: float, xatol: float = 1e-5,
                     max_evals: int = 500) -> tuple[float, float, int]:
    """(x, f(x), evaluations) at a local minimum of ``f`` on [``lo``, ``hi``] (finite, lo <= hi),
    to within about ``xatol``; stops after ``max_evals`` evaluations."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"finite bounds lo <= hi are needed, got [{lo}, {hi}]")
    a, b = lo, hi
    v = w = x = a + _GOLDEN * (b - a)  # x: best so far; w: second best; v: the previous w
    fx = f(x)
    fv = fw = fx
    evals = 1
    d = e = 0.0  # the last step and the one before
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(x) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(x - xm) > tol2 - 0.5 * (b - a):
        golden = True
        if abs(e) > tol1:  # try a parabola through x, w, v
            golden = False
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = d
            if abs(p) < abs(0.5 * q * r) and p > q * (a - x) and p < q * (b - x):
                d = (p + 0.0) / q
                u = x + d
                if (u - a) < tol2 or (b - u) < tol2:  # not too close to a bound
                    d = tol1 * _sign1(xm - x)
            else:
                golden = True
        if golden:
            e = (a - x) if x >= xm else (b - x)
            d = _GOLDEN * e
        u = x + _sign1(d) * max(abs(d), tol1)
        fu = f(u)
        evals += 1
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, fv = w, fw
            w, fw = x, fx
            x, fx = u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv = w, fw
                w, fw = u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(x) + xatol / 3.0
        tol2 = 2.0 * tol1
        if evals >= max_evals:
            break
    return x, fx, evals
