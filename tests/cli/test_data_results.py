"""Data files (CSV, unit conversion, validation) and HDF5 results (layout, atomic write)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from rheosim.errors import DataError
from rheosim.io.data import (
    read_force,
    read_markers,
    write_force_csv,
    write_markers_csv,
)
from rheosim.io.results import Results, atomic_output, read_results, write_results, write_yaml


def _force_file(tmp_path: Path, rows: list[str], header: str = "time_s,force_N") -> Path:
    p = tmp_path / "force.csv"
    p.write_text("\n".join([header, *rows]) + "\n")
    return p


def _rows(n: int = 30) -> list[str]:
    return [f"{0.1 * i:.3f},{1.0 + i:.3f}" for i in range(n)]


def test_force_roundtrip_and_mm_units(tmp_path: Path) -> None:
    t = np.linspace(0, 2, 40)
    f = np.sin(t) + 2
    write_force_csv(tmp_path / "f.csv", t, f)
    data = read_force(tmp_path / "f.csv")
    np.testing.assert_allclose(data.time, t, atol=1e-6)  # written with 6 decimals
    np.testing.assert_allclose(data.force, f, rtol=1e-6)  # written with 7 significant digits
    # milli-units are converted to SI exactly once
    p = _force_file(tmp_path, _rows(), header="time_ms,force_mN")
    data = read_force(p)
    assert data.time[1] == pytest.approx(1e-4) and data.force[1] == pytest.approx(2e-3)


@pytest.mark.parametrize(
    ("rows", "header", "parts"),
    [
        (_rows(), "time_s,force", ["missing column force_N or force_mN", ":1:"]),
        (_rows(), "t,force_N", ["missing column time_s or time_ms"]),
        (_rows()[:5] + ["0.5,nan"] + _rows()[6:], "time_s,force_N", [":7:", "force_N", "finite"]),
        (_rows()[:3] + ["0.1,4"] + _rows()[4:], "time_s,force_N",
         [":5:", "time_s", "strictly increasing"]),
        (_rows()[:3] + ["0.3,abc"] + _rows()[4:], "time_s,force_N", [":5:", "a number", "'abc'"]),
        (_rows()[:3] + ["0.3"] + _rows()[4:], "time_s,force_N", [":5:", "value missing"]),
        (_rows(5), "time_s,force_N", ["5 force samples", "at least 20"]),
    ],
    ids=["no force column", "no time column", "NaN", "unsorted", "text", "short row", "few"],
)
def test_bad_force_file(tmp_path: Path, rows, header, parts) -> None:
    p = _force_file(tmp_path, rows, header)
    with pytest.raises(DataError) as info:
        read_force(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and "\n" not in msg
    for part in parts:
        assert part in msg, (part, msg)


def test_missing_data_file(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="force file not found"):
        read_force(tmp_path / "none.csv")
    with pytest.raises(DataError, match="markers file not found"):
        read_markers(tmp_path / "none.csv")


def test_comment_lines_keep_file_line_numbers(tmp_path: Path) -> None:
    p = _force_file(tmp_path, ["# a comment", *_rows()[:3], "0.2,1"])
    with pytest.raises(DataError, match=r":6: column time_s"):
        read_force(p)


def test_markers_roundtrip_units_and_inside_check(tmp_path: Path) -> None:
    x0 = np.array([[0.01, 0.01], [0.03, 0.019], [0.05, 0.005]])
    write_markers_csv(tmp_path / "m.csv", x0, x0 - 1e-3, x0 - 2e-4)
    m = read_markers(tmp_path / "m.csv").markers
    np.testing.assert_allclose(m.held, x0 - 1e-3, rtol=1e-7)
    mm = tmp_path / "mm.csv"
    mm.write_text("x0_mm,y0_mm,x_held_mm,y_held_mm,x_final_mm,y_final_mm\n10,10,10,9,10,9.5\n")
    assert read_markers(mm).markers.final[0, 1] == pytest.approx(9.5e-3)
    # a unit square made of two triangles: the fe boundary geometry decides what is outside
    from rheosim.commands.common import check_marker_positions
    from rheosim.fe.boundary import outside_distance
    from rheosim.fe.mesh import TriMesh

    mesh = TriMesh(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
                   np.array([[0, 1, 2], [0, 2, 3]]))
    pts = np.array([[0.5, 0.5], [1.0, 1.0], [1.2, 0.5], [0.5, -0.01]])
    np.testing.assert_allclose(outside_distance(mesh, pts), [0.0, 0.0, 0.2, 0.01], atol=1e-12)
    bad = tmp_path / "bad.csv"
    bad.write_text("x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m\n"
                   "0.5,0.5,0.5,0.4,0.5,0.45\n2.0,0.5,2.0,0.4,2.0,0.45\n")
    with pytest.raises(DataError, match=r"bad\.csv:3: columns x0,y0: .*1 m outside the body"):
        check_marker_positions(read_markers(bad), mesh, None)
    near = tmp_path / "near.csv"  # 10 µm outside: within the tolerance, taken on the outline
    near.write_text("x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m\n"
                    "0.5,1.00001,0.5,0.9,0.5,0.95\n")
    check_marker_positions(read_markers(near), mesh, None)
    with pytest.raises(DataError, match=r"near\.csv:2: .*experiment\.marker_tolerance"):
        check_marker_positions(read_markers(near), mesh, 1e-6)


def test_markers_missing_column(tmp_path: Path) -> None:
    p = tmp_path / "m.csv"
    p.write_text("x0_m,y0_m,x_held_m,y_held_m,x_final_m\n1,2,3,4,5\n")
    with pytest.raises(DataError, match="missing column y_final_m or y_final_mm"):
        read_markers(p)


def _results(n_nodes: int = 4) -> Results:
    rng = np.random.default_rng(1)
    nodes = rng.random((n_nodes, 2))
    return Results(
        nodes=nodes, triangles=np.array([[0, 1, 2], [0, 2, 3]]), time=np.linspace(0, 1, 11),
        plate_force=rng.random(11), output_time=np.array([0.0, 0.5, 1.0]),
        displacement=rng.random((3, n_nodes, 2)), initial_shape=nodes,
        held_shape=nodes + 0.1, final_shape=nodes + 0.01,
        model={"E": [1e4, 2e4], "c": [1e6, 1e5], "alpha": [0, 0], "poisson": 0.3,
               "density": 1000.0},
        protocol={"push_time": 5.0, "hold_time": 60.0},
        experiment_time=np.linspace(0, 1, 5), experiment_force=np.ones(5),
        markers={"initial": nodes[:2], "held": nodes[:2], "final": nodes[:2]},
    )


def test_hdf5_layout_units_and_roundtrip(tmp_path: Path) -> None:
    res = _results()
    out = tmp_path / "r.h5"
    write_results(out, res, config_text="geometry: {}\n", config_path="c.yaml")
    with h5py.File(out) as f:
        for name in ("mesh/nodes", "mesh/triangles", "time", "plate_force", "output_time",
                     "displacement", "shapes/initial", "shapes/held", "shapes/final",
                     "experiment/time", "experiment/force", "experiment/markers/held"):
            assert "units" in f[name].attrs, name
            assert f[name].dtype == (np.int64 if name == "mesh/triangles" else np.float64)
        assert f["displacement"].shape == (3, 4, 2)
        assert f.attrs["config"] == "geometry: {}\n"
        assert {"rheosim_version", "created"} <= set(f.attrs)
    back = read_results(out)
    np.testing.assert_array_equal(back.displacement, res.displacement)
    assert back.protocol["hold_time"] == 60.0 and back.model["poisson"] == 0.3
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left


def test_atomic_write_leaves_nothing_on_failure(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "r.h5"
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("boom")
    assert not (tmp_path / "sub").exists()  # the folder made for it is gone too (issue 12)
    # an existing file is kept intact when a rewrite fails
    write_yaml(tmp_path / "a.yaml", {"x": 1})
    with pytest.raises(RuntimeError), atomic_output(tmp_path / "a.yaml") as tmp:
        tmp.write_text("x: 2")
        raise RuntimeError("boom")
    assert (tmp_path / "a.yaml").read_text() == "x: 1\n"


def test_read_results_rejects_other_files(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="not found"):
        read_results(tmp_path / "none.h5")
    (tmp_path / "x.h5").write_text("not hdf5")
    with pytest.raises(DataError, match="not a rheosim results file"):
        read_results(tmp_path / "x.h5")


def test_texture_analyser_export_units_and_plate_paths(tmp_path: Path) -> None:
    """A texture analyser's export: ms, mm and gram- or kilogram-force converted to SI at the
    edge (1 gf = 9.80665e-3 N); the distance column is optional for a force file and the plate
    column of a plate path; both a displacement and a distance column is an error."""
    from rheosim.io.data import read_plate_path

    rows = "".join(f"{10 * k},{0.01 * k},{2 * k}\n" for k in range(30))
    (tmp_path / "ta.csv").write_text("time_ms,distance_mm,force_gf\n" + rows)
    f = read_force(tmp_path / "ta.csv")
    assert f.time[3] == pytest.approx(0.03) and f.distance[3] == pytest.approx(3e-5)
    assert f.force[3] == pytest.approx(6 * 9.80665e-3)
    (tmp_path / "kgf.csv").write_text("time_s,force_kgf\n" + "".join(
        f"{k},{0.5}\n" for k in range(30)))
    kg = read_force(tmp_path / "kgf.csv")
    assert kg.distance is None and kg.force[0] == pytest.approx(0.5 * 9.80665)
    path = read_plate_path(tmp_path / "ta.csv")
    assert path.displacement[3] == pytest.approx(3e-5) and path.lines[0] == 2
    (tmp_path / "both.csv").write_text("time_s,distance_mm,displacement_mm\n0,0,0\n1,1,1\n")
    with pytest.raises(DataError, match="one plate column"):
        read_plate_path(tmp_path / "both.csv")


def test_the_first_bad_cell_as_the_file_reads_is_named(tmp_path: Path) -> None:
    """Columns are read whole (one float() per cell); a bad cell anywhere sends the table back
    to the cell-wise check, row by row: the message names the first bad cell of the file, not
    of the first column that has one."""
    rows = _rows()
    rows[20] = "x,21.000"  # time bad on line 22
    rows[5] = "0.500,1_0"  # force bad on line 7: reported first
    with pytest.raises(DataError, match=r"force\.csv:7: column force_N: expected a plain "
                                        r"number, got '1_0'"):
        read_force(_force_file(tmp_path, rows))
    rows[5] = "0.500,6.000"
    with pytest.raises(DataError, match=r"force\.csv:22: column time_s: expected a number"):
        read_force(_force_file(tmp_path, rows))
    rows[20] = "2.000"  # a short row: the force cell is missing
    with pytest.raises(DataError, match=r"force\.csv:22: column force_N: value missing"):
        read_force(_force_file(tmp_path, rows))
