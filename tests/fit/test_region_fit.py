"""FE-in-the-loop fit of one material region's constants, the other material held
(rheosim.fit.fe_loop.RegionFEForward): a two-region stack (a stiff Maxwell base under the
clay of Table I, different Poisson's ratios, stick plate a third of the width) pushed and held;
data from the FE model itself with 0.5 % force noise. The base's E, c are recovered within
3 SE from a start 50 % off, and without noise to 1e-4."""

import numpy as np
import pytest

import rheosim.fit.fe_loop as L
from rheosim.errors import ModelError
from rheosim.fe.body import Body, Region
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol
from rheosim.fe.solver import SolverOptions
from rheosim.physics.models import ParallelModel

CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))
BASE = ParallelModel(E=(2.0e5,), c=(4.0e6,))
START = ParallelModel(E=(3.0e5,), c=(2.0e6,))


@pytest.fixture(scope="module")
def region_loop():
    mesh = rectangle_mesh(0.06, 0.02, 6, 5, "crossed")
    low = np.flatnonzero(mesh.nodes[mesh.triangles].mean(axis=1)[:, 1] < 0.008)
    body = Body(mesh, 0.03, 1200.0, regions=(Region("base", low, START, 0.2, 1500.0),))
    prot = Protocol((Phase("push", 5.0, 1e-3), Phase("hold", 30.0)), 0.02, 0.03)
    t = np.linspace(0.25, 35.0, 140)
    fw = L.RegionFEForward(L.FEForward(body, 0.3, prot, SolverOptions(dt=0.25), t,
                                       np.zeros(t.size, dtype=int)), "base", CLAY)
    return fw, t, fw(BASE)


def test_region_constants_from_noise_free_data(region_loop):
    fw, t, f = region_loop
    data = L.Observations.build(t, f, noise={L.FORCE: 1e-3 * f.max()})
    fit = L.fit_force_fe(fw, data, START)
    assert fit.converged
    np.testing.assert_allclose(fit.values, [2.0e5, 4.0e6], rtol=1e-4)


def test_region_constants_within_their_standard_errors(region_loop):
    fw, t, f = region_loop
    y = f + 0.005 * f.max() * np.random.default_rng(4).standard_normal(t.size)
    fit = L.fit_force_fe(fw, L.Observations.build(t, y), START)
    assert fit.converged
    assert np.all(np.abs(fit.values - [2.0e5, 4.0e6]) < 3 * fit.standard_errors)
    assert np.all(fit.standard_errors < 0.2 * fit.values)


def test_an_unknown_region_is_refused(region_loop):
    fw, _, _ = region_loop
    with pytest.raises(ModelError, match="no region 'crust'"):
        fw.body.with_region_model("crust", BASE)
