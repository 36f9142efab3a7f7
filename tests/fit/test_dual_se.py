"""Standard errors of the dual-moduli unloading viscosities and α_i (delta method through the
residual constraint) against a Monte-Carlo propagation of the same input covariance.

Inputs: the free force fit of noisy analytic Table II data (its covariance of log E_i, log c_i⁺)
and the measured residual depth with a 2 % SE. The Monte Carlo draws the inputs from that
Gaussian (in log space, as the delta method linearises) and re-solves the min-log-drop rule
exactly: it checks the linearisation and the differentiation, independently of the central
differences used in ``rheosim.fit.dual``.
"""

import numpy as np
import pytest

from rheosim.fe.protocol import push_hold_release
from rheosim.fit.dual import _rule_member, fit_dual
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain

TABLE2 = ParallelModel(E=(1.0553e4, 3.7340e4), c=(6.6093e6, 7.8618e4), alpha=(6.6027e6, 3.7403e4))
V, T_P, T_H, G = 1e-3, 5.0, 60.0, 0.05
PROTOCOL = push_hold_release(V, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
TIME = np.linspace(0.0, T_P + T_H, 401)[1:]
REL_S = 0.02


@pytest.fixture(scope="module")
def free_fit():
    f = surrogate_force(TABLE2, TIME, G, V, T_P)
    noisy = f + 0.01 * f.max() * np.random.default_rng(11).normal(size=TIME.size)
    return fit_force(TIME, noisy, G, PROTOCOL)


@pytest.mark.parametrize(("tau", "draws", "rtol"), [(None, 300, 0.15), (2.0, 80, 0.25)],
                         ids=["complete recovery", "final shape 2 s after release"])
def test_alpha_se_matches_monte_carlo_propagation(free_fit, tau, draws, rtol):
    """rtol: the SD of `draws` samples scatters by 1/sqrt(2 draws) (4 %, 8 %), plus the
    curvature of c⁺ = exp(log c⁺) at the slow layer's 15 % SE (~2 %): 3 SDs and margin."""
    s = float(recovery_strain(TABLE2, V, T_P, T_H, tau if tau else 1e6))
    d = fit_dual(free_fit, s, tau, residual_depth_se=REL_S * s)
    assert d.rule == "min-log-drop"
    # Branch 2 stays on the bound α_2 = 0 (the rule keeps c_2⁻ = c_2⁺): no SE, said why.
    assert d.alpha_se[1] is None and "one-sided" in d.se_note
    assert d.unloading_c_se[1] == pytest.approx(free_fit.standard_errors[3], rel=1e-3)
    assert "ratios of the c_i-" in d.se_note

    rel = free_fit.standard_errors / free_fit.values
    cov = np.zeros((5, 5))
    cov[:4, :4] = free_fit.correlation * np.outer(rel, rel)
    cov[4, 4] = REL_S**2
    p0 = np.append(np.log(free_fit.values), np.log(s))
    rng = np.random.default_rng(5)
    alpha, c_minus = [], []
    for p in rng.multivariate_normal(p0, cov, size=draws):
        e = np.exp(p)
        z = _rule_member(ParallelModel(E=tuple(e[:2]), c=tuple(e[2:4])), V, T_P, T_H, e[4],
                         tau)[0]
        c_minus.append(e[2:4] * np.exp(z))
        alpha.append(0.5 * e[2:4] * (1 - np.exp(z)))
    sd_alpha = np.std(alpha, axis=0, ddof=1)
    sd_cm = np.std(c_minus, axis=0, ddof=1)
    assert d.alpha_se[0] == pytest.approx(sd_alpha[0], rel=rtol)
    assert d.unloading_c_se[0] == pytest.approx(sd_cm[0], rel=rtol)
    assert sd_alpha[1] < 1e-9 * sd_alpha[0]  # the bound branch never moved (one-sided at 0)


def test_recovery_history_rule_says_why_no_se(free_fit):
    tau = np.array([1.0, 3.0, 10.0, 30.0])
    depth = recovery_strain(TABLE2, V, T_P, T_H, tau)
    d = fit_dual(free_fit, float(depth[-1]), 30.0, recovery_time=tau, recovery_depth=depth)
    assert d.rule == "recovery-history" and d.alpha_se == (None, None)
    assert "not propagated" in d.to_dict()["se_note"]
