"""Dual-moduli fit on analytic data (Table II sweets): the rule, finite-time matching, history."""

import numpy as np
import pytest

from rheosim.errors import FitError
from rheosim.fe.protocol import push_hold_release
from rheosim.fit.dual import fit_dual
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import hold_end_viscous_strains, recovery_strain, residual_strain

TABLE2 = ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4), alpha=(6.6027e6, 3.7403e4))
V, T_P, T_H, G = 1e-3, 5.0, 60.0, 0.05
PROTOCOL = push_hold_release(V, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
TIME = np.linspace(0.0, T_P + T_H, 1301)[1:]


@pytest.fixture(scope="module")
def free_fit():
    return fit_force(TIME, surrogate_force(TABLE2, TIME, G, V, T_P), G, PROTOCOL)


def test_free_fit_sees_the_loading_viscosities(free_fit):
    # c + α of Table II is Table I's first sweets set (1e-6: optimiser tolerance on exact data).
    np.testing.assert_allclose(free_fit.model.c, [1.3212e7, 1.16021e5], rtol=1e-6)


def test_complete_recovery_member_is_the_minimal_log_drop(free_fit):
    s = residual_strain(TABLE2, V, T_P, T_H)
    d = fit_dual(free_fit, s, None)
    assert d.rule == "min-log-drop" and "alpha_i >= 0" in d.to_dict()["rule_description"]
    assert d.residual_depth_model == pytest.approx(s, rel=1e-9)
    # For n = 2 the constraint fixes z_fast − z_slow = D. With z ≤ 0 (α ≥ 0) the smallest Σz²
    # lowers only the branch on the wrong side: z = (−D, 0) for D > 0, (0, D) for D < 0.
    x = hold_end_viscous_strains(free_fit.model, V, T_P, T_H)
    cp = np.asarray(free_fit.model.c)
    D = np.log(cp[0] * (s - x[0]) / (cp[1] * (x[1] - s)))
    z = np.log(d.unloading_c / cp)
    expected = [-D, 0.0] if D > 0 else [0.0, D]
    np.testing.assert_allclose(z, expected, atol=1e-6)
    np.testing.assert_allclose(d.model.loading().c, cp, rtol=1e-12)
    # Every α ≥ 0 (the old symmetric rule gave α2 < 0 by construction). On Table II's data the
    # rule puts the whole drop on the slow layer: α1 = 6.5967e6 vs Table II's 6.6027e6 (0.1%,
    # the free fit's c1+ is 0.1% off on these exactly sampled data too), α2 = 0 vs 3.7403e4
    # (the final shape alone cannot tell; the recovery history can: test below).
    assert np.all(np.asarray(d.model.alpha) >= 0.0)
    assert d.model.alpha[0] == pytest.approx(TABLE2.alpha[0], rel=0.005)
    assert d.model.alpha[1] == pytest.approx(0.0, abs=1e-6 * TABLE2.alpha[1])


def test_finite_measurement_time_is_matched_at_that_time(free_fit):
    # Table II's member recovers with rates ~0.1-1/s; at 0.5 s after release it is mid-way.
    tm = 0.5
    s_m = float(recovery_strain(TABLE2, V, T_P, T_H, tm))
    d = fit_dual(free_fit, s_m, tm)
    assert float(recovery_strain(d.model, V, T_P, T_H, tm)) == pytest.approx(s_m, rel=1e-6)
    assert np.all(np.asarray(d.model.alpha) >= -1e-9 * np.asarray(d.model.c))
    limit = residual_strain(d.model, V, T_P, T_H)
    assert d.residual_depth_limit == pytest.approx(limit, rel=1e-12)
    assert d.remaining_recovery == pytest.approx((s_m - limit) / limit, rel=1e-6)
    # This member is still recovering at τ_m: the report says by how much (several %).
    assert abs(d.remaining_recovery) > 0.01


@pytest.mark.parametrize("target_fraction", [0.3, 0.9])
def test_remaining_recovery_sign_follows_the_springback(free_fit, target_fraction):
    """A negative remaining recovery is the model's, not a sign slip: at release the depth
    springs back to the E-weighted mean of the branch viscous strains, then moves monotonically
    (n = 2: one exponential) to the c⁻-weighted mean s(∞), from below when the springback
    undershoots it."""
    x = hold_end_viscous_strains(free_fit.model, V, T_P, T_H)
    E = np.asarray(free_fit.model.E)
    springback = float(E @ x / E.sum())
    s = x.min() + target_fraction * (x.max() - x.min())  # one target each side of springback
    d = fit_dual(free_fit, s, 3.0)
    tau = np.linspace(0.0, 50.0, 501)
    curve = recovery_strain(d.model, V, T_P, T_H, tau)
    assert curve[0] == pytest.approx(springback, rel=1e-9)  # independent of c⁻
    steps = np.diff(curve)
    assert np.all(steps >= -1e-15) or np.all(steps <= 1e-15)  # monotone
    assert np.sign(d.remaining_recovery) == np.sign(springback - d.residual_depth_limit)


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
