"""Joint fit's standard errors (sandwich through the joint Jacobian) against a Monte-Carlo spread.

Analytic data (surrogate force of a clay-like two-layer model, its exact recovery depth), so
the only errors are the drawn ones: 1 % force noise, 2 % residual-depth noise, 0.5 % g error.
"""

import numpy as np
import pytest

from rheosim.fe.protocol import push_hold_release
from rheosim.fit.force import fit_force, surrogate_force
from rheosim.fit.joint import JointErrors, fit_joint
from rheosim.fit.options import FitOptions
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import recovery_strain

TRUTH = ParallelModel(E=(3.2e4, 7.2e4), c=(1.33e7, 7.0e5))
G, V, T_P, T_H, TAU = 0.03, 1e-3, 5.0, 60.0, 200.0
PROTOCOL = push_hold_release(V, T_P, T_H, 1.0, 1.0, 0.5)  # the fits read V, t_p, t_h
TIME = np.linspace(0.0, T_P + T_H, 201)[1:]
F0 = surrogate_force(TRUTH, TIME, G, V, T_P)
S0 = float(recovery_strain(TRUTH, V, T_P, T_H, TAU))
SIG_F, REL_S, REL_G = 0.01 * float(F0.max()), 0.02, 0.005


def _draw(rng, bias):
    f = F0 * np.exp(REL_G * rng.normal()) + SIG_F * rng.normal(size=TIME.size)
    s = S0 * (1 + bias) * (1 + REL_S * rng.normal())
    ff = fit_force(TIME, f, G, PROTOCOL, options=FitOptions(n_layers=2, n_starts=4))
    return fit_joint(ff, TIME, f, s, TAU, weight=0.5,
                     errors=JointErrors(residual_depth_se=REL_S * s, g_se=REL_G * G))


def test_joint_standard_errors_match_the_monte_carlo_spread():
    """A strong conflict (measured depth 4× the force model's): the compromise leaves large
    residuals, so the Gauss-Newton H = KᵀK would be wrong (measured: SEs off by −36..+43 %);
    the full-Hessian sandwich must match the spread of 100 draws within 20 % (the SD of 100
    draws itself scatters by ~7 %)."""
    rng = np.random.default_rng(7)
    fits = [_draw(rng, bias=3.0) for _ in range(100)]
    logs = np.log([j.values for j in fits])
    mc_sd = logs.std(axis=0, ddof=1)
    se = np.mean([j.standard_errors / j.values for j in fits], axis=0)
    np.testing.assert_allclose(se, mc_sd, rtol=0.2)
    j = fits[0]
    assert j.parameter_names == ("E1", "E2", "c1", "c2")
    tau = np.array(j.model.c) / np.array(j.model.E)
    assert tau[0] > tau[1]  # canonical order, slowest first (as ForceFit)
    d = j.to_dict()
    assert d["parameters"]["c1"]["standard_error"] == pytest.approx(j.standard_errors[2])
    lo, hi = d["parameters"]["c1"]["ci95"]
    assert lo < d["parameters"]["c1"]["value"] < hi
