"""The finite-strain fit's LM with direct-differentiation Jacobians (rheosim.fit.finite_fit),
on a forward model with closed-form observables and derivatives (no FE): what the fit adds to
the forward model — the variables (log θ, logit w), the Jacobian chain dθ/dx, the scaling by
the noise, the standard errors and intervals — is checked against independent computations.

Forward model: a push at constant speed V to t_p, then a hold (the closed form of a parallel
model's 1D stress under a ramp-hold, Eqs. 20-21: each layer σ_i = c_i V (e^{−s/τ_i} − e^{−t/τ_i}),
s = max(t − t_p, 0); the spring E_s V min(t, t_p)), times a stiffening factor 1 + w·k·d(t) that
grows with the push depth d; its derivatives are written out by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.fit.fe_loop import LoopOptions, Observations
from rheosim.fit.finite_fit import (
    STOP_SE,
    FiniteLayout,
    estimates_in_x,
    fit_finite,
    information_criteria,
    with_stiffening_start,
)
from rheosim.physics.finite_strain import FiniteLaw, Stiffening
from rheosim.physics.models import ParallelModel

G, V, K, TP = 0.05, 1e-3, 40.0, 2.0  # m, m/s, 1/m (stiffening per metre of depth), s
T = np.linspace(0.02, 10.0, 250)


def closed_form(law) -> tuple[np.ndarray, np.ndarray]:
    """Observables and their derivatives in the law's parameter order (by hand)."""
    m, w = law.model, law.stiffening.w
    a, s = np.minimum(T, TP), np.maximum(T - TP, 0.0)
    stiff = 1.0 + w * K * V * a
    base = np.zeros_like(T)
    cols = []
    for E, c in zip(m.E, m.c, strict=True):
        es, et = np.exp(-s * E / c), np.exp(-T * E / c)
        base += G * c * V * (es - et)
        dE = G * V * (T * et - s * es)
        dc = G * V * (es - et) + G * V * E / c * (s * es - T * et)
        cols += [dE * stiff, dc * stiff]
    if m.spring > 0:
        base += G * m.spring * V * a
        cols.append(G * V * a * stiff)
    if law.stiffening.law == "mooney-rivlin":
        cols.append(base * K * V * a)
    return base * stiff, np.column_stack(cols)


TRUTH = FiniteLaw(ParallelModel(E=(2.0e4, 6.0e4), c=(1.0e5, 3.0e4), spring=5.0e3), 0.35,
                  Stiffening("mooney-rivlin", 0.3))


def test_closed_form_derivatives_are_right() -> None:
    """The test's own forward model: its hand derivatives against central differences."""
    layout = FiniteLayout.of(TRUTH)
    x = layout.vector(TRUTH)
    _, J = closed_form(TRUTH)
    for j in range(x.size):
        h = 1e-6
        up, dn = (closed_form(layout.law(x + s * h * (np.arange(x.size) == j), TRUTH))[0]
                  for s in (1, -1))
        fd = (up - dn) / (2 * h) / layout.dtheta_dx(x)[j]
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-6, atol=1e-12 * np.abs(J).max())


def test_layout_round_trip_and_names() -> None:
    layout = FiniteLayout.of(TRUTH)
    assert layout.names == ("E1", "c1", "E2", "c2", "E_s", "w")
    x = layout.vector(TRUTH)
    np.testing.assert_allclose(layout.theta(x), layout.values(TRUTH), rtol=1e-14)
    back = layout.law(x, TRUTH)
    np.testing.assert_allclose(layout.values(back), layout.values(TRUTH), rtol=1e-13)


@pytest.mark.parametrize("seed", [0, 1])
def test_recovers_the_constants_from_far_starts_within_their_intervals(seed: int) -> None:
    """Noisy data (0.5 % of the peak), a start 3-5× off in every modulus and viscosity and at
    w = 0.2: the fit recovers every constant within 3 SE, and the SEs agree with the
    spread of the estimates over noise draws (checked on the SE formula below)."""
    rng = np.random.default_rng(seed)
    f, _ = closed_form(TRUTH)
    sigma = 0.005 * f.max()
    data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
    far = FiniteLaw(ParallelModel(E=(6.0e4, 1.5e4), c=(4.0e5, 8.0e3), spring=1.5e4), 0.35)
    fit = fit_finite(closed_form, data, with_stiffening_start(far), LoopOptions(max_iter=200))
    loop = fit.loop
    truth = FiniteLayout.of(TRUTH).values(TRUTH)
    order = np.argsort(fit.law.model.c)[::-1]  # layers are interchangeable: match by c
    got = FiniteLayout.of(fit.law).values(fit.law)
    assert loop.converged, loop.stop_reason
    tau = np.asarray(fit.law.model.c) / np.asarray(fit.law.model.E)
    assert np.all(np.diff(tau) < 0)  # layer 1 the slowest, as the small-strain fits write them
    n = fit.law.model.n
    perm = np.concatenate([np.ravel([[2 * i, 2 * i + 1] for i in order]),
                           np.arange(2 * n, truth.size)])
    z = (got[perm] - truth) / loop.standard_errors[perm]
    assert np.all(np.abs(z) < 3.0), dict(zip(loop.parameter_names, z, strict=True))
    assert loop.rmse[0] == pytest.approx(sigma, rel=0.15)
    assert all(lo <= v <= hi for lo, v, hi in
               zip(loop.ci95_low, loop.values, loop.ci95_high, strict=True))
    assert 0.0 < loop.ci95_low[-1] < loop.ci95_high[-1] < 1.0  # w's interval within (0, 1)
    assert fit.to_dict()["sensitivities"] == "direct differentiation"


def test_standard_errors_match_the_spread_over_noise() -> None:
    """Monte Carlo: over 40 noise draws from the truth's start, the SD of each estimate is the
    reported SE within the sampling error of an SD from 40 draws (±35 % at 3σ)."""
    f, _ = closed_form(TRUTH)
    sigma = 0.005 * f.max()
    est, ses = [], []
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
        loop = fit_finite(closed_form, data, TRUTH, LoopOptions(max_iter=100)).loop
        est.append(loop.values)
        ses.append(loop.standard_errors)
    spread, se = np.std(est, axis=0, ddof=1), np.median(ses, axis=0)
    np.testing.assert_allclose(spread, se, rtol=0.35)


def test_estimates_in_x_is_the_delta_method() -> None:
    layout = FiniteLayout.of(TRUTH)
    x = layout.vector(TRUTH)
    cov_x = np.diag(np.full(x.size, 1e-4))
    theta, se, lo, hi, _ = estimates_in_x(layout, x, cov_x, 1000)
    d = layout.dtheta_dx(x)
    np.testing.assert_allclose(se, 1e-2 * d, rtol=1e-12)
    np.testing.assert_allclose(np.log(hi / theta)[:-1], np.log(theta / lo)[:-1], rtol=1e-10)
    w_lo, w_hi = lo[-1], hi[-1]
    assert np.log(w_hi / (1 - w_hi)) - x[-1] == pytest.approx(x[-1] - np.log(w_lo / (1 - w_lo)))


def test_information_criteria() -> None:
    ic = information_criteria(cost=150.0, n_samples=100, n_parameters=4)
    assert ic == {"aic": 158.0, "bic": pytest.approx(150.0 + 4 * np.log(100))}


def test_to_continuum_moves_a_coarse_fit_to_the_continuum_fit() -> None:
    """A coarse mesh's model = the continuum's + h·e(t) (a first-order mesh error, here a
    force that grows with the push: the mesh is too stiff in compression, which the weakly
    determined spring must absorb by a factor 2.6); its refinement has h/2. The fit on the
    coarse model is biased by many SE; moved by ``to_continuum`` (one run of the refined
    model, then LM on the defect-corrected data) it is the continuum model's fit of the same
    data to within 2·STOP_SE (the defect here does not change with θ, so the correction is exact
    but for LM's stopping), and the widened intervals hold it."""
    from rheosim.fit.finite_fit import to_continuum

    f, _ = closed_form(TRUTH)
    sigma = 0.005 * f.max()
    err = 0.08 * f.max() * np.minimum(T, TP) / TP  # the coarse mesh's error at h

    def on_mesh(h):
        def forward(law):
            g, dg = closed_form(law)
            return g + h * err, dg
        return forward

    data = Observations.build(T, f + np.random.default_rng(3).normal(0, sigma, T.size),
                              noise={0: sigma})
    coarse = fit_finite(on_mesh(1.0), data, TRUTH, LoopOptions(max_iter=100))
    continuum = fit_finite(on_mesh(0.0), data, TRUTH, LoopOptions(max_iter=100)).loop
    runs = []

    def given_mesh(law):
        runs.append(FiniteLayout.of(law).vector(law))
        return on_mesh(1.0)(law)

    moved, dx = to_continuum(given_mesh, data, coarse, on_mesh(0.5)(coarse.law)[0])
    got, se = moved.loop, continuum.standard_errors
    # the refit starts from the coarse fit's last run (its curve and Jacobian), not a new one
    start = FiniteLayout.of(coarse.law).vector(coarse.law)
    assert runs and not any(np.array_equal(x, start) for x in runs)
    assert np.max(np.abs(coarse.loop.values - continuum.values) / se) > 5.0  # the bias
    # both fits stop within STOP_SE of their minimum (measured: 0.022 SE at most)
    assert np.all(np.abs(got.values - continuum.values) < 2 * STOP_SE * se)
    np.testing.assert_allclose(got.standard_errors, se, rtol=1e-3)  # statistical, kept
    layout = FiniteLayout.of(coarse.law)
    np.testing.assert_allclose(layout.vector(moved.law) - layout.vector(coarse.law), dx)
    assert np.all((got.ci95_low < continuum.values) & (continuum.values < got.ci95_high))
    assert got.cost == coarse.loop.cost  # the given mesh's curve's statistics
    assert got.n_fe_runs > coarse.loop.n_fe_runs


def test_a_move_to_the_continuum_beyond_one_refinement_is_poor() -> None:
    """The status rule of the finite fit's mesh move: > 5 % of a modulus or > 0.1 of w, and
    > 2 SE, makes the fit poor (naming the constants); within either bound it does not. The
    figures are those of configs/tpa_large.yaml on 10 × 10 (ok) and of a 4 × 4 mesh (poor)."""
    from rheosim.commands.fit_force_finite import mesh_move_reasons

    names = ("E1", "c1", "E2", "c2", "w")
    values = np.array([2.944e4, 6.049e5, 6.091e4, 2.925e4, 0.412])
    se = np.array([118.0, 2527.0, 261.0, 112.0, 0.0138])
    tpa_large = np.array([942.0, 1332.0, -724.0, 1192.0, -0.072])
    assert mesh_move_reasons(names, tpa_large, values, se) == []
    coarse = np.array([-0.055 * 2.944e4, 1332.0, 0.087 * 6.091e4, 1192.0, 0.40])
    (reason,) = mesh_move_reasons(names, coarse, values, se)
    assert "E1, E2, w" in reason and "too coarse" in reason
    # a constant the data barely determine (SE of its own size) may move by 50 %
    assert mesh_move_reasons(names, np.array([0, 3e5, 0, 0, 0.0]), values,
                             np.array([1.0, 6e5, 1.0, 1.0, 1.0])) == []


def test_lm_stops_where_the_gauss_newton_step_is_a_fraction_of_the_standard_errors() -> None:
    """``gauss_newton_within(q)`` on a linear model y = A x + noise with two strongly
    correlated parameters (exact: the GN step from any x is x̂ − x): True at x̂ + 0.9 q along
    any direction of the one-SE ellipsoid, False at 1.1 q — also along the well-determined
    sum of the correlated pair, where 1.1 q of the ellipsoid is 3e-4 of their
    marginal SEs (a per-parameter test would stop there); and LM with it stops on a nonlinear
    fit (the finite fit's closed-form forward model) within q of the tight minimum, in fewer
    evaluations."""
    from rheosim.fit.force_model import LMSettings, gauss_newton_within, levenberg_marquardt

    rng = np.random.default_rng(5)
    base = rng.normal(size=(200, 3))
    A = np.column_stack([base[:, 0], base[:, 0] + 0.01 * base[:, 1], base[:, 2]])
    y = A @ np.array([1.0, -2.0, 3.0]) + rng.normal(0.0, 0.3, 200)
    x_hat = np.linalg.lstsq(A, y, rcond=None)[0]
    r_hat = A @ x_hat - y
    s2 = float(r_hat @ r_hat) / (200 - 3)
    se = np.sqrt(np.diag(np.linalg.inv(A.T @ A)) * s2)
    stop = gauss_newton_within(0.05)
    for v in (np.array([1.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.0]), rng.normal(size=3)):
        v = v / np.sqrt(v @ (A.T @ A) @ v / s2)  # one SE of the ellipsoid along v
        assert stop(A @ (x_hat + 0.045 * v) - y, A)
        assert not stop(A @ (x_hat + 0.055 * v) - y, A)
    v = np.array([1.0, 1.0, 0.0])  # the pair's sum: what the data determine
    v = v / np.sqrt(v @ (A.T @ A) @ v / s2)
    assert np.all(np.abs(0.055 * v[:2]) < 1e-3 * se[:2])  # marginal SEs hide it

    f, _ = closed_form(TRUTH)
    data = Observations.build(T, f + rng.normal(0, 0.005 * f.max(), T.size),
                              noise={0: 0.005 * f.max()})
    layout = FiniteLayout.of(TRUTH)
    x0 = layout.vector(TRUTH) + np.array([0.3, -0.3, 0.2, 0.2, -0.2, 0.5])

    def fun(x):
        g, dg = closed_form(layout.law(x, TRUTH))
        return ((g - data.values) / data.sigma,
                dg * layout.dtheta_dx(x)[None, :] / data.sigma[:, None])

    tight = levenberg_marquardt(fun, x0, x0 - 5, x0 + 5, LMSettings(1e-14, 200, mu0=1e-3))
    quick = levenberg_marquardt(fun, x0, x0 - 5, x0 + 5, LMSettings(1e-14, 200, mu0=1e-3),
                                stop=gauss_newton_within(STOP_SE))
    J = tight.J
    se_x = np.sqrt(np.diag(np.linalg.inv(J.T @ J)) * tight.cost / (T.size - J.shape[1]))
    assert quick.reason == "stop rule" and quick.n_eval < tight.n_eval
    assert np.all(np.abs(quick.x - tight.x) <= 2 * STOP_SE * se_x)
    d = quick.x - tight.x  # and within the ellipsoid: Δχ² ≤ (2 q)² s²
    assert d @ (J.T @ J) @ d <= (2 * STOP_SE) ** 2 * tight.cost / (T.size - J.shape[1])


def test_the_rescaled_start_is_predicted_not_run_and_never_reported_unrun() -> None:
    """The start rescaled to the data's force level (x0 + log s) is s times the run at x0 (the
    force is homogeneous of degree one in the moduli and viscosities together; the test's
    closed form exactly), so LM's first linearisation is that prediction, not a run; an LM
    that never leaves it (max_iter 0) reports statistics of a real run there."""
    layout = FiniteLayout.of(TRUTH)
    xt = layout.vector(TRUTH)
    start = layout.law(np.where(layout.is_fraction, xt, xt - np.log(2.0)), TRUTH)  # moduli / 2
    f, _ = closed_form(TRUTH)
    data = Observations.build(T, f + np.random.default_rng(4).normal(0, 0.005 * f.max(), T.size),
                              noise={0: 0.005 * f.max()})
    runs = []

    def forward(law):
        runs.append(FiniteLayout.of(law).vector(law))
        return closed_form(law)

    x0 = layout.vector(start)
    fit = fit_finite(forward, data, start, LoopOptions(max_iter=100))
    assert runs and np.array_equal(runs[0], x0)
    f0 = closed_form(start)[0]
    s = float(np.sum(f0 * data.values / data.sigma**2) / np.sum(f0**2 / data.sigma**2))
    assert abs(s - 2.0) < 0.01
    x1 = np.where(layout.is_fraction, x0, x0 + np.log(s))
    assert not any(np.allclose(x, x1, rtol=0, atol=1e-12) for x in runs[1:])  # predicted
    assert fit.loop.n_fe_runs == len(runs)
    runs.clear()
    stuck = fit_finite(forward, data, start, LoopOptions(max_iter=0))
    assert len(runs) == 2  # x0, then x1 itself: the reported point is run
    g, dg = closed_form(stuck.law)
    np.testing.assert_allclose(stuck.residuals, (g - data.values) / data.sigma, rtol=1e-12)


def _slow_layer_fit(tau1: float, noise: float, seed: int):
    """(fit, data) of the closed form with a layer of relaxation time ``tau1`` (s) beside a
    0.5 s one (neo-Hookean: no w), white noise of ``noise`` × the peak, fitted from the
    truth: the slow layer's c1 is what the 10 s record may or may not bound from above."""
    truth = FiniteLaw(ParallelModel(E=(2.0e4, 6.0e4), c=(2.0e4 * tau1, 3.0e4)), 0.35)
    f, _ = closed_form(truth)
    sigma = noise * f.max()
    rng = np.random.default_rng(seed)
    data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
    return fit_finite(closed_form, data, truth, LoopOptions(max_iter=100)), data


def _spring_model_misfit(data) -> float:
    """The least Σr² of the spring model (layer 1 → a spring: E_s, E2, c2) by SciPy's
    trust-region least squares from several starts — an independent minimiser of the same
    closed form, for the spring limit's rise."""
    from scipy.optimize import least_squares

    def resid(x):
        law = FiniteLaw(ParallelModel(E=(np.exp(x[1]),), c=(np.exp(x[2]),),
                                      spring=np.exp(x[0])), 0.35)
        return (closed_form(law)[0] - data.values) / data.sigma

    best = np.inf
    for x0 in ([np.log(2e4), np.log(6e4), np.log(3e4)], [np.log(1e4), np.log(1e5),
                                                          np.log(1e4)]):
        res = least_squares(resid, x0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        best = min(best, float(res.fun @ res.fun))
    return best


def test_a_layer_far_slower_than_the_record_has_its_viscosity_open_above() -> None:
    """τ1 = 10⁵ s, 10⁴ × the 10 s record, 0.5 % noise: the record sees layer 1 as a spring.
    The delta-method interval of c1 (symmetric in log c1) is closed; the spring limit —
    the model refitted with layer 1 a spring — is within q² noise units² of the fit, so c1's
    interval opens above, with a note, and the truth stays inside every interval."""
    from rheosim.fit.finite_fit import open_above, spring_limit

    fit, data = _slow_layer_fit(1e5, 0.005, 3)
    assert np.isfinite(fit.loop.ci95_high[1])  # the delta method alone: closed
    limit = spring_limit(closed_form, data, fit, 1)
    assert not limit.bounded and limit.rise < 3.84
    opened = open_above(fit, limit).loop
    assert opened.ci95_high[1] == np.inf
    assert "c1 is bounded only from below" in opened.bound_notes[-1]
    truth = np.array([2.0e4, 2.0e9, 6.0e4, 3.0e4])
    assert np.all((opened.ci95_low <= truth) & (truth <= opened.ci95_high))
    np.testing.assert_array_equal(opened.ci95_high[[0, 2, 3]], fit.loop.ci95_high[[0, 2, 3]])


def test_a_slow_layer_the_record_measures_stays_bounded() -> None:
    """τ1 = 150 s, 15 × the record, 0.5 % noise: the record sees enough of the relaxation to
    exclude a spring (Δχ² ≈ 280). The spring limit runs to its own minimum, whose rise equals
    the one from SciPy's least squares on the spring model (1e-3 relative: both minimise the
    same Σr²; the LM's stop within 0.05 SE of the minimum leaves less than that), and the
    interval stays."""
    from rheosim.fit.finite_fit import open_above, spring_limit

    fit, data = _slow_layer_fit(150.0, 0.005, 4)
    limit = spring_limit(closed_form, data, fit, 1)
    s2 = fit.loop.cost / (data.time.size - 4)
    rise = (_spring_model_misfit(data) - fit.loop.cost) / s2
    assert limit.bounded and rise > 3.84
    assert limit.rise == pytest.approx(rise, rel=1e-3)
    kept = open_above(fit, limit).loop
    np.testing.assert_array_equal(kept.ci95_high, fit.loop.ci95_high)
    assert kept.n_fe_runs == fit.loop.n_fe_runs + limit.runs


def test_defect_correction_removes_a_forward_models_lag() -> None:
    """A forward model with a systematic error, as an FE run's time steps have one: here the
    closed form 0.01 s late (its derivatives too; a defect of a few noise SDs, RMS). At 0.1 %
    noise the fit on it is biased by many SEs. Refitted to the data less its defect at the
    fitted constants (the exact model minus the lagged one,
    ``finite_fit.defect_corrected``), every constant is within 3 SE of the truth, and the
    bias shrinks at least 5-fold."""
    from rheosim.fit.finite_fit import defect_corrected

    lag = 0.01

    def lagged(law):
        f, J = closed_form(law)
        shift = T - lag
        return (np.interp(shift, T, f, left=0.0),
                np.column_stack([np.interp(shift, T, J[:, j], left=0.0)
                                 for j in range(J.shape[1])]))

    rng = np.random.default_rng(3)
    f, _ = closed_form(TRUTH)
    sigma = 0.001 * f.max()
    data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
    start = with_stiffening_start(TRUTH)
    biased = fit_finite(lagged, data, start, LoopOptions(max_iter=200))
    layout = FiniteLayout.of(TRUTH)
    truth = layout.values(TRUTH)
    z_biased = (layout.values(biased.law) - truth) / biased.loop.standard_errors
    assert np.max(np.abs(z_biased)) > 5.0, z_biased  # the lag matters at this noise
    f_fit = data.values + biased.residuals * data.sigma
    defect = closed_form(biased.law)[0] - f_fit
    assert 0.5 < np.sqrt(np.mean((defect / sigma) ** 2)) < 5.0  # a few noise SDs
    moved, dx = defect_corrected(lagged, data, biased, defect, 0.2, LoopOptions(max_iter=20))
    z = (layout.values(moved.law) - truth) / moved.loop.standard_errors
    assert np.all(np.abs(z) < 3.0), dict(zip(moved.loop.parameter_names, z, strict=True))
    assert np.max(np.abs(z)) < np.max(np.abs(z_biased)) / 5.0
    # the correction's share widens the intervals, which still hold the values
    assert all(lo <= v <= hi for lo, v, hi in zip(moved.loop.ci95_low, moved.loop.values,
                                                   moved.loop.ci95_high, strict=True))


def test_a_small_defect_correction_is_one_gauss_newton_step() -> None:
    """A defect of 5 % of the noise SD (RMS; a smooth time-step-like error: the closed form
    5e-4 s late, lag × dF/dt) moves every constant by under one SE (measured ≤ 0.49 SE): the
    Gauss–Newton step on the
    fit's own Jacobian (``linear_within``, no forward runs) lands within 0.02 SE of the
    corrected data's minimum (measured ≤ 0.0015 SE: its error is second order in the move),
    nearer than the LM refit it replaces, which stops within STOP_SE (measured ≤ 0.047 SE); a
    defect that moves some constant by more than LINEAR_MOVE_SE is left to LM (the same result
    as without the option)."""
    from rheosim.fit.finite_fit import LINEAR_MOVE_SE, defect_corrected, linear_move

    rng = np.random.default_rng(5)
    f, _ = closed_form(TRUTH)
    sigma = 0.003 * f.max()
    data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
    fit = fit_finite(closed_form, data, with_stiffening_start(TRUTH), LoopOptions(max_iter=200))
    rate = np.gradient(closed_form(fit.law)[0], T)
    for lag, linear in ((5e-4, True), (0.01, False)):  # the second moves E2 by ~10 SE
        defect = lag * rate
        counted = []

        def forward(law, counted=counted):
            counted.append(1)
            return closed_form(law)

        by_lm, dx_lm = defect_corrected(forward, data, fit, defect, 0.2,
                                        LoopOptions(max_iter=50))
        lm_runs = len(counted)
        by_gn, dx_gn = defect_corrected(forward, data, fit, defect, 0.2,
                                        LoopOptions(max_iter=50), linear_within=LINEAR_MOVE_SE)
        assert (linear_move(fit, data, defect) is not None) is linear
        se = fit.loop.standard_errors
        if linear:
            assert len(counted) == lm_runs  # no forward run
            moved = np.abs(by_lm.loop.values - fit.loop.values) / se
            assert 0.05 < moved.max() < LINEAR_MOVE_SE, moved  # a move that matters, < 1 SE
            # against the target's minimum itself (LM to 1e-6 SE): the step is within 0.02 SE
            # of it, where LM's own stop (STOP_SE) leaves the refit up to 0.05 SE away
            import dataclasses

            import rheosim.fit.finite_fit as ff

            target = dataclasses.replace(data, values=data.values - defect)
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(ff, "STOP_SE", 1e-6)
                best = fit_finite(closed_form, target, fit.law, LoopOptions(max_iter=200),
                                  rescale=False)
            assert np.max(np.abs(by_gn.loop.values - best.loop.values) / se) < 0.02
            assert np.max(np.abs(by_lm.loop.values - best.loop.values) / se) < 0.06
            np.testing.assert_allclose(by_gn.loop.standard_errors, by_lm.loop.standard_errors,
                                       rtol=0.02)
            assert by_gn.loop.n_fe_runs == fit.loop.n_fe_runs
        else:
            assert len(counted) > lm_runs
            np.testing.assert_allclose(by_gn.loop.values, by_lm.loop.values, rtol=1e-12)


@pytest.mark.parametrize("w_true", [0.0, 0.3])
def test_w_at_its_neo_hookean_end(w_true: float) -> None:
    """Neo-Hookean data (w = 0) fitted with Mooney–Rivlin: in logit space w's delta-method
    interval cannot contain 0; the neo-Hookean refit fits within the 95 % quantile², so w's
    interval is opened to 0 with a note. Stiffening data (w = 0.3) exclude w = 0."""
    from rheosim.fit.finite_fit import neo_hookean_limit, open_at_zero

    truth = replace_w(TRUTH, w_true)
    rng = np.random.default_rng(11)
    f, _ = closed_form(truth)
    sigma = 0.005 * f.max()
    data = Observations.build(T, f + rng.normal(0, sigma, T.size), noise={0: sigma})
    fit = fit_finite(closed_form, data, with_stiffening_start(replace_w(TRUTH, 0.0), 0.2),
                     LoopOptions(max_iter=200))
    limit = neo_hookean_limit(closed_form, data, fit, LoopOptions(max_iter=20))
    opened = open_at_zero(fit, limit)
    k = list(fit.loop.parameter_names).index("w")
    if w_true == 0.0:
        assert not limit.excluded and opened.loop.ci95_low[k] == 0.0
        assert any("consistent with 0" in n for n in opened.loop.bound_notes)
    else:
        assert limit.excluded and opened.loop.ci95_low[k] == fit.loop.ci95_low[k] > 0.1


def replace_w(law, w: float):
    """The law with stiffening w (Mooney–Rivlin; neo-Hookean at w = 0)."""
    return FiniteLaw(law.model, law.poisson,
                     Stiffening("mooney-rivlin", w) if w > 0 else Stiffening())
