"""Uniform mesh refinement: every triangle split into four by its edge midpoints.

Used to measure the discretization error of mesh-derived quantities (the plate-force factor g
converges only to first order on the stick-plate geometry because of the plate-edge
singularity), by comparing a quantity on a mesh and on its uniform refinement.
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.mesh import TriMesh

__all__ = ["refine_uniform"]


def refine_uniform(mesh: TriMesh) -> TriMesh:
    """Split every triangle into 4 congruent children through its edge midpoints ("red" refinement).

    Parameters
    ----------
    mesh : linear triangle mesh, n_nodes nodes, n_el counter-clockwise triangles.

    Returns
    -------
    TriMesh with the original nodes first (same indices), then one node per distinct edge at its
    midpoint (an edge shared by two triangles gets one midpoint, so the result is conforming),
    and 4·n_el counter-clockwise triangles: children 4k..4k+3 of triangle k are the three corner
    triangles (at nodes 0, 1, 2 of the parent) and the middle one. Same area, boundary and
    bounding box; element size halved.
    """
    tris = mesh.triangles
    n_el = tris.shape[0]
    # Local edges (0-1), (1-2), (2-0); a sorted key identifies an edge shared by two triangles.
    edges = np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1).reshape(-1, 2)
    unique, inverse = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True)
    mids = mesh.n_nodes + inverse.reshape(n_el, 3)  # midpoint node of local edge 0, 1, 2
    nodes = np.vstack([mesh.nodes, 0.5 * (mesh.nodes[unique[:, 0]] + mesh.nodes[unique[:, 1]])])
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    m01, m12, m20 = mids[:, 0], mids[:, 1], mids[:, 2]
    # Each child keeps its parent's orientation (counter-clockwise).
    children = np.stack(
        [
            np.column_stack([a, m01, m20]),
            np.column_stack([m01, b, m12]),
            np.column_stack([m20, m12, c]),
            np.column_stack([m01, m12, m20]),
        ],
        axis=1,
    ).reshape(-1, 3)
    return TriMesh(nodes, children)
