"""Cylinders from the CLI: every command on an axisymmetric config.

The push-hold data here are the FE model's own on the config's mesh (fit.mesh: as-given), so
the fits must return the model's constants to within the noise: what is tested is the wiring of
the section through every command — silhouette markers mirrored from x < 0, the outline
projection on the r–z section, g and v̂ of the cylinder, the FE self-check, the plots. The
sections' numerics are tested against closed forms in tests/fe/test_sections.py.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.fe.body import Body
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import interpolate, rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import OutputOptions, SolverOptions, simulate
from rheosim.physics.models import ParallelModel

from .conftest import ROOT

R, H, A = 0.015, 0.02, 0.006  # cylinder radius and height, punch radius (m)
MODEL = ParallelModel(E=(3.0e4, 7.0e4), c=(1.2e7, 7.0e5))
GAMMA, RHO = 0.3, 1800.0
SPEED, TP, TH, TR = 5e-4, 4.0, 30.0, 60.0
NOISE = 20e-6  # m, marker noise


def _config(tmp: Path) -> dict:
    return {
        "geometry": {"section": "axisymmetric", "radius": R, "height": H,
                     "mesh": {"nx": 10, "ny": 12, "pattern": "crossed"}},
        "material": {"density": RHO, "poisson": GAMMA, "branches": [
            {"type": "maxwell", "E": e, "c": c} for e, c in zip(MODEL.E, MODEL.c,
                                                               strict=True)]},
        "protocol": {"plate": {"radius": A, "contact": "stick"}, "floor": "fixed",
                     "speed": SPEED, "push_time": TP, "hold_time": TH, "recovery_time": TR},
        "solver": {"rtol": 1e-6},
        "experiment": {"force": str(tmp / "force.csv"), "markers": str(tmp / "markers.csv"),
                       "final_time": TP + TH + TR},
        "fit": {"layers": 2, "mode": "free", "mesh": "as-given", "starts": 8},
    }


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("cylinder")
    edges = [min(max(e, 0.0), R) for e in plate_edges(2 * A, 0.0)]
    mesh = rectangle_mesh(R, H, 10, 12, "crossed", x_breaks=edges)
    protocol = push_hold_release(SPEED, TP, TH, TR, 2 * A, 0.0, contact="stick")
    sim = simulate(Body(mesh, None, RHO, "axisymmetric"), MODEL, GAMMA, protocol,
                   SolverOptions(rtol=1e-7), OutputOptions(interval=TP + TH + TR))
    rng = np.random.default_rng(7)
    t = np.arange(0.0, TP + TH + 1e-9, 0.05)
    f = sim.force_at(t) + rng.normal(0.0, 0.003 * sim.plate_force.max(), t.size)
    np.savetxt(tmp / "force.csv", np.column_stack([t, f]), delimiter=",",
               header="time_s,force_N", comments="", fmt="%.9e")
    # silhouette markers: the side r = R and the top outside the punch, both sides of the axis
    heights = np.linspace(0.002, 0.018, 9)
    radii = np.linspace(0.0075, 0.0145, 6)
    pts = np.vstack([np.column_stack([np.full(heights.size, R), heights]),
                     np.column_stack([radii, np.full(radii.size, H)])])
    u_held = interpolate(mesh, sim.held_shape - sim.initial_shape, pts)
    u_final = interpolate(mesh, sim.final_shape - sim.initial_shape, pts)
    # every other marker on the left of the silhouette (x < 0), as a side camera sees it
    flip = np.where(np.arange(len(pts)) % 2 == 0, 1.0, -1.0)[:, None] * [1.0, 0.0] + [0.0, 1.0]
    cols = [flip * (p + rng.normal(0.0, NOISE, p.shape))
            for p in (pts, pts + u_held, pts + u_final)]
    np.savetxt(tmp / "markers.csv", np.hstack(cols), delimiter=",",
               header="x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m", comments="",
               fmt="%.9e")
    (tmp / "cylinder.yaml").write_text(yaml.safe_dump(_config(tmp)), encoding="utf-8")
    return tmp


def _run(*args: str) -> str:
    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == 0, result.output
    return result.output


def test_every_command_runs_on_a_cylinder(cylinder):
    cfg = str(cylinder / "cylinder.yaml")
    out = _run("mesh", cfg, "-o", str(cylinder / "mesh.h5"), "--plot",
               str(cylinder / "mesh.png"))
    assert "axisymmetric" in out
    _run("fit-shape", cfg, "-o", str(cylinder / "shape.yaml"), "-q")
    shape = yaml.safe_load((cylinder / "shape.yaml").read_text())["fit"]["shape"]
    # γ from the held silhouette (20 µm noise on displacements of ~0.3 mm): SE ~0.01
    assert abs(shape["poisson"] - GAMMA) < 3 * shape["poisson_se"]
    assert shape["poisson_se"] < 0.02
    assert shape["n_markers"] == 15
    _run("fit-force", cfg, "-o", str(cylinder / "force.yaml"), "--shape-fit",
         str(cylinder / "shape.yaml"), "-q")
    force = yaml.safe_load((cylinder / "force.yaml").read_text())["fit"]
    params = force["force"]["parameters"]
    for i, (e, c) in enumerate(zip(MODEL.E, MODEL.c, strict=True), start=1):
        for name, true in ((f"E{i}", e), (f"c{i}", c)):
            p = params[name]
            assert abs(p["value"] / true - 1) < max(0.03, 3 * p["standard_error"] / true), (name, p)
    _run("simulate", cfg, "-o", str(cylinder / "results.h5"), "--material",
         str(cylinder / "force.yaml"), "--plots", str(cylinder / "plots"), "-q")
    with h5py.File(cylinder / "results.h5") as f:
        assert f["mesh"].attrs["kind"] == "axisymmetric"
    _run("report", str(cylinder / "results.h5"), str(cylinder / "shape.yaml"),
         str(cylinder / "force.yaml"), "-o", str(cylinder / "report"), "-q")
    report = (cylinder / "report" / "report.md").read_text()
    assert "Section: axisymmetric" in report
    _run("export", str(cylinder / "results.h5"), "-o", str(cylinder / "fields"), "-q")


def test_sample_cylinder_tpa_config_fits(tmp_path):
    """configs/cylinder_tpa.yaml (in make demo): the 1D-contact fit of its continuum data (a
    3 × finer mesh brought to the continuum g, scripts/make_schedule_samples.py) returns the
    constants that made them within max(1 %, 3 SE)."""
    cfg = ROOT / "configs" / "cylinder_tpa.yaml"
    _run("fit-force", str(cfg), "-o", str(tmp_path / "fit.yaml"), "-q", "--no-check")
    fit = yaml.safe_load((tmp_path / "fit.yaml").read_text())["fit"]
    truth = [{k: float(b[k]) for k in ("E", "c")}  # YAML 1.1 reads 3.0e4 as a string
             for b in yaml.safe_load(cfg.read_text())["material"]["branches"]]
    params = fit["force"]["parameters"]
    for i, b in enumerate(sorted(truth, key=lambda b: -b["c"] / b["E"]), start=1):
        for key in ("E", "c"):
            p = params[f"{key}{i}"]
            tol = max(0.01, 3 * p["standard_error"] / b[key])
            assert abs(p["value"] / b[key] - 1) < tol, (key, i, p)


@pytest.mark.parametrize("geometry, plate, message", [
    ({"section": "axisymmetric", "radius": 0.01, "width": 0.02}, {"radius": 0.02},
     "takes no 'width'"),
    ({"section": "axisymmetric", "height": 0.02}, {"radius": 0.02}, "needs 'radius'"),
    ({"section": "axisymmetric", "radius": 0.01}, {"width": 0.02}, "takes no 'width'"),
    ({"section": "plane-strain", "width": 0.02, "thickness": 0.01}, {"radius": 0.02},
     "plate.radius is for"),
    ({"section": "plane-stress", "width": 0.02}, {"width": 0.02}, "needs 'thickness'"),
    ({"section": "cylinder", "radius": 0.01}, {"radius": 0.02}, "section"),
    ({"section": "axisymmetric", "radius": 0.01}, {"radius": 1e-9}, "did you mean mm"),
    ({"section": "axisymmetric", "radius": 0.01}, {"radius": 0.02, "center": 0.005},
     "takes no 'center'"),
])
def test_section_mistakes_are_named(tmp_path, geometry, plate, message):
    geometry = {"height": 0.02, "mesh": {"nx": 4, "ny": 4}, **geometry}
    cfg = {"geometry": geometry,
           "material": {"density": 1000.0, "poisson": 0.3,
                        "branches": [{"type": "maxwell", "E": 1e4, "c": 1e5}]},
           "protocol": {"plate": plate, "speed": 1e-3, "push_time": 1.0, "hold_time": 1.0,
                        "recovery_time": 1.0}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    result = CliRunner().invoke(app, ["mesh", str(path), "-o", str(tmp_path / "m.h5")])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output


def test_creep_of_a_cylinder_under_a_flat_punch(tmp_path):
    """A force step on an axisymmetric dough cylinder under a flat punch (radius a < R), then
    release: simulate, and the 1d-contact creep fit of the FE's own plate travel (given mesh,
    fit.mesh: as-given) returns the constants within max(2 %, 3 SE)."""
    model = ParallelModel(E=(8.0e3, 2.0e4), c=(4.0e6, 2.0e4))
    r, a, force = 0.015, 0.005, 0.05
    edges = [min(max(e, 0.0), r) for e in plate_edges(2 * a, 0.0)]
    mesh = rectangle_mesh(r, H, 12, 8, "crossed", x_breaks=edges)
    from rheosim.fe.protocol import Phase, Protocol

    protocol = Protocol((Phase("step1_force", 60.0, 0.0, True, False, plate_force=force),
                         Phase("step2_release", 30.0, 0.0, False, True)),
                        plate_width=2 * a, plate_center=0.0, contact="stick", floor="fixed",
                        unilateral=True)
    sim = simulate(Body(mesh, None, RHO, "axisymmetric"), model, 0.4, protocol,
                   SolverOptions(rtol=1e-7), OutputOptions(interval=90.0))
    t = np.arange(0.0, 60.0 + 1e-9, 0.1)
    d = np.interp(t, sim.time, sim.plate_position)
    rng = np.random.default_rng(3)
    f = force + rng.normal(0.0, 0.005 * force, t.size)
    f[0] = rng.normal(0.0, 0.005 * force)  # the record starts at first touch, unloaded
    d = d + rng.normal(0.0, 1e-6, t.size)
    np.savetxt(tmp_path / "creep.csv", np.column_stack([t, 1e3 * d, f]), delimiter=",",
               header="time_s,distance_mm,force_N", comments="", fmt="%.9e")
    cfg = {
        "geometry": {"section": "axisymmetric", "radius": r, "height": H,
                     "mesh": {"nx": 12, "ny": 8, "pattern": "crossed"}},
        "material": {"density": RHO, "poisson": 0.4, "branches": [
            {"type": "maxwell", "E": e, "c": c} for e, c in zip(model.E, model.c, strict=True)]},
        "protocol": {"plate": {"radius": a, "contact": "stick"}, "floor": "fixed",
                     "steps": [{"force": force, "time": 60.0}, {"release": 30.0}]},
        "experiment": {"force": str(tmp_path / "creep.csv")},
        "fit": {"layers": 2, "mode": "free", "mesh": "as-given"},
    }
    path = tmp_path / "creep.yaml"
    path.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    _run("fit-force", str(path), "-o", str(tmp_path / "fit.yaml"), "-q", "--no-check")
    fit = yaml.safe_load((tmp_path / "fit.yaml").read_text())["fit"]
    params = fit["force"]["parameters"]
    for i, (e, c) in enumerate(zip(model.E, model.c, strict=True), start=1):
        for name, true in ((f"E{i}", e), (f"c{i}", c)):
            p = params[name]
            tol = max(0.02, 3 * p["standard_error"] / true)
            assert abs(p["value"] / true - 1) < tol, (name, p)


def test_the_config_as_run_keeps_the_users_keys():
    """The provenance's config of a cylinder names its radius, not a width it never had
    (the fit files and results echo it; a width there would make it an invalid config)."""
    from rheosim.io.config import load_config

    geometry = load_config(ROOT / "configs" / "cylinder_tpa.yaml").config.geometry
    dumped = geometry.model_dump(exclude_none=True)
    assert "width" not in dumped and "thickness" not in dumped
    assert geometry.extent == dumped["radius"] == 0.01
