"""Material regions from Gmsh physical groups: ``where: {group: NAME}`` selects the triangles
of a 2D physical group of the config's ``.msh`` mesh file, exactly as the equivalent box does;
a missing group or a grid mesh is one line naming the key, exit 2."""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.common import build_body
from rheosim.fe.mesh import rectangle_mesh
from rheosim.io.config import load_config

runner = CliRunner()
W, H = 0.03, 0.02


def _config(tmp: Path, where: dict, mesh: dict) -> Path:
    cfg = {
        "geometry": {"width": W, "height": H, "thickness": 0.01, "mesh": mesh},
        "material": {"density": 1200.0, "poisson": 0.35,
                     "branches": [{"type": "maxwell", "E": 3e4, "c": 3e5}],
                     "regions": [{"name": "crust", "where": where, "density": 900.0,
                                  "poisson": 0.3,
                                  "branches": [{"type": "maxwell", "E": 2e5, "c": 1e6}]}]},
        "protocol": {"plate": {"width": W, "contact": "slip"}, "floor": "rollers",
                     "speed": 1e-3, "push_time": 1.0, "hold_time": 1.0, "recovery_time": 1.0},
    }
    path = tmp / f"cfg{len(list(tmp.glob('cfg*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return path


def _msh(tmp: Path) -> Path:
    mesh = rectangle_mesh(W, H, 6, 8, "right")
    top = mesh.nodes[mesh.triangles].mean(axis=1)[:, 1] > 0.015
    tag = np.where(top, 2, 1)
    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    out = meshio.Mesh(points, [("triangle", mesh.triangles)],
                      cell_data={"gmsh:physical": [tag], "gmsh:geometrical": [tag]},
                      field_data={"base": np.array([1, 2]), "crust": np.array([2, 2])})
    path = tmp / "layered.msh"
    meshio.write(path, out, file_format="gmsh22", binary=False)
    return path


def test_a_physical_group_selects_its_triangles(tmp_path: Path):
    msh = _msh(tmp_path)
    grouped = build_body(load_config(_config(tmp_path, {"group": "crust"}, {"file": str(msh)})))
    boxed = build_body(load_config(_config(tmp_path, {"y_min": 0.015}, {"file": str(msh)})))
    (g,), (b,) = grouped.regions, boxed.regions
    assert g.elements.size == 24 and np.array_equal(g.elements, b.elements)
    res = tmp_path / "r.h5"
    r = runner.invoke(app, ["simulate", str(_config(tmp_path, {"group": "crust"},
                                                    {"file": str(msh)})), "-o", str(res), "-q"])
    assert r.exit_code == 0, r.output


def test_group_mistakes_are_one_line(tmp_path: Path):
    msh = _msh(tmp_path)
    for where, mesh, expected in (
            ({"group": "rind"}, {"file": str(msh)}, "no 2D physical group 'rind' (it has: "
                                                    "base, crust)"),
            ({"group": "crust"}, {"nx": 4, "ny": 4}, "expected geometry.mesh.file to be a Gmsh"),
            ({"group": "crust", "y_min": 0.01}, {"file": str(msh)}, "not both")):
        r = runner.invoke(app, ["simulate", str(_config(tmp_path, where, mesh)), "-o",
                                str(tmp_path / "x.h5")])
        assert r.exit_code == 2, r.output
        assert expected in r.stderr and "Traceback" not in r.output
        assert r.stderr.strip().count("\n") == 0
        assert not (tmp_path / "x.h5").exists()
