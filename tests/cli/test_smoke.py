"""Smoke test: the installed ``rheosim`` console script on every config in configs/."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from .conftest import CONFIGS


def _rheosim() -> str:
    # the script next to the running interpreter (the venv's), else whatever is on PATH
    local = Path(sys.executable).with_name("rheosim")
    found = str(local) if local.exists() else shutil.which("rheosim")
    if found is None:
        pytest.fail("the rheosim console script is not installed (run make install)")
    return found


def test_console_script_version() -> None:
    r = subprocess.run([_rheosim(), "--version"], capture_output=True, text=True, check=False)
    assert r.returncode == 0 and r.stdout.startswith("rheosim ")


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.name)
def test_console_script_on_every_config(config: Path, tmp_path: Path) -> None:
    env = {**os.environ, "RHEOSIM_DEBUG": "1"}  # a crash shows its traceback in the test log
    fast = ["--set", "solver.dt=0.25"]  # a coarse step keeps the smoke run short
    schedule = "steps:" in config.read_text()  # a texture analyser's test: no markers
    second = (["mesh", config, "-o", tmp_path / "mesh.h5"] if schedule
              else ["fit-shape", config, "-o", tmp_path / "shape.yaml"])
    for args in (["simulate", config, "-o", tmp_path / "r.h5", "--plots", tmp_path, *fast],
                 second):
        r = subprocess.run([_rheosim(), *map(str, args)], capture_output=True, text=True,
                           check=False, env=env)
        assert r.returncode == 0, r.stderr
        assert "wrote" in r.stdout
    with h5py.File(tmp_path / "r.h5") as f:
        assert f["plate_force"].shape == f["time"].shape
    bad = subprocess.run([_rheosim(), "simulate", str(config), "-o", str(tmp_path / "x.h5"),
                          "--set", "solver.dt=0"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert not (tmp_path / "x.h5").exists()
