"""The FE dynamic engine (Eqs. 29-30, 37) against closed forms (issue 3, "Must show").

Tolerances: the issue's 0.1 % of the peak force / of the residual depth. What separates the FE
solution from the quasi-static closed forms is (i) the BDF2 error, O((r·dt)²), and (ii) inertia:
the velocity jumps excite elastic waves (ρ = 1200 kg/m³) whose force amplitude ~ ρ·c_wave·V·A is
~1e-4 of the peak here and which the L-stable steps damp within a few steps.
"""

import numpy as np
import pytest

from rheosim.errors import ModelError, ProtocolError
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol, push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress

W, H, THICK, RHO = 0.06, 0.02, 0.03, 1200.0
V = 1e-3  # plate speed, m/s
CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))  # Table I, clay, set 1


def _plate_force(model, g, t, speed, push_time):
    """Eqs. 31-32 plate force: g times the 1D ramp-hold stress at strain rate V (N); F(0) = 0
    (the plate at rest, the FE's first sample) where the closed form has the limit c_d V."""
    t = np.asarray(t, dtype=float)
    return g * np.where(t > 0.0, ramp_hold_stress(model, t, speed, push_time), 0.0)


def test_homogeneous_compression_matches_the_closed_form():
    """Full-width slip plate on a roller floor: uniform uniaxial plane-strain compression, so
    F = W·h·(V/H)/(1−γ²)·Σ c_i (1 − e^{−r_i t}) while pushing and
    F = W·h·(V/H)/(1−γ²)·Σ c_i (1 − e^{−r_i t_p}) e^{−r_i (t − t_p)} while holding."""
    gamma, tp, th = 0.2902, 5.0, 10.0
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    protocol = push_hold_release(V, tp, th, 1.0, W, W / 2, contact="slip", floor="rollers")
    res = simulate(Body(mesh, THICK, RHO), CLAY, gamma, protocol, SolverOptions(dt=0.02),
                   OutputOptions(every=50))
    t = res.time[res.time <= tp + th]
    E, c = np.array(CLAY.E), np.array(CLAY.c)
    r = E / c
    shape = np.where((t <= tp)[:, None], 1.0 - np.exp(-r * t[:, None]),
                     (1.0 - np.exp(-r * tp)) * np.exp(-r * (t[:, None] - tp)))
    exact = W * THICK * (V / H) / (1 - gamma**2) * (c * shape).sum(axis=1)
    err = np.abs(res.plate_force[: t.size] - exact)
    assert err.max() < 1e-3 * exact.max()
    # the push field is homogeneous: every node moves with v_y = −V y/H
    held = res.held_shape - res.initial_shape
    assert np.allclose(held[:, 1], -V * tp * mesh.nodes[:, 1] / H, atol=1e-6 * V * tp)


MODELS = {
    "two_maxwell": ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4)),
    "dual_moduli": ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4), alpha=(8e5, 1e4)),
    "five_element": ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4), dashpot=2e4),
}


@pytest.fixture(scope="module")
def paper_setting():
    """Narrow stick plate (1/3 of the width) at the centre, fixed floor, complete recovery."""
    mesh = rectangle_mesh(W, H, 12, 4, "crossed")
    gamma, tp, th, tr = 0.3, 2.0, 4.0, 100.0
    protocol = push_hold_release(V, tp, th, tr, 0.02, W / 2)
    qs = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2, contact="stick", floor="fixed")
    runs = {name: simulate(Body(mesh, THICK, RHO), m, gamma, protocol, SolverOptions(dt=0.01),
                           OutputOptions(every=20))
            for name, m in MODELS.items()}
    return dict(mesh=mesh, gamma=gamma, tp=tp, th=th, qs=qs, runs=runs)


@pytest.mark.parametrize("name", list(MODELS))
def test_paper_setting_force_matches_eqs_31_32(paper_setting, name):
    s = paper_setting
    res, model = s["runs"][name], MODELS[name]
    g = s["qs"].plate_force_factor(s["gamma"])
    m = res.time <= s["tp"] + s["th"]
    exact = _plate_force(model, g, res.time[m], V, s["tp"])
    assert np.abs(res.plate_force[m] - exact).max() < 1e-3 * exact.max()
    assert np.all(res.plate_force[~m] == 0.0)  # the plate is lifted


@pytest.mark.parametrize("name", list(MODELS))
def test_paper_setting_shape_constant_while_holding(paper_setting, name):
    s = paper_setting
    res = s["runs"][name]
    t = res.output_time
    hold = (t >= s["tp"] - 1e-9) & (t <= s["tp"] + s["th"] + 1e-9)
    assert hold.sum() >= 10
    drift = np.abs(res.displacement[hold] - res.displacement[hold][0]).max()
    assert drift < 1e-4 * V * s["tp"]  # 0.01 % of the push depth (observed ~3e-7)
    assert np.allclose(res.held_shape - res.initial_shape, res.displacement[hold][-1], atol=1e-15)
    # and it is the quasi-static push field times the depth (γ alone decides the held shape)
    v_push = s["qs"].push_velocity(s["gamma"], speed=1.0)
    assert np.abs(res.displacement[hold][-1] - s["tp"] * V * v_push).max() < 1e-4 * V * s["tp"]


@pytest.mark.parametrize("name", list(MODELS))
def test_paper_setting_final_shape_matches_eq_34(paper_setting, name):
    """u(∞) = ε(∞)·v̂ (quasistatic module docstring): Eq. 34 for the linear models, the
    c⁻-weighted dual-moduli residual for the dual model, Σc including the dashpot."""
    s = paper_setting
    res, model = s["runs"][name], MODELS[name]
    expected = s["qs"].model_residual_shape(model, s["gamma"], V, s["tp"], s["th"])
    depth = np.abs(expected[:, 1]).max()
    assert depth > 0.05 * V * s["tp"]  # a real residual, not a trivial zero
    final = res.final_shape - res.initial_shape
    assert np.abs(final - expected).max() < 1e-3 * depth
    if not model.is_dual_moduli:
        # Eq. 34 as the fits use it: measured ∫F dt (trapezoid over push and hold) / (Σc·g)
        m = res.time <= s["tp"] + s["th"] + 1e-9
        integral = np.trapezoid(res.plate_force[m], res.time[m])
        eq34 = s["qs"].residual_shape(s["gamma"], integral, model.viscosity_sum)
        assert np.abs(final - eq34).max() < 1e-3 * depth


def test_five_element_no_sawtooth_after_velocity_jumps(paper_setting):
    """L-stability: after the jumps at t = 0 and t_p the force is smooth — concave while pushing,
    convex while holding (sums of exponentials), so its second difference keeps one sign — and
    the dashpot's force c_d·V·g drops at t_p in one step."""
    s = paper_setting
    res, model = s["runs"]["five_element"], MODELS["five_element"]
    t, F = res.time, res.plate_force
    ip = int(np.searchsorted(t, s["tp"] - 1e-9))
    ir = int(np.searchsorted(t, s["tp"] + s["th"] - 1e-9))
    d2_push = np.diff(F[1 : ip + 1], 2)
    d2_hold = np.diff(F[ip + 1 : ir + 1], 2)
    assert np.all(d2_push < 0) and np.all(d2_hold > 0)
    g = s["qs"].plate_force_factor(s["gamma"])
    jump = _plate_force(model, g, np.array([s["tp"]]), V, s["tp"])[0] - \
        _plate_force(model, g, np.array([s["tp"] + 0.01]), V, s["tp"])[0]
    assert F[ip] - F[ip + 1] == pytest.approx(jump, rel=1e-2)
    assert jump > 0.5 * model.dashpot * V * g


def test_maxwell_hold_force_is_monotone(paper_setting):
    s = paper_setting
    res = s["runs"]["two_maxwell"]
    hold = (res.time >= s["tp"]) & (res.time <= s["tp"] + s["th"])
    assert np.all(np.diff(res.plate_force[hold]) < 0)


def test_time_step_order_is_second():
    """Plate-force error against a fine reference (dt/16 of the finest), log-log fit.

    A low density (1e-3 kg/m³) keeps the exact solution smooth on the step scale: with 1200
    kg/m³ the velocity jumps excite kHz elastic waves that the reference resolves and coarse
    L-stable steps damp, which is physics rather than truncation error."""
    mesh = rectangle_mesh(W, H, 6, 2, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e5, 3e4), dashpot=1e3)  # r = 0.1, 1 1/s
    protocol = push_hold_release(V, 1.0, 2.0, 0.5, 0.02, W / 2)
    ref_dt = 1 / 2560
    ref = simulate(Body(mesh, THICK, 1e-3), model, 0.3, protocol, SolverOptions(dt=ref_dt),
                   OutputOptions(every=10_000))
    dts = np.array([1 / 10, 1 / 20, 1 / 40, 1 / 80, 1 / 160])
    errs = []
    for dt in dts:
        res = simulate(Body(mesh, THICK, 1e-3), model, 0.3, protocol, SolverOptions(dt=dt),
                       OutputOptions(every=10_000))
        stride = int(round(dt / ref_dt))
        m = res.time <= 3.0 + 1e-9
        errs.append(np.abs(res.plate_force[m] - ref.plate_force[::stride][m]).max())
    order = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert order >= 1.8, (order, errs)


def test_plate_force_factor_converges_under_mesh_refinement():
    """g on crossed meshes 6×2 … 48×16: successive differences shrink with an observed order
    ≈ 1 (the rigid stick punch has r^(-1/2) edge singularities, so O(h²) is not expected)."""
    gs = []
    for k in (1, 2, 4, 8):
        mesh = rectangle_mesh(W, H, 6 * k, 2 * k, "crossed")
        gs.append(QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).plate_force_factor(0.3))
    d = np.abs(np.diff(gs))
    orders = np.log2(d[:-1] / d[1:])
    assert np.all(orders > 0.8) and np.all(orders < 1.5), orders
    # Richardson-extrapolated limit within 2 % of the finest mesh's value
    limit = gs[-1] - (gs[-2] - gs[-1]) / (2 ** orders[-1] - 1)
    assert abs(gs[-1] - limit) < 0.02 * limit


def test_parallel_spring_recovers_completely_and_adds_its_force():
    mesh = rectangle_mesh(W, H, 6, 2, "crossed")
    model = ParallelModel(E=(1e4,), c=(1e4,), spring=5e3)
    protocol = push_hold_release(V, 1.0, 1.0, 30.0, 0.02, W / 2)
    res = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol, SolverOptions(dt=0.01),
                   OutputOptions(every=1000))
    g = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).plate_force_factor(0.3)
    m = res.time <= 2.0
    exact = _plate_force(model, g, res.time[m], V, 1.0)
    assert np.abs(res.plate_force[m] - exact).max() < 1e-3 * exact.max()
    assert np.abs(res.final_shape - res.initial_shape).max() < 1e-4 * V  # complete recovery


def test_outputs_layer_forces_progress_and_solver_backends():
    mesh = rectangle_mesh(W, H, 6, 2, "right")
    model = ParallelModel(E=(1e4, 3e4), c=(1e5, 3e3))
    protocol = push_hold_release(V, 0.5, 0.5, 0.5, 0.02, W / 2)
    calls = []
    res = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol, SolverOptions(dt=0.01),
                   OutputOptions(every=7, layer_forces=True), progress=calls.append)
    n = res.time.size
    assert n == 151 and res.plate_force.shape == (n,)
    assert np.allclose(res.time[[50, 100, 150]], [0.5, 1.0, 1.5])
    assert np.allclose(res.phase_end_times, [0.5, 1.0, 1.5])
    assert res.output_time[0] == 0.0 and res.output_time[-1] == 1.5
    assert res.displacement.shape == (res.output_time.size, mesh.n_nodes, 2)
    assert res.layer_forces.shape == (res.output_time.size, 2, mesh.n_nodes, 2)
    assert 1 <= len(calls) <= 101 and calls[-1] == 1.0 and np.all(np.diff(calls) > 0)
    # during holding v ≈ 0, so the plate force is −Σ_plate-y of the layer forces (no inertia)
    sets = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).sets
    j = int(np.flatnonzero(np.isclose(res.output_time, 0.98))[0])
    i = int(np.flatnonzero(np.isclose(res.time, 0.98))[0])
    from_layers = -res.layer_forces[j][:, sets.plate, 1].sum()
    assert from_layers == pytest.approx(res.plate_force[i], rel=1e-6)
    # consistent mass: the mass distribution only matters in the inertial transients right after
    # the velocity jumps (observed 3e-4 of the peak in the first step, < 1e-6 a few steps later)
    other = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol,
                     SolverOptions(dt=0.01, mass="consistent", linear_solver="superlu"),
                     OutputOptions(every=7))
    peak = res.plate_force.max()
    diff = np.abs(other.plate_force - res.plate_force)
    assert diff.max() < 1e-3 * peak and np.median(diff) < 1e-5 * peak
    # the SuperLU back end gives the banded Cholesky's answer to round-off
    same = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol,
                    SolverOptions(dt=0.01, linear_solver="superlu"), OutputOptions(every=7))
    assert np.abs(same.plate_force - res.plate_force).max() < 1e-10 * peak
    assert np.abs(same.final_shape - res.final_shape).max() < 1e-14


def test_time_step_that_does_not_divide_a_phase_is_shortened():
    mesh = rectangle_mesh(W, H, 4, 2, "right", x_breaks=(0.02, 0.04))  # the plate edges
    protocol = push_hold_release(V, 0.25, 0.1, 0.1, 0.02, W / 2)
    res = simulate(Body(mesh, THICK, RHO), ParallelModel(E=(1e4,), c=(1e4,)), 0.3, protocol,
                   SolverOptions(dt=0.03))
    assert np.allclose(np.diff(res.time)[:9], 0.25 / 9)  # ceil(0.25/0.03) = 9 steps
    assert np.isclose(res.time[9], 0.25) and np.isclose(res.time[-1], 0.45)


def test_user_errors():
    mesh = rectangle_mesh(W, H, 4, 2, "right")
    model = ParallelModel(E=(1e4,), c=(1e4,))
    ok = push_hold_release(V, 1.0, 1.0, 1.0, 0.02, W / 2)
    with pytest.raises(ProtocolError, match="dt"):
        simulate(Body(mesh, THICK, RHO), model, 0.3, ok, SolverOptions(dt=0.0))
    with pytest.raises(ProtocolError, match="deep"):
        simulate(Body(mesh, THICK, RHO), model, 0.3,
                 push_hold_release(0.01, 2.0, 1, 1, 0.02, W / 2), SolverOptions(dt=0.1))
    with pytest.raises(ProtocolError, match="wider"):
        simulate(Body(mesh, THICK, RHO), model, 0.3, push_hold_release(V, 1, 1, 1, 0.1, W),
                 SolverOptions(dt=0.1))
    with pytest.raises(ModelError, match="ParallelModel"):
        simulate(Body(mesh, THICK, RHO), object(), 0.3, ok, SolverOptions(dt=0.1))
    with pytest.raises(ModelError, match="mass"):
        simulate(Body(mesh, THICK, RHO), model, 0.3, ok, SolverOptions(dt=0.1, mass="diagonal"))
    with pytest.raises(ModelError, match="Poisson"):
        simulate(Body(mesh, THICK, RHO), model, 0.5, ok, SolverOptions(dt=0.1))
    with pytest.raises(ProtocolError, match="speed"):
        push_hold_release(-V, 1.0, 1.0, 1.0, 0.02, W / 2)
    with pytest.raises(ProtocolError, match="duration"):
        push_hold_release(V, 0.0, 1.0, 1.0, 0.02, W / 2)
    with pytest.raises(ProtocolError, match="re-attaches"):
        Protocol((Phase("a", 1.0, 0.0, False), Phase("b", 1.0, V, True)), 0.02, W / 2)
    with pytest.raises(ProtocolError, match="contact"):
        push_hold_release(V, 1.0, 1.0, 1.0, 0.02, W / 2, contact="glue")
    with pytest.raises(ProtocolError, match="detached plate"):
        Phase("lift", 1.0, V, plate_attached=False)
    with pytest.raises(ProtocolError, match="output_every"):
        simulate(Body(mesh, THICK, RHO), model, 0.3, ok, SolverOptions(dt=0.1),
                 OutputOptions(every=0))


def test_protocol_helpers():
    p = push_hold_release(2e-3, 5.0, 60.0, 200.0, 0.02, 0.03)
    assert (p.push_time, p.hold_time, p.release_time, p.total_time) == (5.0, 60.0, 65.0, 265.0)
    assert p.push_depth == pytest.approx(0.01) and p.speed == 2e-3
    assert [ph.viscosity_switch for ph in p.phases] == [False, False, True]


def test_cyclic_protocol_value_with_several_phases():
    """Protocols are values: push, hold, a second push, hold, then two free phases. The force
    of the linear model follows the superposition of two ramp-hold histories (Eqs. 31-32)."""
    mesh = rectangle_mesh(W, H, 6, 2, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4))
    phases = (Phase("push", 1.0, V), Phase("hold", 1.0), Phase("push2", 1.0, V),
              Phase("hold2", 1.0), Phase("free", 2.0, 0.0, False, True),
              Phase("free2", 2.0, 0.0, False, True))
    protocol = Protocol(phases, 0.02, W / 2)
    assert protocol.push_time == 2.0 and protocol.release_time == 4.0
    res = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol, SolverOptions(dt=0.01),
                   OutputOptions(every=50))
    g = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).plate_force_factor(0.3)
    t = res.time[res.time <= 4.0]
    first = _plate_force(model, g, t, V, 1.0)
    second = _plate_force(model, g, np.maximum(t - 2.0, 0.0), V, 1.0)
    exact = first + second
    assert np.abs(res.plate_force[: t.size] - exact).max() < 1e-3 * exact.max()
    assert np.allclose(res.phase_end_times, [1, 2, 3, 4, 6, 8])


def test_plate_never_released_force_matches_eqs_31_32():
    """A protocol that ends with the plate attached (push, hold; no release) and no stored layer
    forces: the plate rows must still get P = M_γ v for the reaction (they once did not, and the
    force came out ≤ 0). Same 0.1 %-of-peak tolerance as the paper's setting."""
    mesh = rectangle_mesh(W, H, 6, 2, "crossed")
    model = ParallelModel(E=(1e4, 3e4), c=(1e6, 3e4))
    protocol = Protocol((Phase("push", 1.0, V), Phase("hold", 1.0)), 0.02, W / 2)
    g = QuasiStatic.build(Body(mesh, THICK, 1000.0), 0.02, W / 2).plate_force_factor(0.3)
    for store in (False, True):
        res = simulate(Body(mesh, THICK, RHO), model, 0.3, protocol, SolverOptions(dt=0.01),
                       OutputOptions(layer_forces=store))
        exact = _plate_force(model, g, res.time, V, 1.0)
        assert np.abs(res.plate_force - exact).max() < 1e-3 * exact.max()
