"""Shared helpers for the CLI-layer tests: sample configs and edited copies of them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
CLAY = ROOT / "configs" / "clay.yaml"
#: overrides that make the clay config's runs and fits take a fraction of a second
TINY = ["--set", "solver.dt=0.25", "--set", "fit.starts=2", "--set", "geometry.mesh.nx=8",
        "--set", "geometry.mesh.ny=4", "--set", "protocol.hold_time=10",
        "--set", "protocol.recovery_time=10", "--set", "experiment.final_time=25", "-q"]


def invoke(args: list, env: dict | None = None) -> tuple[int, str]:
    """Run the CLI in-process: (exit code, stderr stripped)."""
    from rheosim.cli import app

    r = CliRunner().invoke(app, [str(a) for a in args], env=env)
    return r.exit_code, r.stderr.strip()


def start_simulate(tmp_path: Path, out: Path) -> subprocess.Popen:
    """A ``simulate`` of the clay config in a subprocess, returned once its results file is
    being written (a temporary exists: streamed, RHEOSIM_STREAM_MB=0), for signal tests."""
    env = {**os.environ, "RHEOSIM_STREAM_MB": "0"}
    args = [sys.executable, "-m", "rheosim", "simulate", str(CLAY), "-o", str(out),
            "--set", "solver.dt=0.002", "--set", "geometry.mesh.nx=24",
            "--set", "geometry.mesh.ny=8", "-q"]
    proc = subprocess.Popen(args, env=env, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.time() + 60
    while not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()
        time.sleep(0.05)
    time.sleep(0.3)
    return proc


@pytest.fixture
def clay_copy(tmp_path: Path) -> Path:
    """A copy of configs/clay.yaml whose data paths point at the repo's sample data."""
    text = (ROOT / "configs" / "clay.yaml").read_text()
    text = text.replace("../sample_data/", f"{ROOT}/sample_data/")
    path = tmp_path / "clay.yaml"
    path.write_text(text)
    return path


def edited(path: Path, old: str, new: str) -> Path:
    """Replace ``old`` (which must occur) by ``new`` in the file, in place; return the path."""
    text = path.read_text()
    assert old in text, f"test setup: {old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))
    return path


def copy_data(tmp_path: Path, sample: str = "clay") -> Path:
    """Copy sample_data/<sample> into tmp_path and return the folder."""
    dst = tmp_path / sample
    shutil.copytree(ROOT / "sample_data" / sample, dst)
    return dst


#: the small finite-strain test cylinder's geometry block (a config starts with it): 20 mm
#: across, 10 mm high, the r–z half-section on 3 × 3 crossed cells
CYLINDER_3X3 = """\
geometry:
  section: axisymmetric
  radius: 0.01
  height: 0.01
  mesh: {nx: 3, ny: 3, pattern: crossed}
"""


def engine_record(cfg_path: Path, overrides: tuple = ()):
    """The finite-strain engine's own run of an axisymmetric config (its mesh, material and
    protocol; rtol 1e-6, the plate force and position at every step): (protocol, result) —
    synthetic records that the fits must give the config's constants back from."""
    from rheosim.commands.protocol import build_protocol
    from rheosim.commands.strain import finite_laws
    from rheosim.fe.body import Body
    from rheosim.fe.finite import simulate_finite
    from rheosim.fe.mesh import rectangle_mesh
    from rheosim.fe.solver import OutputOptions, SolverOptions
    from rheosim.io.config import load_config, material_model

    truth = load_config(cfg_path, list(overrides))
    cfg = truth.config
    protocol = build_protocol(truth)
    g, m = cfg.geometry, cfg.geometry.mesh
    body = Body(rectangle_mesh(g.extent, g.height, m.nx, m.ny, m.pattern), None,
                cfg.material.density, "axisymmetric")
    sim = simulate_finite(body, finite_laws(cfg.material, material_model(cfg.material),
                                            cfg.material.poisson),
                          protocol, SolverOptions(rtol=1e-6), OutputOptions(every=10**9))
    return protocol, sim
