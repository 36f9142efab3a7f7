"""Connection matrices J_λ, J_μ, mass matrices and M_γ (paper Eq. 29; FE notes).

Everything is vectorised over the elements: element matrices are arrays of shape
(n_el, n_edof, n_edof), assembled by one COO → CSR build. Degrees of freedom are interleaved per
node (u0, v0, u1, v1, ... in 2D). The element kernel (gradients of linear simplex shape
functions, strain-displacement matrix B in Voigt notation) is written for any spatial dimension,
so tetrahedra only need a mesh type with (n_el, 4) cells.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from rheosim.errors import MeshError, ModelError
from rheosim.fe.mesh import TriMesh


def simplex_gradients(nodes: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of the linear shape functions of simplices and their measures.

    Parameters
    ----------
    nodes : shape (n_nodes, d), m.
    cells : shape (n_el, d+1) node indices.

    Returns
    -------
    grads : ∂N_a/∂x_j in 1/m, shape (n_el, d+1, d) (in 2D, rows are the notes' (a_k, b_k)).
    measure : element area (2D, m²) or volume (3D, m³), shape (n_el,).
    """
    p = nodes[cells]  # (n_el, d+1, d)
    d = p.shape[2]
    T = np.swapaxes(p[:, 1:] - p[:, :1], 1, 2)  # columns x_k - x_0, shape (n_el, d, d)
    det = np.linalg.det(T)
    inv = np.linalg.inv(T)  # row k = grad of barycentric coordinate k+1
    grads = np.concatenate([-inv.sum(axis=1, keepdims=True), inv], axis=1)
    return grads, np.abs(det) / np.prod(np.arange(1, d + 1))


def strain_displacement(grads: np.ndarray) -> np.ndarray:
    """Strain-displacement matrices B (engineering shear, Voigt order), interleaved dofs.

    Parameters
    ----------
    grads : shape (n_el, n_en, d) from :func:`simplex_gradients`.

    Returns
    -------
    B in 1/m, shape (n_el, 3, 2·n_en) in 2D (ε_xx, ε_yy, γ_xy) or (n_el, 6, 3·n_en) in 3D
    (ε_xx, ε_yy, ε_zz, γ_yz, γ_xz, γ_xy).
    """
    n_el, n_en, d = grads.shape
    shear = {2: [(0, 1)], 3: [(1, 2), (0, 2), (0, 1)]}[d]
    B = np.zeros((n_el, d + len(shear), d * n_en))
    for j in range(d):  # normal strains (loop over the spatial dimension, not elements)
        B[:, j, j::d] = grads[:, :, j]
    for r, (j, k) in enumerate(shear, start=d):
        B[:, r, j::d] = grads[:, :, k]
        B[:, r, k::d] = grads[:, :, j]
    return B


def _voigt_weights(d: int) -> tuple[np.ndarray, np.ndarray]:
    """m (volumetric selector) and the μ weights diag(2,..,2,1,..,1) of Voigt notation."""
    n_shear = {2: 1, 3: 3}[d]
    m = np.concatenate([np.ones(d), np.zeros(n_shear)])
    w = np.concatenate([2.0 * np.ones(d), np.ones(n_shear)])
    return m, w


def element_dofs(cells: np.ndarray, d: int) -> np.ndarray:
    """Global dof numbers of each element, interleaved, shape (n_el, d·n_en)."""
    return (cells[:, :, None] * d + np.arange(d)).reshape(len(cells), -1)


def assemble(element_matrices: np.ndarray, dofs: np.ndarray, n_dofs: int) -> sp.csr_matrix:
    """Sum element matrices (n_el, k, k) into a CSR matrix (n_dofs, n_dofs) in one COO build."""
    k = dofs.shape[1]
    rows = np.repeat(dofs, k, axis=1).ravel()
    cols = np.tile(dofs, (1, k)).ravel()
    A = sp.coo_matrix((element_matrices.ravel(), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr()
    A.sum_duplicates()
    A.sort_indices()
    return A


def _check_thickness(thickness: float) -> float:
    if not np.isfinite(thickness) or thickness <= 0:
        raise MeshError(f"thickness must be a positive length in m, got {thickness!r}")
    return float(thickness)


def element_connection_matrices(
    mesh: TriMesh, thickness: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Element matrices J_λ^e = V·Bᵀ m mᵀ B and J_μ^e = V·Bᵀ diag(2, 2, 1) B (FE notes).

    Parameters
    ----------
    mesh : the body (nodes in m); thickness : out-of-plane thickness h in m (V = S·h).

    Returns
    -------
    (J_λ^e, J_μ^e) in m, each shape (n_el, 6, 6), and the element dofs, shape (n_el, 6).
    """
    h = _check_thickness(thickness)
    grads, measure = simplex_gradients(mesh.nodes, mesh.triangles)
    B = strain_displacement(grads)
    m, w = _voigt_weights(mesh.dim)
    V = measure * h
    mB = np.einsum("s,esk->ek", m, B)  # mᵀB, shape (n_el, k)
    Jl = V[:, None, None] * mB[:, :, None] * mB[:, None, :]
    Jm = np.einsum("e,esi,s,esj->eij", V, B, w, B)
    return Jl, Jm, element_dofs(mesh.triangles, mesh.dim)


def connection_matrices(mesh: TriMesh, thickness: float) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """J_λ and J_μ of the FE notes, so that λ·J_λ + μ·J_μ is the plane-strain stiffness.

    Parameters
    ----------
    mesh : the body (nodes in m).
    thickness : out-of-plane thickness h in m.

    Returns
    -------
    (J_λ, J_μ) : symmetric positive semi-definite CSR matrices in m, shape (2·n_nodes, 2·n_nodes).
    """
    Jl, Jm, dofs = element_connection_matrices(mesh, thickness)
    n = mesh.n_nodes * mesh.dim
    return assemble(Jl, dofs, n), assemble(Jm, dofs, n)


def mass_matrix(
    mesh: TriMesh, thickness: float, density: float, lumped: bool = True
) -> sp.csr_matrix:
    """Mass matrix M in kg, shape (2·n_nodes, 2·n_nodes).

    Consistent: (ρV/12)·[[2I, I, I], [I, 2I, I], [I, I, 2I]] per triangle (generally
    ρV/((d+1)(d+2))·(1 + δ_ab)·I); lumped: ρV/3 (ρV/(d+1)) on each node's diagonal.

    Parameters
    ----------
    mesh : the body; thickness : h in m; density : ρ in kg/m³ (> 0);
    lumped : diagonal (row-sum) mass if True, consistent mass otherwise.
    """
    h = _check_thickness(thickness)
    if not np.isfinite(density) or density <= 0:
        raise ModelError(f"density must be positive in kg/m³, got {density!r}")
    d = mesh.dim
    _, measure = simplex_gradients(mesh.nodes, mesh.triangles)
    mass = density * measure * h
    n_en = d + 1
    n = mesh.n_nodes * d
    if lumped:
        diag = np.bincount(
            mesh.triangles.ravel(), weights=np.repeat(mass / n_en, n_en), minlength=mesh.n_nodes
        )
        return sp.diags(np.repeat(diag, d)).tocsr()
    node_block = (np.ones((n_en, n_en)) + np.eye(n_en)) / (n_en * (n_en + 1))
    me = mass[:, None, None] * np.kron(node_block, np.eye(d))[None]
    return assemble(me, element_dofs(mesh.triangles, d), n)


def lame_per_modulus(poisson: float) -> tuple[float, float]:
    """Plane-strain Lamé constants per unit Young's modulus (paper, after Eq. 30).

    λ/E = γ/((1+γ)(1−2γ)),  μ/E = 1/(2(1+γ)).

    Parameters
    ----------
    poisson : Poisson's ratio γ, −1 < γ < 0.5.

    Returns
    -------
    (λ/E, μ/E), dimensionless.
    """
    g = float(poisson)
    if not np.isfinite(g) or not -1.0 < g < 0.5:
        raise ModelError(f"Poisson's ratio must lie in (-1, 0.5), got {poisson!r}")
    return g / ((1 + g) * (1 - 2 * g)), 1.0 / (2 * (1 + g))


def stiffness_per_modulus(
    J_lambda: sp.csr_matrix, J_mu: sp.csr_matrix, poisson: float
) -> sp.csr_matrix:
    """M_γ = γ/((1+γ)(1−2γ))·J_λ + 1/(2(1+γ))·J_μ (Eqs. 31-32): stiffness per unit E, in m.

    An elastic element of modulus E has stiffness E·M_γ; a Maxwell layer obeys
    dF_i/dt = −(E_i/c_i)·F_i + E_i·M_γ·v_N (Eq. 29).
    """
    lam, mu = lame_per_modulus(poisson)
    return (lam * J_lambda + mu * J_mu).tocsr()
