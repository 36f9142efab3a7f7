"""PNG plots: written atomically as valid PNGs; the shape outline uses the true boundary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rheosim.fe.mesh import rectangle_mesh
from rheosim.plots import boundary_edges, plot_force, plot_mesh, plot_shapes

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
        plot_force(tmp_path / "f.png", t, f, 5.0, 10.0, t, f + 0.01),
        plot_shapes(tmp_path / "s.png", mesh.triangles, mesh.nodes, held, mesh.nodes * [1, 0.97],
                    {"initial": mesh.nodes[:3], "held": held[:3], "final": held[:3]}),
        plot_mesh(tmp_path / "m.png", mesh.nodes, mesh.triangles, plate=(0.02, 0.04)),
    ]
    for p in out:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f.png", "m.png", "s.png"]
