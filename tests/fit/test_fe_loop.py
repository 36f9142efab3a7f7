"""FE-in-the-loop fit (rheosim.fit.fe_loop): 1D forward models for speed, today's FE on push-hold.

Noise 1 % of the peak force (Gaussian, seeded). Tolerances: recovered parameters within 3 SE of
the truth (all four within 3 SE has probability ≈ 0.99 for honest SEs); the FE-in-the-loop and
the analytic fit of the SAME data agree within 0.5 of their SEs (on push-hold with full contact
both minimise nearly the same cost; the FE's inertia differs from g·σ_1D by far less than the
noise).
"""

from types import SimpleNamespace

import numpy as np
import pytest

from rheosim.errors import FitError
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import Body, SolverOptions
from rheosim.fit import fe_loop as L
from rheosim.fit.force import fit_force, fit_force_schedule
from rheosim.fit.options import FitOptions
from rheosim.fit.schedule import DisplacementSchedule, schedule_force
from rheosim.physics.conversion import to_serial
from rheosim.physics.models import ParallelModel
from rheosim.physics.response import strain_response

TRUTH = ParallelModel(E=(1.5e4, 4e4), c=(3e5, 4e4))
COLD = ParallelModel(E=(1e4, 7e4), c=(5e5, 3e4))  # every parameter 1.3-1.75x off
G = 0.05
STEPS = DisplacementSchedule(np.array([0, 2, 22, 24, 44, 46, 66.0]),
                             1e-3 * np.array([0, 2, 2, 4, 4, 6, 6.0]))
TIME = np.linspace(0.1, 66.0, 660)
TRUE_VALUES = np.concatenate([TRUTH.E, TRUTH.c])


def test_noise_level_is_robust():
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 6, 4000)) + 0.01 * rng.standard_normal(4000)
    y[2000:] += 5.0  # a jump does not move the MAD
    assert L.noise_level(y) == pytest.approx(0.01, rel=0.05)


def test_one_d_forward_recovers_the_truth_from_a_cold_start():
    rng = np.random.default_rng(3)
    f = schedule_force(TRUTH, TIME, G, STEPS)
    y = f + 0.01 * f.max() * rng.standard_normal(TIME.size)
    data = L.Observations.build(TIME, y)
    fit = L.fit_force_fe(L.OneDForward(G, TIME, data.kind, schedule=STEPS), data, COLD)
    assert fit.route == "fe-in-the-loop" and fit.converged
    assert np.all(np.abs(fit.values - TRUE_VALUES) < 3 * fit.standard_errors)
    # Same data, same model: the analytic route gives the same optimum and SEs.
    an = fit_force_schedule(TIME, y, G, STEPS, FitOptions(n_layers=2))
    np.testing.assert_allclose(fit.values, an.values, rtol=1e-4)
    np.testing.assert_allclose(fit.standard_errors, an.standard_errors, rtol=0.05)
    assert fit.to_dict()["n_forward_runs"] == fit.n_fe_runs > 0


def test_creep_positions_through_the_serial_equivalent():
    """Force-controlled (creep) observables: plate position from strain_response of the serial
    equivalent under σ = F/g; noise 1 % of the final position."""
    load = np.where(TIME < 2.0, TIME / 2.0, 1.0) * 2.0  # N: ramp to 2 N in 2 s, then held
    pos = strain_response(to_serial(TRUTH.loading()), np.append(0.0, TIME),
                          np.append(0.0, load) / G)[1:]
    rng = np.random.default_rng(8)
    y = pos + 0.01 * pos.max() * rng.standard_normal(TIME.size)
    kind = np.full(TIME.size, L.POSITION)
    data = L.Observations.build(TIME, y, kind)
    fw = L.OneDForward(G, TIME, kind, plate_force=load)
    fit = L.fit_force_fe(fw, data, COLD)
    assert np.all(np.abs(fit.values - TRUE_VALUES) < 3 * fit.standard_errors)
    assert set(fit.to_dict()["rmse"]) == {"position_m"}


def test_position_needs_the_extended_simulation_result():
    sim = SimpleNamespace(force_at=lambda t: np.zeros_like(t), time=np.arange(3.0))
    with pytest.raises(FitError, match="plate_position"):
        L.sampled_observables(sim, np.array([0.5, 1.5]), np.array([L.FORCE, L.POSITION]))
    sim.plate_position = np.array([0.0, 1.0, 2.0])
    got = L.sampled_observables(sim, np.array([0.5, 1.5]), np.array([L.FORCE, L.POSITION]))
    np.testing.assert_allclose(got, [0.0, 1.5])


def test_warm_start_stops_at_the_first_lift_off():
    """Data that drop to 0 N at lift-off (the 1D force clipped): the warm start fits only the
    part before it and lands near the truth."""
    fast = DisplacementSchedule(np.array([0, 5, 25, 27, 40.0]), 1e-3 * np.array([0, 5, 5, 3, 3]))
    t = np.linspace(0.1, 40.0, 400)
    f = np.maximum(schedule_force(TRUTH, t, G, fast), 0.0)
    y = f + 0.005 * f.max() * np.random.default_rng(2).standard_normal(t.size)
    t_off = L.contact_end_time(t, y)
    assert 25.0 < t_off < 27.5
    start = L.warm_start(t, y, G, fast)
    np.testing.assert_allclose(np.concatenate([start.E, start.c]), TRUE_VALUES, rtol=0.2)


@pytest.fixture(scope="module")
def fe_push_hold():
    """FE push-hold data on a 10 × 5 mesh (fixed dt = 0.1 s) with 1 % noise, and g."""
    mesh = rectangle_mesh(0.06, 0.02, 10, 5, pattern="crossed", x_breaks=(0.02, 0.04))
    body = Body(mesh, 0.03, 1200.0)
    prot = Protocol((Phase("push", 5.0, 1e-3), Phase("hold", 60.0)), plate_width=0.02,
                    plate_center=0.03)
    solver = SolverOptions(dt=0.1)
    t = np.linspace(0.1, 65.0, 650)
    fw = L.FEForward(body, 0.3, prot, solver, t, np.zeros(t.size, dtype=int))
    f = fw(TRUTH)
    y = f + 0.01 * f.max() * np.random.default_rng(5).standard_normal(t.size)
    g = QuasiStatic.for_protocol(Body(mesh, 0.03, 1000.0), prot).plate_force_factor(0.3)
    return fw, prot, t, y, g


def test_fe_in_the_loop_agrees_with_the_analytic_fit(fe_push_hold):
    fw, prot, t, y, g = fe_push_hold
    an = fit_force(t, y, g, prot, FitOptions(n_layers=2))
    start = L.warm_start(t, y, g, prot)
    fe = L.fit_force_fe(fw, L.Observations.build(t, y), start)
    assert fe.converged and fe.n_fe_runs < 40
    assert np.all(np.abs(fe.values - an.values) < 0.5 * an.standard_errors)
    np.testing.assert_allclose(fe.standard_errors, an.standard_errors, rtol=0.1)
    assert np.all(np.abs(fe.values - TRUE_VALUES) < 3 * fe.standard_errors)


def test_fe_in_the_loop_from_a_cold_start(fe_push_hold):
    fw, prot, t, y, g = fe_push_hold
    fe = L.fit_force_fe(fw, L.Observations.build(t, y), COLD)
    assert fe.converged
    assert np.all(np.abs(fe.values - TRUE_VALUES) < 3 * fe.standard_errors)


def test_progress_moves_with_every_forward_run():
    """Issue 19: the FE-in-the-loop stage reports progress through its iterations."""
    rng = np.random.default_rng(3)
    f = schedule_force(TRUTH, TIME, G, STEPS)
    data = L.Observations.build(TIME, f + 0.01 * f.max() * rng.standard_normal(TIME.size))
    seen: list[float] = []
    fit = L.fit_force_fe(L.OneDForward(G, TIME, data.kind, schedule=STEPS), data, COLD,
                         progress=seen.append)
    assert len(seen) == fit.n_fe_runs + 1 and seen[-1] == 1.0
    assert np.all(np.diff(seen) > 0) and 0.0 < seen[0] < 0.2 and seen[-2] < 1.0
