"""Sections of the discretised body against mathematics: plane stress, axisymmetric, and the
plane-strain engine unchanged.

Closed forms used (E Young's modulus, ν Poisson's ratio, δ the plate displacement):
* slip platen over the whole top, floor on rollers — homogeneous uniaxial stress σ = E δ/H,
  so g = F/(E δ) is π R²/H (axisymmetric), W h/H (plane stress) and W h/(H (1−ν²)) (plane
  strain), for any ν. The linear elements hold the exact fields, so to rounding (1e-10).
* uniform radial expansion u_r = a r, u_z = 0: the centroid rule of the hoop strain is exact
  for it (patch test), so the interior nodes reproduce it to rounding.
* a rigid flat frictionless punch of radius a on an elastic half-space (Boussinesq):
  F = 2 a E δ/(1 − ν²); on a cylinder of radius and height L·a the finite size adds O(a/L).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from rheosim.errors import MeshError, ProtocolError
from rheosim.fe.assembly import Section, mass_matrix
from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels, observed_order
from rheosim.fe.linsys import solve_spd
from rheosim.fe.mesh import TriMesh, rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.solver import OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel
from rheosim.physics.ramp_hold import ramp_hold_stress

R, H, W, THICK, RHO = 0.015, 0.02, 0.03, 0.01, 1100.0
GEL = ParallelModel(E=(2.0e4, 5.0e4), c=(4.0e6, 2.0e5))


@pytest.mark.parametrize("nu", [0.05, 0.3, 0.49])
@pytest.mark.parametrize("pattern", ["crossed", "alternating"])
def test_slip_platen_on_rollers_gives_the_homogeneous_closed_form(nu, pattern):
    mesh = rectangle_mesh(R, H, 7, 5, pattern)
    axi = QuasiStatic.build(Body(mesh, None, RHO, "axisymmetric"), 2 * 0.05, 0.0, "slip",
                            "rollers")
    assert axi.plate_force_factor(nu) == pytest.approx(np.pi * R**2 / H, rel=1e-10)
    plane = rectangle_mesh(W, H, 7, 5, pattern)
    stress = QuasiStatic.build(Body(plane, THICK, RHO, "plane-stress"), W, W / 2, "slip",
                               "rollers")
    assert stress.plate_force_factor(nu) == pytest.approx(W * THICK / H, rel=1e-10)
    strain = QuasiStatic.build(Body(plane, THICK, RHO), W, W / 2, "slip", "rollers")
    assert strain.plate_force_factor(nu) == pytest.approx(W * THICK / (H * (1 - nu**2)),
                                                          rel=1e-10)
    # the push field is the homogeneous one: u_r = ν r/H per unit plate displacement
    v = axi.push_velocity(nu)
    assert np.allclose(v[:, 0], nu * mesh.nodes[:, 0] / H, atol=1e-12)
    assert np.allclose(v[:, 1], -mesh.nodes[:, 1] / H, atol=1e-12)


def test_uniform_radial_expansion_patch():
    """u_r = a r, u_z = 0 prescribed on the outline; the interior solves to it exactly."""
    mesh = rectangle_mesh(R, H, 6, 6, "crossed")
    body = Body(mesh, None, RHO, "axisymmetric")
    K = body.stiffness(0.35)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    tol = 1e-9
    outline = (x < tol) | (x > R - tol) | (y < tol) | (y > H - tol)
    fixed = np.sort(np.concatenate([2 * np.flatnonzero(outline), 2 * np.flatnonzero(outline)
                                    + 1]))
    free = np.setdiff1d(np.arange(2 * mesh.n_nodes), fixed)
    exact = np.column_stack([1e-3 * x, np.zeros_like(x)]).ravel()
    u = exact.copy()
    u[free] = solve_spd(K[free][:, free].tocsc(), -(K[free][:, fixed] @ exact[fixed]))
    assert np.max(np.abs(u - exact)) < 1e-13
    # the outer surface's radial reaction: σ_rr = (λ + 2μ)a + λa = 2(λ + μ)a on r = R
    nu = 0.35
    lam, mu = nu / ((1 + nu) * (1 - 2 * nu)), 1 / (2 * (1 + nu))
    f = K @ exact
    outer = np.flatnonzero(x > R - tol)
    assert f[2 * outer].sum() == pytest.approx(2 * (lam + mu) * 1e-3 * 2 * np.pi * R * H,
                                               rel=1e-12)


def test_axisymmetric_mass_is_the_body_of_revolution():
    """Σ M = ρ π R² H for both mass matrices; the consistent one has the exact first moment."""
    mesh = rectangle_mesh(R, H, 5, 4, "right")
    sec = Section("axisymmetric")
    for lumped in (True, False):
        M = mass_matrix(mesh, sec, RHO, lumped=lumped)
        assert M.sum() / 2 == pytest.approx(RHO * np.pi * R**2 * H, rel=1e-12)
    M = mass_matrix(mesh, sec, RHO, lumped=False)
    x = mesh.nodes[:, 0]
    ones_r = np.zeros(2 * mesh.n_nodes)
    ones_r[0::2] = 1.0
    xr = np.zeros(2 * mesh.n_nodes)
    xr[0::2] = x
    # ∫ρ r · 2πr dA = 2πρ H R³/3
    assert ones_r @ M @ xr == pytest.approx(2 * np.pi * RHO * H * R**3 / 3, rel=1e-12)


def test_axisymmetric_mesh_must_lie_at_non_negative_radius():
    mesh = rectangle_mesh(R, H, 3, 3, "right")
    shifted = TriMesh(mesh.nodes - [R / 2, 0.0], mesh.triangles)
    with pytest.raises(MeshError, match="r >= 0"):
        Body(shifted, None, RHO, "axisymmetric")
    with pytest.raises(MeshError, match="thickness"):
        Body(mesh, None, RHO, "plane-strain")
    with pytest.raises(ProtocolError, match="centred on the axis"):
        Body(mesh, None, RHO, "axisymmetric").check_plate(0.01, 0.005)


def _graded(length: float, n: int, first: float) -> np.ndarray:
    ratio = brentq(lambda q: first * (q**n - 1) / (q - 1) - length, 1.000001, 10.0)
    return np.concatenate([[0.0], np.cumsum(first * ratio ** np.arange(n))])


def _punch_mesh(a: float, size: float, k: int, n: int) -> TriMesh:
    """k cells across the punch, then n cells graded geometrically to the radius (and from the
    top down to the floor): a large cylinder resolved at the punch edge."""
    x = np.concatenate([np.linspace(0.0, a, k + 1), a + _graded(size - a, n, a / k)[1:]])
    y = np.sort(size - _graded(size, n + k, a / k))
    y[0] = 0.0
    X, Y = np.meshgrid(x, y)
    nx, ny = x.size - 1, y.size - 1
    i, j = (v.ravel() for v in np.meshgrid(np.arange(nx), np.arange(ny)))
    a0 = j * (nx + 1) + i
    tris = np.vstack([np.column_stack([a0, a0 + 1, a0 + nx + 2]),
                      np.column_stack([a0, a0 + nx + 2, a0 + nx + 1])])
    return TriMesh(np.column_stack([X.ravel(), Y.ravel()]), tris)


def test_flat_punch_converges_to_boussinesq_on_a_large_cylinder():
    """Frictionless flat punch, radius a, on a cylinder 640 a wide and high (fixed floor): the
    Richardson-extrapolated g is 2a/(1−ν²) within 0.5 % (the finite size adds ~0.8 a/L = 0.1 %,
    the extrapolation leaves < 0.3 %), and g converges at order ~1 (the punch edge's r^−½
    stress singularity: order 1 in a force, an energy functional)."""
    a, nu = 1e-3, 0.3
    quasi = QuasiStatic.build(Body(_punch_mesh(a, 640 * a, 8, 24), None, RHO, "axisymmetric"),
                              2 * a, 0.0, "slip", "fixed")
    push = RefinementLevels.build(quasi, 3).push(nu)
    assert push.g == pytest.approx(2 * a / (1 - nu**2), rel=5e-3)
    assert 0.8 < push.g_order < 1.6
    # a bonded (stick) punch is stiffer by (1−ν) ln(3−4ν)/(1−2ν) = +2.9 % (Mossakovskii)
    stick = QuasiStatic.build(quasi.body, 2 * a, 0.0, "stick", "fixed")
    ratio = RefinementLevels.build(stick, 3).push(nu).g / push.g
    assert ratio == pytest.approx((1 - nu) * np.log(3 - 4 * nu) / (1 - 2 * nu), rel=3e-3)


def test_bonded_cylinder_g_converges_at_first_order():
    """Stick platen wider than the cylinder, fixed floor, ν = 0.3: the bonded corners'
    singularities make g converge at order ~1.1-1.4 towards its extrapolated limit; the limit
    lies above the slip value π R²/H (bonded ends restrain the bulging: +8.6 % here). (Near
    ν = 0.5 the linear triangles stay pre-asymptotic longer: order 0.4 → 1.1 over the same
    levels at ν = 0.45; the continuum extrapolation reports its own uncertainty.)"""
    mesh = rectangle_mesh(R, H, 6, 8, "crossed")
    quasi = QuasiStatic.build(Body(mesh, None, RHO, "axisymmetric"), 2 * 0.04, 0.0, "stick",
                              "fixed")
    push = RefinementLevels.build(quasi, 4).push(0.3)
    assert 0.9 < observed_order(push.g_levels[:3]) < 1.6
    assert 0.9 < observed_order(push.g_levels[1:]) < 1.6
    assert push.g / (np.pi * R**2 / H) == pytest.approx(1.086, abs=0.01)
    assert abs(push.g_levels[-1] / push.g - 1) < 0.01


def test_viscoelastic_cylinder_push_hold_release_is_g_times_the_1d_response():
    """Axisymmetric slip platen on rollers: F(t) = g·σ_1D(t) with g = π R²/H (Eqs. 31-32 on a
    cylinder); error-controlled steps, within 2e-3 of the peak (the stepping tolerance and
    inertia)."""
    mesh = rectangle_mesh(R, H, 6, 6, "crossed")
    speed, tp, th = 1e-3, 2.0, 4.0
    protocol = push_hold_release(speed, tp, th, 3.0, 2 * R, 0.0, contact="slip",
                                 floor="rollers")
    res = simulate(Body(mesh, None, RHO, "axisymmetric"), GEL, 0.3, protocol, SolverOptions(),
                   OutputOptions(every=20))
    t = res.time[(res.time > 0) & (res.time <= tp + th)]
    exact = np.pi * R**2 / H * ramp_hold_stress(GEL, t, speed, tp)
    got = res.force_at(t)
    assert np.max(np.abs(got - exact)) < 2e-3 * exact.max()
    # the radial bulge while held: u_r = ν_eff r ε; at the top-outer node, ν = 0.3 exactly
    top_outer = np.argmax(mesh.nodes[:, 0] + mesh.nodes[:, 1])
    u = res.held_shape[top_outer] - res.initial_shape[top_outer]
    assert u[0] == pytest.approx(0.3 * R * speed * tp / H, rel=1e-6)


def test_plane_stress_viscoelastic_force():
    mesh = rectangle_mesh(W, H, 6, 3, "crossed")
    protocol = push_hold_release(1e-3, 2.0, 2.0, 1.0, W, W / 2, contact="slip", floor="rollers")
    res = simulate(Body(mesh, THICK, RHO, "plane-stress"), GEL, 0.4, protocol, SolverOptions())
    t = res.time[(res.time > 0) & (res.time <= 4.0)]
    exact = W * THICK / H * ramp_hold_stress(GEL, t, 1e-3, 2.0)
    assert np.max(np.abs(res.force_at(t) - exact)) < 2e-3 * exact.max()


def test_plane_strain_configs_are_unchanged(monkeypatch):
    """The sample push-hold (bilateral path) and TPA (contact path) configs give the forces and
    shapes of the engine before the discretised body, to 1e-12 (tests/data, made by the
    commit before it: the same arithmetic, so only rounding-order differences are allowed).
    That engine estimated the local error with 2/7 (the constant is 2/11 since: the same
    arithmetic needs the same step sequence, so the old constant is put back here)."""
    import rheosim.fe.integrate as integrate
    from rheosim.commands.common import simulate_config
    from rheosim.io.config import load_config

    monkeypatch.setattr(integrate, "LTE_BDF2", 2.0 / 7.0)

    root = Path(__file__).resolve().parents[2]
    ref = np.load(root / "tests" / "data" / "plane_strain_reference.npz")
    for name in ("clay", "tpa"):
        _, res, _ = simulate_config(load_config(root / "configs" / f"{name}.yaml"))
        for key, got in (("time", res.time), ("force", res.plate_force),
                         ("held", res.held_shape), ("final", res.final_shape)):
            want = ref[f"{name}_{key}"]
            assert got.shape == want.shape
            assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want)), (name, key)
