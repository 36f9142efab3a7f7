"""Triangle meshes of the 2D object: structured rectangles, node sets and marker location.

The body lies in the x-y plane with y up; the floor is the bottom of the bounding box and the top
surface its top (docs/architecture.md). Lengths are in m. Triangles are linear (3 nodes) and
counter-clockwise; everything is vectorised over elements and points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rheosim.errors import MeshError
from rheosim.fe.grid import contact_edges, grid_lines, plate_edges

PATTERNS = ("right", "left", "alternating", "crossed")


@dataclass(frozen=True, eq=False)
class TriMesh:
    """A validated linear triangle mesh.

    Parameters
    ----------
    nodes : node coordinates (x, y) in m, shape (n_nodes, 2).
    triangles : node indices of each triangle, counter-clockwise, shape (n_el, 3).

    Raises
    ------
    MeshError
        bad shapes, non-finite coordinates, indices out of range, degenerate (zero-area) or
        inverted (clockwise) triangles; the message names the first offending element.
    """

    nodes: np.ndarray
    triangles: np.ndarray

    def __post_init__(self) -> None:
        nodes = np.array(self.nodes, dtype=float, order="C")
        tris = np.asarray(self.triangles)
        if nodes.ndim != 2 or nodes.shape[1] != 2 or nodes.shape[0] < 3:
            raise MeshError(f"nodes must have shape (n_nodes >= 3, 2), got {nodes.shape}")
        if not np.all(np.isfinite(nodes)):
            bad = int(np.flatnonzero(~np.isfinite(nodes).all(axis=1))[0])
            raise MeshError(f"node {bad} has a non-finite coordinate {nodes[bad].tolist()}")
        if tris.ndim != 2 or tris.shape[1] != 3 or tris.shape[0] < 1:
            raise MeshError(f"triangles must have shape (n_el >= 1, 3), got {tris.shape}")
        if not np.issubdtype(tris.dtype, np.integer):
            if not np.all(np.equal(np.mod(tris, 1), 0)):
                raise MeshError("triangles must hold integer node indices")
        tris = np.array(tris, dtype=np.int64, order="C")
        if tris.min() < 0 or tris.max() >= nodes.shape[0]:
            bad = int(np.flatnonzero((tris < 0).any(axis=1) | (tris >= len(nodes)).any(axis=1))[0])
            raise MeshError(
                f"triangle {bad} refers to node indices {tris[bad].tolist()}, "
                f"expected 0..{nodes.shape[0] - 1}"
            )
        area = _signed_areas(nodes, tris)
        extent = np.ptp(nodes, axis=0).max()
        tiny = 1e-12 * extent**2
        degenerate = np.abs(area) <= tiny
        if degenerate.any():
            bad = int(np.flatnonzero(degenerate)[0])
            raise MeshError(
                f"triangle {bad} (nodes {tris[bad].tolist()}) is degenerate: area "
                f"{area[bad]:.3g} m², expected a positive area"
            )
        if (area < 0).any():
            bad = int(np.flatnonzero(area < 0)[0])
            raise MeshError(
                f"triangle {bad} (nodes {tris[bad].tolist()}) is inverted (clockwise, signed area "
                f"{area[bad]:.3g} m²); expected counter-clockwise node order"
            )
        nodes.flags.writeable = False
        tris.flags.writeable = False
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "triangles", tris)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension (2)."""
        return int(self.nodes.shape[1])

    @cached_property
    def areas(self) -> np.ndarray:
        """Element areas in m², shape (n_el,)."""
        return _signed_areas(self.nodes, self.triangles)

    @property
    def area(self) -> float:
        """Total area of the body in m²."""
        return float(self.areas.sum())

    @property
    def bounding_box(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) in m."""
        lo = self.nodes.min(axis=0)
        hi = self.nodes.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @property
    def width(self) -> float:
        x0, _, x1, _ = self.bounding_box
        return x1 - x0

    @property
    def height(self) -> float:
        _, y0, _, y1 = self.bounding_box
        return y1 - y0

    @cached_property
    def _inverse_maps(self) -> np.ndarray:
        # inv([p1-p0, p2-p0]) per element, shape (n_el, 2, 2): barycentric (λ1, λ2) = inv·(x-p0)
        p = self.nodes[self.triangles]
        T = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)
        return np.linalg.inv(T)

    @cached_property
    def _centroid_tree(self):
        # imported here: scipy.spatial costs ~0.2 s of import (of a 1 s `simulate`), and only
        # marker location needs it
        from scipy.spatial import cKDTree

        return cKDTree(self.nodes[self.triangles].mean(axis=1))


def _signed_areas(nodes: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p0, p1, p2 = (nodes[tris[:, k]] for k in range(3))
    d1, d2 = p1 - p0, p2 - p0
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def rectangle_mesh(
    width: float,
    height: float,
    nx: int,
    ny: int,
    pattern: str = "crossed",
    x_breaks: Sequence[float] = (),
) -> TriMesh:
    """Structured triangulation of the rectangle [0, width] × [0, height].

    Parameters
    ----------
    width, height : size of the body in m (> 0).
    nx, ny : number of cells along x and y (>= 1).
    pattern : diagonal pattern of each cell: ``"right"`` (diagonal bottom-left to top-right),
        ``"left"`` (bottom-right to top-left), ``"alternating"`` (right/left in a checkerboard),
        ``"crossed"`` (both diagonals: a centre node and 4 triangles per cell, mirror-symmetric).
    x_breaks : x positions in m that must be grid lines, e.g. the plate edges
        (``plate_edges(plate_width, plate_center)``); values at 0 or ``width`` are ignored.
        The nx columns are shared among the segments between breaks in proportion to their
        lengths (see :func:`grid_lines`); without breaks the grid is uniform.

    Returns
    -------
    TriMesh with (nx+1)(ny+1) grid nodes (numbered row by row from the floor; centre nodes of
    "crossed" follow) and 2·nx·ny (4·nx·ny for "crossed") triangles.

    Raises
    ------
    MeshError for non-positive sizes or cell counts, an unknown pattern, a break outside
    [0, width], or fewer columns than segments between breaks.
    """
    for name, v in (("width", width), ("height", height)):
        if not np.isfinite(v) or v <= 0:
            raise MeshError(f"{name} must be a positive length in m, got {v!r}")
    for name, v in (("nx", nx), ("ny", ny)):
        if int(v) != v or v < 1:
            raise MeshError(f"{name} must be a positive integer number of cells, got {v!r}")
    if pattern not in PATTERNS:
        raise MeshError(f"unknown mesh pattern {pattern!r}; expected one of {', '.join(PATTERNS)}")
    nx, ny = int(nx), int(ny)
    x = grid_lines(width, nx, x_breaks)
    y = np.linspace(0.0, height, ny + 1)
    X, Y = np.meshgrid(x, y)
    nodes = np.column_stack([X.ravel(), Y.ravel()])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    a = j * (nx + 1) + i
    b, c, d = a + 1, a + nx + 2, a + nx + 1
    if pattern == "crossed":
        e = len(nodes) + np.arange(nx * ny)
        centres = np.column_stack([(x[i] + x[i + 1]) / 2, (y[j] + y[j + 1]) / 2])
        nodes = np.vstack([nodes, centres])
        tris = np.stack(
            [np.column_stack(t) for t in ((a, b, e), (b, c, e), (c, d, e), (d, a, e))], axis=1
        ).reshape(-1, 3)
    else:
        right = np.stack([np.column_stack((a, b, c)), np.column_stack((a, c, d))], axis=1)
        left = np.stack([np.column_stack((a, b, d)), np.column_stack((b, c, d))], axis=1)
        if pattern == "right":
            use_right = np.ones(len(a), dtype=bool)
        elif pattern == "left":
            use_right = np.zeros(len(a), dtype=bool)
        else:
            use_right = (i + j) % 2 == 0
        tris = np.where(use_right[:, None, None], right, left).reshape(-1, 3)
    return TriMesh(nodes, tris)


@dataclass(frozen=True, eq=False)
class NodeSets:
    """Boundary node sets (sorted node indices).

    floor : nodes on the bottom (y = y_min); top : nodes on the top surface (y = y_max);
    left, right : nodes on x = x_min and x = x_max; plate : top nodes under the plate.
    """

    floor: np.ndarray
    top: np.ndarray
    left: np.ndarray
    right: np.ndarray
    plate: np.ndarray


def node_sets(
    mesh: TriMesh, plate_width: float, plate_center: float, tol: float | None = None
) -> NodeSets:
    """Floor, top, left, right and plate node sets of a mesh.

    Parameters
    ----------
    mesh : the body.
    plate_width : width of the flat plate in m.
    plate_center : x of the plate centre in m.
    tol : geometric tolerance in m; default 1e-6 × the largest bounding-box side.

    Returns
    -------
    NodeSets; ``plate`` = top nodes between the plate edges (each widened by its edge
    tolerance below).

    Raises
    ------
    MeshError if the plate touches no node of the top surface, or if a plate edge (inside the
    top surface) has no top node within max(tol, EDGE_TOL × the local top-edge length)
    (rheosim.fe.grid.contact_edges): the contact would silently end at the last node inside,
    narrower than the plate. Why that tolerance: moving an edge by δ changes the contact width,
    hence g, by about δ/plate width, so 10⁻³ of an element keeps that error below 10⁻³ even for
    a one-element plate, while node coordinates rounded to ~6 significant digits (mesh files)
    still pass.
    """
    x0, y0, x1, y1 = mesh.bounding_box
    if tol is None:
        tol = 1e-6 * max(x1 - x0, y1 - y0)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    top = np.flatnonzero(y >= y1 - tol)
    lo, hi = plate_edges(plate_width, plate_center)
    inside = top[(x[top] >= lo - tol) & (x[top] <= hi + tol)]
    if inside.size == 0:
        raise MeshError(
            f"the plate (width {plate_width} m, centre x = {plate_center} m) touches no node of "
            f"the top surface y = {y1} m; expected it to cover at least one top node"
        )
    edges, etol = contact_edges(np.unique(x[top]), lo, hi, tol, x[inside])
    plate = top[(x[top] >= edges[0] - etol[0]) & (x[top] <= edges[1] + etol[1])]
    return NodeSets(
        floor=np.flatnonzero(y <= y0 + tol),
        top=top,
        left=np.flatnonzero(x <= x0 + tol),
        right=np.flatnonzero(x >= x1 - tol),
        plate=plate,
    )


#: Up to this many point × element pairs, points are located by testing every element.
BRUTE_FORCE_PAIRS = 400_000


def locate_points_or_none(
    mesh: TriMesh, points: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Element containing each point (−1 outside the body) and its barycentric coordinates.

    A KD-tree on element centroids proposes the nearest candidates; a vectorised barycentric
    test decides; the few points not resolved that way are tested against all elements.

    Parameters
    ----------
    mesh : the body.
    points : positions (x, y) in m, shape (m, 2).
    tol : relative tolerance on barycentric coordinates (points on edges count as inside).

    Returns
    -------
    element_index : shape (m,) int, −1 for points outside; barycentric : shape (m, 3), rows sum
    to 1 (zeros for points outside).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise MeshError(f"points must have shape (m, 2), got {pts.shape}")
    m = len(pts)
    elem = np.full(m, -1, dtype=np.int64)
    bary = np.zeros((m, 3))
    if m == 0:
        return elem, bary
    if m * mesh.n_elements <= BRUTE_FORCE_PAIRS:
        # few points (markers): test every element at once, without building the KD-tree
        # (scipy.spatial's import alone is ~0.2 s of a 1 s command)
        lam = _barycentric(mesh, pts[:, None, :], np.broadcast_to(np.arange(mesh.n_elements),
                                                                  (m, mesh.n_elements)))
        score = lam.min(axis=2)
        best = np.argmax(score, axis=1)
        ok = score[np.arange(m), best] >= -tol
        elem[ok] = best[ok]
        bary[ok] = lam[np.arange(m)[ok], best[ok]]
        return elem, bary
    k = min(mesh.n_elements, 12)
    _, cand = mesh._centroid_tree.query(pts, k=k)
    cand = np.asarray(cand).reshape(m, k)
    lam = _barycentric(mesh, pts[:, None, :], cand)  # (m, k, 3)
    inside = lam.min(axis=2) >= -tol
    found = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    rows = np.flatnonzero(found)
    elem[rows] = cand[rows, first[rows]]
    bary[rows] = lam[rows, first[rows]]
    rest = np.flatnonzero(~found)
    all_el = np.arange(mesh.n_elements)
    chunk = max(1, 2_000_000 // (3 * mesh.n_elements))
    for s in range(0, rest.size, chunk):  # loop over point chunks, vectorised over elements
        idx = rest[s : s + chunk]
        cand_all = np.broadcast_to(all_el, (idx.size, all_el.size))
        lam = _barycentric(mesh, pts[idx][:, None, :], cand_all)
        score = lam.min(axis=2)
        best = np.argmax(score, axis=1)
        ok = score[np.arange(idx.size), best] >= -tol
        elem[idx[ok]] = best[ok]
        bary[idx[ok]] = lam[np.arange(idx.size)[ok], best[ok]]
    return elem, bary


def locate_points(
    mesh: TriMesh, points: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`locate_points_or_none`, for points that must all lie inside the body.

    Raises
    ------
    MeshError naming the first point (index and position) that lies outside the body.
    """
    elem, bary = locate_points_or_none(mesh, points, tol)
    if (elem < 0).any():
        pts = np.asarray(points, dtype=float)
        bad = int(np.flatnonzero(elem < 0)[0])
        raise MeshError(
            f"point {bad} at ({pts[bad, 0]:.6g}, {pts[bad, 1]:.6g}) m lies outside the body; "
            "expected every point inside the mesh"
        )
    return elem, bary


def _barycentric(mesh: TriMesh, pts: np.ndarray, elems: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of pts (m, 1, 2) in elements elems (m, k) → (m, k, 3)."""
    p0 = mesh.nodes[mesh.triangles[elems, 0]]
    inv = mesh._inverse_maps[elems]
    l12 = np.einsum("mkij,mkj->mki", inv, pts - p0)
    return np.concatenate([1.0 - l12.sum(axis=2, keepdims=True), l12], axis=2)


def interpolate(mesh: TriMesh, nodal_values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Values at points from nodal values through the linear shape functions.

    Parameters
    ----------
    mesh : the body.
    nodal_values : shape (n_nodes,) or (n_nodes, k), any unit.
    points : positions in m, shape (m, 2); must lie inside the body (else MeshError).

    Returns
    -------
    shape (m,) or (m, k), same unit as nodal_values.
    """
    vals = np.asarray(nodal_values, dtype=float)
    if vals.shape[0] != mesh.n_nodes:
        raise MeshError(
            f"nodal_values must have one row per node ({mesh.n_nodes}), got shape {vals.shape}"
        )
    elem, bary = locate_points(mesh, points)
    corner = vals[mesh.triangles[elem]]  # (m, 3, ...) values at the element's nodes
    return np.einsum("mj,mj...->m...", bary, corner)
