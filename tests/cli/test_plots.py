"""PNG plots: written atomically as valid PNGs; the shape outline uses the true boundary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rheosim.commands.plots import boundary_edges, plot_force, plot_mesh, plot_shapes
from rheosim.fe.mesh import rectangle_mesh

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("pattern", ["crossed", "right", "alternating"])
def test_boundary_edges_of_a_rectangle(pattern: str) -> None:
    mesh = rectangle_mesh(0.06, 0.02, 6, 3, pattern)
    edges = boundary_edges(mesh.triangles)
    assert len(edges) == 2 * (6 + 3)  # one edge per boundary cell side
    mid = mesh.nodes[edges].mean(axis=1)  # every boundary edge's midpoint lies on the outline
    on = (np.isclose(mid[:, 0], 0) | np.isclose(mid[:, 0], 0.06) | np.isclose(mid[:, 1], 0)
          | np.isclose(mid[:, 1], 0.02))
    assert on.all()


def test_plots_are_png_files(tmp_path: Path) -> None:
    mesh = rectangle_mesh(0.06, 0.02, 6, 3)
    t = np.linspace(0, 20, 200)
    f = np.where(t < 5, t, np.exp(-(t - 5)))
    held = mesh.nodes * [1.0, 0.9]
    out = [
        plot_force(tmp_path / "f.png", t, f, 5.0, 10.0, (t, f + 0.01)),
        plot_shapes(tmp_path / "s.png", mesh.triangles, mesh.nodes, held, mesh.nodes * [1, 0.97],
                    {"initial": mesh.nodes[:3], "held": held[:3], "final": held[:3]}),
        plot_mesh(tmp_path / "m.png", mesh.nodes, mesh.triangles, plate=(0.02, 0.04)),
    ]
    for p in out:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f.png", "m.png", "s.png"]


def _affine_results(rng):
    from rheosim.io.results import Results

    mesh = rectangle_mesh(0.06, 0.02, 12, 4)
    A_held = np.array([[1.02, 0.01], [-0.03, 0.85]])  # any affine map: linear triangles
    A_final = np.array([[1.001, 0.0], [0.004, 0.97]])  # reproduce it exactly
    b = np.array([1e-4, -2e-4])
    held, final = mesh.nodes @ A_held.T + b, mesh.nodes @ A_final.T
    x0 = rng.uniform([0.001, 0.001], [0.059, 0.019], size=(15, 2))
    res = Results(nodes=mesh.nodes, triangles=mesh.triangles, time=np.arange(2.0),
                  plate_force=np.zeros(2), output_time=np.arange(2.0),
                  displacement=np.zeros((2, mesh.n_nodes, 2)), initial_shape=mesh.nodes,
                  held_shape=held, final_shape=final,
                  markers={"initial": x0, "held": x0 @ A_held.T + b, "final": x0 @ A_final.T})
    return res


def test_simulated_markers_follow_the_fe_displacement() -> None:
    """QA: the shape plot showed no simulated markers. They are the FE displacement
    interpolated at the measured initial positions: exact for an affine field (P1 elements)."""
    from rheosim.commands.common import simulated_markers
    from rheosim.io.results import Results

    res = _affine_results(np.random.default_rng(3))
    sim = simulated_markers(res)
    # 1e-15 m: round-off only (positions ~1e-2 m), the field is reproduced exactly
    np.testing.assert_allclose(sim["held"], res.markers["held"], atol=1e-15)
    np.testing.assert_allclose(sim["final"], res.markers["final"], atol=1e-15)
    assert simulated_markers(Results(**{**res.__dict__, "markers": None})) is None


def test_shape_plot_draws_simulated_markers(tmp_path: Path, monkeypatch) -> None:
    import rheosim.commands.plots
    from rheosim.commands.common import simulated_markers, write_plots

    drawn = {}
    real_save = rheosim.commands.plots._save

    def spy(fig, path):
        drawn[Path(path).name] = {line.get_label(): line.get_xydata() for ax in fig.axes
                                  for line in ax.get_lines()}
        return real_save(fig, path)

    monkeypatch.setattr(rheosim.commands.plots, "_save", spy)
    res = _affine_results(np.random.default_rng(4))
    res = type(res)(**{**res.__dict__, "protocol": {"push_time": 0.5, "hold_time": 0.5,
                                                     "plate_width": 0.02, "plate_center": 0.03}})
    write_plots(tmp_path, res)
    lines = drawn["shapes.png"]
    sim = simulated_markers(res)
    for key in ("held", "final"):
        # drawn in mm at the simulated positions
        np.testing.assert_allclose(lines[f"simulated markers, {key}"], sim[key] * 1e3)
        assert f"measured markers, {key}" in lines
