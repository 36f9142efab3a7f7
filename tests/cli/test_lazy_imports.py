"""Issue 19, item 8: each command imports only what its path needs (the start-up cost of every
command is its imports). Each check runs in a fresh interpreter and looks at ``sys.modules``;
no wall time is measured.

* ``import rheosim.cli`` (what ``--help`` and every command pay): no NumPy, SciPy, h5py,
  matplotlib or rich.
* ``simulate -q`` without ``--plots``: no matplotlib, rich, scipy.optimize / spatial /
  interpolate; with ``--plots`` matplotlib is loaded (the check is not vacuous).
* ``table``: no SciPy, h5py or the config schema; ``export``: no config schema.
* ``mesh`` and ``export``: no SciPy (they use the element geometry, not a matrix).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CLAY = ROOT / "configs" / "clay.yaml"
SMALL = ["--set", "geometry.mesh.nx=8", "--set", "geometry.mesh.ny=4", "--set", "solver.dt=5.0"]
WATCHED = ("numpy", "scipy", "scipy.optimize", "scipy.spatial", "scipy.interpolate", "h5py",
           "matplotlib", "rich", "rheosim.io.config", "rheosim.fe.solver")


def _loaded_after(args: list[str] | None) -> set[str]:
    """The WATCHED modules in ``sys.modules`` after ``import rheosim.cli`` and, given ``args``,
    a run of ``rheosim ARGS`` in the same fresh interpreter."""
    code = ("import json, sys\nfrom rheosim.cli import app\n"
            f"args = {args!r}\n"
            "if args is not None:\n"
            "    try:\n        app(args)\n    except SystemExit as exc:\n"
            "        assert not exc.code, exc.code\n"
            f"print(json.dumps([m for m in {WATCHED!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=False)
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_the_cli_module_imports_no_numerics_and_no_rich() -> None:
    assert _loaded_after(None) == set()


def test_help_imports_no_numerics() -> None:
    assert _loaded_after(["--help"]) == set()


def test_simulate_without_plots_imports_no_matplotlib(tmp_path: Path) -> None:
    loaded = _loaded_after(["simulate", str(CLAY), "-o", str(tmp_path / "r.h5"), "-q", *SMALL])
    assert {"numpy", "h5py", "rheosim.fe.solver"} <= loaded  # the run happened
    assert not loaded & {"matplotlib", "rich", "scipy.optimize", "scipy.spatial",
                         "scipy.interpolate"}, loaded


@pytest.mark.parametrize("quiet", [True, False])
def test_simulate_with_plots_imports_matplotlib(tmp_path: Path, quiet: bool) -> None:
    loaded = _loaded_after(["simulate", str(CLAY), "-o", str(tmp_path / "r.h5"), "--plots",
                            str(tmp_path / "plots"), *SMALL] + (["-q"] if quiet else []))
    assert "matplotlib" in loaded
    assert ("rich" in loaded) is not quiet  # the summary table, only without -q
    assert not loaded & {"scipy.optimize", "scipy.spatial"}, loaded


def test_table_and_export_import_no_config_schema(tmp_path: Path) -> None:
    results, fit = tmp_path / "r.h5", tmp_path / "fit.yaml"
    _loaded_after(["fit-force", str(CLAY), "-o", str(fit), "--no-check", "-q",
                   "--set", "fit.mesh=as-given", *SMALL])
    table = _loaded_after(["table", str(fit), "-o", str(tmp_path / "t.csv"), "-q"])
    assert not table & {"scipy", "h5py", "matplotlib", "rheosim.io.config",
                        "rheosim.fe.solver"}, table
    _loaded_after(["simulate", str(CLAY), "-o", str(results), "-q", *SMALL])
    export = _loaded_after(["export", str(results), "-o", str(tmp_path / "fields"), "-q"])
    assert "h5py" in export and not export & {"rheosim.io.config", "matplotlib",
                                              "scipy", "scipy.optimize"}, export


def test_mesh_imports_no_scipy(tmp_path: Path) -> None:
    mesh = _loaded_after(["mesh", str(CLAY), "-o", str(tmp_path / "m.h5"), "-q", *SMALL])
    assert {"numpy", "h5py"} <= mesh and not mesh & {"scipy", "matplotlib"}, mesh
