"""The navigation's closed-form chi-square quantiles (vehicle/navigation/chi2.py) against
scipy.stats.chi2.ppf, and their refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from vehicle.navigation.chi2 import chi2_quantile


@pytest.mark.parametrize("dof", [1, 2])
def test_quantiles_match_scipy(dof: int) -> None:
    ps = np.concatenate([np.linspace(0.5, 0.999999, 2001), [0.9, 0.95, 0.99, 0.997, 0.999, 0.9999]])
    ours = np.array([chi2_quantile(float(p), dof) for p in ps])
    np.testing.assert_allclose(ours, chi2.ppf(ps, dof), rtol=1e-10, atol=0.0)


def test_known_values() -> None:
    assert chi2_quantile(0.95, 1) == pytest.approx(3.841458820694124, rel=1e-12)
    assert chi2_quantile(0.999, 2) == pytest.approx(13.815510557964274, rel=1e-12)


@pytest.mark.parametrize(("p", "dof"), [(0.0, 1), (1.0, 2), (-0.1, 1), (float("nan"), 2), (0.9, 3)])
def test_refuses_what_it_cannot_answer(p: float, dof: int) -> None:
    with pytest.raises(ValueError):
        chi2_quantile(p, dof)
