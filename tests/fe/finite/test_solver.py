"""simulate_finite's contract: the SimulationResult of today's engine, schedules, refusals.

* The result has every field of rheosim.fe.solver.SimulationResult with the shapes the
  writers expect (layer_forces None: a finite-strain law has no nodal layer forces), the
  output grid of ``interval``, and the plate position NaN after the release.
* A two-bite TPA with unilateral contact: the plate lifts off between the bites (force exactly
  0 while it is above the recovering top) and meets the body again in the second bite.
* A tabulated path equal to a constant-speed move gives the same forces (fixed steps: the
  same time grid and the same prescribed positions, so to the Newton tolerance, 1e-8).
* Creep (a force-controlled phase after a touch): the plate force equals the prescribed one at
  every step (to the Newton tolerance, 1e-9 relative), and at small strain the plate position
  equals today's engine's (rheosim.fe.solver.simulate, same steps) with a difference first
  order in the strain (observed 1.2e-4 of the position at 1e-4 strain, 1.4e-3 at 1e-3).
* Refusals, never a wrong run: material regions, a negative friction coefficient (ModelError
  naming the problem); a force phase with no node on the plate (ProtocolError).
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError, ProtocolError
from rheosim.fe.body import Body, Region, elements_in_box
from rheosim.fe.finite import simulate_finite
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, PlatePath, Protocol, push_hold_release
from rheosim.fe.solver import OutputOptions, SolverOptions, simulate
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

from .materials import two_bite_tpa

W, H, THICK, RHO = 0.02, 0.01, 0.01, 1100.0
MODEL = ParallelModel(E=(2e4, 5e4), c=(2e5, 2.5e4))
LAW = FiniteLaw(MODEL, 0.35)


def _body(nx=6, ny=3):
    return Body(rectangle_mesh(W, H, nx, ny, "crossed"), THICK, RHO)


def test_the_result_has_the_small_engines_fields_and_shapes():
    body = _body()
    protocol = push_hold_release(0.2 * H, 1.0, 0.5, 0.5, W, W / 2, "stick", "fixed")
    res = simulate_finite(body, (LAW, LAW), protocol, SolverOptions(dt=0.05),
                          OutputOptions(interval=0.25, final_time=1.8))
    n = body.mesh.n_nodes
    assert res.time.shape == res.plate_force.shape == res.plate_position.shape
    assert res.contact_width.shape == res.contact_tension.shape == res.penetration.shape
    assert np.allclose(res.output_time, np.arange(9) * 0.25)
    assert res.displacement.shape == (9, n, 2)
    assert res.held_shape.shape == res.final_shape.shape == (n, 2)
    assert res.phase_shapes.shape == (3, n, 2)
    assert res.phase_names == ("push", "hold", "release")
    assert res.layer_forces is None
    released = res.time > 1.5 + 1e-9
    assert np.all(np.isnan(res.plate_position[released]))
    assert np.all(res.plate_force[released] == 0.0)
    assert res.final_time == 1.8
    # the held shape is the state at the release; the stored displacement there matches it
    k = int(np.argmin(np.abs(res.output_time - 1.5)))
    assert np.allclose(res.initial_shape + res.displacement[k], res.held_shape, atol=1e-12)


def test_two_bite_tpa_lifts_off_and_meets_the_body_again():
    t = 0.2 * H / 0.01
    protocol = two_bite_tpa(W, H, 0.2, 0.01, "slip", "rollers")
    res = simulate_finite(_body(), lambda i: LAW, protocol, SolverOptions(dt=t / 20),
                          OutputOptions())
    wait = (res.time > 2 * t + 1e-9) & (res.time < 2 * t + 0.5 - 1e-9)
    assert np.all(res.plate_force[wait] == 0.0)  # the top recovers slower than 0.5 s
    second = (res.time > 2 * t + 0.5) & (res.time < 3 * t + 0.5 + 1e-9)
    assert res.plate_force[second].max() > 0.5 * res.plate_force.max()
    first_touch = res.time[second][np.argmax(res.plate_force[second] > 0)]
    assert first_touch > 2 * t + 0.5 + 0.05 * t  # the residual deformation delays the touch


def test_a_tabulated_path_equals_the_constant_speed_move():
    v, T = 0.002, 1.0
    move = Protocol((Phase("push", T, v), Phase("hold", 0.5)), plate_width=W,
                    plate_center=W / 2, contact="stick", floor="fixed")
    path = Protocol((Phase("push", T, plate_path=PlatePath.tabulated([0, T], [0, v * T])),
                     Phase("hold", 0.5)), plate_width=W, plate_center=W / 2, contact="stick",
                    floor="fixed")
    a = simulate_finite(_body(), lambda i: LAW, move, SolverOptions(dt=0.05), OutputOptions())
    b = simulate_finite(_body(), lambda i: LAW, path, SolverOptions(dt=0.05), OutputOptions())
    assert np.allclose(a.plate_force, b.plate_force, rtol=1e-8, atol=1e-10)


def test_creep_holds_the_force_and_matches_the_small_engine_at_small_strain():
    body = _body(8, 4)
    model = ParallelModel(E=(2e4, 5e4), c=(1e5, 1e5), spring=1e4)
    law = FiniteLaw(model, 0.3)
    diffs = []
    for eps in (1e-4, 1e-3):
        v = eps * H / 0.5

        def protocol(phases):
            return Protocol(tuple(phases), plate_width=W / 2, plate_center=W / 2,
                            contact="stick", floor="fixed", unilateral=True)

        touch = simulate(body, model, 0.3, protocol([Phase("touch", 0.5, v)]),
                         SolverOptions(dt=0.01), OutputOptions())
        F = float(touch.plate_force[-1])
        p = protocol([Phase("touch", 0.5, v), Phase("creep", 2.0, plate_force=F)])
        small = simulate(body, model, 0.3, p, SolverOptions(dt=0.01), OutputOptions())
        big = simulate_finite(body, lambda i: law, p, SolverOptions(dt=0.01), OutputOptions())
        creep = big.time > 0.5 + 1e-9
        assert np.abs(big.plate_force[creep] - F).max() <= 1e-9 * F
        assert np.all(np.diff(big.plate_position[creep]) > 0)  # it creeps down
        ref = np.interp(big.time, small.time, small.plate_position)
        diffs.append(np.abs(big.plate_position - ref).max() / np.abs(ref).max())
    assert diffs[0] < 3e-4
    assert np.log10(diffs[1] / diffs[0]) == pytest.approx(1.0, abs=0.1)


def test_refusals():
    body = _body()
    creep = Protocol((Phase("up", 0.5, -1e-3), Phase("load", 1.0, plate_force=1.0)),
                     plate_width=W, plate_center=W / 2, unilateral=True)  # the plate left
    with pytest.raises(ProtocolError, match="no node is in contact"):
        simulate_finite(body, lambda i: LAW, creep)
    region = Region("core", elements_in_box(body.mesh, y_max=H / 2), MODEL, 0.3, RHO)
    with pytest.raises(ModelError, match="regions"):
        simulate_finite(body.with_mesh(body.mesh, (region,)), lambda i: LAW,
                        push_hold_release(1e-3, 1.0, 1.0, 1.0, W, W / 2))
    with pytest.raises(ModelError, match="friction"):
        simulate_finite(body, lambda i: LAW, push_hold_release(1e-3, 1.0, 1.0, 1.0, W, W / 2),
                        friction=-0.1)
