"""QA fixes of the force fit on analytic data (Eqs. 31-32): fixed-Σc VarPro, Σc's and the
finite-time correction's uncertainty, log-space intervals, comparable start costs.

The data come from the analytic model itself, so these check the optimiser, derivatives and
uncertainty propagation (the physics is checked against FE data elsewhere).
"""

import numpy as np
import pytest
from scipy.optimize import least_squares

from rheosim.fe.protocol import push_hold_release
from rheosim.fit import force as F
from rheosim.fit import force_model as FM
from rheosim.fit.options import FitOptions, ForceErrors
from rheosim.fit.shape import ShapeFit, correct_viscosity_sum, kappa_log_se, recovery_fraction
from rheosim.fit.stats import t_quantile
from rheosim.physics.models import ParallelModel

T_P, T_H, SPEED, G = 5.0, 60.0, 1e-3, 0.05
PROTOCOL = push_hold_release(SPEED, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
PROTOCOL_QA = push_hold_release(1.5e-3, 4.0, 40.0, 1.0, 1.0, 0.5)
TIME = np.linspace(0.0, T_P + T_H, 1301)[1:]
SWEETS = ParallelModel(E=(1.0553e4, 3.7340e4), c=(1.3212e7, 1.1602e5))  # Table I, set 1


def _noisy(model, rng, level, t=TIME, push_time=T_P, speed=SPEED):
    f = F.surrogate_force(model, t, G, speed, push_time)
    return f + level * f.max() * rng.standard_normal(f.size)


@pytest.mark.parametrize("dashpot", [False, True])
@pytest.mark.parametrize("sum_factor", [0.7, 1.3, 3e-3])  # 3e-3: only one layer stays active
def test_fixed_sum_varpro_jacobian_and_constraint(dashpot, sum_factor):
    model = ParallelModel(E=(1e4, 4e4, 1e5), c=(1e6, 1e5, 1e4))
    y = _noisy(model, np.random.default_rng(1), 0.01)
    S = sum_factor * model.viscosity_sum
    prob = FM.ForceProblem(TIME, y, G * SPEED, T_P, 3, dashpot, S, y.max())
    x = np.log([1e-3, 0.3, 5.0])
    r, J, c = prob.varpro_fixed(x)
    assert c.sum() == pytest.approx(S, rel=1e-12) and np.all(c >= 0)
    num = np.column_stack([(prob.varpro_fixed(x + e)[0] - prob.varpro_fixed(x - e)[0]) / 2e-6
                           for e in 1e-6 * np.eye(3)])
    # Central differences, step 1e-6: truncation ~1e-10 relative; 1e-6 allows rounding.
    np.testing.assert_allclose(J, num, rtol=1e-5, atol=1e-6 * np.abs(J).max())


def test_fixed_sum_fit_matches_an_independent_optimiser():
    """VarPro over log-rates vs scipy's trust-region on the full softmax problem from the
    truth: the same optimum (cost to 1e-9 relative: both converge to 1e-12-ish tolerances)."""
    y = _noisy(SWEETS, np.random.default_rng(2), 0.005)
    S = 0.8 * SWEETS.viscosity_sum  # binding: the force error rises
    fit = F.fit_force(TIME, y, G, PROTOCOL, options=FitOptions(n_starts=8), viscosity_sum=S)
    prob = FM.ForceProblem(TIME, y, G * SPEED, T_P, 2, False, S, y.max())
    x0 = prob.initial_x(np.log(SWEETS.relaxation_rates), np.asarray(SWEETS.c))
    ref = least_squares(prob.residual, x0, jac=prob.jacobian, method="trf", ftol=1e-15,
                        xtol=1e-15, gtol=1e-15, max_nfev=2000)
    assert fit.cost == pytest.approx(2 * ref.cost * y.max() ** 2, rel=1e-9)
    assert fit.model.viscosity_sum == pytest.approx(S, rel=1e-12)
    assert fit.n_reached_best == fit.n_starts


def test_start_costs_are_on_all_samples():
    """Start costs are full-data costs of the starts' end points: never below the polished
    cost, and the best within 2% of it (the subsample optimum's excess, ~p/500 relative)."""
    y = _noisy(SWEETS, np.random.default_rng(3), 0.005, t=np.linspace(0, T_P + T_H, 5001)[1:])
    t = np.linspace(0, T_P + T_H, 5001)[1:]
    for vs in (None, 0.9 * SWEETS.viscosity_sum):
        fit = F.fit_force(t, y, G, PROTOCOL, options=FitOptions(n_starts=8), viscosity_sum=vs)
        assert fit.start_costs.min() >= fit.cost * (1 - 1e-12)
        assert fit.start_costs.min() <= fit.cost * 1.02
        assert fit.to_dict()["start_costs_N2"][0] == pytest.approx(fit.start_costs[0])


def test_intervals_are_built_in_log_space():
    """A slow layer (τ ≫ t_h) has a large relative SE: the natural-units interval θ ± q·se
    would include negative moduli; the log-space one is positive and asymmetric. The
    constants determined to within PROFILE_LOG_SE in log keep the delta-method interval
    exp(log θ ± q·SE/θ) exactly; the weaker ones get the profile-likelihood interval
    (``rheosim.fit.profile_likelihood``), also positive and around the value."""
    from rheosim.fit.profile_likelihood import PROFILE_LOG_SE

    model = ParallelModel(E=(2e4, 6e4), c=(8e6, 6e5))  # τ1 = 400 s, hold 40 s
    t = np.linspace(0, 44.0, 881)[1:]
    y = _noisy(model, np.random.default_rng(4), 0.03, t=t, push_time=4.0, speed=1.5e-3)
    fit = F.fit_force(t, y, G, PROTOCOL_QA)
    q = t_quantile(fit.n_samples - fit.n_free)
    rel = fit.standard_errors / fit.values
    tight = rel <= PROFILE_LOG_SE
    assert tight.any() and not tight.all()
    assert set(fit.profiled) == {n for n, k in zip(fit.parameter_names, tight, strict=True)
                                if not k}
    np.testing.assert_allclose(fit.ci95_low[tight], (fit.values * np.exp(-q * rel))[tight],
                               rtol=1e-12)
    np.testing.assert_allclose(fit.ci95_high[tight], (fit.values * np.exp(q * rel))[tight],
                               rtol=1e-12)
    assert np.all(fit.ci95_low >= 0) and np.all(fit.ci95_low < fit.values)
    assert np.all(fit.ci95_high > fit.values)
    assert np.any(fit.values - q * fit.standard_errors < 0)  # the old interval's defect
    assert fit.to_dict()["ci95_method"] == "log-space"
    assert fit.to_dict()["ci95_profiled"] == list(fit.profiled)


def test_sum_se_is_propagated_into_the_constrained_fit():
    """Σc drawn with a 3% SE plus 0.5% force noise, 60 draws: the spread of every fitted
    parameter agrees with its mean reported SE within 25% (the sampling error of a standard
    deviation from 60 draws is ~9%). Without the propagation the c's SE is far too small."""
    f = F.surrogate_force(SWEETS, TIME, G, SPEED, T_P)
    rng = np.random.default_rng(5)
    vals, ses, bare = [], [], []
    for _ in range(60):
        S = SWEETS.viscosity_sum * (1 + 0.03 * rng.standard_normal())
        y = f + 0.005 * f.max() * rng.standard_normal(f.size)
        fit = F.fit_force(TIME, y, G, PROTOCOL, options=FitOptions(n_starts=2, initial=SWEETS),
                          viscosity_sum=S, errors=ForceErrors(viscosity_sum_se=0.03 * S))
        vals.append(fit.values)
        ses.append(fit.standard_errors)
        assert fit.viscosity_sum_se == pytest.approx(0.03 * S)
    fit0 = F.fit_force(TIME, y, G, PROTOCOL, options=FitOptions(n_starts=2, initial=SWEETS),
                       viscosity_sum=S)
    bare = fit0.standard_errors
    spread = np.std(vals, axis=0, ddof=1)
    np.testing.assert_allclose(spread, np.mean(ses, axis=0), rtol=0.25)
    assert bare[2] < 0.3 * spread[2]  # c1: the sum's uncertainty dominates


def test_correction_se_matches_the_spread_of_the_correction():
    """Finite-time correction κ = ε(T+τ_m)/ε(∞) from a free fit with a slow layer (τ = 400 s,
    hold 40 s, τ_m = 200 s), 0.2% force noise, 60 draws: the spread of log κ̂ agrees with the
    mean delta-method SE within 25% (~9% sampling error). (At several % noise the slow layer's
    estimate is non-Gaussian and the delta method understates the tails: documented.)"""
    model = ParallelModel(E=(2e4, 6e4), c=(8e6, 6e5))
    t = np.linspace(0, 44.0, 2201)[1:]
    f = F.surrogate_force(model, t, G, 1.5e-3, 4.0)
    rng = np.random.default_rng(6)
    lk, se = [], []
    for _ in range(60):
        fit = F.fit_force(t, f + 0.002 * f.max() * rng.standard_normal(f.size), G, PROTOCOL_QA,
                          options=FitOptions(n_starts=2, initial=model))
        lk.append(np.log(recovery_fraction(fit.model, 4.0, 40.0, 200.0)))
        se.append(kappa_log_se(fit, 4.0, 40.0, 200.0))
    assert np.std(lk, ddof=1) == pytest.approx(np.mean(se), rel=0.25)
    assert abs(np.mean(lk) - np.log(recovery_fraction(model, 4.0, 40.0, 200.0))) < 3 * np.mean(
        se) / np.sqrt(60)


def test_correction_se_enters_the_viscosity_sum_se():
    model = ParallelModel(E=(2e4, 6e4), c=(8e6, 6e5))
    t = np.linspace(0, 44.0, 881)[1:]
    y = _noisy(model, np.random.default_rng(7), 0.01, t=t, push_time=4.0, speed=1.5e-3)
    fit = F.fit_force(t, y, G, PROTOCOL_QA)
    base = ShapeFit(poisson=0.3, poisson_se=0.001, g=G, g_se=0.0, force_integral=1e7 * G * 1e-3,
                    viscosity_sum=1e7, viscosity_sum_se=2e5, viscosity_sum_uncorrected=1e7,
                    residual_depth=1e-3, residual_depth_measured=1e-3, recovery_fraction=1.0,
                    correction=0.0, final_time=200.0, held_rms=0.0, final_rms=0.0, n_markers=9,
                    n_evaluations=0, wall_time=0.0)
    corr = correct_viscosity_sum(base, fit.model, PROTOCOL_QA, fit)
    k = recovery_fraction(fit.model, 4.0, 40.0, 200.0)
    s_log = kappa_log_se(fit, 4.0, 40.0, 200.0)
    assert corr.correction == pytest.approx(k - 1, rel=1e-9)
    assert corr.correction_se == pytest.approx(k * s_log, rel=1e-12)
    assert corr.viscosity_sum_se / corr.viscosity_sum == pytest.approx(np.hypot(0.02, s_log))
    # Repeated correction (fit-force's iteration) does not compound the SE.
    again = correct_viscosity_sum(corr, fit.model, PROTOCOL_QA, fit)
    assert again.viscosity_sum_se == pytest.approx(corr.viscosity_sum_se, rel=1e-12)


def test_log_variables_are_clipped_before_exp():
    """A trial point far past the bounds (as an optimiser's step or a finite difference may
    produce) evaluates finitely and silently: exp() sees the clipped log variables."""
    y = _noisy(SWEETS, np.random.default_rng(8), 0.01)
    for fixed in (None, SWEETS.viscosity_sum):
        prob = FM.ForceProblem(TIME, y, G * SPEED, T_P, 2, False, fixed, y.max(),
                               log_rate_bounds=(-10.0, 3.0), log_c_bounds=(-30.0, 30.0))
        k = 2 if fixed is None else 1
        x = np.concatenate([[800.0, -900.0], np.full(k, 1e3)])
        with np.errstate(over="raise", invalid="raise", divide="raise"):  # underflow is benign
            r, J = prob.residual(x), prob.jacobian(x)
            clipped = np.concatenate([[3.0, -10.0], np.full(k, 30.0)])
            np.testing.assert_array_equal(r, prob.residual(clipped))
        assert np.all(np.isfinite(r)) and np.all(np.isfinite(J))


@pytest.mark.parametrize("noise,warned", [(0.002, False), (0.03, True)])
def test_poorly_determined_correction_is_warned_about(noise, warned):
    """The QA's case in small: a slow layer (τ = 400 s, hold 40 s, τ_m = 200 s). At 0.2% noise
    the correction is well determined; at 3% its SE exceeds half of it and the fit says so,
    once, however often the correction is re-applied."""
    model = ParallelModel(E=(2e4, 6e4), c=(8e6, 6e5))
    t = np.linspace(0, 44.0, 881)[1:]
    y = _noisy(model, np.random.default_rng(9), noise, t=t, push_time=4.0, speed=1.5e-3)
    fit = F.fit_force(t, y, G, PROTOCOL_QA)
    base = ShapeFit(poisson=0.3, poisson_se=0.001, g=G, g_se=0.0, force_integral=1e7 * G * 1e-3,
                    viscosity_sum=1e7, viscosity_sum_se=2e5, viscosity_sum_uncorrected=1e7,
                    residual_depth=1e-3, residual_depth_measured=1e-3, recovery_fraction=1.0,
                    correction=0.0, final_time=200.0, held_rms=0.0, final_rms=0.0, n_markers=9,
                    n_evaluations=0, wall_time=0.0, warnings=("refine the mesh: kept",))
    corr = correct_viscosity_sum(correct_viscosity_sum(base, fit.model, PROTOCOL_QA, fit),
                                 fit.model, PROTOCOL_QA, fit)
    flagged = [w for w in corr.warnings if w.startswith("the finite-time correction")]
    assert len(flagged) == int(warned)
    assert (corr.correction_se > 0.5 * corr.correction) == warned
    assert "refine the mesh: kept" in corr.warnings
