"""Parameter recovery on synthetic data from rheosim's FE engine (issue 4, "Must show").

Truth: two Maxwell layers E = (1.5e4, 4e4) Pa, c = (3e5, 4e4) Pa·s (τ = 20 s and 1 s, both
resolved by the 60 s hold), γ = 0.33; one FE simulation (24×12 crossed mesh, dt = 0.05 s) per
module; only the noise is redrawn (1% of the peak force; 20 µm on every marker coordinate).
"""

import numpy as np
import pytest

from rheosim.fit.force import fit_force, select_layers
from rheosim.fit.options import FitOptions, ShapeOptions
from rheosim.fit.pipeline import fit_experiment
from rheosim.fit.selfcheck import selfcheck
from rheosim.physics.models import ParallelModel

from .synthetic import PROTOCOL, simulate_experiment

AS_GIVEN = ShapeOptions(mesh="as-given")

TRUTH = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
GAMMA = 0.33


@pytest.fixture(scope="module")
def exp():
    return simulate_experiment(TRUTH, GAMMA)


def _fit(exp, rng, **noise):
    f, md = exp.noisy(rng, **noise)
    return fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, shape_options=AS_GIVEN), f, md


def _truth_vector():
    return np.concatenate([TRUTH.E, TRUTH.c])


def test_noise_free_data_give_every_parameter_within_half_a_percent(exp):
    r, _, _ = _fit(exp, np.random.default_rng(0), force_noise=0.0, marker_noise=0.0)
    # Remaining differences are FE time-stepping and inertia (~1e-4 of the peak force).
    assert r.shape.poisson == pytest.approx(GAMMA, rel=0.005)
    assert r.shape.viscosity_sum == pytest.approx(TRUTH.viscosity_sum, rel=0.005)
    np.testing.assert_allclose(r.free.values, _truth_vector(), rtol=0.005)
    np.testing.assert_allclose(r.constrained.values, _truth_vector(), rtol=0.005)


def test_noisy_data_recover_the_truth_within_the_reported_uncertainty(exp):
    r, f, md = _fit(exp, np.random.default_rng(1))
    assert abs(r.shape.poisson - GAMMA) <= 0.005
    assert r.shape.viscosity_sum == pytest.approx(TRUTH.viscosity_sum, rel=0.03)
    tol = np.maximum(3 * r.free.standard_errors, 0.01 * _truth_vector())
    assert np.all(np.abs(r.free.values - _truth_vector()) <= tol)
    # 95% intervals are reported and bracket the estimate.
    assert np.all(r.free.ci95_low < r.free.values) and np.all(r.free.values < r.free.ci95_high)
    # A linear material: honouring the residual shape costs (almost) nothing in force.
    assert r.constrained.cost <= 1.05 * r.free.cost
    assert r.free.n_reached_best >= r.free.n_starts // 2


def test_reported_standard_errors_are_honest_over_20_noise_draws(exp):
    # With 20 draws the sample SD itself scatters by ~1/√38 ≈ 16%, so the brief's 30% band is
    # about two of those standard deviations; seed fixed.
    rng = np.random.default_rng(2024)
    vals, ses = [], []
    for _ in range(20):
        r, _, _ = _fit(exp, rng)
        vals.append(np.concatenate([[r.shape.poisson, r.shape.viscosity_sum], r.free.values]))
        ses.append(np.concatenate([[r.shape.poisson_se, r.shape.viscosity_sum_se],
                                   r.free.standard_errors]))
    vals, ses = np.array(vals), np.array(ses)
    # Every draw meets γ ±0.005 and Σc 3%. For the moduli, max(3 SE, 1%) is a 3σ test: over
    # 20 × 4 checks a Gaussian estimator exceeds it 0.2 times on average; allow one.
    assert np.all(np.abs(vals[:, 0] - GAMMA) <= 0.005)
    assert np.all(np.abs(vals[:, 1] / TRUTH.viscosity_sum - 1) <= 0.03)
    miss = np.abs(vals[:, 2:] - _truth_vector()) > np.maximum(3 * ses[:, 2:],
                                                               0.01 * _truth_vector())
    assert miss.sum() <= 1
    ratio = np.std(vals, axis=0, ddof=1) / np.mean(ses, axis=0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.3, err_msg="spread / mean SE per parameter "
                               "(γ, Σc, E1, E2, c1, c2)")


def test_ten_random_initial_guesses_over_two_decades_give_the_same_fit(exp):
    rng = np.random.default_rng(5)
    f, md = exp.noisy(rng)
    g = exp.quasi.plate_force_factor(GAMMA)
    best = fit_force(exp.time, f, g, PROTOCOL)
    for _ in range(10):
        k = 10.0 ** rng.uniform(-1, 1, size=4)  # each modulus off by up to a decade either way
        guess = ParallelModel(E=tuple(TRUTH.E * k[:2]), c=tuple(TRUTH.c * k[2:]))
        local = fit_force(exp.time, f, g, PROTOCOL, options=FitOptions(initial=guess, n_starts=0))
        # Same minimum: agreement to 1e-5 relative (optimiser tolerance), far below the SEs.
        np.testing.assert_allclose(local.values, best.values, rtol=1e-5)


def test_layer_selection_on_fe_data_supports_two_layers(exp):
    f, md = exp.noisy(np.random.default_rng(9))
    sel = select_layers(exp.time, f, exp.quasi.plate_force_factor(GAMMA), PROTOCOL, max_layers=4)
    assert sel.best_bic == 2
    assert sel.bic[0] - sel.bic[1] > 100  # one layer is decisively rejected


def test_selfcheck_fe_resimulation_reproduces_the_data(exp):
    r, f, md = _fit(exp, np.random.default_rng(3))
    chk = selfcheck(model=r.free.model, poisson=r.shape.poisson, time=exp.time, force=f,
                    markers=md, **exp.selfcheck_kwargs())
    # The FE force misfit is the 1% noise (RMSE ≈ σ within its sampling error and the small
    # FE-vs-surrogate difference), and equals the surrogate's to 0.1% of the peak.
    assert 0.009 < chk.fe_force_rmse_relative < 0.011
    assert abs(chk.fe_force_rmse - chk.surrogate_force_rmse) < 1e-3 * chk.peak_force
    # Shapes: RMS distance ≈ 2·20 µm (two noisy position sets per comparison, 2 coordinates).
    assert chk.fe_held_rms < 60e-6 and chk.fe_final_rms < 60e-6
    assert abs(chk.fe_residual_depth_error) < 0.01
    assert set(chk.to_dict()) >= {"fe_force_rmse", "surrogate_force_rmse", "fe_final_rms"}


def test_final_shape_measured_before_recovery_completes_is_corrected():
    # Final shape taken 2 s after release, ~1.5% short of its limit: Eq. 34 with the limit
    # would bias Σc low by that much; the recovery-curve correction removes it (noise-free data;
    # 0.5% covers FE time stepping and inertia).
    early = simulate_experiment(TRUTH, GAMMA, recovery_time=2.0)
    f, md = early.noisy(np.random.default_rng(0), force_noise=0.0, marker_noise=0.0)
    r = fit_experiment(early.quasi, md, early.time, f, PROTOCOL, shape_options=AS_GIVEN)
    assert r.shape.viscosity_sum_uncorrected / TRUTH.viscosity_sum - 1 < -0.01
    assert r.shape.viscosity_sum == pytest.approx(TRUTH.viscosity_sum, rel=0.005)
    assert r.shape.correction > 0.01 and r.shape.recovery_fraction > 1.01
    np.testing.assert_allclose(r.constrained.values, _truth_vector(), rtol=0.005)


def test_a_slow_layer_is_reported_as_poorly_determined_not_biased():
    # τ_1 = c_1/E_1 = 2000 s, long against the 60 s hold: the force barely constrains c_1. The
    # fit must say so through c_1's standard error (here ~7%, 20× the others), not hide a bias:
    # over 20 draws the mean z-score of c_1 is ~0 (|z̄| < 3/√20) and its spread matches its SE.
    slow = ParallelModel(E=(1e4, 4e4), c=(2e7, 4e4))
    truth = np.concatenate([slow.E, slow.c])
    exp = simulate_experiment(slow, GAMMA)
    rng = np.random.default_rng(77)
    vals, ses = [], []
    for _ in range(20):
        r, _, _ = _fit(exp, rng)
        vals.append(r.free.values)
        ses.append(r.free.standard_errors)
    vals, ses = np.array(vals), np.array(ses)
    rel = np.mean(ses / vals, axis=0)
    assert rel[2] > 0.05 and np.all(rel[2] > 5 * rel[[0, 1, 3]])
    z = (vals - truth) / ses
    assert abs(z[:, 2].mean()) < 3 / np.sqrt(20)
    assert np.std(vals[:, 2], ddof=1) / ses[:, 2].mean() == pytest.approx(1.0, abs=0.3)
