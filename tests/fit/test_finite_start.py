"""The finite fit's start from a small-strain fit (rheosim.fit.finite_fit.separated_layers):
layers the small-strain fit collapsed are made distinct, live ones are left alone."""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fit.finite_fit import START_TAU_SPACING, separated_layers
from rheosim.physics.models import ParallelModel


def taus(model: ParallelModel) -> np.ndarray:
    return np.asarray(model.c) / np.asarray(model.E)


def test_distinct_live_layers_are_kept() -> None:
    m = ParallelModel(E=(3.0e4, 6.0e4), c=(6.0e5, 3.0e4), spring=1e3)
    assert separated_layers(m) is m


@pytest.mark.parametrize("E, c", [
    ((1e-6, 7.466e4), (8.995e-3, 1.265e5)),      # a layer on the modulus floor (τ at 9 ks)
    ((3.543e4, 3.923e4), (6.003e4, 6.648e4)),    # two layers with one τ (1.69 s)
])
def test_collapsed_layers_are_spread_about_the_dominant_time(E, c) -> None:
    """The cases the small-strain 1D-contact fit returned for a finite-strain TPA (τ = 2 s and
    0.3 s): the same ΣE, equal shares, τ a decade apart about the fit's dominant 1.69 s."""
    m = ParallelModel(E=E, c=c, dashpot=5.0, spring=2e3)
    s = separated_layers(m)
    assert sum(s.E) == pytest.approx(sum(E), rel=1e-12)
    assert s.E[0] == pytest.approx(s.E[1], rel=1e-12)
    t = taus(s)
    assert t[1] / t[0] == pytest.approx(START_TAU_SPACING, rel=1e-12)
    dominant = c[1] / E[1]                              # the live layer's (both: ~1.69 s)
    assert np.sqrt(t[0] * t[1]) == pytest.approx(dominant, rel=0.07)
    assert (s.dashpot, s.spring) == (5.0, 2e3)


def test_the_spread_stays_within_the_search() -> None:
    m = ParallelModel(E=(1e4, 1e4, 1e4), c=(1e4, 1.2e4, 1.1e4))   # three layers at τ ≈ 1 s
    t = taus(separated_layers(m, (0.5, 20.0)))
    assert t.min() >= 0.5 and t.max() <= 20.0 * (1 + 1e-12)
    assert np.all(np.diff(np.sort(t)) > 0)
