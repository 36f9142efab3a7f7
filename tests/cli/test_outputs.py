"""Output paths are checked before any work: a folder for a file, a file for a folder, an output
over an input, a file as a parent folder: one line, exit 2, nothing written (QA: these were exit
1, "internal error", IsADirectoryError / FileExistsError after the whole computation)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import ROOT, copy_data

runner = CliRunner()
CLAY = ROOT / "configs" / "clay.yaml"
FAST = ["--set", "solver.dt=0.25", "--set", "fit.starts=2", "--set", "geometry.mesh.nx=12",
        "--set", "geometry.mesh.ny=4", "-q"]


def _user_error(args: list) -> str:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in r.output, err
    assert err.startswith("error: ") and "internal error" not in err
    return err


@pytest.mark.parametrize("command", ["mesh", "simulate", "fit-shape", "fit-force"])
def test_output_file_that_is_a_folder(command: str, tmp_path: Path) -> None:
    err = _user_error([command, CLAY, "-o", tmp_path, *FAST])
    assert f"--output {tmp_path}: is an existing folder" in err
    assert list(tmp_path.iterdir()) == []  # nothing written into it either


@pytest.mark.parametrize("command", ["mesh", "simulate", "fit-shape", "fit-force"])
def test_output_under_a_file(command: str, tmp_path: Path) -> None:
    blocker = tmp_path / "plain.txt"
    blocker.write_text("x")
    err = _user_error([command, CLAY, "-o", blocker / "sub" / "out.h5", *FAST])
    assert f"{blocker} is a file, not a folder" in err
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("command", ["mesh", "simulate", "fit-shape", "fit-force"])
def test_output_never_overwrites_an_input(command: str, tmp_path: Path) -> None:
    data = copy_data(tmp_path)  # a copy: a regression must not clobber the repo's sample data
    cfg = tmp_path / "clay.yaml"
    text = CLAY.read_text().replace("../sample_data/clay/", "clay/")
    cfg.write_text(text)
    err = _user_error([command, cfg, "-o", cfg, *FAST])
    assert "is also an input of this command" in err
    assert cfg.read_text() == text
    force = data / "force.csv"
    before = force.read_bytes()
    err = _user_error([command, cfg, "-o", force, *FAST])
    assert "is also an input" in err and force.read_bytes() == before


def test_mesh_plot_and_simulate_plots_paths(tmp_path: Path) -> None:
    err = _user_error(["mesh", CLAY, "-o", tmp_path / "m.h5", "--plot", tmp_path, *FAST])
    assert f"--plot {tmp_path}: is an existing folder" in err
    assert not (tmp_path / "m.h5").exists()
    err = _user_error(["mesh", CLAY, "-o", tmp_path / "m.h5", "--plot", tmp_path / "m.h5",
                       *FAST])
    assert "the same file as --output" in err
    a_file = tmp_path / "plots"
    a_file.write_text("not a folder")
    err = _user_error(["simulate", CLAY, "-o", tmp_path / "r.h5", "--plots", a_file, *FAST])
    assert f"--plots {a_file}: is an existing file; expected a folder" in err
    assert not (tmp_path / "r.h5").exists()


def test_report_output_that_is_a_file(tmp_path: Path) -> None:
    res = tmp_path / "r.h5"
    r = runner.invoke(app, ["simulate", str(CLAY), "-o", str(res), *FAST])
    assert r.exit_code == 0, r.output
    existing = tmp_path / "report"
    existing.write_text("keep me")
    err = _user_error(["report", res, "-o", existing])
    assert f"--output {existing}: is an existing file; expected a folder" in err
    assert existing.read_text() == "keep me"
    # an existing folder is fine: the report is (re)written into it
    (tmp_path / "rep").mkdir()
    r = runner.invoke(app, ["report", str(res), "-o", str(tmp_path / "rep"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "rep" / "report.md").is_file()


def test_outputs_get_the_usual_permissions(tmp_path: Path) -> None:
    """Atomic writes go through mkstemp (mode 0600); the renamed file must follow the umask."""
    import os

    old = os.umask(0o022)
    try:
        for args in (["mesh", CLAY, "-o", tmp_path / "m.h5", "--plot", tmp_path / "m.png"],
                     ["simulate", CLAY, "-o", tmp_path / "r.h5", "--plots", tmp_path / "p"],
                     ["report", tmp_path / "r.h5", "-o", tmp_path / "rep"]):
            r = runner.invoke(app, [*map(str, args), *(FAST if args[0] != "report" else [])])
            assert r.exit_code == 0, r.output
    finally:
        os.umask(old)
    for out in ("m.h5", "m.png", "r.h5", "p/force.png", "rep/report.md", "rep/shapes.png"):
        assert (tmp_path / out).stat().st_mode & 0o777 == 0o644, out
