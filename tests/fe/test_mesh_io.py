"""Mesh files (rheosim.fe.mesh_io): rheosim HDF5 round trip, Gmsh via meshio (optional)."""

import sys

import h5py
import numpy as np
import pytest

from rheosim.errors import MeshError
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.mesh_io import read_mesh, write_mesh_h5


def test_h5_round_trip_is_exact_and_atomic(tmp_path):
    mesh = rectangle_mesh(0.06, 0.02, 5, 3, "crossed")
    path = tmp_path / "mesh.h5"
    path.write_text("old content")  # replaced, not appended to
    write_mesh_h5(mesh, path)
    back = read_mesh(path)
    assert np.array_equal(back.nodes, mesh.nodes) and np.array_equal(back.triangles, mesh.triangles)
    assert [p.name for p in tmp_path.iterdir()] == ["mesh.h5"]  # no temporary left behind
    with h5py.File(path) as f:
        assert f["mesh/nodes"].dtype == np.float64


def test_h5_errors(tmp_path):
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f["mesh/nodes"] = np.zeros((3, 2))
    with pytest.raises(MeshError, match="/mesh/triangles"):
        read_mesh(bad)
    with pytest.raises(MeshError, match="mesh file not found"):
        read_mesh(tmp_path / "missing.h5")
    other = tmp_path / "mesh.vtk"
    other.write_text("")
    with pytest.raises(MeshError, match="expected .msh or .h5"):
        read_mesh(other)


def test_msh_without_meshio_says_how_to_install(tmp_path, monkeypatch):
    path = tmp_path / "body.msh"
    path.write_text("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n")
    monkeypatch.setitem(sys.modules, "meshio", None)  # makes `import meshio` fail
    with pytest.raises(MeshError, match=r"pip install 'rheosim\[gmsh\]' or pip install meshio"):
        read_mesh(path)


def test_msh_keeps_triangles_drops_unused_nodes_and_orients(tmp_path):
    meshio = pytest.importorskip("meshio")
    # two clockwise triangles of the unit square, an unused node, and a line cell
    points = np.array([[0, 0, 0], [9, 9, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    cells = [("line", np.array([[0, 2]])), ("triangle", np.array([[0, 3, 2], [0, 4, 3]]))]
    path = tmp_path / "square.msh"
    meshio.write_points_cells(path, points, cells, file_format="gmsh22", binary=False)
    mesh = read_mesh(path)
    assert mesh.n_nodes == 4 and mesh.n_elements == 2
    assert np.all(mesh.areas > 0) and mesh.area == pytest.approx(1.0)
    assert not np.any(np.all(mesh.nodes == [9.0, 9.0], axis=1))
