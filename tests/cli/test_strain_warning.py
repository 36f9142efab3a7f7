"""A small-strain run or fit that presses deeper than SMALL_STRAIN_WARN of the height says the
linear model is out of its range (a 95 % push ran silently), and only then."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.protocol import build_protocol
from rheosim.io.config import load_config

from .conftest import ROOT

SMALL = ["--set", "geometry.mesh.nx=8", "--set", "geometry.mesh.ny=4"]


@pytest.mark.parametrize(("push_time", "warned"), [(5.0, False), (7.0, True), (19.0, True)])
def test_a_deep_small_strain_push_is_warned(tmp_path: Path, push_time: float, warned: bool):
    """clay.yaml pushes 1 mm/s into a 20 mm body: 5 s is the paper's 25 %, 7 s is 35 %."""
    r = CliRunner().invoke(app, ["simulate", str(ROOT / "configs" / "clay.yaml"), "-o",
                                 str(tmp_path / "r.h5"), "--set",
                                 f"protocol.push_time={push_time}", *SMALL])
    assert r.exit_code == 0, r.output
    assert ("with the small-strain model" in r.output) is warned, r.output
    if warned:
        assert f"{100 * push_time / 20:.0f} % of its height" in r.output


def test_the_deepest_displacement_of_a_schedule_is_its_deepest_point_not_its_end():
    """tpa.yaml: 5 mm down and back twice, so it ends at 0 but presses 5 mm."""
    protocol = build_protocol(load_config(ROOT / "configs" / "tpa.yaml"))
    assert protocol.deepest_displacement == pytest.approx(0.005, rel=1e-12)
    assert protocol.push_depth == pytest.approx(0.0, abs=1e-12)


def test_the_finite_model_is_not_warned(tmp_path: Path):
    loaded = load_config(ROOT / "configs" / "tpa_large.yaml")
    from rheosim.commands.strain import small_strain_warnings

    assert build_protocol(loaded).deepest_displacement > 0.3 * loaded.config.geometry.height
    assert not small_strain_warnings(loaded, build_protocol(loaded))


@pytest.mark.parametrize(("nx", "ny", "noted"), [(10, 10, False), (14, 10, False),
                                                 (40, 20, True), (10, 20, True)])
def test_a_finite_fits_coarse_mesh_warning_names_oblong_cells(nx: int, ny: int, noted: bool):
    """tpa_large's 10 × 10 mm section: 40 × 20 cells are 0.25 × 0.5 mm (2 : 1), which at finite
    strain were as far from the continuum as 10 × 10's (README, mesh convergence); 14 × 10
    (1.4 : 1) is within CELL_ASPECT_NOTE."""
    from rheosim.commands.fit_force_finite import _cell_shape_note

    loaded = load_config(ROOT / "configs" / "tpa_large.yaml",
                         [f"geometry.mesh.nx={nx}", f"geometry.mesh.ny={ny}"])
    note = _cell_shape_note(loaded)
    assert bool(note) is noted, note
    if noted:
        assert "2.0 : 1" in note and "geometry.mesh" in note and "square" in note, note
        if nx == 40:
            assert "0.25 × 0.5 mm" in note, note
