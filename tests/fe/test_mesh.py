"""Mesh construction, validation, node sets and marker location (rheosim.fe.mesh)."""

import numpy as np
import pytest

from rheosim.errors import MeshError
from rheosim.fe.mesh import PATTERNS, TriMesh, interpolate, locate_points, node_sets, rectangle_mesh


@pytest.mark.parametrize("pattern", PATTERNS)
def test_rectangle_patterns_tile_the_rectangle(pattern):
    W, H, nx, ny = 0.06, 0.02, 6, 3
    mesh = rectangle_mesh(W, H, nx, ny, pattern)
    per_cell = 4 if pattern == "crossed" else 2
    assert mesh.n_elements == per_cell * nx * ny
    assert mesh.n_nodes == (nx + 1) * (ny + 1) + (nx * ny if pattern == "crossed" else 0)
    assert np.all(mesh.areas > 0)  # counter-clockwise, validated
    # the triangles tile the rectangle: areas sum exactly, every cell area split evenly
    assert mesh.area == pytest.approx(W * H, rel=1e-13)
    assert np.allclose(mesh.areas, W * H / mesh.n_elements, rtol=1e-12)


def _mirror_key(mesh, tris, W):
    """Set of triangles as frozensets of rounded node positions after x -> W - x."""
    pts = np.column_stack([W - mesh.nodes[:, 0], mesh.nodes[:, 1]])
    return {frozenset(map(tuple, np.round(pts[t], 12))) for t in tris}


def test_crossed_pattern_is_mirror_symmetric_and_right_is_not():
    W = 0.06
    for pattern, symmetric in (("crossed", True), ("right", False)):
        mesh = rectangle_mesh(W, 0.02, 6, 3, pattern)
        own = {frozenset(map(tuple, np.round(mesh.nodes[t], 12))) for t in mesh.triangles}
        assert (_mirror_key(mesh, mesh.triangles, W) == own) is symmetric


def test_degenerate_and_inverted_triangles_are_rejected_by_index():
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0]])
    with pytest.raises(MeshError, match="triangle 1 .*degenerate"):
        TriMesh(nodes, np.array([[0, 1, 2], [0, 1, 3]]))  # collinear nodes 0, 1, 3
    with pytest.raises(MeshError, match="triangle 1 .*inverted"):
        TriMesh(nodes, np.array([[0, 1, 2], [0, 2, 1]]))
    with pytest.raises(MeshError, match="triangle 0 refers to node indices"):
        TriMesh(nodes, np.array([[0, 1, 7]]))
    with pytest.raises(MeshError, match="shape"):
        TriMesh(nodes[:, :1], np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match="pattern"):
        rectangle_mesh(1.0, 1.0, 2, 2, "diagonal")
    with pytest.raises(MeshError, match="nx"):
        rectangle_mesh(1.0, 1.0, 0, 2)


def test_node_sets():
    mesh = rectangle_mesh(0.06, 0.02, 12, 4, "crossed")
    sets = node_sets(mesh, plate_width=0.02, plate_center=0.03)
    x, y = mesh.nodes.T
    assert np.allclose(y[sets.floor], 0.0) and len(sets.floor) == 13
    assert np.allclose(y[sets.top], 0.02) and len(sets.top) == 13
    assert np.allclose(x[sets.left], 0.0) and len(sets.left) == 5
    assert np.allclose(x[sets.right], 0.06) and len(sets.right) == 5
    # plate edges at x = 0.02 and 0.04 fall on nodes: they are included (tolerance)
    assert np.allclose(np.sort(x[sets.plate]), [0.02, 0.025, 0.03, 0.035, 0.04])
    with pytest.raises(MeshError, match="touches no node"):
        node_sets(mesh, plate_width=0.001, plate_center=0.0326)


def test_locate_points_matches_brute_force_and_interpolates_linear_fields_exactly():
    rng = np.random.default_rng(1)
    mesh = rectangle_mesh(0.06, 0.02, 15, 5, "alternating")
    pts = rng.uniform([0, 0], [0.06, 0.02], size=(500, 2))
    pts[:5] = mesh.nodes[:5]  # points on nodes and edges are inside
    elem, bary = locate_points(mesh, pts)
    assert np.allclose(bary.sum(axis=1), 1.0) and bary.min() >= -1e-9
    # barycentric coordinates reproduce the points
    assert np.allclose(np.einsum("mj,mjk->mk", bary, mesh.nodes[mesh.triangles[elem]]), pts)
    # linear fields are reproduced exactly by P1 interpolation (vector-valued too)
    f = np.column_stack([3 * mesh.nodes[:, 0] - 2 * mesh.nodes[:, 1] + 1, mesh.nodes[:, 1]])
    got = interpolate(mesh, f, pts)
    assert np.allclose(got[:, 0], 3 * pts[:, 0] - 2 * pts[:, 1] + 1, atol=1e-14)
    assert np.allclose(interpolate(mesh, f[:, 1], pts), pts[:, 1], atol=1e-15)


def test_points_outside_the_body_name_the_first_offender():
    mesh = rectangle_mesh(0.06, 0.02, 6, 2, "crossed")
    pts = np.array([[0.01, 0.01], [0.03, 0.025], [0.07, 0.01]])
    with pytest.raises(MeshError, match=r"point 1 at \(0.03, 0.025\) m lies outside"):
        locate_points(mesh, pts)


def test_locate_points_on_a_non_convex_mesh_uses_the_fallback():
    # an L-shaped mesh: the nearest centroid of a point can be across the notch
    mesh = rectangle_mesh(2.0, 2.0, 2, 2, "right")
    keep = ~((mesh.nodes[mesh.triangles].mean(axis=1) > 1.0).all(axis=1))
    L = TriMesh(mesh.nodes, mesh.triangles[keep])
    elem, bary = locate_points(L, np.array([[1.9, 0.99], [0.99, 1.9]]))
    assert np.all(elem >= 0)
    with pytest.raises(MeshError, match="point 0"):
        locate_points(L, np.array([[1.5, 1.5]]))
