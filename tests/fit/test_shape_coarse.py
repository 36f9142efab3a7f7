"""γ on coarse meshes: the mesh uncertainty must cover the continuum's γ, and a mesh too coarse
for the held shape makes the fit poor.

The sample markers (``sample_data/clay``, ``sample_data/sweets``) are the continuum's: solved
on a 96 × 32 crossed mesh and its two uniform refinements and extrapolated
(scripts/make_sample_data.py), so a fit on a mesh of 3-12 cells across meets neither its own
discretisation nor its refinements'. Before, a 3 × 20 mesh of the clay block returned
γ = 0.358 ± 0.014 (mesh uncertainty 0.003) for the continuum's 0.2902, status ok, exit 0: the
Richardson levels 3, 6, 12 looked asymptotic (observed orders ~1) while moving γ away from the
continuum. Tolerance: the 95 % interval of the reported SEs (statistical and mesh in
quadrature, as ``table`` and ``report`` combine them), i.e. |γ − γ_true| ≤ 1.96 SE.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app

ROOT = Path(__file__).resolve().parents[2]
#: the Poisson's ratios the samples were made with (scripts/make_sample_data.py)
TRUTH = {"clay": 0.2902, "sweets": 0.3353}
runner = CliRunner()


@pytest.mark.parametrize(("sample", "nx"), [("clay", 3), ("clay", 5), ("clay", 8),
                                            ("clay", 12), ("sweets", 3), ("sweets", 8)])
def test_the_interval_covers_the_continuum_gamma_on_coarse_meshes(tmp_path, sample, nx):
    out = tmp_path / "shape.yaml"
    r = runner.invoke(app, ["fit-shape", str(ROOT / "configs" / f"{sample}.yaml"), "-o",
                            str(out), "--set", f"geometry.mesh.nx={nx}", "--accept-poor", "-q"])
    assert r.exit_code == 0, r.output
    fit = yaml.safe_load(out.read_text())["fit"]
    shape = fit["shape"]
    se = math.hypot(shape["poisson_se"], shape["poisson_mesh_se"])
    assert abs(shape["poisson"] - TRUTH[sample]) <= 1.96 * se, (shape["poisson"], se)
    # the mesh's share is named: γ on the given mesh and its move
    assert shape["poisson_given_mesh"] != shape["poisson"]
    if nx == 3:  # γ ± 0.04 from the mesh alone (0.044, 0.043 measured)
        assert fit["status"] == "poor"
        assert any("mesh is too coarse for the held shape" in x for x in fit["status_reasons"])
    else:
        assert fit["status"] == "ok", fit["status_reasons"]


def test_a_poor_coarse_mesh_fit_exits_3_without_accept_poor(tmp_path):
    out = tmp_path / "shape.yaml"
    r = runner.invoke(app, ["fit-shape", str(ROOT / "configs" / "clay.yaml"), "-o", str(out),
                            "--set", "geometry.mesh.nx=3", "-q"])
    assert r.exit_code == 3
    assert "refine geometry.mesh" in r.stderr
