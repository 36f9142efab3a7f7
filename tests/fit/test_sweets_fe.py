"""The paper's sweets story (§V, Tables I-II) on FE-simulated data from the dual-moduli Table II.

Truth: Table II, E = (1.0553e4, 3.7340e4) Pa, c = (6.6093e6, 7.8618e4) Pa·s,
α = (6.6027e6, 3.7403e4) Pa·s, γ = 0.3353 (Table I); c + α is Table I's first sweets set. The
force carries 0.5% noise, the markers 20 µm; the final shape is taken 200 s after release.
"""

import numpy as np
import pytest

from rheosim.fit.options import ShapeOptions
from rheosim.fit.pipeline import fit_experiment
from rheosim.fit.selfcheck import selfcheck
from rheosim.physics.models import ParallelModel

from .synthetic import PROTOCOL, simulate_experiment

AS_GIVEN = ShapeOptions(mesh="as-given")

TABLE2 = ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4), alpha=(6.6027e6, 3.7403e4))
TABLE1_SET1 = np.array([1.0553e4, 3.7340e4, 1.3212e7, 1.1602e5])  # E1, E2, c1, c2


@pytest.fixture(scope="module")
def story():
    exp = simulate_experiment(TABLE2, 0.3353)
    f, md = exp.noisy(np.random.default_rng(0), force_noise=0.005)
    fit = fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, dual=True, shape_options=AS_GIVEN)
    return exp, f, md, fit


def test_free_linear_fit_returns_table_1_first_set(story):
    _, _, _, fit = story
    tol = np.maximum(0.02 * TABLE1_SET1, 3 * fit.free.standard_errors)
    assert np.all(np.abs(fit.free.values - TABLE1_SET1) <= tol)
    assert fit.shape.poisson == pytest.approx(0.3353, abs=0.005)


def test_honouring_the_residual_shape_raises_the_force_error_many_fold(story):
    exp, f, md, fit = story
    # Σc from the residual shape (Eq. 34) is far below the free fit's Σc, as in Table I.
    assert fit.constrained.model.viscosity_sum == pytest.approx(fit.shape.viscosity_sum, rel=1e-9)
    assert fit.shape.viscosity_sum < 0.2 * fit.free.model.viscosity_sum
    # Paper: e(θ) 0.8388 → 186.48 N² (×222). Here: at least ×20.
    assert fit.constrained.cost > 20 * fit.free.cost
    # And the free fit, good in force, misses the residual shape badly (FE re-simulation).
    chk = selfcheck(model=fit.free.model, poisson=fit.shape.poisson, time=exp.time, force=f,
                    markers=md, **exp.selfcheck_kwargs())
    assert chk.fe_force_rmse_relative < 0.0055  # ≈ the 0.5% noise
    assert chk.fe_residual_depth_error < -0.5


def test_dual_moduli_fit_reproduces_force_and_residual_shape_in_fe(story):
    exp, f, md, fit = story
    d = fit.dual
    np.testing.assert_allclose(d.loading_c, fit.free.model.c, rtol=1e-12)
    chk = selfcheck(model=d.model, poisson=fit.shape.poisson, time=exp.time, force=f,
                    markers=md, **exp.selfcheck_kwargs())
    assert chk.fe_force_rmse_relative <= 0.02
    assert abs(chk.fe_residual_depth_error) <= 0.05
    # The picked member has (nearly) finished recovering at the measurement time.
    assert abs(d.remaining_recovery) < 0.01
    # The rule keeps Table II's signs (α ≥ 0) and puts the whole drop on the slow layer:
    # measured α1 = 6.609e6 (Table II 6.6027e6), α2 = 0 (Table II 3.7403e4; the final shape
    # alone cannot separate the two drops — the recovery history can, test below).
    assert d.rule == "min-log-drop"
    assert np.all(np.asarray(d.model.alpha) >= 0.0)
    assert d.model.alpha[0] == pytest.approx(TABLE2.alpha[0], rel=0.02)


def test_joint_fit_shows_the_compromise(story):
    from rheosim.fit.joint import joint_tradeoff

    exp, f, md, fit = story
    sweep = joint_tradeoff(fit.free, exp.time, f, fit.shape.residual_depth_measured,
                           md.final_time, weights=(0.0, 0.1, 0.5, 0.9, 0.99))
    costs = np.array([j.force_cost for j in sweep])
    errs = np.abs([j.residual_depth_error for j in sweep])
    # λ = 0 is the free force fit; raising λ trades force error for shape error, monotonically.
    assert costs[0] == pytest.approx(fit.free.cost, rel=1e-6)
    assert np.all(np.diff(costs) > 0) and np.all(np.diff(errs) < 0)
    assert errs[0] > 0.5 and errs[-1] < 0.01
    assert costs[-1] > 100 * costs[0]
    assert sweep[2].to_dict()["weight"] == 0.5


def test_dual_fit_to_the_fe_recovery_history_recovers_table_2():
    # With the plate-centre rebound recorded every second after release, the unloading
    # viscosities are fitted to the history instead of the min-log-change rule. τ = 0 is left
    # out: the model's elastic spring-back at release is instantaneous, the FE's is not.
    exp = simulate_experiment(TABLE2, 0.3353, history_every=20)
    f, md = exp.noisy(np.random.default_rng(0), force_noise=0.005)
    fit = fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, shape_options=AS_GIVEN)
    from rheosim.fit.dual import fit_dual

    d = fit_dual(fit.free, fit.shape.residual_depth_measured, md.final_time,
                 exp.history_time[1:], exp.history_depth[1:])
    assert d.rule == "recovery-history"
    # c⁻ = c − α of Table II within 1% (the loading side carries the force fit's ~0.2% errors).
    np.testing.assert_allclose(d.unloading_c, np.asarray(TABLE2.unloading().c), rtol=0.01)
    assert d.history_rmse < 1e-3 * fit.shape.residual_depth_measured


def test_every_result_serialises_to_plain_yaml(story):
    import yaml

    from rheosim.fit.joint import fit_joint

    exp, f, md, fit = story
    chk = selfcheck(model=fit.dual.model, poisson=fit.shape.poisson, time=exp.time, force=f,
                    markers=md, **exp.selfcheck_kwargs())
    joint = fit_joint(fit.free, exp.time, f, fit.shape.residual_depth_measured, md.final_time)
    for result in (fit, fit.shape, fit.free, fit.dual, chk, joint):
        d = result.to_dict()
        assert yaml.safe_load(yaml.safe_dump(d)) == d  # plain floats/lists/str/None only
