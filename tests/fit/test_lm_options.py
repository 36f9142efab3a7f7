"""Levenberg-Marquardt options for misfits with curved valleys and bounds
(rheosim.fit.force_model): LM on residuals with known minima (Rosenbrock's valley; a bounded
linear least-squares problem solved by scipy).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

from rheosim.fit.force_model import LMSettings, levenberg_marquardt


def test_lm_active_set_reaches_the_minimum_on_a_bound():
    """A quadratic whose unconstrained intercept (−0.5) lies below its bound 0: a step clipped
    at the bound is not the constrained step, and plain LM with clipping ends at 100 iterations
    1.06 from the minimum; holding the coordinate at its bound (active set) reaches scipy's
    bounded linear least squares to 1e-8 in a few iterations, stationary on the box."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 200)
    A = np.column_stack([np.ones_like(t), t, t * t])
    b = A @ np.array([-0.5, 1.0, 2.0]) + rng.normal(0.0, 0.01, t.size)
    lo, hi = np.array([0.0, -10.0, -10.0]), np.full(3, 10.0)
    ref = lsq_linear(A, b, bounds=(lo, hi), tol=1e-14).x

    def fun(x):
        return A @ x - b, A

    x0 = np.array([1.0, 0.0, 0.0])
    plain = levenberg_marquardt(fun, x0, lo, hi, LMSettings(1e-12, 100, gtol=1e-10))
    held = levenberg_marquardt(fun, x0, lo, hi,
                               LMSettings(1e-12, 100, gtol=1e-10, active_set=True))
    assert np.max(np.abs(plain.x - ref)) > 0.1
    assert np.max(np.abs(held.x - ref)) < 1e-8 and held.n_iter < 10
    assert held.gradient < 1e-8


def test_lm_geodesic_acceleration_follows_a_curved_valley():
    """Rosenbrock's valley x2 = x1² (residuals 100(x2 − x1²), 1 − x1; minimum (1, 1)) from
    (−1.2, 1): plain LM needs 136 iterations, with the geodesic acceleration (α = 0.75) and
    the damping × 2 / ÷ 10 of the contact fit 24. Tolerance 1e-8 on x (both reach it)."""
    def fun(x):
        return (np.array([100.0 * (x[1] - x[0] ** 2), 1.0 - x[0]]),
                np.array([[-200.0 * x[0], 100.0], [-1.0, 0.0]]))

    lo, hi, x0 = np.full(2, -10.0), np.full(2, 10.0), np.array([-1.2, 1.0])
    plain = levenberg_marquardt(fun, x0, lo, hi, LMSettings(1e-30, 1000, gtol=1e-12, mu0=1e-3))
    geo = levenberg_marquardt(fun, x0, lo, hi,
                              LMSettings(1e-30, 1000, gtol=1e-12, mu0=1e-3, geodesic=0.75,
                                         mu_up=2.0, mu_down=10.0))
    for res in (plain, geo):
        np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-8)
    assert plain.n_iter > 100 and geo.n_iter < 40
