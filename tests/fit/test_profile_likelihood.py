"""Profile-likelihood intervals (``rheosim.fit.profile_likelihood``) on closed forms.

None of the data come from rheosim's models: linear residuals (the misfit exactly quadratic),
an exponential decay whose profile a grid gives exactly (its amplitude is linear), and the
ramp-hold force of two Maxwell branches written out below (Eqs. 31-32) for the route-level
checks of the analytic force fit.
"""

import numpy as np
import pytest

from rheosim.fe.protocol import push_hold_release
from rheosim.fit import force as F
from rheosim.fit import profile_likelihood as pl
from rheosim.fit import stats
from rheosim.fit.options import FitOptions


def _quadratic(seed=0, n=200, p=3):
    """Residuals r = A x − b (misfit exactly quadratic in x = log θ) and their optimum."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, p)) * np.array([1.0, 0.3, 0.1])[:p]
    b = rng.normal(size=n) * 4.0
    x_hat = np.linalg.lstsq(A, b, rcond=None)[0]
    return A, b, x_hat


def _wald(A, r, weights, dof):
    """Delta-method SE of weights · x for linear residuals: √(wᵀ s²(AᵀA)⁻¹ w)."""
    cov = stats.covariance_log(A, float(r @ r))
    return np.array([float(np.sqrt(w @ cov @ w)) for w in weights])


def test_an_exactly_quadratic_misfit_gives_the_wald_interval():
    """S(x) = ‖A x − b‖²: the profile of any linear combination w·x is exactly quadratic, so
    its ends are w·x̂ ± q·SE. Checked for single coordinates and for log c = log E + log τ
    (the contact route's change of coordinates: x_0 eliminated while x_0 + x_1 is held).
    Tolerance 2e-3 of the half-width: the refits stop at 1e-3 noise units² and the end is
    interpolated on √ΔS, which is exactly linear here."""
    A, b, x_hat = _quadratic()
    n, p = A.shape
    dof = n - p
    q = stats.t_quantile(dof)
    misfit = pl.Misfit(lambda x: A @ x - b, np.full(p, -50.0), np.full(p, 50.0),
                       lambda k, s: ("", ""), jacobian=lambda x: A)
    coords = [pl.Coordinate("a", np.eye(p)[0], 0), pl.Coordinate("b", np.eye(p)[1], 1),
              pl.Coordinate("a+b", np.eye(p)[0] + np.eye(p)[1], 0),
              pl.Coordinate("c", np.eye(p)[2], 2)]
    W = np.array([c.weights for c in coords])
    se = _wald(A, A @ x_hat - b, W, dof)
    assert np.all(se > pl.PROFILE_LOG_SE)                  # all of them profiled
    values = np.exp(W @ x_hat)
    low, high = stats.log_interval(values, se * values, q)
    out = pl.profiled_intervals(misfit, x_hat, A, coords,
                                pl.Wald(values, se * values, low, high, dof, q))
    assert out.better is None and out.notes == () and len(out.profiled) == 4
    half = q * se
    np.testing.assert_allclose(np.log(out.low), W @ x_hat - half, atol=2e-3 * half.min())
    np.testing.assert_allclose(np.log(out.high), W @ x_hat + half, atol=2e-3 * half.min())
    # forward differences (no analytic Jacobian) give the same ends
    fd = pl.profiled_intervals(pl.Misfit(misfit.residual, misfit.lo, misfit.hi, misfit.limit),
                               x_hat, A, coords, pl.Wald(values, se * values, low, high, dof, q))
    np.testing.assert_allclose(np.log(fd.low), np.log(out.low), atol=2e-3 * half.min())
    np.testing.assert_allclose(np.log(fd.high), np.log(out.high), atol=2e-3 * half.min())


def _decay(t, y, grid):
    """The exact profile of log τ of y ≈ A e^{−t/τ} on a grid (A solved linearly at each τ)
    and the optimum, polished by least squares from the grid's best point."""
    from scipy.optimize import least_squares

    phi = np.exp(-t[:, None] / np.exp(grid))
    a = (phi * y[:, None]).sum(axis=0) / (phi * phi).sum(axis=0)
    cost = ((a * phi - y[:, None]) ** 2).sum(axis=0)
    k = int(np.argmin(cost))

    def residual(x):
        return np.exp(x[0]) * np.exp(-t / np.exp(x[1])) - y

    x_hat = least_squares(residual, [np.log(a[k]), grid[k]], xtol=1e-14, ftol=1e-14).x
    return cost, residual, x_hat


def test_a_skewed_misfit_matches_the_brute_force_profile():
    """y = 2 e^{−t/1.5} + 30 % noise on t ∈ (0, 1]: τ is weakly determined (SE of log τ
    0.12) and its misfit skewed in log τ. The profile interval of τ agrees with the exact
    profile of a grid (log τ step 1e-3, A linear at each τ) to 2 % of each half-width (the
    end is interpolated on √ΔS within a bracket refined to END_TOL; the grid's own step is
    0.5 % of it); the Wald ends, symmetric in log τ, are off by ~10 %. A (SE of log A 0.04,
    below PROFILE_LOG_SE) keeps its Wald interval, within 4 % of the exact one (3 % here;
    the grids' steps 0.7 %): the evidence for the threshold (at SE 0.07 the Wald ends of τ
    are off by 6 %, at 0.12 by 10 %)."""
    t = np.linspace(0.01, 1.0, 100)
    y = 2.0 * np.exp(-t / 1.5) + 0.3 * np.random.default_rng(3).standard_normal(t.size)
    grid = np.linspace(-3.0, 6.0, 9001)
    cost, residual, x_hat = _decay(t, y, grid)
    r_hat = residual(x_hat)
    J = np.column_stack([(residual(x_hat + h) - r_hat) / 1e-7 for h in 1e-7 * np.eye(2)])
    dof = t.size - 2
    q = stats.t_quantile(dof)
    thr = float(r_hat @ r_hat) * (1.0 + q * q / dof)
    inside = grid[cost <= thr]
    exact = (x_hat[1] - inside.min(), inside.max() - x_hat[1])   # the exact half-widths
    misfit = pl.Misfit(residual, np.array([-20.0, -3.0]), np.array([20.0, 6.0]),
                       lambda k, s: ("", ""))
    coords = [pl.Coordinate("A", np.eye(2)[0], 0), pl.Coordinate("tau", np.eye(2)[1], 1)]
    se = np.sqrt(np.diag(stats.covariance_log(J, float(r_hat @ r_hat))))
    values = np.exp(x_hat)
    low, high = stats.log_interval(values, se * values, q)
    out = pl.profiled_intervals(misfit, x_hat, J, coords,
                                pl.Wald(values, se * values, low, high, dof, q))
    assert out.profiled == ("tau",) and out.better is None
    got = (x_hat[1] - np.log(out.low[1]), np.log(out.high[1]) - x_hat[1])
    np.testing.assert_allclose(got, exact, rtol=0.02)
    wald = q * se[1]
    assert max(abs(wald - exact[0]) / exact[0], abs(wald - exact[1]) / exact[1]) > 0.05
    assert out.low[0] == low[0] and out.high[0] == high[0]
    la = np.linspace(x_hat[0] - 0.3, x_hat[0] + 0.3, 1201)
    phi = np.exp(-t[:, None] / np.exp(grid[::5]))
    a_ok = la[[float(np.min(((np.exp(v) * phi - y[:, None]) ** 2).sum(axis=0))) <= thr
               for v in la]]
    np.testing.assert_allclose(np.log([low[0], high[0]]), [a_ok.min(), a_ok.max()],
                               atol=0.04 * q * se[0])


def test_a_bound_the_misfit_never_reaches_opens_the_interval_with_a_note():
    """The decay with τ = 30 s on a 1 s record and 10 % noise: τ → ∞ (a constant) fits as
    well, so log τ reaches the top of its box (e^6 s) with ΔS < q² s²: τ's interval is open
    above and the note says which constant, which bound, and by how much the misfit rose."""
    t = np.linspace(0.01, 1.0, 100)
    y = 2.0 * np.exp(-t / 30.0) + 0.2 * np.random.default_rng(1).standard_normal(t.size)
    lo, hi = np.array([-20.0, -3.0]), np.array([20.0, 6.0])

    def residual(x):
        return np.exp(x[0]) * np.exp(-t / np.exp(x[1])) - y

    from scipy.optimize import least_squares
    x_hat = least_squares(residual, [np.log(2.0), 1.0], bounds=(lo, hi)).x
    assert x_hat[1] < hi[1] - 0.5                           # an interior optimum
    r_hat = residual(x_hat)
    J = np.column_stack([(residual(x_hat + h) - r_hat) / 1e-7 for h in 1e-7 * np.eye(2)])
    dof = t.size - 2
    q = stats.t_quantile(dof)
    misfit = pl.Misfit(residual, lo, hi,
                       lambda k, s: ("with τ at the top of its box", "a constant fits as well"))
    se = np.sqrt(np.diag(stats.covariance_log(J, float(r_hat @ r_hat))))
    values = np.exp(x_hat)
    low, high = stats.log_interval(values, se * values, q)
    out = pl.profiled_intervals(misfit, x_hat, J, [pl.Coordinate("tau", np.eye(2)[1], 1)],
                                pl.Wald(values[1:], se[1:] * values[1:], low[1:], high[1:],
                                        dof, q))
    assert out.high[0] == np.inf and 0.0 < out.low[0] < values[1]
    assert len(out.notes) == 1 and out.notes[0].startswith("tau is bounded only from below")
    assert "with τ at the top of its box" in out.notes[0] and "open above" in out.notes[0]


def test_a_start_off_the_minimum_is_returned_as_a_better_point():
    """x̂ moved 3 SE along a coordinate: the profile of another meets a lower misfit on its
    path and hands that point back (the caller restarts its fit there)."""
    A, b, x_opt = _quadratic(seed=2)
    n, p = A.shape
    dof = n - p
    q = stats.t_quantile(dof)
    se = _wald(A, A @ x_opt - b, np.eye(p), dof)
    x_off = x_opt + 3.0 * se[1] * np.eye(p)[1]
    misfit = pl.Misfit(lambda x: A @ x - b, np.full(p, -50.0), np.full(p, 50.0),
                       lambda k, s: ("", ""), jacobian=lambda x: A)
    values = np.exp(x_off)
    low, high = stats.log_interval(values, se * values, q)
    out = pl.profiled_intervals(misfit, x_off, A, [pl.Coordinate("a", np.eye(p)[0], 0)],
                                pl.Wald(values[:1], (se * values)[:1], low[:1], high[:1], dof,
                                        q))
    assert out.better is not None
    cost = lambda x: float(np.sum((A @ x - b) ** 2))  # noqa: E731
    assert cost(out.better) < cost(x_off) - pl.BETTER * cost(x_opt) / dof


def test_widening_by_a_fixed_input_keeps_the_wald_rule_and_open_sides():
    """stats.widened: for a Wald interval exactly exp(log θ ± q·√((SE/θ)² + u²)); an open
    side stays open; an asymmetric (profile) side keeps its own half-width in quadrature."""
    v, se, q, u = np.array([2.0, 3.0, 5.0]), np.array([0.2, 0.6, 1.0]), 2.0, 0.05
    low, high = stats.log_interval(v, se, q)
    low[2], high[1] = 0.0, np.inf
    lo, hi = stats.widened(v, low, high, q, u)
    total = q * np.hypot(se / v, u)
    np.testing.assert_allclose(lo[:2], v[:2] * np.exp(-total[:2]), rtol=1e-12)
    np.testing.assert_allclose(hi[[0, 2]], (v * np.exp(total))[[0, 2]], rtol=1e-12)
    assert lo[2] == 0.0 and hi[1] == np.inf


# ------------------------------------------------------------ the analytic force route
G, V, TP, TH = 0.06, 1e-3, 5.0, 10.0


def _ramp_hold(t, E, tau):
    """F = g V Σ c_i φ_i, φ_i = 1 − e^{−t/τ_i} while pushing, (1 − e^{−t_p/τ_i}) e^{−(t−t_p)/τ_i}
    after (Eqs. 31-32, written out)."""
    f = np.zeros_like(t)
    for e, ta in zip(E, tau, strict=True):
        phi = np.where(t <= TP, -np.expm1(-t / ta), -np.expm1(-TP / ta) * np.exp(-(t - TP) / ta))
        f += e * ta * phi
    return G * V * f


def test_a_layer_faster_than_the_test_is_open_above_or_covered():
    """The fast layer of the audit's M3 (τ2 = c2/E2 = 0.05 s in a 5 s push, 10 s hold)
    sampled at 200 Hz (5 ms) with 5 % noise: the layer acts almost as a dashpot, c2 is
    measured and E2 is not bounded above. Over 8 noise draws, E2's interval contains the
    true 40 kPa or is open above with the note naming τ2 at the bottom of the search (a
    dashpot); at least 6 of 8 contain it (95 % intervals: P(≤ 5 of 8) ≈ 0.6 %). The Wald
    interval, symmetric in log E2, was closed above in every draw."""
    E, tau = (2e4, 4e4), (5.0, 0.05)
    t = np.arange(1, int((TP + TH) * 200) + 1) / 200.0
    f0 = _ramp_hold(t, E, tau)
    protocol = push_hold_release(V, TP, TH, 1.0, 1.0, 0.5)
    covered, opened = 0, 0
    for seed in range(8):
        y = f0 + 0.05 * f0.max() * np.random.default_rng(seed).standard_normal(t.size)
        fit = F.fit_force(t, y, G, protocol, FitOptions(n_layers=2))
        assert "E2" in fit.profiled
        lo, hi = fit.ci95_low[1], fit.ci95_high[1]
        covered += bool(lo <= E[1] <= hi)
        if hi == np.inf:
            opened += 1
            note = [n for n in fit.bound_notes if n.startswith("E2 is bounded only from below")]
            assert note and "τ2 = c2/E2 at the bottom of the relaxation-time search" in note[0]
            assert "dashpot" in note[0]
    assert covered >= 6 and opened >= 3, (covered, opened)


def test_the_slow_layer_profile_opens_c1_above():
    """A layer 100 × slower than the record (τ1 = 1500 s, 15 s record, 5 % noise at 10 Hz):
    c1's interval is open above with the note of the former special case ('c1 is bounded
    only from below', τ1 at the top of the search), E1 is measured (a two-sided interval
    containing the truth) — in each of 3 draws."""
    E, tau = (3e4, 7e4), (1500.0, 2.0)
    t = np.arange(1, 151) * 0.1
    f0 = _ramp_hold(t, E, tau)
    protocol = push_hold_release(V, TP, 10.0, 1.0, 1.0, 0.5)
    for seed in range(3):
        y = f0 + 0.05 * f0.max() * np.random.default_rng(seed).standard_normal(t.size)
        fit = F.fit_force(t, y, G, protocol, FitOptions(n_layers=2))
        assert fit.ci95_high[2] == np.inf and fit.ci95_low[2] <= E[0] * tau[0]
        note = [n for n in fit.bound_notes if n.startswith("c1 is bounded only from below")]
        assert note and "τ1 = c1/E1 at the top of the relaxation-time search" in note[0]
        assert 0 < fit.ci95_low[0] <= E[0] <= fit.ci95_high[0] < np.inf


def test_a_true_spring_opens_c1_above_inside_or_at_the_top_of_the_search():
    """A spring E_s = 10 kPa (τ = ∞: its force g E_s d(t)) beside a Maxwell layer, fitted with
    two layers at 1 % noise: the slow layer's τ1 ends inside the search (draws 0, 2: c1's
    profile reaches the top, where the box holds the misfit up) or at its top (draws 1, 3:
    the fit's optimum itself leans on the bound, so c1 is open above by that alone; E1 is
    profiled within the box). Either way c1 is open above with the note, and E1 has a
    two-sided interval containing E_s."""
    t = np.arange(1, 301) * 0.05
    E_s = 1e4
    f0 = _ramp_hold(t, (4e4,), (2.0,)) + G * E_s * V * np.minimum(t, TP)
    protocol = push_hold_release(V, TP, TH, 1.0, 1.0, 0.5)
    at_top = []
    for seed in range(4):
        y = f0 + 0.01 * f0.max() * np.random.default_rng(seed).standard_normal(t.size)
        fit = F.fit_force(t, y, G, protocol, FitOptions(n_layers=2))
        at_top.append(fit.values[2] / fit.values[0] > 0.999 * 1e3 * t.max())
        assert fit.ci95_high[2] == np.inf
        assert any(n.startswith("c1 is bounded only from below: with τ1 = c1/E1 at the top")
                   for n in fit.bound_notes)
        assert 0 < fit.ci95_low[0] <= E_s <= fit.ci95_high[0] < np.inf
    assert any(at_top) and not all(at_top)


@pytest.mark.parametrize("route", ["analytic"])
def test_tight_constants_keep_the_delta_method_interval(route):
    """Well-determined constants (SE of log θ ≤ PROFILE_LOG_SE) are not profiled: their
    interval is exp(log θ ± q·SE/θ) to rounding, and nothing is profiled at 0.5 % noise."""
    E, tau = (2e4, 4e4), (5.0, 0.5)
    t = np.arange(1, 301) * 0.05
    f0 = _ramp_hold(t, E, tau)
    y = f0 + 0.005 * f0.max() * np.random.default_rng(0).standard_normal(t.size)
    fit = F.fit_force(t, y, G, push_hold_release(V, TP, TH, 1.0, 1.0, 0.5),
                      FitOptions(n_layers=2))
    assert fit.profiled == () and fit.bound_notes == ()
    q = stats.t_quantile(fit.n_samples - fit.n_free)
    low, high = stats.log_interval(fit.values, fit.standard_errors, q)
    np.testing.assert_allclose(fit.ci95_low, low, rtol=1e-12)
    np.testing.assert_allclose(fit.ci95_high, high, rtol=1e-12)
