"""Dense linear algebra on small symmetric matrices as lists of lists (n <= 6).

The filter runs one update per bearing on a 2- or 4-state; at this size plain Python
is several times faster than numpy calls (measured in ``cotrack benchmark sim-speed``).
"""

from __future__ import annotations

import math

Mat = list[list[float]]
Vec = list[float]


def cholesky(A: Mat) -> Mat | None:
    """Lower-triangular L with A = L L^T, or None if A is not (numerically) positive definite."""
    n = len(A)
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        Li = L[i]
        for j in range(i + 1):
            Lj = L[j]
            s = A[i][j]
            for k in range(j):
                s -= Li[k] * Lj[k]
            if i == j:
                if not s > 1e-300 or not math.isfinite(s):
                    return None
                Li[i] = math.sqrt(s)
            else:
                Li[j] = s / Lj[j]
    return L


def is_positive_definite(A: Mat) -> bool:
    """True if every pivot of Gaussian elimination on the symmetric A is positive (the test a
    Cholesky factorization makes, without its square roots)."""
    n = len(A)
    M = [list(row) for row in A]
    for k in range(n):
        Mk = M[k]
        piv = Mk[k]
        if not piv > 1e-300 or not math.isfinite(piv):
            return False
        for i in range(k + 1, n):
            Mi = M[i]
            f = Mi[k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    Mi[j] -= f * Mk[j]
    return True


def chol_solve(L: Mat, b: Vec) -> Vec:
    n = len(L)
    y = [0.0] * n
    for i in range(n):
        s = b[i]
        Li = L[i]
        for k in range(i):
            s -= Li[k] * y[k]
        y[i] = s / Li[i]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k][i] * x[k]
        x[i] = s / L[i][i]
    return x


def chol_inverse(L: Mat) -> Mat:
    n = len(L)
    cols = []
    for j in range(n):
        e = [0.0] * n
        e[j] = 1.0
        cols.append(chol_solve(L, e))
    return symmetrize([[cols[j][i] for j in range(n)] for i in range(n)])


def symmetrize(A: Mat) -> Mat:
    n = len(A)
    return [[0.5 * (A[i][j] + A[j][i]) for j in range(n)] for i in range(n)]


def add(A: Mat, B: Mat) -> Mat:
    return [[a + b for a, b in zip(ra, rb)] for ra, rb in zip(A, B)]


def matvec(A: Mat, v: Vec) -> Vec:
    return [sum(a * b for a, b in zip(row, v)) for row in A]


def quad(A: Mat, v: Vec) -> float:
    """v^T A v."""
    return sum(v[i] * sum(A[i][j] * v[j] for j in range(len(v))) for i in range(len(v)))


def outer_sum(terms: list[tuple[float, Vec, Vec]], n: int) -> Mat:
    """sum_k c_k (u_k v_k^T)."""
    M = [[0.0] * n for _ in range(n)]
    for c, u, v in terms:
        for i in range(n):
            ci = c * u[i]
            if ci != 0.0:
                Mi = M[i]
                for j in range(n):
                    Mi[j] += ci * v[j]
    return M


def repair_spd(A: Mat, floor: float = 1e-9) -> Mat:
    """Make a symmetric matrix positive definite (math.md 1.4 fallback): symmetrize and add
    growing diagonal jitter until the Cholesky factorization succeeds."""
    S = symmetrize(A)
    n = len(S)
    if cholesky(S) is not None:
        return S
    scale = max(max(abs(S[i][i]) for i in range(n)), floor)
    jitter = floor * scale
    for _ in range(60):
        T = [[S[i][j] + (jitter if i == j else 0.0) for j in range(n)] for i in range(n)]
        if cholesky(T) is not None:
            return T
        jitter *= 10.0
    return [[scale if i == j else 0.0 for j in range(n)] for i in range(n)]
