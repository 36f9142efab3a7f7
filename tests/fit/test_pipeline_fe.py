"""The QA's slow-layer case on FE data: Σc's uncertainty includes the finite-time correction's,
and the Σc-constrained fit carries Σc's uncertainty (it used to treat Σc as exact).

Truth: E = (2e4, 6e4) Pa, c = (8e6, 6e5) Pa·s, τ = 400 s and 10 s against a 60 s hold, γ = 0.33;
final shape 200 s after release, when the slow layer has not finished recovering (κ ≈ 1.3%).
One FE simulation (24×12 crossed, dt = 0.05 s); 1% force noise, 20 µm marker noise.
"""

import numpy as np
import pytest

from rheosim.fit.force import fit_force
from rheosim.fit.options import ForceErrors, ShapeOptions
from rheosim.fit.pipeline import fit_experiment, fit_force_with_shape
from rheosim.fit.shape import correct_viscosity_sum, fit_shape
from rheosim.physics.models import ParallelModel

from .synthetic import PROTOCOL, simulate_experiment

AS_GIVEN = ShapeOptions(mesh="as-given")

TRUTH = ParallelModel(E=(2e4, 6e4), c=(8e6, 6e5))
GAMMA = 0.33


@pytest.fixture(scope="module")
def runs():
    exp = simulate_experiment(TRUTH, GAMMA)
    rng = np.random.default_rng(11)
    out = []
    for _ in range(20):
        f, md = exp.noisy(rng)
        fit = fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, shape_options=AS_GIVEN)
        out.append((fit, f, md))
    return exp, out


def test_sum_se_covers_the_correction_and_is_honest(runs):
    _, out = runs
    S = TRUTH.viscosity_sum
    vals = np.array([r.shape.viscosity_sum for r, _, _ in out])
    ses = np.array([r.shape.viscosity_sum_se for r, _, _ in out])
    base = np.array([r.shape.viscosity_sum_se_uncorrected / r.shape.viscosity_sum_uncorrected
                     for r, _, _ in out])
    corr_se = np.array([r.shape.correction_se for r, _, _ in out])
    assert np.all(corr_se > 0)
    assert np.all(ses / vals > base)  # the correction's SE is added, not ignored
    # 3σ on each of 20 draws; spread vs mean SE within 30% (SD of 20 draws scatters ~16%).
    assert np.all(np.abs(vals - S) <= 3 * ses)
    assert np.std(vals, ddof=1) / ses.mean() == pytest.approx(1.0, abs=0.3)


def test_constrained_fit_carries_the_sum_uncertainty(runs):
    _, out = runs
    truth = np.concatenate([TRUTH.E, TRUTH.c])
    vals = np.array([r.constrained.values for r, _, _ in out])
    ses = np.array([r.constrained.standard_errors for r, _, _ in out])
    # max(3 SE, 1%) on 20 × 4 checks; a Gaussian estimator misses 0.2 on average: allow one.
    miss = np.abs(vals - truth) > np.maximum(3 * ses, 0.01 * truth)
    assert miss.sum() <= 1
    ratio = np.std(vals, axis=0, ddof=1) / ses.mean(axis=0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.3, err_msg="spread / SE of E1, E2, c1, c2")
    for r, _, _ in out:
        assert r.constrained.viscosity_sum_se == pytest.approx(r.shape.viscosity_sum_se)
        assert r.constrained.viscosity_sum_shape is not None


def test_fit_force_with_shape_reports_both_sums(runs):
    exp, out = runs
    _, f, md = out[0]
    shape = fit_shape(exp.quasi, md, exp.time, f, PROTOCOL, ShapeOptions(mesh="as-given"))
    free = fit_force(exp.time, f, shape.g, PROTOCOL, shape=shape,
                     errors=ForceErrors(g_se=shape.g_se))
    shape = correct_viscosity_sum(shape, free.model, PROTOCOL, free)  # what fit-shape writes
    fit = fit_force_with_shape(exp.time, f, shape, PROTOCOL)
    assert fit.viscosity_sum_shape == pytest.approx(shape.viscosity_sum, rel=1e-12)
    assert fit.model.viscosity_sum == pytest.approx(fit.viscosity_sum, rel=1e-12)
    change = fit.viscosity_sum / shape.viscosity_sum - 1
    assert change != 0.0
    assert any("Σc was re-corrected" in w for w in fit.warnings) == (abs(change) > 1e-3)
    assert any(w.startswith("refine the mesh") for w in fit.warnings)  # 24×12: g moves 1.7%
    d = fit.to_dict()
    assert d["viscosity_sum_shape"] == pytest.approx(shape.viscosity_sum)
    assert d["mesh_systematic_rel"] == pytest.approx(shape.mesh_systematic_rel)
    # The same Σc and parameters as the pipeline's constrained fit.
    assert fit.viscosity_sum == pytest.approx(out[0][0].constrained.viscosity_sum, rel=1e-5)
