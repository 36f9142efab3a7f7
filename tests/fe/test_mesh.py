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


# ---- plate edges on grid lines (x_breaks) and the contact-edge check of node_sets ----------
# The brief's case: a 15 mm plate centred at 22 mm on a 20-column mesh of a 50 mm block. On the
# uniform grid (2.5 mm columns) its edges 14.5 and 29.5 mm fall between nodes.
W50, PW, PC = 0.05, 0.015, 0.022


@pytest.mark.parametrize("pattern", PATTERNS)
def test_x_breaks_become_grid_lines_with_proportional_uniform_segments(pattern):
    from rheosim.fe.mesh import plate_edges

    lo, hi = plate_edges(PW, PC)
    mesh = rectangle_mesh(W50, 0.016, 20, 16, pattern, x_breaks=(lo, hi))
    per_cell = 4 if pattern == "crossed" else 2
    assert mesh.n_elements == per_cell * 20 * 16  # still nx × ny cells
    assert mesh.area == pytest.approx(W50 * 0.016, rel=1e-13)  # still tiles the rectangle
    grid = np.unique(mesh.nodes[mesh.nodes[:, 1] == 0.0, 0])  # floor nodes: the grid lines
    assert grid.size == 21
    assert np.isclose(grid, lo, rtol=0, atol=1e-15).any()
    assert np.isclose(grid, hi, rtol=0, atol=1e-15).any()
    # segment lengths 14.5, 15, 20.5 mm get 6, 6, 8 columns (Adams rule: largest cells first;
    # exact proportions would be 5.8, 6.0, 8.2), equal columns inside each segment
    for a, b, n in ((0.0, lo, 6), (lo, hi, 6), (hi, W50, 8)):
        seg = grid[(grid >= a - 1e-15) & (grid <= b + 1e-15)]
        assert seg.size == n + 1
        assert np.allclose(np.diff(seg), (b - a) / n, rtol=1e-12)
    sets = node_sets(mesh, PW, PC)
    x_plate = mesh.nodes[sets.plate, 0]
    assert x_plate.min() == pytest.approx(lo, abs=1e-15)
    assert x_plate.max() == pytest.approx(hi, abs=1e-15)


def test_x_breaks_on_the_uniform_grid_give_the_uniform_mesh_bit_for_bit():
    plain = rectangle_mesh(0.06, 0.02, 48, 16)
    aligned = rectangle_mesh(0.06, 0.02, 48, 16, x_breaks=(0.02, 0.04, 0.0, 0.06))
    assert np.array_equal(plain.nodes, aligned.nodes)
    assert np.array_equal(plain.triangles, aligned.triangles)


def test_symmetric_breaks_keep_the_crossed_mesh_mirror_symmetric():
    W = 0.06  # segments 21.5, 17, 21.5 mm; 11 columns -> 4, 3, 4
    mesh = rectangle_mesh(W, 0.02, 11, 3, "crossed", x_breaks=(0.0215, W - 0.0215))
    own = {frozenset(map(tuple, np.round(mesh.nodes[t], 12))) for t in mesh.triangles}
    assert _mirror_key(mesh, mesh.triangles, W) == own


def test_bad_x_breaks_are_rejected():
    with pytest.raises(MeshError, match="x_breaks must lie in"):
        rectangle_mesh(0.05, 0.02, 10, 2, x_breaks=(0.06,))
    with pytest.raises(MeshError, match="nx = 2 columns cannot give each of the 3 segments"):
        rectangle_mesh(0.05, 0.02, 2, 2, x_breaks=(0.01, 0.02))
    rectangle_mesh(0.05, 0.02, 3, 2, x_breaks=(0.01, 0.02))  # one column each is enough


def test_plate_edges_between_nodes_raise_naming_edges_span_and_remedy():
    mesh = rectangle_mesh(W50, 0.016, 20, 16)  # 2.5 mm columns; edges at 14.5 and 29.5 mm
    msg = (r"plate edges x = 0\.0145 m and 0\.0295 m miss the mesh nodes: the top nodes under "
           r"the plate span only x = 0\.015\.\.0\.0275 m \(16\.7% narrower contact\); put "
           r"top-surface nodes at x = 0\.0145 and 0\.0295 m, or for a rectangle mesh pass the "
           r"plate edges as x_breaks")
    with pytest.raises(MeshError, match=msg):
        node_sets(mesh, PW, PC)
    # every engine entry point goes through node_sets
    from rheosim.fe.body import Body
    from rheosim.fe.quasistatic import QuasiStatic

    with pytest.raises(MeshError, match="miss the mesh nodes"):
        QuasiStatic.build(Body(mesh, 0.03, 1000.0), PW, PC)
    # one edge on a node, the other not: only the missing one is named
    with pytest.raises(MeshError, match=r"put top-surface nodes at x = 0\.0295 m,"):
        node_sets(mesh, 0.0145, 0.02225)  # edges 15 mm (a node) and 29.5 mm


def test_edge_tolerance_is_a_small_fraction_of_the_local_edge():
    """A top node EDGE_TOL/10 of an element off the plate edge (rounded file coordinates) still
    counts as the edge node, whether just inside or just outside; 10·EDGE_TOL off raises."""
    from rheosim.fe.grid import EDGE_TOL

    base = rectangle_mesh(0.06, 0.02, 12, 4, "right")  # 5 mm columns, plate edges 20, 40 mm
    x, y = base.nodes.T
    edge = np.flatnonzero(np.isclose(x, 0.02) & np.isclose(y, 0.02))[0]
    h = 0.005
    for shift, ok in ((-0.1 * EDGE_TOL * h, True), (0.1 * EDGE_TOL * h, True),
                      (10 * EDGE_TOL * h, False), (-10 * EDGE_TOL * h, False)):
        nodes = base.nodes.copy()
        nodes[edge, 0] += shift
        mesh = TriMesh(nodes, base.triangles)
        if ok:
            sets = node_sets(mesh, 0.02, 0.03)
            assert edge in sets.plate and sets.plate.size == 5
        else:
            with pytest.raises(MeshError, match="miss the mesh nodes"):
                node_sets(mesh, 0.02, 0.03)


def test_full_width_plate_ends_at_the_body_edges():
    mesh = rectangle_mesh(0.06, 0.02, 7, 2, "left")  # 7 columns: no interior node at all of
    sets = node_sets(mesh, 0.06, 0.03)  # any particular break, but the edges are the body's
    assert sets.plate.size == 8
