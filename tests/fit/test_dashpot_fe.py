"""A 5-element material (two Maxwell layers + parallel dashpot, Eqs. 15-17, 20-21) on FE data:
the dashpot is fitted (Eq. 20's jump at t_p) and Σc from the residual shape includes it."""

import numpy as np
import pytest

from rheosim.fit.options import FitOptions, ShapeOptions
from rheosim.fit.pipeline import fit_experiment
from rheosim.physics.models import ParallelModel

from .synthetic import PROTOCOL, simulate_experiment

TRUTH = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4), dashpot=5e4)
VALUES = np.array([1.5e4, 4e4, 3e5, 4e4, 5e4])  # E1, E2, c1, c2, c_d


@pytest.fixture(scope="module")
def exp():
    return simulate_experiment(TRUTH, 0.3)


def test_noise_free_five_element_recovery(exp):
    f, md = exp.noisy(np.random.default_rng(0), force_noise=0.0, marker_noise=0.0)
    r = fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, options=FitOptions(dashpot=True),
                       shape_options=ShapeOptions(mesh="as-given"))
    assert r.free.parameter_names == ("E1", "E2", "c1", "c2", "c_d")
    np.testing.assert_allclose(r.free.values, VALUES, rtol=0.005)
    assert r.shape.viscosity_sum == pytest.approx(TRUTH.viscosity_sum, rel=0.005)  # c1+c2+c_d


def test_noisy_five_element_recovery_within_reported_errors(exp):
    f, md = exp.noisy(np.random.default_rng(1))
    r = fit_experiment(exp.quasi, md, exp.time, f, PROTOCOL, options=FitOptions(dashpot=True),
                       shape_options=ShapeOptions(mesh="as-given"))
    tol = np.maximum(3 * r.free.standard_errors, 0.01 * VALUES)
    assert np.all(np.abs(r.free.values - VALUES) <= tol)
    assert r.shape.viscosity_sum == pytest.approx(TRUTH.viscosity_sum, rel=0.03)
    assert abs(r.shape.poisson - 0.3) <= 0.005
    # Fixed-Σc mode keeps the dashpot inside the sum.
    assert r.constrained.model.viscosity_sum == pytest.approx(r.shape.viscosity_sum, rel=1e-9)
