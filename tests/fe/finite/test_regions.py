"""Material regions at finite strain (rheosim.fe.finite.regions): a layered body.

* Stitching: a body cut into two regions of the same law runs as the body of one material —
  every sample of the force and every shape to 1e-9 of its peak (the regions' local solves
  test convergence on their own points, so their last iterates may differ by Newton's
  tolerance, not more).
* Physics, against the small-strain engine's regions (rheosim.fe.solver, its own region
  tests): a stiff crust (one Maxwell branch, γ = 0.4, ρ = 1300) on a softer crumb (two
  branches and a dashpot, γ = 0.3) pressed by a narrow stick punch, at 1e-5 strain: the two
  engines within 1e-4 of the peak force and held displacement (issue 20 §3's small-strain
  limit, here with regions; observed 3.2e-5; the difference is first order in the strain, as
  for one material, tests/fe/finite/test_small_strain.py: observed order 1.0003). The crust
  raises the peak by 25 %, so regions ignored or misplaced fail by far. The crust's fewer
  internal variables leave state columns at zero, which the crumb's fill.
"""

from __future__ import annotations

import numpy as np
import pytest

from rheosim.errors import ModelError
from rheosim.fe.body import Body, Region
from rheosim.fe.finite import simulate_finite
from rheosim.fe.finite.law import LawMaterial
from rheosim.fe.finite.regions import RegionMaterial
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import OutputOptions, SolverOptions, simulate
from rheosim.physics.finite_strain import FiniteLaw
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO = 0.02, 0.01, 0.01, 1100.0
CRUMB = ParallelModel(E=(2.0e4, 5.0e4), c=(1e5, 1e5), dashpot=50.0)
CRUST = ParallelModel(E=(1.5e5,), c=(3e5,))


def _layered(crust_model=CRUST, crust_nu=0.4, crust_rho=1300.0):
    mesh = rectangle_mesh(W, H, 6, 4, "right")
    centroid_y = mesh.nodes[mesh.triangles][:, :, 1].mean(axis=1)
    top = np.flatnonzero(centroid_y > 0.75 * H)
    return Body(mesh, THICK, RHO, "plane-strain",
                (Region("crust", top, crust_model, crust_nu, crust_rho),)), top


def _materials(body, parts):
    """A RegionMaterial of (elements, FiniteLaw) pairs."""
    return RegionMaterial(tuple((el, LawMaterial(law, body.section)) for el, law in parts),
                          body.mesh.n_elements)


def test_two_regions_of_one_law_run_as_one_material():
    law = FiniteLaw(CRUMB, 0.3)
    body, top = _layered(CRUMB, 0.3, RHO)
    rest = np.setdiff1d(np.arange(body.mesh.n_elements), top)
    p = push_hold_release(0.2 * H, 1.0, 1.0, 1.0, W / 3, W / 2, "stick", "fixed")
    mat = _materials(body, ((top, law), (rest, law)))
    cut = simulate_finite(body, lambda i: mat, p, SolverOptions(dt=0.02), OutputOptions())
    whole = simulate_finite(Body(body.mesh, THICK, RHO), lambda i: law, p,
                            SolverOptions(dt=0.02), OutputOptions())
    peak = np.abs(whole.plate_force).max()
    np.testing.assert_allclose(cut.plate_force, whole.plate_force, rtol=0, atol=1e-9 * peak)
    for a, b in ((cut.held_shape, whole.held_shape), (cut.final_shape, whole.final_shape)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * H)


@pytest.fixture(scope="module")
def limit():
    body, top = _layered()
    rest = np.setdiff1d(np.arange(body.mesh.n_elements), top)
    mat = _materials(body, ((top, FiniteLaw(CRUST, 0.4)), (rest, FiniteLaw(CRUMB, 0.3))))
    out = []
    for eps in (1e-5, 1e-4, 1e-3):
        p = push_hold_release(eps * H / 1.0, 1.0, 1.0, 1.0, W / 3, W / 2, "stick", "fixed")
        small = simulate(body, CRUMB, 0.3, p, SolverOptions(dt=0.01), OutputOptions())
        big = simulate_finite(body, lambda i: mat, p, SolverOptions(dt=0.01), OutputOptions())
        assert np.allclose(small.time, big.time, rtol=1e-12, atol=1e-12)
        peak = np.abs(small.plate_force).max()
        u_peak = np.abs(small.held_shape - small.initial_shape).max()
        out.append(((big.plate_force - small.plate_force) / peak,
                    (big.held_shape - small.held_shape) / u_peak))
    return out


def test_a_layered_body_at_small_strain_is_the_small_engines(limit):
    force, held = limit[0]
    assert np.abs(force).max() < 1e-4
    assert np.abs(held).max() < 1e-4
    d5, d4, d3 = (d[0] for d in limit)
    order = np.log10(np.abs(d3 - d4).max() / np.abs(d4 - d5).max())
    assert order == pytest.approx(1.0, abs=0.05)


def test_regions_must_cover_the_body_once():
    law = FiniteLaw(CRUMB, 0.3)
    body, top = _layered()
    with pytest.raises(ModelError, match="belong to no region"):
        _materials(body, ((top, law),))
    with pytest.raises(ModelError, match="shares elements"):
        _materials(body, ((top, law), (np.arange(body.mesh.n_elements), law)))
    with pytest.raises(ModelError, match="RegionMaterial"):
        p = push_hold_release(0.001, 1.0, 1.0, 1.0, W / 3, W / 2, "stick", "fixed")
        simulate_finite(body, lambda i: law, p, SolverOptions(dt=0.05), OutputOptions())
