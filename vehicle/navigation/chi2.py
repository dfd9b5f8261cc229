"""Chi-square quantiles of 1 and 2 degrees of freedom in closed form, for the navigation's
innovation gates (a GPS fix: 2 dof; a range: 1 dof), without scipy.stats (whose import costs
about 0.9 s CPU and 70 MB, more than a whole short mission).

* 2 dof: the chi-square distribution is the exponential of mean 2, so
  ``P(X <= x) = 1 - exp(-x / 2)`` and the quantile is ``-2 ln(1 - p)``;
* 1 dof: ``X = Z^2`` with ``Z`` standard normal, so the quantile is
  ``(Phi^-1((1 + p) / 2))^2`` (``statistics.NormalDist.inv_cdf``, Wichura's AS 241, good to
  about 1e-16 relative).

Both agree with ``scipy.stats.chi2.ppf`` to about 1e-11 relative over p in [0.5, 0.999999]
(tests/unit/test_nav_chi2.py).
"""

from __future__ import annotations

import math
from statistics import NormalDist

_NORMAL = NormalDist()


def chi2_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile (0 < p < 1) of the chi-square distribution with ``dof`` (1 or 2)
    degrees of freedom."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"a probability in (0, 1) is needed, got {p}")
    if dof == 2:
        return -2.0 * math.log1p(-p)
    if dof == 1:
        z = _NORMAL.inv_cdf(0.5 + 0.5 * p)
        return z * z
    raise ValueError(f"1 or 2 degrees of freedom, got {dof}")
