"""Analytic shortcuts of §IV-B (rheosim.fe.quasistatic) against closed forms."""

import numpy as np
import pytest
from scipy.integrate import quad

from rheosim.errors import ProtocolError
from rheosim.fe.body import Body
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic, residual_scale
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress

W, H, THICK = 0.06, 0.02, 0.03


def _plate_force(model, g, t, speed, push_time):
    """Eqs. 31-32 plate force: g times the 1D ramp-hold stress at strain rate V (N); F(0) = 0
    (the plate at rest, the FE's first sample) where the closed form has the limit c_d V."""
    t = np.asarray(t, dtype=float)
    return g * np.where(t > 0.0, ramp_hold_stress(model, t, speed, push_time), 0.0)


@pytest.mark.parametrize("pattern", ["right", "crossed"])
def test_homogeneous_push_field_and_g_are_exact(pattern):
    """Full-width slip plate on a roller floor: uniaxial plane-strain compression,
    v_y = −V y/H, v_x = V γ/(1−γ)(x − x_c)/H, g = W h /(H (1−γ²)) (σ_xx = 0, plane strain)."""
    mesh = rectangle_mesh(W, H, 6, 3, pattern)
    qs = QuasiStatic.build(Body(mesh, THICK, 1000.0), W, W / 2, contact="slip", floor="rollers")
    for gamma in (0.0, 0.29, 0.45):
        v = qs.push_velocity(gamma, speed=2e-3)
        x, y = mesh.nodes.T
        assert np.allclose(v[:, 1], -2e-3 * y / H, atol=1e-15)
        assert np.allclose(v[:, 0], 2e-3 * gamma / (1 - gamma) * (x - W / 2) / H, atol=1e-15)
        assert qs.plate_force_factor(gamma) == pytest.approx(W * THICK / (H * (1 - gamma**2)),
                                                             rel=1e-12)


def test_ramp_hold_plate_force_closed_form_and_integral():
    model = ParallelModel(E=(1e4, 3e4), c=(2e5, 6e3), dashpot=1e3, spring=50.0)
    g, V, tp = 0.05, 1e-3, 5.0
    t = np.array([0.0, 1.0, 5.0, 5.0 + 1e-12, 30.0])
    F = _plate_force(model, g, t, V, tp)
    r = np.array([1e4 / 2e5, 3e4 / 6e3])
    c = np.array([2e5, 6e3])
    push = lambda s: g * (np.sum(c * V * (1 - np.exp(-r * s))) + 1e3 * V + 50 * V * s)  # noqa: E731
    hold = lambda s: g * (np.sum(c * V * (1 - np.exp(-r * tp)) * np.exp(-r * (s - tp)))  # noqa: E731
                          + 50 * V * tp)
    assert F[0] == 0.0
    assert F[1] == pytest.approx(push(1.0), rel=1e-14)
    assert F[2] == pytest.approx(push(5.0), rel=1e-14)  # t_p belongs to the push (left limit)
    assert F[3] == pytest.approx(hold(5.0), rel=1e-10)
    assert F[4] == pytest.approx(hold(30.0), rel=1e-14)


def test_residual_scale_is_eq27_for_linear_and_weights_dual_moduli():
    V, tp, th = 1e-3, 5.0, 60.0
    lin = ParallelModel(E=(1e4, 3e4), c=(2e5, 6e3), dashpot=1e3)
    sigma = lambda s: _plate_force(lin, 1.0, np.array([s]), V, tp)[0]  # noqa: E731
    integral = quad(sigma, 0, tp, limit=200)[0] + quad(sigma, tp, tp + th, limit=200)[0]
    assert residual_scale(lin, V, tp, th) == pytest.approx(integral / lin.viscosity_sum, rel=1e-9)
    # dual moduli: ε(∞) = [Σ c⁻_i (1/c⁺_i)∫σ_i + c_d⁻ V t_p] / Σ c⁻, checked branch by branch
    dual = ParallelModel(E=(1e4, 3e4), c=(2e5, 6e3), dashpot=1e3, alpha=(1.5e5, -2e3),
                         dashpot_alpha=500.0)
    num = 0.0
    for E, cp, cm in zip(dual.E, dual.loading().c, dual.unloading().c, strict=True):
        one = ParallelModel(E=(E,), c=(cp,))
        s = lambda q: _plate_force(one, 1.0, np.array([q]), V, tp)[0]  # noqa: B023,E731
        num += cm / cp * (quad(s, 0, tp)[0] + quad(s, tp, tp + th, limit=200)[0])
    num += (1e3 - 500.0) * V * tp
    den = sum(dual.unloading().c) + 500.0
    assert residual_scale(dual, V, tp, th) == pytest.approx(num / den, rel=1e-9)
    assert residual_scale(ParallelModel(E=(1e4,), c=(1e5,), spring=10.0), V, tp, th) == 0.0


def test_residual_shape_is_scalar_times_push_field():
    mesh = rectangle_mesh(W, H, 12, 4, "crossed")
    qs = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2)
    g = qs.plate_force_factor(0.3)
    u = qs.residual_shape(0.3, force_integral=2.0, viscosity_sum=4e5)
    assert np.allclose(u, 2.0 / (4e5 * g) * qs.push_velocity(0.3, 1.0), rtol=1e-14)
    # the plate nodes sink by exactly the residual depth
    assert np.allclose(u[qs.sets.plate, 1], -2.0 / (4e5 * g))


def test_plate_off_the_body_is_rejected():
    mesh = rectangle_mesh(W, H, 6, 2)
    with pytest.raises(ProtocolError, match="wider than the body"):
        # a platen off the whole top
        QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.07, W / 2 + 0.01)
    with pytest.raises(ProtocolError, match="off the body"):
        QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, 0.055)
    with pytest.raises(ProtocolError, match="contact"):
        QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2, contact="glue")
