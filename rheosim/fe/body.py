"""The discretised body: mesh, section, material regions, and what is built from them once.

One value per run (``commands.common`` builds it from the config) that fe, fit and the commands
take instead of a loose thickness, a density and a plate width: the mesh (m), its
:class:`~rheosim.fe.assembly.Section` (plane strain, plane stress, axisymmetric), its material
regions, and — computed on first use and kept — the connection matrices J_λ, J_μ (per region),
the mass matrix, and the node sets and constrained dofs of a plate geometry.

Axisymmetric bodies: x is the radius r (the axis at x = 0, no node at x < 0), y the axis z.
The radial dofs of the nodes on the axis are held at 0 in every phase (symmetry), so a floor on
rollers needs no pin; a plate of radius a is the plate [−a, a] about the axis (``plate_center``
0, ``plate_width`` 2a): at least the body's radius, a platen over the whole top; smaller, a flat
punch on the axis.

Regions: element sets with their own parallel model, Poisson's ratio and density
(:class:`Region`); the body's ``density`` and the model and Poisson's ratio passed to the solver
apply to the elements no region claims. One material (no regions) is the paper's model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rheosim.errors import MeshError, ModelError, ProtocolError
from rheosim.fe.assembly import (
    Section,
    connection_matrices,
    mass_matrix,
    stiffness_per_modulus,
)
from rheosim.fe.constraints import BoundaryDofs, boundary_dofs
from rheosim.fe.mesh import NodeSets, TriMesh, node_sets
from rheosim.physics.models import ParallelModel

if TYPE_CHECKING:  # only in annotations: `mesh` builds a Body without SciPy (its matrices are
    # built by rheosim.fe.assembly, which imports SciPy when it builds one)
    import scipy.sparse as sp


@dataclass(frozen=True, eq=False)
class Region:
    """A material region: element indices (sorted, unique) and its own material.

    name : the region's name (config ``material.regions[].name``); elements : int array;
    model : its parallel model; poisson : its Poisson's ratio γ; density : kg/m³.
    """

    name: str
    elements: np.ndarray
    model: ParallelModel
    poisson: float
    density: float

    def __post_init__(self) -> None:
        el = np.unique(np.asarray(self.elements, dtype=np.int64))
        if el.size == 0:
            raise MeshError(f"region {self.name!r} has no element; expected a `where` that "
                            "selects part of the mesh")
        if not (np.isfinite(self.poisson) and -1.0 < self.poisson < 0.5):
            raise ModelError(f"region {self.name!r}: Poisson's ratio must lie in (-1, 0.5), "
                             f"got {self.poisson!r}")
        if not (np.isfinite(self.density) and self.density > 0):
            raise ModelError(f"region {self.name!r}: density must be positive in kg/m³, got "
                             f"{self.density!r}")
        el.flags.writeable = False
        object.__setattr__(self, "elements", el)


@dataclass(frozen=True)
class Material:
    """The material of one set of elements, as the step kernel needs it: elements (None: the
    whole body), parallel model, Poisson's ratio, and its stiffness per unit modulus M_γ."""

    name: str
    elements: np.ndarray | None
    model: ParallelModel
    poisson: float
    stiffness: sp.csr_matrix = field(repr=False)


@dataclass(frozen=True, eq=False)
class Body:
    """The discretised body of a run (module docstring).

    Parameters
    ----------
    mesh : the triangle mesh (m).
    thickness : out-of-plane thickness h in m of a plane section; None for axisymmetric.
    density : ρ in kg/m³ of the elements no region claims (all of them without regions).
    section : "plane-strain" (default), "plane-stress" or "axisymmetric".
    regions : material regions (disjoint element sets), default none.
    """

    mesh: TriMesh
    thickness: float | None
    density: float
    section: str = "plane-strain"
    regions: tuple[Region, ...] = ()
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        sec = Section(self.section, self.thickness)  # validates kind and thickness
        object.__setattr__(self, "thickness", sec.thickness)
        object.__setattr__(self, "_section", sec)
        if not (np.isfinite(self.density) and self.density > 0):
            raise ModelError(f"density must be positive in kg/m³, got {self.density!r}")
        if sec.axisymmetric:
            x0 = float(self.mesh.nodes[:, 0].min())
            tol = 1e-9 * max(self.mesh.width, self.mesh.height)
            if x0 < -tol:
                raise MeshError(
                    f"an axisymmetric mesh lies at x = r >= 0 (the axis at x = 0); this one "
                    f"reaches x = {x0:.6g} m; expected the r–z half-section")
        regions = tuple(self.regions)
        object.__setattr__(self, "regions", regions)
        if regions:
            owner = np.full(self.mesh.n_elements, -1)
            for k, r in enumerate(regions):
                if r.elements.max() >= self.mesh.n_elements:
                    raise MeshError(f"region {r.name!r} names element {int(r.elements.max())}; "
                                    f"the mesh has {self.mesh.n_elements}")
                clash = r.elements[owner[r.elements] >= 0]
                if clash.size:
                    other = regions[int(owner[clash[0]])].name
                    raise MeshError(f"regions {other!r} and {r.name!r} both claim element "
                                    f"{int(clash[0])}; expected disjoint regions")
                owner[r.elements] = k
            names = [r.name for r in regions]
            if len(set(names)) != len(names):
                raise MeshError(f"region names must be distinct, got {names}")
            object.__setattr__(self, "_owner", owner)

    # ------------------------------------------------------------------ geometry
    @property
    def section_of(self) -> Section:
        """The :class:`~rheosim.fe.assembly.Section` value (kind and thickness)."""
        return self._section  # type: ignore[attr-defined]

    @property
    def axisymmetric(self) -> bool:
        return self.section_of.axisymmetric

    @property
    def height(self) -> float:
        return self.mesh.height

    @property
    def top_area(self) -> float:
        """The top surface's area in m²: width × h (plane) or π R² (axisymmetric)."""
        x0, _, x1, _ = self.mesh.bounding_box
        if self.axisymmetric:
            return float(np.pi * x1**2)
        return float((x1 - x0) * self.thickness)

    def with_mesh(self, mesh: TriMesh, regions: tuple[Region, ...] | None = None) -> Body:
        """The same section and material on another mesh (regions must be given anew unless
        the body has none)."""
        if regions is None and self.regions:
            raise MeshError("with_mesh: a body with regions needs the regions of the new mesh")
        return Body(mesh, self.thickness, self.density, self.section,
                    self.regions if regions is None else regions)

    def refined(self) -> Body:
        """The body on the uniform red refinement of its mesh (rheosim.fe.refine): children
        4k..4k+3 of element k keep its region."""
        from rheosim.fe.refine import refine_uniform

        fine = refine_uniform(self.mesh)
        regions = tuple(Region(r.name, (4 * r.elements[:, None] + np.arange(4)).ravel(),
                               r.model, r.poisson, r.density) for r in self.regions)
        return Body(fine, self.thickness, self.density, self.section, regions)

    # ------------------------------------------------------------------ matrices
    def connection(self, elements: np.ndarray | None = None) -> tuple[sp.csr_matrix,
                                                                       sp.csr_matrix]:
        """(J_λ, J_μ) in m of the whole body (elements None, kept) or of some elements."""
        if elements is not None:
            return connection_matrices(self.mesh, self.section_of, elements)
        if "J" not in self._cache:
            self._cache["J"] = connection_matrices(self.mesh, self.section_of)
        return self._cache["J"]

    def stiffness(self, poisson: float) -> sp.csr_matrix:
        """M_γ in m of the whole body for one Poisson's ratio (stiffness per unit E)."""
        J_lambda, J_mu = self.connection()
        return stiffness_per_modulus(J_lambda, J_mu, poisson, self.section_of)

    def materials(self, model: ParallelModel, poisson: float) -> tuple[Material, ...]:
        """The body's materials: one (the whole body) without regions; otherwise one per region
        and, for the elements no region claims, ``model`` with ``poisson``."""
        if not self.regions:
            return (Material("body", None, model, float(poisson), self.stiffness(poisson)),)
        out = []
        rest = np.flatnonzero(self._owner < 0)  # type: ignore[attr-defined]
        parts = [(r.name, r.elements, r.model, r.poisson) for r in self.regions]
        if rest.size:
            parts.append(("rest", rest, model, float(poisson)))
        for k, (name, el, m, nu) in enumerate(parts):
            key = ("Mg", k, float(nu))  # the elements of part k are fixed per body
            if key not in self._cache:
                J_lambda, J_mu = self.connection(el)
                self._cache[key] = stiffness_per_modulus(J_lambda, J_mu, nu, self.section_of)
            out.append(Material(name, el, m, float(nu), self._cache[key]))
        return tuple(out)

    def with_region_model(self, name: str, model: ParallelModel) -> Body:
        """The same body with region ``name``'s parallel model replaced (an FE-in-the-loop fit
        of that region). The matrices kept so far are shared: none depends on a model."""
        names = [r.name for r in self.regions]
        if name not in names:
            raise ModelError(f"no region {name!r}; the body's regions are {names}")
        regions = tuple(Region(r.name, r.elements, model, r.poisson, r.density)
                        if r.name == name else r for r in self.regions)
        return Body(self.mesh, self.thickness, self.density, self.section, regions,
                    self._cache)

    def element_density(self) -> np.ndarray:
        """ρ of every element in kg/m³, shape (n_el,)."""
        rho = np.full(self.mesh.n_elements, float(self.density))
        for r in self.regions:
            rho[r.elements] = r.density
        return rho

    def mass(self, lumped: bool = True) -> sp.csr_matrix:
        """The mass matrix in kg (rheosim.fe.assembly.mass_matrix), kept per kind."""
        key = ("M", bool(lumped))
        if key not in self._cache:
            self._cache[key] = mass_matrix(self.mesh, self.section_of, self.element_density(),
                                           lumped=lumped)
        return self._cache[key]

    # ------------------------------------------------------------------ the plate
    def check_plate(self, plate_width: float, plate_center: float) -> None:
        """ProtocolError unless the plate (width, centre x in m) lies within the top of the body
        or, wider than the body (a texture analyser's platen), covers the whole top. An
        axisymmetric plate is centred on the axis (its width is twice its radius)."""
        check_plate_on_body(self.mesh, plate_width, plate_center, self.axisymmetric)

    def boundary(self, plate_width: float, plate_center: float, contact: str,
                 floor: str) -> tuple[NodeSets, BoundaryDofs]:
        """Node sets and constrained dofs of a plate geometry (kept per geometry).

        Axisymmetric: the radial dofs of the nodes on the axis join the dofs held at 0 in
        every phase; a roller floor then needs no pinned node.
        """
        key = ("B", float(plate_width), float(plate_center), contact, floor)
        if key not in self._cache:
            self.check_plate(plate_width, plate_center)
            sets = node_sets(self.mesh, plate_width, plate_center)
            bd = boundary_dofs(self.mesh, sets, contact, floor, plate_center,
                               axis=self.axis_nodes() if self.axisymmetric else None)
            self._cache[key] = (sets, bd)
        return self._cache[key]

    def boundary_of(self, protocol) -> tuple[NodeSets, BoundaryDofs]:
        """:meth:`boundary` with the plate geometry, contact and floor of a protocol
        (``rheosim.fe.protocol.Protocol``: the one value for which test)."""
        return self.boundary(protocol.plate_width, protocol.plate_center, protocol.contact,
                             protocol.floor)

    def axis_nodes(self) -> np.ndarray:
        """Nodes on the axis x = 0 (axisymmetric), sorted."""
        tol = 1e-6 * max(self.mesh.width, self.mesh.height)
        return np.flatnonzero(self.mesh.nodes[:, 0] <= tol)


def check_plate_on_body(mesh: TriMesh, plate_width: float, plate_center: float,
                        axisymmetric: bool = False) -> None:
    """ProtocolError unless the plate (width, centre x in m) lies within the top of the body or,
    wider than the body (a texture analyser's platen), covers the whole top (full contact).

    Axisymmetric: the plate must be centred on the axis (x = 0); any radius (width/2) is a
    platen (>= the body's radius) or a flat punch on the axis.
    """
    x0, _, x1, _ = mesh.bounding_box
    tol = 1e-9 * (x1 - x0)
    if not np.isfinite(plate_width) or plate_width <= 0:
        raise ProtocolError(f"plate width must be positive in m, got {plate_width!r}")
    if axisymmetric:
        if abs(plate_center) > tol:
            raise ProtocolError(f"an axisymmetric plate is centred on the axis (x = 0), got "
                                f"centre x = {plate_center!r} m")
        return
    lo, hi = plate_center - plate_width / 2, plate_center + plate_width / 2
    if plate_width > (x1 - x0) + tol and (lo > x0 + tol or hi < x1 - tol):
        raise ProtocolError(
            f"the plate ({plate_width} m) is wider than the body ({x1 - x0} m) but spans only "
            f"x = {lo:.6g}..{hi:.6g} m of its top x = {x0:.6g}..{x1:.6g} m; expected a platen "
            "over the whole top or a plate on the body"
        )
    if plate_width <= (x1 - x0) + tol and (lo < x0 - tol or hi > x1 + tol):
        raise ProtocolError(
            f"the plate spans x = {lo:.6g}..{hi:.6g} m, off the body's top x = "
            f"{x0:.6g}..{x1:.6g} m; expected the plate within the body"
        )


def elements_in_box(mesh: TriMesh, x_min: float | None = None, x_max: float | None = None,
                    y_min: float | None = None, y_max: float | None = None) -> np.ndarray:
    """Indices of the elements whose centroid lies in the box (bounds in m, None: unbounded;
    inclusive up to 1e-9 of the mesh size), sorted, int64."""
    c = mesh.nodes[mesh.triangles].mean(axis=1)
    tol = 1e-9 * max(mesh.width, mesh.height)
    inside = np.ones(mesh.n_elements, dtype=bool)
    for value, column, sign in ((x_min, 0, 1), (x_max, 0, -1), (y_min, 1, 1), (y_max, 1, -1)):
        if value is not None:
            inside &= sign * (c[:, column] - value) >= -tol
    return np.flatnonzero(inside).astype(np.int64)
