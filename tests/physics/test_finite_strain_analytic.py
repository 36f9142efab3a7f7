"""The analytic tangent and sensitivities of rheosim.physics.finite_strain against the complex-step
chain rule they replaced (tests/physics/finite_complex_step_reference.py, the previous
implementation kept verbatim).

Both are exact derivatives of the same discrete update: the complex step (h = 1e-30) has no
truncation error, and they linearise at the same Newton iterate or, when the local solve takes
its last correction without a new Jacobian (below 1e-9 relative, _finite_flow._ACCEPT_TOL), at
iterates up to 1e-9 apart; so the agreement is asserted at 1e-8 relative to each block's
largest entry (observed ≤ 4e-10, ~1e-15 at a shared iterate). A wrong term is O(1) relative.
Central differences of the whole update stay in test_finite_strain.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.physics import finite_strain as fs
from rheosim.physics.models import ParallelModel

from . import finite_complex_step_reference as cs
from .test_finite_strain import LAWS, _near

TOL = 1e-8
BLOCKS = ("P", "A", "state", "dP_dpred", "dstate_df", "dstate_dpred")


def _rel(a, b):
    scale = np.max(np.abs(b))
    return np.max(np.abs(a - b)) / scale if scale > 0 else np.max(np.abs(a))


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("far", [False, True])
@pytest.mark.parametrize("beta", [0.0, 0.2, 50.0])
def test_tangent_and_blocks_equal_the_complex_step_chain_rule(name, far, beta):
    law = LAWS[name]
    rng = np.random.default_rng(21)
    f, pred = _near(rng, law, 7, far)
    a = fs.respond(law, f, pred, beta, sensitivities=True)
    b = cs.respond(law, f, pred, beta, sensitivities=True)
    for key in BLOCKS:
        assert _rel(getattr(a, key), getattr(b, key)) < TOL, key
    dP, ds = fs.parameter_sensitivity(law, f, pred, beta, a)
    dP_cs, ds_cs = cs.parameter_sensitivity_cs(law, f, pred, beta, b)
    assert _rel(dP, dP_cs) < TOL
    assert _rel(ds, ds_cs) < TOL


@pytest.mark.parametrize("model", [
    ParallelModel(E=(2.0e4,), c=(5.0e3,)),                           # one branch, nothing else
    ParallelModel(E=(1.0e4, 3.0e4, 5.0e4), c=(1.0e4, 3.0e5, 1.0e3), spring=5.0e3),
    ParallelModel(E=(), c=(), spring=5.0e3, dashpot=1.0e3),           # no Maxwell branch
])
@pytest.mark.parametrize("stiffening", [fs.Stiffening(), fs.Stiffening("mooney-rivlin", 0.6)])
def test_other_model_layouts_equal_the_complex_step_chain_rule(model, stiffening):
    """Branch counts 0, 1 and 3, with and without spring and dashpot, γ = 0.45 and −0.3."""
    for gamma in (0.45, -0.3):
        law = fs.FiniteLaw(model, gamma, stiffening)
        rng = np.random.default_rng(22)
        f, pred = _near(rng, law, 5, True)
        a = fs.respond(law, f, pred, 0.1, sensitivities=True)
        b = cs.respond(law, f, pred, 0.1, sensitivities=True)
        for key in BLOCKS:
            assert _rel(getattr(a, key), getattr(b, key)) < TOL, (key, gamma)
        dP, ds = fs.parameter_sensitivity(law, f, pred, 0.1, a)
        dP_cs, ds_cs = cs.parameter_sensitivity_cs(law, f, pred, 0.1, b)
        assert _rel(dP, dP_cs) < TOL and _rel(ds, ds_cs) < TOL


def test_blocks_of_points_join_seamlessly():
    """More points than one block (respond splits them): the same values as point by point."""
    from rheosim.physics import _finite_update as fu
    law = LAWS["neo-hookean"]
    n = fu._block_size(law) + 7
    rng = np.random.default_rng(23)
    f, pred = _near(rng, law, n, True)
    a = fs.respond(law, f, pred, 0.2, sensitivities=True)
    idx = [0, n // 2, n - 1]
    b = fs.respond(law, f[idx], pred[idx], 0.2, sensitivities=True)
    for key in BLOCKS:
        np.testing.assert_allclose(getattr(a, key)[idx], getattr(b, key), rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(getattr(b, key))))


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("beta", [0.0, 0.2])
def test_plane_stress_iteration_values_are_the_full_responses(name, beta):
    """zz_response (the plane-stress Newton's P_zz and A_zz, one tangent direction) equals
    respond's P[:, 4] and A[:, 4, 4]; started from b_e at a nearby F_zz (the warm start of the
    loop) it reaches the same b_e. Both to round-off of the Newton tolerance, 1e-12."""
    from rheosim.physics import _finite_update as fu
    law = LAWS[name]
    rng = np.random.default_rng(24)
    f, pred = _near(rng, law, 6, True)
    r, be = fu.respond_and_be(law, f, pred, beta, False)
    Pzz, Azz, be_zz = fu.zz_response(law, f, pred, beta)
    np.testing.assert_allclose(Pzz, r.P[:, 4], rtol=1e-12, atol=1e-12 * np.max(np.abs(r.P)))
    np.testing.assert_allclose(Azz, r.A[:, 4, 4], rtol=1e-12)
    g = f.copy()
    g[:, 4] *= 1.01
    _, _, be_near = fu.zz_response(law, g, pred, beta)
    _, _, be_warm = fu.zz_response(law, f, pred, beta, be_near)
    for a, b in zip(be_warm, be, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
