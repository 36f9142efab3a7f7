"""Element and assembly checks of J_λ, J_μ, M_γ and the mass matrices (rheosim.fe.assembly)."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from rheosim.errors import ModelError
from rheosim.fe.assembly import (
    connection_matrices,
    element_connection_matrices,
    lame_per_modulus,
    mass_matrix,
    stiffness_per_modulus,
)
from rheosim.fe.mesh import TriMesh, rectangle_mesh

THICK = 0.03


def _distorted_mesh(seed=0):
    """A 4×3 'alternating' mesh of 0.06 × 0.02 m with randomly moved interior nodes."""
    mesh = rectangle_mesh(0.06, 0.02, 4, 3, "alternating")
    nodes = mesh.nodes.copy()
    x, y = nodes.T
    interior = (x > 1e-9) & (x < 0.06 - 1e-9) & (y > 1e-9) & (y < 0.02 - 1e-9)
    rng = np.random.default_rng(seed)
    nodes[interior] += rng.uniform(-0.3, 0.3, (interior.sum(), 2)) * [0.015, 0.0067]
    return TriMesh(nodes, mesh.triangles)


def _rigid_modes(p):
    """The 3 rigid-body modes of one triangle, p shape (3, 2) → (6, 3) interleaved dofs."""
    R = np.zeros((6, 3))
    R[0::2, 0] = 1.0
    R[1::2, 1] = 1.0
    R[0::2, 2] = -p[:, 1]
    R[1::2, 2] = p[:, 0]
    return R


def test_element_matrices_symmetric_psd_with_three_zero_energy_modes():
    mesh = _distorted_mesh()
    Jl, Jm, _ = element_connection_matrices(mesh, THICK)
    lam, mu = lame_per_modulus(0.3)
    for e in range(mesh.n_elements):
        p = mesh.nodes[mesh.triangles[e]]
        scale = np.abs(Jm[e]).max()
        for K, rank in ((Jl[e], 1), (Jm[e], 3), (lam * Jl[e] + mu * Jm[e], 3)):
            assert np.allclose(K, K.T, atol=1e-14 * scale)
            w = np.linalg.eigvalsh(K)
            assert w.min() > -1e-12 * scale
            # J_μ and M_γ: exactly 3 zero modes (rigid motions); J_λ only sees the volume change
            assert np.sum(w > 1e-10 * scale) == rank
        R = _rigid_modes(p)
        assert np.abs(Jm[e] @ R).max() < 1e-12 * scale
        assert np.abs(Jl[e] @ R).max() < 1e-12 * scale


def test_connection_matrices_match_the_notes_formula_for_one_triangle():
    # right triangle with legs 2 (x) and 1 (y): a = (1/2S)[y_j-y_k, ...], b = (1/2S)[x_k-x_j, ...]
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    mesh = TriMesh(nodes, np.array([[0, 1, 2]]))
    S = 1.0
    x, y = nodes.T
    a = np.array([y[1] - y[2], y[2] - y[0], y[0] - y[1]]) / (2 * S)
    b = np.array([x[2] - x[1], x[0] - x[2], x[1] - x[0]]) / (2 * S)
    B = np.zeros((3, 6))
    B[0, 0::2], B[1, 1::2], B[2, 0::2], B[2, 1::2] = a, b, b, a
    m = np.array([1.0, 1.0, 0.0])
    Jl, Jm = connection_matrices(mesh, 0.5)
    assert np.allclose(Jl.toarray(), 0.5 * S * B.T @ np.outer(m, m) @ B, atol=1e-15)
    assert np.allclose(Jm.toarray(), 0.5 * S * B.T @ np.diag([2.0, 2.0, 1.0]) @ B, atol=1e-15)


def test_patch_test_plane_strain_displacements_and_forces():
    """Linear displacement u = G·x + a on the boundary ⇒ the FE solution is that field inside,
    the strain uniform and the boundary nodal forces equal the plane-strain traction σ·n of
    σ = E(λ̃ tr ε I + 2 μ̃ ε), λ̃ = γ/((1+γ)(1−2γ)), μ̃ = 1/(2(1+γ)), lumped to the edge ends.
    γ = 0.35 ≠ 0 so plane strain, plane stress and a wrong λ would all fail (they differ)."""
    E, gamma = 2.5e4, 0.35
    mesh = _distorted_mesh(seed=3)
    Jl, Jm = connection_matrices(mesh, THICK)
    K = E * stiffness_per_modulus(Jl, Jm, gamma)
    G = np.array([[1.0e-2, 3.0e-3], [-2.0e-3, -4.0e-3]])
    u_exact = mesh.nodes @ G.T + np.array([1e-4, -2e-4])
    x, y = mesh.nodes.T
    bnd = (np.isclose(x, 0) | np.isclose(x, 0.06) | np.isclose(y, 0) | np.isclose(y, 0.02))
    fixed = np.sort(np.concatenate([2 * np.flatnonzero(bnd), 2 * np.flatnonzero(bnd) + 1]))
    free = np.setdiff1d(np.arange(2 * mesh.n_nodes), fixed)
    u = np.zeros(2 * mesh.n_nodes)
    u[fixed] = u_exact.ravel()[fixed]
    u[free] = spla.spsolve(K[free][:, free].tocsc(), -K[free][:, fixed] @ u[fixed])
    assert np.abs(u - u_exact.ravel()).max() < 1e-12 * np.abs(u_exact).max()
    # forces: zero on interior nodes, traction on boundary nodes
    f = (K @ u).reshape(-1, 2)
    eps = 0.5 * (G + G.T)
    lam, mu = lame_per_modulus(gamma)
    sigma = E * (lam * np.trace(eps) * np.eye(2) + 2 * mu * eps)
    expected = np.zeros_like(f)
    corners = {(0.0, 0.0), (0.06, 0.0), (0.06, 0.02), (0.0, 0.02)}
    for n in np.flatnonzero(bnd):
        px, py = mesh.nodes[n]
        # tributary length along each side the node lies on (regular spacing on the boundary)
        for on_side, normal, h in (
            (np.isclose(px, 0), (-1, 0), 0.02 / 3), (np.isclose(px, 0.06), (1, 0), 0.02 / 3),
            (np.isclose(py, 0), (0, -1), 0.06 / 4), (np.isclose(py, 0.02), (0, 1), 0.06 / 4),
        ):
            if on_side:
                is_corner = (round(px, 12), round(py, 12)) in corners
                expected[n] += sigma @ np.array(normal) * THICK * (h / 2 if is_corner else h)
    scale = np.abs(expected).max()
    assert np.abs(f - expected).max() < 1e-10 * scale


def test_mass_matrices_conserve_mass_and_agree_on_rigid_motion():
    mesh = _distorted_mesh()
    rho = 1200.0
    total = rho * mesh.area * THICK
    for lumped in (True, False):
        M = mass_matrix(mesh, THICK, rho, lumped=lumped)
        ones_x = np.zeros(M.shape[0])
        ones_x[0::2] = 1.0
        assert ones_x @ M @ ones_x == pytest.approx(total, rel=1e-13)
        assert abs(M - M.T).max() == 0
    # consistent mass integrates a linear velocity field's kinetic energy exactly:
    # ∫ρ x² dV over the rectangle [0, 0.06] × [0, 0.02]
    Mc = mass_matrix(mesh, THICK, rho, lumped=False)
    vx = np.zeros(Mc.shape[0])
    vx[0::2] = mesh.nodes[:, 0]
    assert vx @ Mc @ vx == pytest.approx(rho * THICK * 0.02 * 0.06**3 / 3, rel=1e-12)


def test_lame_and_validation():
    lam, mu = lame_per_modulus(0.25)
    assert lam == pytest.approx(0.25 / (1.25 * 0.5)) and mu == pytest.approx(1 / 2.5)
    for bad in (0.5, -1.0, float("nan")):
        with pytest.raises(ModelError, match="Poisson"):
            lame_per_modulus(bad)
    with pytest.raises(ModelError, match="density"):
        mass_matrix(rectangle_mesh(1, 1, 1, 1), 1.0, 0.0)
