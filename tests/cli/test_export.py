"""``rheosim export`` and ``simulate --fields``: XDMF read back with meshio equals the HDF5
results (issue 19, items 1 and 9)."""

from __future__ import annotations

import csv
from pathlib import Path

import h5py
import meshio
import numpy as np
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.fe.fields import element_strain, strain_operator, strain_tensor

runner = CliRunner()
TINY = ["--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=3",
        "--set", "protocol.recovery_time=20", "--set", "experiment.final_time=80",
        "--set", "solver.output_interval=5"]


def _simulate(config: Path, out: Path, *extra: str) -> Path:
    res = out / "results.h5"
    r = runner.invoke(app, ["simulate", str(config), "-o", str(res), "-q", *TINY, *extra])
    assert r.exit_code == 0, r.output
    return res


def _check_fields(folder: Path, results: Path) -> None:
    reader = meshio.xdmf.TimeSeriesReader(str(folder / "fields.xdmf"))
    points, cells = reader.read_points_cells()
    with h5py.File(results) as f:
        nodes, tri = np.asarray(f["mesh/nodes"]), np.asarray(f["mesh/triangles"])
        u, times = np.asarray(f["displacement"]), np.asarray(f["output_time"])
    np.testing.assert_allclose(points[:, :2], nodes, rtol=0, atol=1e-12)
    assert cells[0].type == "triangle"
    np.testing.assert_array_equal(cells[0].data, tri)
    assert reader.num_steps == times.size
    op = strain_operator(nodes, tri)
    for j in range(reader.num_steps):
        t, point_data, cell_data = reader.read_data(j)
        assert t == times[j]
        np.testing.assert_allclose(point_data["displacement"][:, :2], u[j], rtol=0, atol=1e-12)
        assert not point_data["displacement"][:, 2].any()
        eps = strain_tensor(element_strain(op, u[j])).reshape(-1, 9)
        np.testing.assert_allclose(cell_data["strain"][0], eps, rtol=0, atol=1e-12)
        parts = [k for k in cell_data if k.startswith("stress_branch")]
        assert len(parts) == 2
        np.testing.assert_allclose(cell_data["stress"][0], sum(cell_data[k][0] for k in parts),
                                   rtol=1e-12, atol=1e-12)
    with open(folder / "curves.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time_s", "plate_force_N", "plate_position_m", "contact_width_m"]
    with h5py.File(results) as f:
        np.testing.assert_array_equal([float(r[1]) for r in rows[1:]], f["plate_force"][()])


def test_export_round_trips_through_meshio(clay_copy: Path, tmp_path: Path):
    res = _simulate(clay_copy, tmp_path)
    r = runner.invoke(app, ["export", str(res), "-o", str(tmp_path / "fields"), "-q"])
    assert r.exit_code == 0, r.output
    _check_fields(tmp_path / "fields", res)
    assert (tmp_path / "fields" / "experiment.csv").is_file()


DUAL = ["--set", "material.branches=[{type: maxwell, E: 3.1753e4, c: 1.3291e7, alpha: 2.0e6}, "
        "{type: maxwell, E: 7.2168e4, c: 6.9737e5}]"]


def test_simulate_fields_equal_export(clay_copy: Path, tmp_path: Path):
    """Dual moduli: the live writer takes the switch from the protocol, export from the
    results file's /protocol phase_switches; both give the same stresses."""
    res = _simulate(clay_copy, tmp_path, "--fields", str(tmp_path / "live"), *DUAL)
    _check_fields(tmp_path / "live", res)
    runner.invoke(app, ["export", str(res), "-o", str(tmp_path / "again"), "-q"])
    with h5py.File(tmp_path / "live" / "fields.h5") as a, \
            h5py.File(tmp_path / "again" / "fields.h5") as b:
        for name in ("stress", "stress_branch1", "strain", "displacement"):
            for key in a[name]:
                np.testing.assert_array_equal(a[name][key][()], b[name][key][()])


def test_export_of_a_missing_file_is_one_line(tmp_path: Path):
    r = runner.invoke(app, ["export", str(tmp_path / "none.h5"), "-o", str(tmp_path / "d")])
    assert r.exit_code == 2
    assert "results file not found" in r.output
    assert not (tmp_path / "d").exists()


def test_export_of_a_results_file_with_a_nan_shape_is_one_line(clay_copy: Path, tmp_path: Path):
    """A damaged frame (NaN) would have made NaN strains and stresses, exit 0."""
    res = _simulate(clay_copy, tmp_path)
    with h5py.File(res, "a") as f:
        f["displacement"][2] = np.nan
    r = runner.invoke(app, ["export", str(res), "-o", str(tmp_path / "d")])
    assert r.exit_code == 2
    assert "/displacement output 2" in r.stderr and "NaN" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "d").exists()
