"""Connection matrices J_λ, J_μ, mass matrices and M_γ (paper Eq. 29; FE notes).

Everything is vectorised over the elements: element matrices are arrays of shape
(n_el, n_edof, n_edof), assembled by one COO → CSR build. Degrees of freedom are interleaved per
node (u0, v0, u1, v1, ... in 2D). The element kernel (gradients of linear simplex shape
functions, strain-displacement matrix B in Voigt notation) is written for any spatial dimension,
so tetrahedra only need a mesh type with (n_el, 4) cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rheosim.errors import MeshError, ModelError
from rheosim.fe.mesh import TriMesh

if TYPE_CHECKING:  # SciPy is imported where a matrix is built: `mesh` and `export` use this
    # module's sections and element geometry only (SciPy's import is ~0.2 s of their start)
    import scipy.sparse as sp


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
    import scipy.sparse as sp

    k = dofs.shape[1]
    rows = np.repeat(dofs, k, axis=1).ravel()
    cols = np.tile(dofs, (1, k)).ravel()
    A = sp.coo_matrix((element_matrices.ravel(), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr()
    A.sum_duplicates()
    A.sort_indices()
    return A


#: The 2D sections a triangle mesh can stand for (the body: rheosim.fe.body).
SECTIONS = ("plane-strain", "plane-stress", "axisymmetric")


@dataclass(frozen=True)
class Section:
    """What the 2D mesh stands for.

    kind : "plane-strain" (a long prism, ε_zz = 0; the paper's model), "plane-stress" (a thin
        plate, σ_zz = 0) or "axisymmetric" (a body of revolution about x = 0: x is the radius r,
        y the axis z; hoop strain u_r/r, volume 2πr dA).
    thickness : the out-of-plane thickness h in m of the plane sections; None (unused) for
        the axisymmetric one.
    """

    kind: str = "plane-strain"
    thickness: float | None = 1.0

    def __post_init__(self) -> None:
        if self.kind not in SECTIONS:
            raise MeshError(f"section must be one of {', '.join(SECTIONS)}, got {self.kind!r}")
        if self.kind == "axisymmetric":
            object.__setattr__(self, "thickness", None)
            return
        h = self.thickness
        if h is None or not np.isfinite(h) or h <= 0:
            raise MeshError(f"thickness must be a positive length in m, got {h!r}")
        object.__setattr__(self, "thickness", float(h))

    @property
    def axisymmetric(self) -> bool:
        return self.kind == "axisymmetric"

    def describe(self) -> str:
        """One line for summaries and reports."""
        if self.axisymmetric:
            return "axisymmetric (a cylinder: x is the radius, y the axis)"
        return f"{self.kind} (thickness {self.thickness:g} m)"


def as_section(section: Section | float) -> Section:
    """A Section, or a plane-strain one of that thickness (m) for a bare number."""
    return section if isinstance(section, Section) else Section("plane-strain", section)


def element_volumes(nodes: np.ndarray, cells: np.ndarray, section: Section | float) -> np.ndarray:
    """Volume of every element in m³, shape (n_el,): A·h (plane) or 2π r̄ A (axisymmetric,
    Pappus: exact for a triangle with centroid radius r̄)."""
    sec = as_section(section)
    _, area = simplex_gradients(nodes, cells)
    if sec.axisymmetric:
        return 2.0 * np.pi * nodes[cells][:, :, 0].mean(axis=1) * area
    return area * sec.thickness


def section_strain_displacement(nodes: np.ndarray, cells: np.ndarray,
                                section: Section | float) -> tuple[np.ndarray, np.ndarray]:
    """(B, V): strain-displacement matrices of the section and element volumes (m³).

    Plane sections: B of :func:`strain_displacement`, rows (ε_xx, ε_yy, γ_xy). Axisymmetric:
    rows (ε_rr, ε_zz, γ_rz, ε_θθ), the hoop strain u_r/r taken at the centroid (N_a = 1/3,
    r = r̄): one-point quadrature, exact for uniform stress fields (the patch tests).
    """
    sec = as_section(section)
    grads, area = simplex_gradients(nodes, cells)
    B = strain_displacement(grads)
    if not sec.axisymmetric:
        return B, area * sec.thickness
    r_bar = nodes[cells][:, :, 0].mean(axis=1)
    hoop = np.zeros((B.shape[0], 1, B.shape[2]))
    hoop[:, 0, 0::2] = 1.0 / (3.0 * r_bar[:, None])
    return np.concatenate([B, hoop], axis=1), 2.0 * np.pi * r_bar * area


def _section_weights(section: Section) -> tuple[np.ndarray, np.ndarray]:
    """m (volumetric selector) and the μ weights of the section's Voigt rows."""
    if section.axisymmetric:  # (ε_rr, ε_zz, γ_rz, ε_θθ)
        return np.array([1.0, 1.0, 0.0, 1.0]), np.array([2.0, 2.0, 1.0, 2.0])
    return _voigt_weights(2)


def element_connection_matrices(
    mesh: TriMesh, section: Section | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Element matrices J_λ^e = V·Bᵀ m mᵀ B and J_μ^e = V·Bᵀ diag(w) B (FE notes).

    Parameters
    ----------
    mesh : the body (nodes in m); section : the :class:`Section` (a bare number: the
        thickness h in m of a plane-strain section; V = A·h, or 2π r̄ A axisymmetric).

    Returns
    -------
    (J_λ^e, J_μ^e) in m, each shape (n_el, 6, 6), and the element dofs, shape (n_el, 6).
    """
    sec = as_section(section)
    B, V = section_strain_displacement(mesh.nodes, mesh.triangles, sec)
    m, w = _section_weights(sec)
    mB = np.einsum("s,esk->ek", m, B)  # mᵀB, shape (n_el, k)
    Jl = V[:, None, None] * mB[:, :, None] * mB[:, None, :]
    Jm = np.einsum("e,esi,s,esj->eij", V, B, w, B)
    return Jl, Jm, element_dofs(mesh.triangles, mesh.dim)


def connection_matrices(mesh: TriMesh, section: Section | float,
                        elements: np.ndarray | None = None) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """J_λ and J_μ of the FE notes, so that λ·J_λ + μ·J_μ is the section's stiffness (with the
    section's λ: :func:`lame_per_modulus`).

    Parameters
    ----------
    mesh : the body (nodes in m).
    section : the :class:`Section`, or the thickness h in m of a plane-strain one.
    elements : only these elements (a region), default all.

    Returns
    -------
    (J_λ, J_μ) : symmetric positive semi-definite CSR matrices in m, shape (2·n_nodes, 2·n_nodes).
    """
    Jl, Jm, dofs = element_connection_matrices(mesh, section)
    if elements is not None:
        Jl, Jm, dofs = Jl[elements], Jm[elements], dofs[elements]
    n = mesh.n_nodes * mesh.dim
    return assemble(Jl, dofs, n), assemble(Jm, dofs, n)


def mass_matrix(
    mesh: TriMesh, section: Section | float, density: float | np.ndarray, lumped: bool = True
) -> sp.csr_matrix:
    """Mass matrix M in kg, shape (2·n_nodes, 2·n_nodes).

    Plane sections, consistent: (ρV/12)·[[2I, I, I], [I, 2I, I], [I, I, 2I]] per triangle;
    lumped: ρV/3 on each node's diagonal. Axisymmetric (weight 2πr integrated exactly):
    consistent 2πρ ∫N_a N_b r dA = 2πρ Σ_c r_c ∫N_a N_b N_c dA, with ∫N_a N_b N_c dA =
    A/60·(1 + δ_ab + δ_bc + δ_ac + 2δ_abc); lumped: its row sums 2πρ A (3 r̄ + r_a)/12.

    Parameters
    ----------
    mesh : the body; section : :class:`Section` (or plane-strain thickness h, m);
    density : ρ in kg/m³ (> 0), one value or one per element (regions);
    lumped : diagonal (row-sum) mass if True, consistent mass otherwise.
    """
    sec = as_section(section)
    rho = np.broadcast_to(np.asarray(density, dtype=float), (mesh.n_elements,))
    if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
        raise ModelError(f"density must be positive in kg/m³, got {density!r}")
    d = mesh.dim
    _, area = simplex_gradients(mesh.nodes, mesh.triangles)
    n_en = d + 1
    n = mesh.n_nodes * d
    if sec.axisymmetric:
        r = mesh.nodes[mesh.triangles][:, :, 0]  # (n_el, 3)
        eye = np.eye(3)
        T = (1.0 + eye[:, :, None] + eye[None, :, :] + eye[:, None, :]
             + 2.0 * np.einsum("ab,bc->abc", eye, eye)) / 60.0  # ∫N_a N_b N_c / A
        node_block = 2.0 * np.pi * (rho * area)[:, None, None] * np.einsum("abc,ec->eab", T, r)
    else:
        mass = rho * area * sec.thickness
        node_block = mass[:, None, None] * ((np.ones((n_en, n_en)) + np.eye(n_en))
                                            / (n_en * (n_en + 1)))[None]
    if lumped:
        diag = np.bincount(mesh.triangles.ravel(), weights=node_block.sum(axis=2).ravel(),
                           minlength=mesh.n_nodes)
        import scipy.sparse as sp

        return sp.diags(np.repeat(diag, d)).tocsr()
    me = np.einsum("eab,ij->eaibj", node_block, np.eye(d)).reshape(len(area), n_en * d, n_en * d)
    return assemble(me, element_dofs(mesh.triangles, d), n)


def lame_per_modulus(poisson: float, section: Section | float | None = None
                     ) -> tuple[float, float]:
    """Lamé constants per unit Young's modulus of a section (paper, after Eq. 30).

    Plane strain and axisymmetric: λ/E = γ/((1+γ)(1−2γ)); plane stress (σ_zz = 0, ε_zz
    condensed out): λ*/E = γ/(1−γ²); always μ/E = 1/(2(1+γ)).

    Parameters
    ----------
    poisson : Poisson's ratio γ, −1 < γ < 0.5.
    section : the :class:`Section` (default plane strain).

    Returns
    -------
    (λ/E, μ/E), dimensionless.
    """
    g = float(poisson)
    if not np.isfinite(g) or not -1.0 < g < 0.5:
        raise ModelError(f"Poisson's ratio must lie in (-1, 0.5), got {poisson!r}")
    if section is not None and as_section(section).kind == "plane-stress":
        return g / (1 - g * g), 1.0 / (2 * (1 + g))
    return g / ((1 + g) * (1 - 2 * g)), 1.0 / (2 * (1 + g))


def stiffness_per_modulus(
    J_lambda: sp.csr_matrix, J_mu: sp.csr_matrix, poisson: float,
    section: Section | float | None = None,
) -> sp.csr_matrix:
    """M_γ = γ/((1+γ)(1−2γ))·J_λ + 1/(2(1+γ))·J_μ (Eqs. 31-32): stiffness per unit E, in m.

    An elastic element of modulus E has stiffness E·M_γ; a Maxwell layer obeys
    dF_i/dt = −(E_i/c_i)·F_i + E_i·M_γ·v_N (Eq. 29).
    """
    lam, mu = lame_per_modulus(poisson, section)
    return (lam * J_lambda + mu * J_mu).tocsr()
