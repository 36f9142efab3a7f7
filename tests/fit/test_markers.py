"""Marker data validation and interpolation through the mesh's shape functions."""

import numpy as np
import pytest

from rheosim.errors import DataError
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fit.markers import MarkerData, marker_displacements, marker_operator, rms_distance

MESH = rectangle_mesh(0.06, 0.02, 12, 4, pattern="right")


def test_linear_field_is_interpolated_exactly_off_the_nodes():
    # Linear shape functions reproduce any affine field exactly, wherever the marker sits.
    rng = np.random.default_rng(0)
    pts = rng.random((40, 2)) * [0.06, 0.02]
    A = np.array([[1e-3, -2e-3], [4e-3, 5e-4]])
    b = np.array([1e-4, -3e-4])
    u_nodes = MESH.nodes @ A.T + b
    np.testing.assert_allclose(marker_displacements(MESH, u_nodes, pts), pts @ A.T + b,
                               rtol=0, atol=1e-15)


def test_operator_rows_are_partitions_of_unity_and_nodes_pick_themselves():
    W = marker_operator(MESH, MESH.nodes[:7] + 0.0)
    np.testing.assert_allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0, atol=1e-14)
    np.testing.assert_allclose(W.toarray()[:, :7], np.eye(7), atol=1e-12)


def test_quadratic_field_error_shrinks_with_the_mesh():
    # Interpolation error of a smooth field is O(h²): halving h quarters it (order 2 ± 0.2).
    pts = np.array([[0.0111, 0.0073], [0.0317, 0.0151], [0.047, 0.0029]])
    errs = []
    for nx in (6, 12, 24):
        mesh = rectangle_mesh(0.06, 0.02, nx, nx // 3, pattern="alternating")
        u = np.column_stack([mesh.nodes[:, 0] ** 2, mesh.nodes[:, 0] * mesh.nodes[:, 1]])
        exact = np.column_stack([pts[:, 0] ** 2, pts[:, 0] * pts[:, 1]])
        errs.append(np.abs(marker_displacements(mesh, u, pts) - exact).max())
    order = np.polyfit(np.log([1, 0.5, 0.25]), np.log(errs), 1)[0]
    assert order == pytest.approx(2.0, abs=0.2)


def test_marker_outside_the_body_is_a_data_error_naming_it():
    pts = np.array([[0.01, 0.01], [0.07, 0.01]])
    with pytest.raises(DataError, match=r"point 1 at \(0.07, 0.01\)"):
        marker_operator(MESH, pts)


def test_marker_data_validation():
    a = np.zeros((3, 2))
    md = MarkerData(a, a, a, final_time=200)
    assert md.n == 3 and md.final_time == 200.0
    with pytest.raises(DataError, match="same shape"):
        MarkerData(a, np.zeros((2, 2)), a)
    with pytest.raises(DataError, match=r"shape \(m, 2\)"):
        MarkerData(np.zeros((3, 3)), a, a)
    with pytest.raises(DataError, match="finite"):
        MarkerData(a, np.full((3, 2), np.nan), a)
    with pytest.raises(DataError, match="final_time"):
        MarkerData(a, a, a, final_time=-1.0)
    assert rms_distance(np.zeros((2, 2)), np.array([[3.0, 4.0], [0.0, 0.0]])) == pytest.approx(
        np.sqrt(12.5))
