"""Total-Lagrangian kinematics of linear triangles: deformation gradients, f_int and K.

One integration point per triangle (the gradient of a linear field is constant on it). With the
element dofs u_e = (u_0x, u_0y, u_1x, u_1y, u_2x, u_2y) on the reference mesh (X, Y), the
deformation gradient in the shared order f = (F_xx, F_xy, F_yx, F_yy, F_zz) is affine in u_e,

    f = f₀ + G u_e,   f₀ = (1, 0, 0, 1, 1),
    F_ij = δ_ij + Σ_a u_a,i ∂N_a/∂X_j,

and the hoop row of an axisymmetric section (x = R the radius) is F_θθ = 1 + u_R/R taken at
the centroid, u_R = (u_0x + u_1x + u_2x)/3, R = R̄ (the centroid radius) — the centroid rule of the
small-strain engine (rheosim.fe.assembly.section_strain_displacement), exact for the uniform
radial expansion patch. Plane strain: F_zz = 1 (a zero row of G). Plane stress: F_zz is no
function of u (the material solves P_zz = 0 locally); G's row is zero there too.

Because P depends on u only through f, the virtual work Σ_e V_e P : δF gives (Bonet & Wood,
Nonlinear Continuum Mechanics for FE Analysis, 2nd ed., §§8-9, total-Lagrangian form)

    f_int = Σ_e V_e Gᵀ P,     K = ∂f_int/∂u = Σ_e V_e Gᵀ A G,   A = dP/df,

with V_e the reference volume A_e·h (plane) or 2π R̄ A_e (axisymmetric, Pappus), the volumes
of rheosim.fe.assembly.element_volumes. Both are assembled vectorised over the elements; the
sparsity of K is fixed by the mesh, so the COO → CSR map is built once and each Newton
iteration only sums values into it (np.bincount).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rheosim.fe.assembly import Section, element_dofs, element_volumes, simplex_gradients
from rheosim.fe.mesh import TriMesh

#: f of the undeformed state, (F_xx, F_xy, F_yx, F_yy, F_zz)
IDENTITY = np.array([1.0, 0.0, 0.0, 1.0, 1.0])


@dataclass(frozen=True, eq=False)
class Kinematics:
    """What the total-Lagrangian element loop needs, built once per body.

    G : (n_el, 5, 6) map from element dofs to f − f₀, 1/m.
    volume : (n_el,) reference volumes V_e, m³ (thickness or 2π R̄ included).
    dofs : (n_el, 6) global dofs of each element (interleaved).
    n_dof : 2·n_nodes.
    csr_indptr, csr_indices : the CSR pattern of K (n_dof × n_dof).
    coo_to_csr : (n_el·36,) position in the CSR data of every element-matrix entry.
    plane_stress : True when F_zz comes from the material (P_zz = 0), not from u.
    """

    G: np.ndarray
    volume: np.ndarray
    dofs: np.ndarray
    n_dof: int
    csr_indptr: np.ndarray
    csr_indices: np.ndarray
    coo_to_csr: np.ndarray
    plane_stress: bool

    @property
    def n_elements(self) -> int:
        return int(self.G.shape[0])


def gradient_matrices(mesh: TriMesh, section: Section) -> np.ndarray:
    """G (n_el, 5, 6) with f − f₀ = G u_e (module docstring), 1/m."""
    grads, _ = simplex_gradients(mesh.nodes, mesh.triangles)  # ∂N_a/∂X_j, (n_el, 3, 2)
    G = np.zeros((mesh.n_elements, 5, 6))
    G[:, 0, 0::2] = grads[:, :, 0]  # F_xx − 1 = Σ u_ax ∂N_a/∂X
    G[:, 1, 0::2] = grads[:, :, 1]  # F_xy = Σ u_ax ∂N_a/∂Y
    G[:, 2, 1::2] = grads[:, :, 0]  # F_yx = Σ u_ay ∂N_a/∂X
    G[:, 3, 1::2] = grads[:, :, 1]  # F_yy − 1 = Σ u_ay ∂N_a/∂Y
    if section.axisymmetric:  # F_θθ − 1 = u_R(centroid)/R̄
        r_bar = mesh.nodes[mesh.triangles][:, :, 0].mean(axis=1)
        G[:, 4, 0::2] = 1.0 / (3.0 * r_bar[:, None])
    return G


def build_kinematics(mesh: TriMesh, section: Section) -> Kinematics:
    """The :class:`Kinematics` of a mesh and section (G, volumes, CSR pattern of K)."""
    G = gradient_matrices(mesh, section)
    volume = element_volumes(mesh.nodes, mesh.triangles, section)
    dofs = element_dofs(mesh.triangles, 2)
    n_dof = 2 * mesh.n_nodes
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    # the pattern once: unique (row, col) keys in row-major order are exactly the CSR entries
    key = rows.astype(np.int64) * n_dof + cols
    uniq, coo_to_csr = np.unique(key, return_inverse=True)
    indptr = np.searchsorted(uniq // n_dof, np.arange(n_dof + 1)).astype(np.int64)
    indices = (uniq % n_dof).astype(np.int64)
    return Kinematics(G, volume, dofs, n_dof, indptr, indices, coo_to_csr.ravel(),
                      section.kind == "plane-stress")


def deformation_gradient(kin: Kinematics, u: np.ndarray) -> np.ndarray:
    """f = f₀ + G u_e per element, shape (n_el, 5); u : nodal displacements, m, (n_dof,).
    Plane stress: the F_zz column is 1 here (the material replaces it)."""
    return IDENTITY + np.einsum("eij,ej->ei", kin.G, u[kin.dofs])


def internal_force(kin: Kinematics, P: np.ndarray) -> tuple[np.ndarray, float]:
    """f_int = Σ_e V_e Gᵀ P in N, shape (n_dof,), and the largest element nodal force in N (the
    scale of its round-off: f_int of a stressed body at rest is a sum of cancelling terms);
    P : first Piola–Kirchhoff stress, Pa, (n_el, 5)."""
    fe = np.einsum("eij,ei->ej", kin.G, P * kin.volume[:, None])
    f = np.bincount(kin.dofs.ravel(), weights=fe.ravel(), minlength=kin.n_dof)
    return f, float(np.abs(fe).max())


def tangent_data(kin: Kinematics, A: np.ndarray) -> np.ndarray:
    """The CSR data of K = Σ_e V_e Gᵀ A G in N/m on the pattern of ``kin``; A = dP/df, Pa,
    (n_el, 5, 5)."""
    GT = np.swapaxes(kin.G, 1, 2)
    ke = (GT * kin.volume[:, None, None]) @ A @ kin.G  # (n_el, 6, 6)
    return np.bincount(kin.coo_to_csr, weights=ke.ravel(), minlength=kin.csr_indices.size)


def tangent(kin: Kinematics, A: np.ndarray) -> sp.csr_matrix:
    """K = Σ_e V_e Gᵀ A G in N/m, CSR (n_dof, n_dof); A = dP/df, Pa, (n_el, 5, 5)."""
    return pattern_matrix(kin, tangent_data(kin, A))


def pattern_matrix(kin: Kinematics, data: np.ndarray) -> sp.csr_matrix:
    """The CSR matrix of values ``data`` on the pattern of K."""
    return sp.csr_matrix((data, kin.csr_indices, kin.csr_indptr), shape=(kin.n_dof, kin.n_dof))


def on_pattern(kin: Kinematics, M: sp.spmatrix) -> np.ndarray:
    """The values of a matrix whose nonzeros lie in K's pattern (a lumped or consistent mass
    matrix: every node's diagonal and element couplings), as data on that pattern."""
    C = sp.coo_matrix(M)
    rows = np.repeat(np.arange(kin.n_dof), np.diff(kin.csr_indptr))
    keys = rows * kin.n_dof + kin.csr_indices
    where = np.searchsorted(keys, C.row.astype(np.int64) * kin.n_dof + C.col)
    if np.any(where >= keys.size) or np.any(keys[np.minimum(where, keys.size - 1)]
                                             != C.row.astype(np.int64) * kin.n_dof + C.col):
        raise ValueError("the matrix has entries outside the element pattern")
    return np.bincount(where, weights=C.data, minlength=keys.size)


def free_block(kin: Kinematics, free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indptr, indices, take) of the CSC matrix K[free][:, free]: its data is
    ``data[take]`` for any data on K's pattern (built once per set of free dofs)."""
    marker = pattern_matrix(kin, np.arange(1, kin.csr_indices.size + 1, dtype=float))
    sub = sp.csc_matrix(marker[free][:, free])
    sub.sort_indices()
    return sub.indptr, sub.indices, sub.data.astype(np.int64) - 1
