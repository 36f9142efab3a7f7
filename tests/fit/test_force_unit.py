"""Unit checks of the force fit that need no FE engine: Jacobians, exact recovery, errors.

Synthetic data here come from the analytic Eqs. 31-32 themselves, so they check the optimiser and
the derivatives, not the physics (the FE-based recovery tests are in test_force_fe.py).
"""

import numpy as np
import pytest

from rheosim.errors import DataError, FitError
from rheosim.fe.protocol import push_hold_release
from rheosim.fit import force as F
from rheosim.fit import force_model as FM
from rheosim.fit.options import FitOptions
from rheosim.physics.models import ParallelModel

T_P, T_H, SPEED, G = 5.0, 60.0, 1e-3, 0.05
PROTOCOL = push_hold_release(SPEED, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
TIME = np.linspace(0.0, T_P + T_H, 1301)[1:]


def _central_diff(fun, x, h=1e-6):
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.column_stack(cols)


def test_basis_matches_eqs_31_32():
    r = np.array([0.02, 1.5])
    phi, dphi = F.force_basis(TIME, r, T_P)
    t = TIME[:, None]
    expect = np.where(t <= T_P, 1 - np.exp(-r * t), (1 - np.exp(-r * T_P)) * np.exp(-r * (t - T_P)))
    np.testing.assert_allclose(phi, expect, rtol=1e-12, atol=1e-15)
    # ∂φ/∂log r by central differences in log r; 1e-7 relative is the FD truncation level.
    num = np.column_stack([
        (F.force_basis(TIME, r * np.exp(1e-6 * (np.arange(2) == k)), T_P)[0][:, k]
         - F.force_basis(TIME, r * np.exp(-1e-6 * (np.arange(2) == k)), T_P)[0][:, k]) / 2e-6
        for k in range(2)
    ])
    np.testing.assert_allclose(dphi, num, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("dashpot,fixed", [(False, None), (True, None), (False, 2e6), (True, 2e6)])
def test_full_jacobian_matches_finite_differences(dashpot, fixed):
    rng = np.random.default_rng(3)
    y = rng.random(TIME.size)
    prob = FM.ForceProblem(TIME, y, G * SPEED, T_P, 2, dashpot, fixed, 1.0)
    m = 2 + int(dashpot)
    x = np.concatenate([np.log([0.01, 0.7]), rng.normal(size=m if fixed is None else m - 1)
                        + (np.log(1e5) if fixed is None else 0.0)])
    np.testing.assert_allclose(prob.jacobian(x), _central_diff(prob.residual, x), rtol=1e-5,
                               atol=1e-7 * np.abs(prob.jacobian(x)).max())


def test_varpro_jacobian_matches_finite_differences():
    model = ParallelModel(E=(1e4, 4e4), c=(1e6, 5e4))
    rng = np.random.default_rng(4)
    y = F.surrogate_force(model, TIME, G, SPEED, T_P) * (1 + 0.05 * rng.standard_normal(TIME.size))
    prob = FM.ForceProblem(TIME, y, G * SPEED, T_P, 2, False, None, y.max())
    x = np.log([0.02, 0.5])
    J = prob.varpro(x)[1]
    np.testing.assert_allclose(J, _central_diff(lambda z: prob.varpro(z)[0], x), rtol=1e-5,
                               atol=1e-8 * np.abs(J).max())


@pytest.mark.parametrize(
    "model",
    [
        ParallelModel(E=(2e4,), c=(3e5,)),
        ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4)),
        ParallelModel(E=(1e4, 3e4, 8e4), c=(2e6, 2e5, 2e4)),
        ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4), dashpot=2e4),
    ],
)
def test_noise_free_analytic_data_recovered_exactly(model):
    y = F.surrogate_force(model, TIME, G, SPEED, T_P)
    fit = F.fit_force(TIME, y, G, PROTOCOL,
                      options=FitOptions(n_layers=model.n, dashpot=model.dashpot > 0))
    # Exact data: only the optimiser's tolerance limits the agreement (1e-6 relative).
    np.testing.assert_allclose(fit.model.E, model.E, rtol=1e-6)
    np.testing.assert_allclose(fit.model.c, model.c, rtol=1e-6)
    assert fit.model.dashpot == pytest.approx(model.dashpot, rel=1e-6, abs=1e-9)
    assert fit.r_squared > 1 - 1e-12
    assert fit.n_reached_best >= 1


def test_fixed_sum_mode_keeps_the_sum_and_recovers_a_consistent_truth():
    model = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
    y = F.surrogate_force(model, TIME, G, SPEED, T_P)
    fit = F.fit_force(TIME, y, G, PROTOCOL, viscosity_sum=model.viscosity_sum)
    np.testing.assert_allclose(fit.model.c, model.c, rtol=1e-6)
    assert fit.model.viscosity_sum == pytest.approx(model.viscosity_sum, rel=1e-12)
    # A wrong sum gives a strictly worse fit, and the sum is still honoured exactly.
    bad = F.fit_force(TIME, y, G, PROTOCOL, viscosity_sum=0.3 * model.viscosity_sum)
    assert bad.model.viscosity_sum == pytest.approx(0.3 * model.viscosity_sum, rel=1e-12)
    assert bad.cost > 1e3 * max(fit.cost, 1e-12)
    assert bad.n_free == 3


def test_canonical_order_is_slowest_first():
    model = ParallelModel(E=(4e4, 1.5e4), c=(4e4, 3e5))  # fast layer given first
    y = F.surrogate_force(model, TIME, G, SPEED, T_P)
    fit = F.fit_force(TIME, y, G, PROTOCOL)
    assert fit.model.relaxation_times[0] > fit.model.relaxation_times[1]
    assert fit.parameter_names == ("E1", "E2", "c1", "c2")
    d = fit.to_dict()
    assert set(d["parameters"]) == {"E1", "E2", "c1", "c2"}
    assert isinstance(d["cost_N2"], float) and isinstance(d["correlation"][0][0], float)


def test_standard_errors_of_a_one_layer_fit_match_monte_carlo():
    # Independent check of s²(JᵀJ)⁻¹ and the delta method: 200 noise draws on analytic data.
    # Relative sampling error of a standard deviation from 200 draws is 1/√400 = 5%: allow 15%.
    model = ParallelModel(E=(2e4,), c=(3e5,))
    f = F.surrogate_force(model, TIME, G, SPEED, T_P)
    rng = np.random.default_rng(11)
    vals, ses = [], []
    for _ in range(200):
        fit = F.fit_force(TIME, f + 0.01 * f.max() * rng.standard_normal(f.size), G, PROTOCOL,
                          options=FitOptions(n_layers=1, n_starts=1))
        vals.append(fit.values)
        ses.append(fit.standard_errors)
    spread = np.std(vals, axis=0, ddof=1)
    np.testing.assert_allclose(spread, np.mean(ses, axis=0), rtol=0.15)


def test_select_layers_prefers_the_true_number():
    model = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
    f = F.surrogate_force(model, TIME, G, SPEED, T_P)
    y = f + 0.01 * f.max() * np.random.default_rng(5).standard_normal(f.size)
    sel = F.select_layers(TIME, y, G, PROTOCOL, max_layers=3)
    assert [fit.model.n for fit in sel.fits] == [1, 2, 3]
    assert sel.best_bic == 2
    assert sel.aic[1] < sel.aic[0]


def test_input_errors():
    y = np.ones(TIME.size)
    with pytest.raises(DataError, match="strictly increasing"):
        F.fit_force(TIME[::-1], y, G, PROTOCOL)
    with pytest.raises(DataError, match="finite"):
        F.fit_force(TIME, np.where(TIME > 3, np.nan, 1.0), G, PROTOCOL)
    with pytest.raises(DataError, match="need more than"):
        F.fit_force(TIME[:4], y[:4], G, PROTOCOL)
    with pytest.raises(FitError, match="n_layers"):
        F.fit_force(TIME, y, G, PROTOCOL, options=FitOptions(n_layers=0))
    with pytest.raises(FitError, match="viscosity_sum"):
        F.fit_force(TIME, y, G, PROTOCOL, viscosity_sum=-1.0)
    with pytest.raises(FitError, match="bounds"):
        F.fit_force(TIME, y, G, PROTOCOL, options=FitOptions(bounds=(10.0, 1.0)))
    with pytest.raises(FitError, match="g must be"):
        F.fit_force(TIME, y, 0.0, PROTOCOL)


def test_t_quantile_equals_scipy_stats():
    """stats.t_quantile (scipy.special.stdtrit, no scipy.stats import) vs scipy.stats.t.ppf."""
    from scipy.stats import t as student_t

    from rheosim.fit.stats import t_quantile

    for dof in (1, 2, 7, 40, 5000):
        assert t_quantile(dof) == pytest.approx(student_t.ppf(0.975, dof), rel=1e-12)
    assert t_quantile(10, 0.9) == pytest.approx(student_t.ppf(0.95, 10), rel=1e-12)


def test_fits_refuse_a_protocol_that_is_not_push_hold():
    """Eqs. 31-34 hold for push-hold only: a cyclic protocol is refused with a clear message."""
    from rheosim.errors import ProtocolError
    from rheosim.fe.protocol import Phase, Protocol

    cyclic = Protocol((Phase("push", T_P, SPEED), Phase("hold", T_H), Phase("push 2", T_P, SPEED),
                       Phase("hold 2", T_H)), plate_width=1.0, plate_center=0.5)
    with pytest.raises(ProtocolError, match="push-hold protocol"):
        F.fit_force(TIME, np.ones(TIME.size), G, cyclic)
    assert PROTOCOL.require_push_hold() is PROTOCOL
