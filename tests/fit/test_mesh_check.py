"""Uniform refinement and the mesh-discretization check of g (systematic error of the moduli)."""

import numpy as np
import pytest

from rheosim.fe.body import Body
from rheosim.fe.mesh import TriMesh, rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic
from rheosim.fe.refine import refine_uniform
from rheosim.fit.markers import MarkerData, marker_operator
from rheosim.fit.options import ShapeOptions
from rheosim.fit.shape import MESH_WARN, ShapeFit, fit_shape, mesh_check
from tests.fit.synthetic import (
    PLATE_CENTER,
    PLATE_WIDTH,
    PROTOCOL,
    T_H,
    T_P,
    THICKNESS,
    V,
    marker_points,
)

GAMMA = 0.29


def _edges(mesh: TriMesh) -> tuple[np.ndarray, np.ndarray]:
    t = mesh.triangles
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


@pytest.mark.parametrize("pattern", ["crossed", "alternating"])
def test_refine_uniform_is_a_conforming_red_refinement(pattern):
    mesh = rectangle_mesh(0.06, 0.02, 6, 3, pattern=pattern)
    fine = refine_uniform(mesh)
    assert fine.n_elements == 4 * mesh.n_elements
    assert fine.area == pytest.approx(mesh.area, rel=1e-13)
    assert np.all(fine.areas > 0)  # TriMesh rejects inverted triangles; all counter-clockwise
    np.testing.assert_allclose(np.sort(fine.areas.reshape(-1, 4), axis=1),
                               np.repeat(mesh.areas[:, None] / 4, 4, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(fine.nodes[: mesh.n_nodes], mesh.nodes)
    # One new node per distinct parent edge (shared edges deduplicated), no duplicate nodes.
    parent_edges, _ = _edges(mesh)
    assert fine.n_nodes == mesh.n_nodes + len(parent_edges)
    assert len(np.unique(np.round(fine.nodes / 1e-9), axis=0)) == fine.n_nodes
    # Conforming: every edge is shared by two triangles, except boundary edges (one), and the
    # boundary is the parent's with every edge halved.
    _, count = _edges(fine)
    _, pcount = _edges(mesh)
    assert set(count.tolist()) == {1, 2}
    assert np.sum(count == 1) == 2 * np.sum(pcount == 1)


def test_g_mesh_change_shrinks_under_refinement():
    """g converges to first order (plate-edge singularity): the change under one refinement
    roughly halves each time (ratio 0.5 ± 0.15, measured 0.50), and the Richardson estimate
    predicts the next mesh's g much better than the mesh itself does."""
    changes, gs, ext = [], [], []
    for nx, ny in [(12, 4), (24, 8), (48, 16)]:
        q = QuasiStatic.build(Body(rectangle_mesh(0.06, 0.02, nx, ny, "crossed"), THICKNESS,
                                   1000.0),
                              PLATE_WIDTH, PLATE_CENTER)
        g = q.plate_force_factor(GAMMA)
        chk = mesh_check(q, GAMMA, g)
        changes.append(chk["g_mesh_change"])
        gs.append(g)
        ext.append(chk["g_extrapolated"])
        assert chk["mesh_systematic_rel"] == pytest.approx(abs(g / chk["g_extrapolated"] - 1))
        assert bool(chk["warnings"]) == (abs(chk["g_mesh_change"]) > MESH_WARN)
    assert all(c < 0 for c in changes)  # the coarse mesh is too stiff
    r1, r2 = changes[1] / changes[0], changes[2] / changes[1]
    assert 0.35 < r1 < 0.65 and 0.35 < r2 < 0.65
    # The red refinement of a crossed 12×4 mesh is not the crossed 24×8 mesh, but both halve
    # the element size: their g agree far better than either does with the coarse mesh's.
    assert abs(gs[0] * (1 + changes[0]) / gs[1] - 1) < 0.1 * abs(changes[0])
    assert abs(ext[0] / gs[2] - 1) < 0.5 * abs(gs[0] / gs[2] - 1)


@pytest.fixture(scope="module")
def coarse_shape_fit():
    """Markers from the quasi-static push field of a fine mesh, fitted on a coarse one."""
    coarse = rectangle_mesh(0.06, 0.02, 12, 4, "crossed")
    q = QuasiStatic.build(Body(coarse, THICKNESS, 1000.0), PLATE_WIDTH, PLATE_CENTER)
    pts = marker_points()
    w = marker_operator(coarse, pts) @ q.push_velocity(GAMMA, 1.0)
    md = MarkerData(pts, pts + V * T_P * w, pts + 0.4 * V * T_P * w)
    t = np.linspace(0.0, T_P + T_H, 651)
    f = np.where(t < T_P, 0.3 * t / T_P, 0.3 * np.exp(-(t - T_P) / 20.0))
    return fit_shape(q, md, t, f, PROTOCOL, ShapeOptions(mesh="as-given"))


def test_shape_fit_reports_the_mesh_systematic_beside_the_se(coarse_shape_fit):
    fit = coarse_shape_fit
    assert fit.g_refined is not None and fit.g_mesh_change == pytest.approx(
        fit.g_refined / fit.g - 1, rel=1e-12)
    assert abs(fit.g_mesh_change) > MESH_WARN  # 12×4 changes by ~4%
    assert fit.mesh_systematic_rel > 0.05
    assert len(fit.warnings) == 1 and fit.warnings[0].startswith("refine the mesh: g changes by")
    # Kept out of the statistical SE: the markers are exact here, so Σc's SE is tiny.
    assert fit.viscosity_sum_se / fit.viscosity_sum < 0.1 * fit.mesh_systematic_rel
    d = fit.to_dict()
    assert d["warnings"] == list(fit.warnings) and isinstance(d["g_mesh_change"], float)
    back = ShapeFit(**d)  # the CLI rebuilds it from YAML
    assert back.warnings == fit.warnings and back.mesh_systematic_rel == fit.mesh_systematic_rel


def test_unchecked_as_given_skips_the_check(coarse_shape_fit):
    pts = marker_points()
    q = QuasiStatic.build(Body(rectangle_mesh(0.06, 0.02, 12, 4, "crossed"), THICKNESS, 1000.0),
                          PLATE_WIDTH,
                          PLATE_CENTER)
    w = marker_operator(q.mesh, pts) @ q.push_velocity(GAMMA, 1.0)
    md = MarkerData(pts, pts + V * T_P * w, pts + 0.4 * V * T_P * w)
    t = np.linspace(0.0, T_P + T_H, 651)
    f = np.where(t < T_P, 0.3 * t / T_P, 0.3 * np.exp(-(t - T_P) / 20.0))
    fit = fit_shape(q, md, t, f, PROTOCOL, ShapeOptions(mesh="as-given-unchecked"))
    assert fit.g_refined is None and fit.warnings == ()
    assert fit.viscosity_sum == pytest.approx(coarse_shape_fit.viscosity_sum, rel=1e-9)
