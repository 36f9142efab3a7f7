"""The body's outline: boundary segments, distance outside the body, nearest boundary points.

Markers painted on a specimen's outline are photographed with noise, so about half of them lie
a little outside the meshed body. The fits take such a marker as the nearest point of the
boundary (``rheosim.fit.markers.project_markers``); this module supplies the geometry.
"""

from __future__ import annotations

import numpy as np

from rheosim.fe.mesh import TriMesh, locate_points_or_none


def boundary_segments(mesh: TriMesh) -> np.ndarray:
    """Edges that belong to exactly one triangle, as node index pairs, shape (n_edges, 2)."""
    tris = mesh.triangles
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    uniq, counts = np.unique(key, axis=0, return_counts=True)
    return uniq[counts == 1]


def nearest_boundary_points(mesh: TriMesh, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of the outline for each point, and its distance.

    Parameters
    ----------
    mesh : the body. points : positions (m, 2) in m.

    Returns
    -------
    nearest : (m, 2) points on boundary segments, m; distance : (m,) Euclidean distance, m.
    Vectorised over points × boundary segments, in chunks (O(√n_elements) segments).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = boundary_segments(mesh)
    a, b = mesh.nodes[seg[:, 0]], mesh.nodes[seg[:, 1]]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), np.finfo(float).tiny)
    nearest = np.empty_like(pts)
    dist = np.empty(len(pts))
    chunk = max(1, 2_000_000 // max(len(seg), 1))
    for s in range(0, len(pts), chunk):
        p = pts[s:s + chunk, None, :]  # (k, 1, 2)
        t = np.clip(np.sum((p - a) * ab, axis=2) / L2, 0.0, 1.0)  # (k, n_seg)
        q = a + t[..., None] * ab
        d2 = np.sum((p - q) ** 2, axis=2)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(best))
        nearest[s:s + chunk] = q[rows, best]
        dist[s:s + chunk] = np.sqrt(d2[rows, best])
    return nearest, dist


def outside_distance(mesh: TriMesh, points: np.ndarray) -> np.ndarray:
    """Distance (m) of each point outside the body to the boundary; 0 for points inside."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.zeros(len(pts))
    elem, _ = locate_points_or_none(mesh, pts)
    outside = np.flatnonzero(elem < 0)
    if outside.size:
        out[outside] = nearest_boundary_points(mesh, pts[outside])[1]
    return out
