"""What the filter allows for that a single bearing does not say (pure functions on lists).

* ``correlation_scale``: bearing errors correlated in time (AR(1), correlation time tau):
  ``N`` bearings ``dt`` apart carry about ``N (1 - a)/(1 + a)`` white bearings' information,
  ``a = exp(-dt / tau)``, so each one's variance is inflated by ``(1 + a)/(1 - a)`` in the
  update (``gekf.update(noise_scale=...)``): 6.05 at 1 Hz and tau = 3 s.
* ``add_position_variance``: the own navigation drifts between fixes; the estimate is relative
  to the own position, so in the vehicle's frame the source wanders as much: the growth of
  the navigation variance is added to the source's position variance.
* ``widen`` and the hold (``MirrorTracker._hold``): a position estimate as a constant-velocity state (velocity 0,
  ``v_std``, uncorrelated), and the CV start-up rule: while the position std (sqrt of the
  trace) exceeds ``release_std_m`` the velocity is held at 0, else the filter explains the
  bearing rate of an unresolved range by a velocity (1.5 m/s within a minute was measured
  in claytor-lake at 0.3 m/s) and runs off. Meanwhile the CV predict acts as a random walk
  of ``q = T v_std^2`` (the hold's std, small: with the release's prior, 0.25 m/s, the walk
  kept the position std above the release threshold in a world with correlated bearings,
  and the filter never left the hold).
"""

from __future__ import annotations

import math

Vec = list[float]
Mat = list[list[float]]


def correlation_scale(dt_s: float, tau_s: float) -> float:
    """``(1 + a)/(1 - a)``, ``a = exp(-dt/tau)`` (at most 0.99); 1 when tau = 0 (white)."""
    if tau_s <= 0.0:
        return 1.0
    a = min(0.99, math.exp(-max(0.0, dt_s) / tau_s))
    return (1.0 + a) / (1.0 - a)


def add_position_variance(P: Mat, add_m2: float) -> Mat:
    """P with ``add_m2`` more on each position axis (a new matrix)."""
    out = [list(row) for row in P]
    out[0][0] += add_m2
    out[1][1] += add_m2
    return out


def widen(x: Vec, P: Mat, dim: int, v_std_mps: float) -> tuple[Vec, Mat]:
    """The position part of (x, P) as a ``dim``-state: velocity 0 with ``v_std``, uncorrelated."""
    if len(x) >= dim:
        return x, P
    v2 = v_std_mps**2
    out = [list(row[:2]) + [0.0] * (dim - 2) for row in P[:2]]
    out += [[0.0] * i + [v2] + [0.0] * (dim - i - 1) for i in range(2, dim)]
    return list(x[:2]) + [0.0] * (dim - 2), out
