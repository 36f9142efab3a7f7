"""Bodies with material regions on the FE engine (rheosim.fe.regions_step, rheosim.fe.layers)
against mathematics.

The stack: a slip platen over the whole top, the floor on rollers, two regions split by the
grid line y = H1 (region "base" below, the solver's model above). The sides are free and
nothing holds the interface laterally, so each layer is in a uniform uniaxial state exactly
when the layers' free lateral strains agree: plane strain ε_xx = −γ(1+γ)σ/E, plane stress and
axisymmetric −γσ/E. Then the plate force is the series-spring closed form

    F = δ / Σ_i H_i/(A_i E_i),   A_i = W h/(1 − γ_i²) (plane strain), W h (plane stress),
    π R² (axisymmetric),

which P1 elements represent exactly (piecewise-linear displacements, the interface on element
edges): to 1e-8 after the hold has damped the elastic waves. With one γ ≠ 0 and different E
the lateral strains differ, the interface shears and the closed form is off by a few percent
in the continuum itself; γ = 0 (A = W h) is the exact "same γ" case.

Viscoelastic: with γ = 0 every layer is a 1D column of its parallel model; the two columns in
series under the plate displacement d(t) (H1 ε1 + H2 ε2 = d, equal stresses) are integrated
independently with scipy's Radau at rtol 1e-11 and F = W h σ.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rheosim.fe.body import Body, Region
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.protocol import Phase, Protocol, push_hold_release
from rheosim.fe.solver import OutputOptions, simulate
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO = 0.06, 0.02, 0.03, 1200.0
H1 = 0.008  # the interface, a grid line of the 6 × 5 mesh
CLAY = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))  # Table I, clay, set 1
V, T_PUSH, T_HOLD = 1e-3, 1.0, 4.0


def _mesh(width=W):
    return rectangle_mesh(width, H, 6, 5, "crossed")


def _below(mesh, y=H1):
    return np.flatnonzero(mesh.nodes[mesh.triangles].mean(axis=1)[:, 1] < y)


def _stack_protocol(width=W, center=W / 2):
    return Protocol((Phase("push", T_PUSH, V), Phase("hold", T_HOLD)), width, center, "slip",
                    "rollers")


def _spring(E):
    return ParallelModel(E=(), c=(), spring=E)


@pytest.mark.parametrize("section, nu1, nu2", [
    ("plane-strain", 0.0, 0.0),
    ("plane-strain", 0.3, None),  # γ2 from γ2(1 + γ2)/E2 = γ1(1 + γ1)/E1
    ("plane-stress", 0.3, None),  # γ2 = γ1 E2/E1
    ("axisymmetric", 0.3, None),
])
def test_elastic_stack_is_the_series_spring(section, nu1, nu2):
    """Plate force at the end of the hold vs F = δ/Σ H_i/(A_i E_i) (module docstring), 1e-8."""
    E1, E2 = 2e5, 5e4
    if nu2 is None:
        if section == "plane-strain":
            c = nu1 * (1 + nu1) * E2 / E1
            nu2 = (-1 + np.sqrt(1 + 4 * c)) / 2
        else:
            nu2 = nu1 * E2 / E1
    axi = section == "axisymmetric"
    mesh = _mesh(W / 2 if axi else W)
    body = Body(mesh, None if axi else THICK, RHO, section,
                (Region("base", _below(mesh), _spring(E1), nu1, 1500.0),))
    protocol = _stack_protocol(W, 0.0) if axi else _stack_protocol()
    res = simulate(body, _spring(E2), nu2, protocol)

    def area(nu):
        if axi:
            return np.pi * (W / 2) ** 2
        return W * THICK / (1 - nu**2) if section == "plane-strain" else W * THICK

    exact = V * T_PUSH / (H1 / (area(nu1) * E1) + (H - H1) / (area(nu2) * E2))
    assert res.plate_force[-1] == pytest.approx(exact, rel=1e-8)
    # each layer strains uniformly: the top moves d, the interface d·(H1/E1A1)/Σ
    top = np.isclose(mesh.nodes[:, 1], H)
    mid = np.isclose(mesh.nodes[:, 1], H1)
    u = res.final_shape - mesh.nodes
    assert np.allclose(u[top, 1], -V * T_PUSH, rtol=1e-8)
    share = (H1 / (area(nu1) * E1)) * exact
    assert np.allclose(u[mid, 1], -share, rtol=1e-7)


def test_same_poisson_ratio_different_moduli_is_near_the_series_spring():
    """γ = 0.3 in both layers: the interface shears, so the series spring is only near (a few %
    here, the continuum's own deviation), and the regions change the force against a
    homogeneous body of either modulus."""
    E1, E2, nu = 2e5, 5e4, 0.3
    mesh = _mesh()
    body = Body(mesh, THICK, RHO, regions=(Region("base", _below(mesh), _spring(E1), nu, RHO),))
    res = simulate(body, _spring(E2), nu, _stack_protocol())
    series = V * T_PUSH * W * THICK / (1 - nu**2) / (H1 / E1 + (H - H1) / E2)
    assert abs(res.plate_force[-1] / series - 1) < 0.1


def _series_1d(models, heights, speed, t_push, times):
    """Stress σ(t) (Pa) of two parallel models (Maxwell layers and a parallel spring, no
    dashpot) in series, heights H_r (m), under d = speed·min(t, t_push). States: the layer
    stresses and ε1; ε2 = (d − H1 ε1)/H2; equal stresses, differentiated:
    ε̇1 (E1 + E2 H1/H2) = E2 ḋ/H2 − Σ r2 σ2 + Σ r1 σ1 (E_r = Σ E + E_s, instantaneous)."""
    (m1, m2), (h1, h2) = models, heights
    E1, c1, E2, c2 = (np.asarray(x, float) for x in (m1.E, m1.c, m2.E, m2.c))
    r1, r2, n1 = E1 / c1, E2 / c2, len(E1)
    e1, e2 = E1.sum() + m1.spring, E2.sum() + m2.spring

    def rhs(t, y, v):
        s1, s2, eps1 = y[:n1], y[n1:-1], y[-1]
        de1 = (e2 * v / h2 - r2 @ s2 + r1 @ s1) / (e1 + e2 * h1 / h2)
        de2 = (v - h1 * de1) / h2
        del eps1
        return np.concatenate([E1 * de1 - r1 * s1, E2 * de2 - r2 * s2, [de1]])

    out = np.empty(times.size)
    y = np.zeros(n1 + len(E2) + 1)
    for (a, b), v in (((0.0, t_push), speed), ((t_push, times.max()), 0.0)):
        q = (times >= a) & (times <= b)
        sol = solve_ivp(rhs, (a, b), y, args=(v,), method="Radau", rtol=1e-11, atol=1e-14,
                        dense_output=True)
        Y = sol.sol(times[q])
        out[q] = Y[:n1].sum(axis=0) + m1.spring * Y[-1]
        y = sol.y[:, -1]
    return out


def test_viscoelastic_stack_matches_two_1d_columns_in_series():
    """Maxwell regions under push-hold vs the independent 1D series (module docstring):
    |F − W h σ| < 1e-3 of the peak (observed 4e-5 at the default tolerances: the inertia the
    quasi-static 1D columns lack, and BDF2)."""
    base = ParallelModel(E=(2.0e5,), c=(4.0e5,), spring=3.0e4)
    mesh = _mesh()
    body = Body(mesh, THICK, RHO, regions=(Region("base", _below(mesh), base, 0.0, 1500.0),))
    res = simulate(body, CLAY, 0.0, _stack_protocol())
    sigma = _series_1d((base, CLAY), (H1, H - H1), V, T_PUSH, res.time)
    exact = W * THICK * sigma
    err = np.abs(res.plate_force - exact).max() / exact.max()
    assert err < 1e-3


def _covering(mesh, model, nu):
    return (Region("all", np.arange(mesh.n_elements), model, nu, RHO),)


@pytest.mark.parametrize("protocol", [
    push_hold_release(V, 2.0, 3.0, 3.0, W, W / 2, "stick", "fixed"),
    Protocol((Phase("down", 3.0, V), Phase("hold", 2.0), Phase("up", 3.0, -V),
              Phase("off", 2.0)), W, W / 2, "slip", "rollers", unilateral=True),
    Protocol((Phase("creep", 3.0, plate_force=2.0), Phase("less", 2.0, plate_force=0.5)), W,
             W / 2, "slip", "rollers", unilateral=True),
], ids=["push-hold-release", "unilateral", "creep"])
def test_one_region_over_every_element_is_the_plain_body(protocol):
    """The region kernel (per-material P_r products) on a region covering the whole body gives
    the fast path's run: the same steps, forces, positions, shapes and layer forces (1e-10)."""
    model = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5), spring=1e4,
                          alpha=(2e6, 1e5))
    mesh = _mesh()
    out = OutputOptions(layer_forces=True)
    plain = simulate(Body(mesh, THICK, RHO), model, 0.29, protocol, output=out)
    region = simulate(Body(mesh, THICK, RHO, regions=_covering(mesh, model, 0.29)), model, 0.29,
                      protocol, output=out)
    assert region.time.size == plain.time.size
    peak = np.abs(plain.plate_force).max()
    assert np.abs(region.plate_force - plain.plate_force).max() < 1e-10 * peak
    assert np.abs(region.final_shape - plain.final_shape).max() < 1e-10 * H
    pos = np.nan_to_num(plain.plate_position)
    assert np.abs(np.nan_to_num(region.plate_position) - pos).max() <= 1e-10 * np.abs(pos).max()
    layer_peak = np.abs(plain.layer_forces).max()
    assert region.layer_forces.shape == plain.layer_forces.shape
    assert np.abs(region.layer_forces - plain.layer_forces).max() < 1e-10 * layer_peak


def test_layer_forces_of_two_regions_are_each_materials_layers():
    """Layer-force rows: the Maxwell layers of each material in turn (region first, then the
    rest); a layer's nodal forces vanish on the nodes its material does not touch."""
    base = ParallelModel(E=(2.0e5,), c=(4.0e5,))
    mesh = _mesh()
    body = Body(mesh, THICK, RHO, regions=(Region("base", _below(mesh), base, 0.2, 1500.0),))
    res = simulate(body, CLAY, 0.3, _stack_protocol(), output=OutputOptions(layer_forces=True))
    assert res.layer_forces.shape[1] == 3
    above = mesh.nodes[:, 1] > H1 + 1e-12
    below = mesh.nodes[:, 1] < H1 - 1e-12
    assert np.all(res.layer_forces[:, 0][:, above] == 0.0)
    assert np.all(res.layer_forces[:, 1:][:, :, below] == 0.0)
    assert np.abs(res.layer_forces[-1, 0]).max() > 0
