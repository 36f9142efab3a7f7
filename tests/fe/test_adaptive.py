"""Error-controlled time stepping (issue 10, "Must show"): accuracy against a fine fixed-step
reference and the closed forms, tolerance proportionality, no ringing, shapes at the requested
times, factorizations reused.

Tolerances: the issue's 1e-4 of the peak force against the dt = 0.01 fixed-step run in the
paper's setting; 0.1 % of the peak / of the residual depth against the quasi-static closed forms
(which leave out the inertial transients, ~1e-4 of the peak with ρ = 1200-1800 kg/m³).
"""

import numpy as np
import pytest

from rheosim.errors import ProtocolError
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.fit.force_model import surrogate_force
from rheosim.physics.models import ParallelModel

W, H, THICK = 0.06, 0.02, 0.03
V = 1e-3  # plate speed, m/s
CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))  # Table I, clay, set 1


@pytest.fixture(scope="module")
def clay_runs():
    """configs/clay.yaml's setting (ρ = 1800, γ = 0.2902, 0.02 m stick plate at the centre,
    fixed floor, t_p = 5 s, t_h = 60 s, t_r = 200 s) on a coarser mesh: fixed dt = 0.01 and
    adaptive with the default tolerances."""
    mesh = rectangle_mesh(W, H, 12, 4, "crossed", x_breaks=(0.02, 0.04))
    protocol = push_hold_release(V, 5.0, 60.0, 200.0, 0.02, W / 2)
    args = (Body(mesh, THICK, 1800.0), CLAY, 0.2902, protocol)
    fixed = simulate(*args, SolverOptions(dt=0.01), OutputOptions(every=10**6))
    adaptive = simulate(*args, output=OutputOptions(interval=5.0, final_time=250.0))
    return dict(mesh=mesh, protocol=protocol, args=args, fixed=fixed, adaptive=adaptive)


def test_default_tolerances_reproduce_the_dt_001_plate_force(clay_runs):
    fixed, adaptive = clay_runs["fixed"], clay_runs["adaptive"]
    attached = fixed.time <= 65.0
    peak = fixed.plate_force.max()
    err = np.abs(adaptive.force_at(fixed.time[attached]) - fixed.plate_force[attached])
    assert err.max() < 1e-4 * peak  # observed ~5e-5
    c = adaptive.counts
    assert c.accepted < 600 and c.rejected < 0.1 * c.accepted  # vs 26,500 fixed steps
    # the held shape comes from the state at exactly t_p + t_h
    depth = V * 5.0
    assert np.abs(adaptive.held_shape - fixed.held_shape).max() < 1e-6 * depth


def test_factorizations_are_reused(clay_runs):
    """Fixed steps: push and hold share the BDF2 factor; each phase start factorizes its two
    sub-step systems (β = h/6, h/3): 3 + 2 + 3 = 8. Adaptive: one per step size used."""
    fixed, adaptive = clay_runs["fixed"], clay_runs["adaptive"]
    assert fixed.counts.factorizations == 8 and fixed.counts.accepted == 26_500
    assert adaptive.counts.factorizations <= 40
    assert adaptive.counts.factorizations < adaptive.counts.accepted / 5


def test_shapes_at_the_requested_times(clay_runs):
    """output_interval = 5 s: shapes exactly at 0, 5, ..., 265 s (dense output), agreeing with
    the fixed-step states at those times; final_shape at final_time = 250 s."""
    s = clay_runs
    adaptive = s["adaptive"]
    assert np.allclose(adaptive.output_time, np.arange(0.0, 265.1, 5.0), rtol=0, atol=1e-12)
    ref = simulate(*s["args"], SolverOptions(dt=0.01),
                   OutputOptions(interval=5.0, final_time=250.0))
    assert np.allclose(ref.output_time, adaptive.output_time, rtol=0, atol=1e-12)
    depth = V * 5.0
    assert np.abs(adaptive.displacement - ref.displacement).max() < 1e-4 * depth
    assert np.abs(adaptive.final_shape - ref.final_shape).max() < 1e-4 * depth
    at_250 = ref.displacement[np.flatnonzero(np.isclose(ref.output_time, 250.0))[0]]
    assert np.array_equal(ref.final_shape, ref.initial_shape + at_250)
    assert adaptive.final_time == 250.0
    # recovery goes on after 250 s: the final shape is not the end shape
    assert np.abs(adaptive.displacement[-1] - at_250).max() > 1e-4 * depth


MODELS = {
    "two_maxwell": ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4)),
    "dual_moduli": ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4), alpha=(8e5, 1e4)),
    "three_layers_dashpot": ParallelModel(E=(1e4, 3e4, 2e4), c=(1e6, 3e4, 2e3), dashpot=2e4),
}


@pytest.fixture(scope="module")
def closed_form_setting():
    mesh = rectangle_mesh(W, H, 12, 4, "crossed")
    gamma, tp, th = 0.3, 2.0, 4.0
    protocol = push_hold_release(V, tp, th, 100.0, 0.02, W / 2)
    qs = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2, contact="stick", floor="fixed")
    runs = {name: simulate(Body(mesh, THICK, 1200.0), m, gamma, protocol)
            for name, m in MODELS.items()}
    return dict(gamma=gamma, tp=tp, th=th, qs=qs, runs=runs)


@pytest.mark.parametrize("name", list(MODELS))
def test_adaptive_force_and_residual_shape_match_eqs_31_32_34(closed_form_setting, name):
    s = closed_form_setting
    res, model = s["runs"][name], MODELS[name]
    g = s["qs"].plate_force_factor(s["gamma"])
    t = np.linspace(0.0, s["tp"] + s["th"], 601)
    exact = surrogate_force(model, t, g, V, s["tp"])
    assert np.abs(res.force_at(t) - exact).max() < 1e-3 * exact.max()
    expected = s["qs"].model_residual_shape(model, s["gamma"], V, s["tp"], s["th"])
    depth = np.abs(expected[:, 1]).max()
    assert np.abs(res.final_shape - res.initial_shape - expected).max() < 1e-3 * depth
    assert res.counts.accepted < 600  # ~440 at the default rtol = 1e-5 (26,500 at dt = 0.01)


def test_homogeneous_compression_adaptive():
    """Full-width slip plate on rollers: F = W·h·(V/H)/(1−γ²)·Σ c_i (1 − e^{−r_i t}) pushing,
    ·(1 − e^{−r_i t_p}) e^{−r_i (t − t_p)} holding; the push field is v_y = −V y/H."""
    gamma, tp, th = 0.2902, 5.0, 10.0
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    protocol = push_hold_release(V, tp, th, 1.0, W, W / 2, contact="slip", floor="rollers")
    res = simulate(Body(mesh, THICK, 1200.0), CLAY, gamma, protocol)
    t = np.linspace(0.0, tp + th, 301)
    r, c = np.array(CLAY.E) / np.array(CLAY.c), np.array(CLAY.c)
    shape = np.where((t <= tp)[:, None], 1.0 - np.exp(-r * t[:, None]),
                     (1.0 - np.exp(-r * tp)) * np.exp(-r * (t[:, None] - tp)))
    exact = W * THICK * (V / H) / (1 - gamma**2) * (c * shape).sum(axis=1)
    assert np.abs(res.force_at(t) - exact).max() < 2e-4 * exact.max()
    held = res.held_shape - res.initial_shape
    assert np.allclose(held[:, 1], -V * tp * mesh.nodes[:, 1] / H, atol=1e-6 * V * tp)


def test_error_follows_the_tolerance_over_three_decades():
    """Plate-force error against a fine fixed-step reference for rtol = 1e-2 … 1e-5. With the
    error per step held at the tolerance, h ∝ tol^(1/3) and the global error of a second-order
    method ∝ tol^(2/3): the fitted log-log slope must lie in [0.5, 1], each decade gaining at
    least a factor 3. A low density (1e-3 kg/m³) keeps the solution smooth on the step scale,
    as in the order test of test_solver.py (with 1200 kg/m³ the inertial transients, ~1e-5 of
    the peak, are damped rather than resolved, which is the point, and floor the comparison)."""
    mesh = rectangle_mesh(W, H, 6, 2, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e5, 3e4), dashpot=1e3)  # r = 0.1, 1 1/s
    protocol = push_hold_release(V, 1.0, 2.0, 3.0, 0.02, W / 2)
    ref = simulate(Body(mesh, THICK, 1e-3), model, 0.3, protocol, SolverOptions(dt=1 / 5120),
                   OutputOptions(every=10**6))
    peak = ref.plate_force.max()
    m = (ref.time <= 3.0) & (ref.time > 0)
    tols = np.array([1e-2, 1e-3, 1e-4, 1e-5])
    errs = []
    for rtol in tols:
        res = simulate(Body(mesh, THICK, 1e-3), model, 0.3, protocol,
                       SolverOptions(rtol=rtol, atol=1e-12))
        errs.append(np.abs(res.force_at(ref.time[m]) - ref.plate_force[m]).max() / peak)
    errs = np.array(errs)
    slope = np.polyfit(np.log(tols), np.log(errs), 1)[0]
    assert 0.5 <= slope <= 1.0, (slope, errs)
    assert np.all(errs[:-1] / errs[1:] > 3.0), errs
    assert errs[0] < 1e-2  # the error is at most the tolerance's order


def test_no_ringing_after_the_velocity_jumps_with_a_parallel_dashpot():
    """Five-element model, real density: the force samples are smooth (concave while pushing,
    convex while holding: second divided differences keep one sign) right after the jumps at
    t = 0 and t_p, and the dashpot's c_d·V·g drops out at t_p (Eqs. 31-32 on both sides)."""
    mesh = rectangle_mesh(W, H, 12, 4, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4), dashpot=2e4)
    tp, th = 2.0, 4.0
    protocol = push_hold_release(V, tp, th, 10.0, 0.02, W / 2)
    res = simulate(Body(mesh, THICK, 1200.0), model, 0.3, protocol)
    t, F = res.time, res.plate_force

    def second_divided(tt, ff):
        slope = np.diff(ff) / np.diff(tt)
        return np.diff(slope) / (tt[2:] - tt[:-2])

    push = (t > 0) & (t <= tp)
    hold = (t > tp) & (t <= tp + th)
    assert push.sum() > 5 and hold.sum() > 5
    assert np.all(second_divided(t[push], F[push]) < 0)
    assert np.all(second_divided(t[hold], F[hold]) > 0)
    g = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).plate_force_factor(0.3)
    first_hold = np.flatnonzero(hold)[0]
    exact = surrogate_force(model, t[[first_hold - 1, first_hold]], g, V, tp)
    assert np.abs(F[[first_hold - 1, first_hold]] - exact).max() < 1e-3 * exact[0]
    assert exact[0] - exact[1] > 0.5 * model.dashpot * V * g


def test_adaptive_backends_and_layer_forces_agree():
    """SuperLU gives the banded Cholesky's answer to round-off in adaptive mode too; stored
    layer forces follow the requested times."""
    mesh = rectangle_mesh(W, H, 6, 2, "right")
    model = ParallelModel(E=(1e4, 3e4), c=(1e5, 3e3))
    protocol = push_hold_release(V, 0.5, 0.5, 0.5, 0.02, W / 2)
    a = simulate(Body(mesh, THICK, 1200.0), model, 0.3, protocol,
                 output=OutputOptions(interval=0.25, layer_forces=True))
    b = simulate(Body(mesh, THICK, 1200.0), model, 0.3, protocol,
                 SolverOptions(linear_solver="superlu"),
                 OutputOptions(interval=0.25, layer_forces=True))
    assert np.array_equal(a.time, b.time)
    assert np.abs(a.plate_force - b.plate_force).max() < 1e-9 * a.plate_force.max()
    assert np.allclose(a.output_time, [0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5])
    assert a.layer_forces.shape == (7, 2, mesh.n_nodes, 2)


def test_tolerance_and_time_errors():
    mesh = rectangle_mesh(W, H, 4, 2, "right")
    model = ParallelModel(E=(1e4,), c=(1e4,))
    ok = push_hold_release(V, 1.0, 1.0, 1.0, 0.02, W / 2)
    with pytest.raises(ProtocolError, match="rtol"):
        simulate(Body(mesh, THICK, 1200.0), model, 0.3, ok, SolverOptions(rtol=0.0))
    with pytest.raises(ProtocolError, match="atol"):
        simulate(Body(mesh, THICK, 1200.0), model, 0.3, ok, SolverOptions(atol=-1.0))
    with pytest.raises(ProtocolError, match="final_time"):
        simulate(Body(mesh, THICK, 1200.0), model, 0.3, ok, output=OutputOptions(final_time=4.0))
    with pytest.raises(ProtocolError, match="output_interval"):
        simulate(Body(mesh, THICK, 1200.0), model, 0.3, ok, output=OutputOptions(interval=0.0))


def test_the_bdf2_error_constant_is_exact_on_a_cubic():
    """y' = 3t² (y = t³, y‴ = 6 constant): from exact y at t = 0, h, 2h, BDF2's step to 3h and
    the quadratic extrapolation of the three points; their difference times LTE_BDF2 is BDF2's
    true error (exactly: the error terms of both formulas are exact for a cubic)."""
    from fractions import Fraction

    from rheosim.fe.integrate import LTE_BDF2

    for h in (Fraction(1), Fraction(1, 7), Fraction(3, 2)):
        y = [(k * h) ** 3 for k in range(3)]
        bdf2 = (Fraction(4, 3) * y[2] - Fraction(1, 3) * y[1]
                + Fraction(2, 3) * h * 3 * (3 * h) ** 2)
        extrapolated = 3 * y[2] - 3 * y[1] + y[0]
        error = bdf2 - (3 * h) ** 3
        assert error == Fraction(2, 9) * h**3 * 6          # BDF2's error constant
        assert error / (bdf2 - extrapolated) == Fraction(2, 11)
    assert abs(LTE_BDF2 - 2.0 / 11.0) < 1e-16
