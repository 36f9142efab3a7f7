"""Dual-moduli fit on analytic data (Table II sweets): the rule, finite-time matching, history."""

import numpy as np
import pytest

from rheosim.errors import FitError
from rheosim.fit.dual import fit_dual
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import hold_end_viscous_strains, recovery_strain, residual_strain

TABLE2 = ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4), alpha=(6.6027e6, 3.7403e4))
V, T_P, T_H, G = 1e-3, 5.0, 60.0, 0.05
TIME = np.linspace(0.0, T_P + T_H, 1301)[1:]


@pytest.fixture(scope="module")
def free_fit():
    return fit_force(TIME, surrogate_force(TABLE2, TIME, G, V, T_P), G, V, T_P, T_H)


def test_free_fit_sees_the_loading_viscosities(free_fit):
    # c + α of Table II is Table I's first sweets set (1e-6: optimiser tolerance on exact data).
    np.testing.assert_allclose(free_fit.model.c, [1.3212e7, 1.16021e5], rtol=1e-6)


def test_complete_recovery_member_is_the_minimal_log_change(free_fit):
    s = residual_strain(TABLE2, V, T_P, T_H)
    d = fit_dual(free_fit, s, None)
    assert d.residual_depth_model == pytest.approx(s, rel=1e-9)
    # For n = 2 the constraint fixes z_fast − z_slow = D; the smallest Σz² is z = ±D/2.
    x = hold_end_viscous_strains(free_fit.model, V, T_P, T_H)
    cp = np.asarray(free_fit.model.c)
    D = np.log(cp[0] * (s - x[0]) / (cp[1] * (x[1] - s)))
    z = np.log(d.unloading_c / cp)
    np.testing.assert_allclose(z, [-D / 2, D / 2], rtol=1e-6)
    np.testing.assert_allclose(d.model.loading().c, cp, rtol=1e-12)


def test_finite_measurement_time_is_matched_at_that_time(free_fit):
    s20 = float(recovery_strain(TABLE2, V, T_P, T_H, 20.0))
    d = fit_dual(free_fit, s20, 20.0)
    assert float(recovery_strain(d.model, V, T_P, T_H, 20.0)) == pytest.approx(s20, rel=1e-6)
    # This member is still recovering at 20 s: the report says by how much (several %).
    assert abs(d.remaining_recovery) > 0.01
    assert d.residual_depth_limit != pytest.approx(s20, rel=1e-3)


def test_recovery_history_recovers_table_2(free_fit):
    tau = np.linspace(0.0, 200.0, 41)
    hist = recovery_strain(TABLE2, V, T_P, T_H, tau)
    d = fit_dual(free_fit, float(hist[-1]), 200.0, tau, hist)
    assert d.rule == "recovery-history"
    np.testing.assert_allclose(d.model.c, TABLE2.c, rtol=1e-4)
    np.testing.assert_allclose(d.model.alpha, TABLE2.alpha, rtol=1e-4)


def test_unreachable_residual_is_an_error(free_fit):
    with pytest.raises(FitError, match="not reachable"):
        fit_dual(free_fit, 6e-3)
    with pytest.raises(FitError, match="not reachable"):
        fit_dual(free_fit, 1e-5)
