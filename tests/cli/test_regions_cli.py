"""``material.regions`` from the config to the results: a two-region clay config runs through
``simulate`` (with ``--fields``), ``export`` and ``report``; bad regions and the commands that
need one material are one line with file:line and the key, exit 2."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.commands.common import build_body
from rheosim.fe.body import Body
from rheosim.fe.solver import simulate
from rheosim.io.config import load_config, material_model

from .conftest import edited

runner = CliRunner()
TINY = ["--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=5",
        "--set", "protocol.recovery_time=20", "--set", "experiment.final_time=80",
        "--set", "solver.output_interval=5"]
BASE = """  regions:
    - name: base
      where: {y_max: 0.008}
      density: 1500.0
      poisson: 0.3
      branches:
        - {type: maxwell, E: 2.0e5, c: 4.0e5}
        - {type: spring, E: 3.0e4}
"""
ANCHOR = "    - {type: maxwell, E: 7.2168e4, c: 6.9737e5}\n"


@pytest.fixture
def layered(clay_copy: Path) -> Path:
    return edited(clay_copy, ANCHOR, ANCHOR + BASE)


def _error(args: list) -> str:
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 2, r.output
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.output
    return r.stderr


def test_simulate_a_two_region_config_runs_the_regions(layered: Path, tmp_path: Path):
    """The results equal a direct ``simulate`` of the body with the region (the config path
    adds nothing); the region is stored; the base region's elements are those below y = 8 mm."""
    res = tmp_path / "res.h5"
    r = runner.invoke(app, ["simulate", str(layered), "-o", str(res), "-q", *TINY,
                            "--fields", str(tmp_path / "fields")])
    assert r.exit_code == 0, r.output
    loaded = load_config(layered, TINY[1::2])
    body = build_body(loaded)
    (region,) = body.regions
    centroids = body.mesh.nodes[body.mesh.triangles].mean(axis=1)
    np.testing.assert_array_equal(region.elements, np.flatnonzero(centroids[:, 1] < 0.008))
    assert region.model.n == 1 and region.model.spring == 3.0e4 and region.poisson == 0.3
    with h5py.File(res) as f:
        force = f["plate_force"][()]
        assert f["regions/0"].attrs["name"] == "base"
        np.testing.assert_array_equal(f["regions/0/elements"][()], region.elements)
    from rheosim.commands.common import solver_options
    from rheosim.commands.protocol import build_protocol
    from rheosim.fe.solver import OutputOptions

    direct = simulate(body, material_model(loaded.config.material),
                      loaded.config.material.poisson, build_protocol(loaded),
                      solver_options(loaded), OutputOptions(interval=5.0, final_time=80.0))
    np.testing.assert_allclose(force, direct.plate_force, rtol=0, atol=1e-12 * force.max())
    plain = simulate(Body(body.mesh, body.thickness, body.density),
                     material_model(loaded.config.material), loaded.config.material.poisson,
                     build_protocol(loaded), solver_options(loaded))
    assert abs(plain.plate_force.max() / force.max() - 1) > 0.05  # the region matters


def test_region_fields_use_each_elements_material(layered: Path, tmp_path: Path):
    """``simulate --fields`` and ``export`` agree; in the base region the branch-2 stress is 0
    (one Maxwell branch there) and the spring's is E_s·D_γ ε with the region's γ."""
    import meshio

    from rheosim.fe.fields import element_strain, strain_operator, unit_stress

    res = tmp_path / "res.h5"
    r = runner.invoke(app, ["simulate", str(layered), "-o", str(res), "-q", *TINY,
                            "--fields", str(tmp_path / "fields")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["export", str(res), "-o", str(tmp_path / "again"), "-q"])
    assert r.exit_code == 0, r.output
    a = meshio.xdmf.TimeSeriesReader(str(tmp_path / "fields" / "fields.xdmf"))
    b = meshio.xdmf.TimeSeriesReader(str(tmp_path / "again" / "fields.xdmf"))
    a.read_points_cells()
    b.read_points_cells()
    with h5py.File(res) as f:
        nodes, tri, u = f["mesh/nodes"][()], f["mesh/triangles"][()], f["displacement"][()]
        base = f["regions/0/elements"][()]
    op = strain_operator(nodes, tri)
    for j in range(a.num_steps):
        _, _, ca = a.read_data(j)
        _, _, cb = b.read_data(j)
        assert sorted(ca) == sorted(cb)
        for k in ca:
            np.testing.assert_allclose(ca[k][0], cb[k][0], rtol=0, atol=1e-9)
        assert not ca["stress_branch2"][0][base].any()
        spring = 3.0e4 * unit_stress(element_strain(op, u[j])[base], 0.3).reshape(-1, 9)
        np.testing.assert_allclose(ca["stress_spring"][0][base], spring, rtol=1e-12, atol=1e-9)
        rest = np.setdiff1d(np.arange(len(tri)), base)
        assert not ca["stress_spring"][0][rest].any()


def test_report_on_a_region_results_file(layered: Path, tmp_path: Path):
    res = tmp_path / "res.h5"
    assert runner.invoke(app, ["simulate", str(layered), "-o", str(res), "-q",
                               *TINY]).exit_code == 0
    r = runner.invoke(app, ["report", str(res), "-o", str(tmp_path / "rep"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "rep" / "report.md").is_file()


@pytest.mark.parametrize("old, new, parts", [
    ("where: {y_max: 0.008}", "where: {y_min: 0.05}", ["material.regions[0].where",
                                                       "selects no element"]),
    ("where: {y_max: 0.008}", "where: {y_max: 0.008, colour: red}",
     ["material.regions[0].where.colour", "unknown key"]),
    ("where: {y_max: 0.008}", "where: {}", ["material.regions[0].where", "at least one"]),
    ("where: {y_max: 0.008}", "where: {y_min: 0.01, y_max: 0.008}",
     ["material.regions[0].where", "y_min < y_max"]),
    ("      poisson: 0.3\n", "      poisson: 0.3\n      colour: red\n",
     ["material.regions[0].colour", "unknown key"]),
    ("      poisson: 0.3\n", "      poisson: 0.7\n", ["material.regions[0].poisson", "< 0.5"]),
    ("        - {type: spring, E: 3.0e4}\n", "        - {type: spring, E: 3.0e4}\n"
     "    - name: base\n      where: {x_min: 0.05}\n      density: 1000.0\n      poisson: 0.2\n"
     "      branches: [{type: spring, E: 1.0e4}]\n", ["material.regions[1].name", "distinct"]),
    ("        - {type: spring, E: 3.0e4}\n", "        - {type: spring, E: 3.0e4}\n"
     "    - name: corner\n      where: {x_min: 0.05, y_max: 0.004}\n      density: 1000.0\n"
     "      poisson: 0.2\n      branches: [{type: spring, E: 1.0e4}]\n",
     ["material.regions[1].where", "overlaps region 'base'"]),
], ids=["empty", "unknown where key", "no bound", "bounds unordered", "unknown key",
        "poisson", "duplicate name", "overlap"])
def test_bad_regions_are_one_line(layered: Path, tmp_path: Path, old, new, parts):
    edited(layered, old, new)
    msg = _error(["simulate", layered, "-o", tmp_path / "res.h5", "-q", *TINY])
    assert str(layered) in msg and f"{layered.name}:" in msg
    line = msg.split(f"{layered.name}:")[1].split(":")[0]
    assert line.isdigit(), msg
    for part in parts:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("command", ["fit-shape", "fit-force"])
def test_fits_needing_one_material_refuse_regions(layered: Path, tmp_path: Path, command):
    msg = _error([command, layered, "-o", tmp_path / "fit.yaml", *TINY])
    for part in ("material.regions", command, "FE-in-the-loop", f"{layered.name}:"):
        assert part in msg, (part, msg)


def test_fit_force_of_one_region_with_the_fe_in_the_loop(layered: Path, tmp_path: Path):
    """``fit.region: base``: data simulated with the base's true constants (0.5 % force noise),
    the config's base branches a start 40 % off; the fitted E, c lie within 3 SE of the truth,
    and the fit file's material (with its regions) runs again through ``simulate --material``."""
    import yaml

    quick = ["--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=5",
             "--set", "protocol.hold_time=20", "--set", "protocol.recovery_time=5",
             "--set", "experiment.final_time=30", "--set", "solver.output_interval=5"]
    edited(layered, "        - {type: spring, E: 3.0e4}\n", "")
    res = tmp_path / "truth.h5"
    assert runner.invoke(app, ["simulate", str(layered), "-o", str(res), "-q",
                               *quick]).exit_code == 0
    with h5py.File(res) as f:
        t, force = f["time"][()], f["plate_force"][()]
    grid = np.arange(0.0, 30.0, 0.1)
    y = np.interp(grid, t, force)
    y = y + 0.005 * y.max() * np.random.default_rng(1).standard_normal(grid.size)
    data = tmp_path / "force.csv"
    data.write_text("time_s,force_N\n" + "".join(f"{a:.6f},{b:.6e}\n" for a, b in zip(
        grid, y, strict=True)))
    edited(layered, "{type: maxwell, E: 2.0e5, c: 4.0e5}", "{type: maxwell, E: 1.2e5, c: 6.0e5}")
    text = layered.read_text()
    start = text.index("  force: ")
    layered.write_text(text[:start] + f"  force: {data}\n" + text[text.index("\n", start) + 1:])
    fit = tmp_path / "fit.yaml"
    r = runner.invoke(app, ["fit-force", str(layered), "-o", str(fit), "-q", *quick,
                            "--set", "fit.region=base", "--accept-poor"])
    assert r.exit_code == 0, r.output
    out = yaml.safe_load(fit.read_text())
    assert out["fit"]["route"] == "fe-in-the-loop" and out["fit"]["region"] == "base"
    params = out["fit"]["force"]["parameters"]
    for key, truth in (("E1", 2.0e5), ("c1", 4.0e5)):
        p = params[key]
        assert abs(p["value"] - truth) < 3 * p["standard_error"], (key, p)
    branches = out["material"]["regions"][0]["branches"]
    assert branches[0]["E"] == pytest.approx(params["E1"]["value"])
    r = runner.invoke(app, ["simulate", str(layered), "-o", str(tmp_path / "again.h5"), "-q",
                            "--material", str(fit), *quick])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["report", str(tmp_path / "again.h5"), str(fit), "-o",
                            str(tmp_path / "rep"), "-q"])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "route fe-in-the-loop" in text and "region 'base'" in text


def test_fit_region_needs_a_region(layered: Path, tmp_path: Path):
    msg = _error(["fit-force", layered, "-o", tmp_path / "fit.yaml", *TINY,
                  "--set", "fit.region=crust"])
    assert "fit.region" in msg and "no region 'crust'" in msg

