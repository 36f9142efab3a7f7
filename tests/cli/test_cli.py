"""The command line through typer's CliRunner: every command, exit codes, one-line errors."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rheosim import __version__
from rheosim.cli import app

from .conftest import ROOT, copy_data, edited
from .test_config import BAD

runner = CliRunner()


def _one_line_error(result, code: int = 2) -> str:
    assert result.exit_code == code, result.output
    err = result.stderr.strip()
    assert err.count("\n") == 0, err
    assert "Traceback" not in result.output
    return err


def test_version_and_help() -> None:
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"rheosim {__version__}"
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0
    for cmd in ("mesh", "simulate", "fit-shape", "fit-force", "report"):
        assert cmd in r.stdout
        sub = runner.invoke(app, [cmd, "--help"])
        assert sub.exit_code == 0, sub.output
        assert "Example" in sub.stdout and f"rheosim {cmd} " in sub.stdout  # a worked example


def test_bad_arguments_exit_2() -> None:
    r = runner.invoke(app, ["simulate", str(ROOT / "configs" / "clay.yaml")])  # no -o
    assert r.exit_code == 2 and "Missing option" in r.output
    r = runner.invoke(app, ["no-such-command"])
    assert r.exit_code == 2


def test_mesh_command(tmp_path: Path) -> None:
    out, png = tmp_path / "m" / "mesh.h5", tmp_path / "m" / "mesh.png"
    r = runner.invoke(app, ["mesh", str(ROOT / "configs" / "clay.yaml"), "-o", str(out),
                            "--plot", str(png)])
    assert r.exit_code == 0, r.output
    assert "nodes" in r.stdout and "wrote" in r.stdout  # the summary table
    assert png.read_bytes()[:4] == b"\x89PNG"
    with h5py.File(out) as f:  # 40 x 20 crossed cells: (41*21 corner + 40*20 centre) nodes
        assert f["mesh/nodes"].shape == (41 * 21 + 40 * 20, 2)
    r = runner.invoke(app, ["mesh", str(ROOT / "configs" / "clay.yaml"), "-o", str(out), "-q"])
    assert r.exit_code == 0 and r.stdout == ""


def test_mesh_file_in_a_config(tmp_path: Path, clay_copy: Path) -> None:
    """A mesh written by 'rheosim mesh' is read back through geometry.mesh.file."""
    mesh = tmp_path / "mesh.h5"
    _ok = runner.invoke(app, ["mesh", str(clay_copy), "-o", str(mesh), "-q",
                              "--set", "geometry.mesh.nx=12", "--set", "geometry.mesh.ny=4"])
    assert _ok.exit_code == 0, _ok.output
    edited(clay_copy, "mesh: {nx: 40, ny: 20, pattern: crossed}", "mesh: {file: mesh.h5}")
    r = runner.invoke(app, ["mesh", str(clay_copy), "-o", str(tmp_path / "again.h5")])
    assert r.exit_code == 0, r.output
    with h5py.File(mesh) as a, h5py.File(tmp_path / "again.h5") as b:
        assert (a["mesh/nodes"][()] == b["mesh/nodes"][()]).all()
    # a mesh that does not span the configured body is refused, naming both
    edited(clay_copy, "width: 0.06", "width: 0.07")
    err = _one_line_error(runner.invoke(app, ["mesh", str(clay_copy), "-o",
                                              str(tmp_path / "x.h5")]))
    assert "geometry.mesh.file" in err and "geometry.width = 0.07" in err
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("case", sorted(BAD), ids=str)
def test_bad_config_through_cli(case: str, clay_copy: Path, tmp_path: Path) -> None:
    old, new, parts = BAD[case]
    edited(clay_copy, old, new)
    out = tmp_path / "out" / "results.h5"
    r = runner.invoke(app, ["simulate", str(clay_copy), "-o", str(out), "--plots",
                            str(tmp_path / "out")])
    err = _one_line_error(r)
    assert err.startswith("error: ") and parts[0] in err
    assert not (tmp_path / "out").exists()  # no output file (nor folder) left behind


@pytest.mark.parametrize(
    ("file", "old", "new", "part"),
    [
        ("force.csv", None, None, "force file not found"),
        ("force.csv", "time_s,force_N", "time_s,force", "missing column force_N"),
        ("force.csv", "\n10.000000,", "\nnan,", "finite"),
        ("force.csv", "\n10.000000,", "\n9.000000,", "strictly increasing"),
        ("markers.csv", None, None, "markers file not found"),
        ("markers.csv", "x_final_m,", "x_fin_m,", "missing column x_final_m"),
        ("markers.csv", "first x0", "0.07", "outside the body"),
    ],
    ids=["no force file", "force column", "NaN time", "unsorted", "no markers file",
         "marker column", "marker outside"],
)
def test_bad_data_through_cli(tmp_path: Path, file, old, new, part) -> None:
    data = copy_data(tmp_path)
    cfg = tmp_path / "clay.yaml"
    cfg.write_text((ROOT / "configs" / "clay.yaml").read_text().replace("../sample_data/clay/",
                                                                        "clay/"))
    if old is None:
        (data / file).unlink()
    elif old == "first x0":  # move the first marker 10 mm beyond the right face (W = 60 mm)
        lines = (data / file).read_text().splitlines(keepends=True)
        lines[1] = new + lines[1][lines[1].index(","):]
        (data / file).write_text("".join(lines))
    else:
        edited(data / file, old, new)
    out = tmp_path / "out" / "results.h5"
    err = _one_line_error(runner.invoke(app, ["simulate", str(cfg), "-o", str(out)]))
    assert part in err and str(data / file) in err
    assert not out.exists()


def test_missing_config_is_a_user_error(tmp_path: Path) -> None:
    err = _one_line_error(runner.invoke(app, ["mesh", str(tmp_path / "x.yaml"), "-o",
                                              str(tmp_path / "m.h5")]))
    assert "file not found" in err


def test_internal_error_exit_1_and_debug_traceback(monkeypatch, tmp_path: Path) -> None:
    import rheosim.commands.mesh

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(rheosim.commands.mesh, "run_mesh", broken)
    args = ["mesh", str(ROOT / "configs" / "clay.yaml"), "-o", str(tmp_path / "m.h5")]
    err = _one_line_error(runner.invoke(app, args), code=1)
    assert err.startswith("internal error: ZeroDivisionError") and "RHEOSIM_DEBUG" in err
    r = runner.invoke(app, args, env={"RHEOSIM_DEBUG": "1"})
    assert r.exit_code == 1 and "Traceback" in r.stderr


def test_progress_bar_on_a_terminal(tmp_path: Path) -> None:
    """On a terminal the engine's progress(fraction) callback drives a rich bar to 100 %."""
    r = runner.invoke(app, ["simulate", str(ROOT / "configs" / "clay.yaml"), "-o",
                            str(tmp_path / "r.h5"), "--set", "solver.dt=0.25"],
                      env={"FORCE_COLOR": "1", "TTY_COMPATIBLE": "1"})  # rich: act as a tty
    assert r.exit_code == 0, r.output
    assert "simulating" in r.stderr and "100.0%" in r.stderr
    quiet = runner.invoke(app, ["simulate", str(ROOT / "configs" / "clay.yaml"), "-o",
                                str(tmp_path / "r.h5"), "--set", "solver.dt=0.25", "-q"],
                          env={"FORCE_COLOR": "1", "TTY_COMPATIBLE": "1"})
    assert quiet.exit_code == 0 and quiet.stderr == "" and quiet.stdout == ""


def test_help_shows_readable_metavars() -> None:
    """QA: 'report --help' showed typer's '<list[Path]>'; arguments read as file kinds."""
    expected = {"report": ["{RESULTS.h5} [FIT.yaml]...", "-o, --output DIR"],
                "simulate": ["{CONFIG.yaml}", "RESULTS.h5", "--plots DIR", "--material FIT.yaml"],
                "mesh": ["MESH.h5", "--plot MESH.png"],
                "fit-shape": ["SHAPE_FIT.yaml"],
                "fit-force": ["FORCE_FIT.yaml", "--shape-fit SHAPE_FIT.yaml", "--layers N"]}
    for cmd, parts in expected.items():
        text = runner.invoke(app, [cmd, "--help"], env={"COLUMNS": "100"}).stdout
        assert "<list" not in text and "<path>" not in text, text
        for part in parts:
            assert part in text, (cmd, part, text)


def test_config_grid_passes_the_plate_edges(tmp_path: Path) -> None:
    """nx = 10 on W = 60 mm puts uniform grid lines every 6 mm, none at the plate edges 20 and
    40 mm; the config's mesh bends its grid so that top nodes sit exactly on both edges."""
    out = tmp_path / "m.h5"
    r = runner.invoke(app, ["mesh", str(ROOT / "configs" / "clay.yaml"), "-o", str(out), "-q",
                            "--set", "geometry.mesh.nx=10", "--set", "geometry.mesh.ny=4"])
    assert r.exit_code == 0, r.output
    with h5py.File(out) as f:
        nodes = f["mesh/nodes"][()]
    top_x = np.sort(nodes[np.isclose(nodes[:, 1], 0.02), 0])
    for edge in (0.02, 0.04):
        assert np.min(np.abs(top_x - edge)) < 1e-15  # on the edge, to round-off
    assert top_x.min() == 0.0 and top_x.max() == pytest.approx(0.06, abs=1e-15)


def test_imported_mesh_with_misaligned_plate_edges(tmp_path: Path, clay_copy: Path) -> None:
    """A mesh file whose top nodes miss the plate edges would shrink the contact silently:
    one line naming geometry.mesh.file, exit 2, no output."""
    from rheosim.fe.mesh import rectangle_mesh
    from rheosim.fe.mesh_io import write_mesh_h5

    write_mesh_h5(rectangle_mesh(0.06, 0.02, 10, 4), tmp_path / "mesh.h5")  # 6 mm columns
    edited(clay_copy, "mesh: {nx: 40, ny: 20, pattern: crossed}", "mesh: {file: mesh.h5}")
    for cmd, suffix in (("mesh", ".h5"), ("simulate", ".h5"), ("fit-shape", ".yaml")):
        out = tmp_path / f"{cmd}_out{suffix}"
        err = _one_line_error(runner.invoke(app, [cmd, str(clay_copy), "-o", str(out)]))
        assert f"{clay_copy}:" in err and "geometry.mesh.file" in err, err
        assert "plate edges" in err and "x_breaks" not in err, err
        assert not out.exists()
