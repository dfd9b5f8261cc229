"""The predicted posterior information over a plan and its adjoint (math.md 5.1, the
better-posed variant of paper eqs. 10-11), for ``vehicle.control.rhc_problem``.

    I[0] = P^-1,   I[j] = (I[j-1]^-1 + q_j 1)^-1 + S[j]   (j = 1..M),
    V = sum_j c_j ln det I[j]^-1

with S[j] the team's bearing information at step j (m^-2, NED) and q_j the source's
random-walk variance over the step (m^2, isotropic). For Q = q 1 the prediction has the
closed form ``(I^-1 + q)^-1 = (I + q det I 1) / (1 + q tr I + q^2 det I)``, and its
Jacobian is ``K = (I^-1 + q)^-1 I^-1 = 1 - q (I^-1 + q)^-1`` (symmetric). The adjoint
``Lambda[M] = -c_M I[M]^-1``, ``Lambda[j] = -c_j I[j]^-1 + K_{j+1} Lambda[j+1] K_{j+1}``
is dV/dS[j] (so dV/dtheta = tr(Lambda[j] dS[j]/dtheta)). Only the two 2x2 recursions are
sequential (scalar Python, the fastest way for 2x2 at H ~ 30); everything else is numpy
over the steps. Symmetric 2x2 matrices are (11, 12, 22) triples throughout.
"""

from __future__ import annotations

import math

import numpy as np

Arr = np.ndarray


def predicted(P0: Arr, S11: Arr, S12: Arr, S22: Arr, q: Arr, c: Arr) -> tuple[float, Arr, Arr, Arr]:
    """``V`` and the adjoint (Lambda11, Lambda12, Lambda22), each (M + 1,) with index 0 unused
    (zero), from the prior covariance P0 (2, 2), the information S and noise q per step
    (M + 1,; index 0 unused) and the weights c (M + 1,)."""
    M = len(S11) - 1
    d0 = float(P0[0, 0] * P0[1, 1] - P0[0, 1] ** 2)
    i11, i12, i22 = float(P0[1, 1]) / d0, -float(P0[0, 1]) / d0, float(P0[0, 0]) / d0
    s11, s12, s22, qs = S11.tolist(), S12.tolist(), S22.tolist(), q.tolist()
    I11, I12, I22 = [0.0] * (M + 1), [0.0] * (M + 1), [0.0] * (M + 1)
    K11, K12, K22 = [1.0] * (M + 2), [0.0] * (M + 2), [1.0] * (M + 2)  # K[j]: the prediction into step j
    for j in range(1, M + 1):
        qj = qs[j]
        qd = qj * (i11 * i22 - i12 * i12)
        g = 1.0 / (1.0 + qj * (i11 + i22) + qj * qd)
        k11, k12, k22 = (i11 + qd) * g, i12 * g, (i22 + qd) * g
        K11[j], K12[j], K22[j] = 1.0 - qj * k11, -qj * k12, 1.0 - qj * k22
        i11, i12, i22 = k11 + s11[j], k12 + s12[j], k22 + s22[j]
        I11[j], I12[j], I22[j] = i11, i12, i22
    a11, a12, a22 = np.array(I11), np.array(I12), np.array(I22)
    det = a11 * a22 - a12 * a12
    det[0] = 1.0
    V = -float(np.sum(c[1:] * np.log(det[1:])))
    f = c / det
    o11, o12, o22 = (-f * a22).tolist(), (f * a12).tolist(), (-f * a11).tolist()  # -c_j I[j]^-1
    L11, L12, L22 = [0.0] * (M + 1), [0.0] * (M + 1), [0.0] * (M + 1)
    l11 = l12 = l22 = 0.0
    for j in range(M, 0, -1):
        k11, k12, k22 = K11[j + 1], K12[j + 1], K22[j + 1]
        m11, m12, m21, m22 = l11 * k11 + l12 * k12, l11 * k12 + l12 * k22, l12 * k11 + l22 * k12, l12 * k12 + l22 * k22
        l11 = o11[j] + k11 * m11 + k12 * m21
        l12 = o12[j] + k11 * m12 + k12 * m22
        l22 = o22[j] + k12 * m12 + k22 * m22
        L11[j], L12[j], L22[j] = l11, l12, l22
    if not math.isfinite(V):
        V = math.inf
    return V, np.array(L11), np.array(L12), np.array(L22)
