"""What the fit commands and the report show (QA items): the parallel dashpot c_d, the mesh check
of g with its warning (fit file, summary table, stderr, report), the Σc used against the shape
file's, the Σc correction's SE, log-space intervals and the dual-moduli rule.

One coarse run (12 × 4 mesh, dt = 0.25 s, 4 starts, ``fit.mesh: as-given``) serves most tests: on
this mesh g changes by several % under refinement, so the mesh warning must fire. The continuum
default is shown through the CLI by its own run.
"""

from __future__ import annotations

import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import ROOT

runner = CliRunner()
CLAY = str(ROOT / "configs" / "clay.yaml")
COARSE = ["--set", "solver.dt=0.25", "--set", "fit.starts=4", "--set", "geometry.mesh.nx=12",
          "--set", "geometry.mesh.ny=4", "--set", "fit.mesh=as-given"]


def _run(args: list) -> tuple[str, str]:
    r = runner.invoke(app, [str(a) for a in args], env={"COLUMNS": "200"})  # no table wrapping
    assert r.exit_code == 0, r.output
    return r.stdout, r.stderr


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("fits")
    out = {"dir": d}
    out["shape"] = _run(["fit-shape", CLAY, "-o", d / "shape.yaml", *COARSE])
    out["shape_quiet"] = _run(["fit-shape", CLAY, "-o", d / "shape_q.yaml", *COARSE, "-q"])
    out["free"] = _run(["fit-force", CLAY, "-o", d / "free.yaml", "--shape-fit", d / "shape.yaml",
                        "--free", "--set", "fit.dashpot=true", *COARSE])
    out["sum"] = _run(["fit-force", CLAY, "-o", d / "sum.yaml", "--shape-fit", d / "shape.yaml",
                       *COARSE])
    out["dual"] = _run(["fit-force", CLAY, "-o", d / "dual.yaml", "--shape-fit",
                        d / "shape.yaml", "--dual-moduli", *COARSE, "-q"])
    _run(["simulate", CLAY, "-o", d / "r.h5", "--material", d / "dual.yaml", *COARSE, "-q"])
    out["report"] = _run(["report", d / "r.h5", d / "shape.yaml", d / "free.yaml",
                          d / "sum.yaml", d / "dual.yaml", "-o", d / "rep"])
    out["md"] = (d / "rep" / "report.md").read_text()
    for name in ("shape", "free", "sum", "dual"):
        out[f"{name}.yaml"] = yaml.safe_load((d / f"{name}.yaml").read_text())
    return out


def test_mesh_warning_in_fit_file_summary_stderr_and_report(run) -> None:
    fit = run["shape.yaml"]["fit"]
    check = fit["mesh_check"]
    # 12 × 4 cells: g changes by ≈ 4 % when the cells are halved (first-order convergence)
    assert -0.08 < check["g_mesh_change"] < -0.02
    assert check["mesh_systematic_rel"] == pytest.approx(abs(check["g"] / check["g_extrapolated"]
                                                             - 1), rel=1e-9)
    assert any("refine the mesh" in w for w in fit["warnings"])
    stdout, stderr = run["shape"]
    assert "WARNING" in stdout and "mesh systematic" in stdout
    assert "warning: refine the mesh" in stderr
    assert run["shape_quiet"] == ("", "")  # --quiet: no table, no warnings
    for name in ("free", "sum"):  # the force fits carry the shape fit's check and warning
        f = run[f"{name}.yaml"]["fit"]
        assert f["mesh_check"]["g_mesh_change"] == pytest.approx(check["g_mesh_change"])
        assert f["warnings"] and "warning: refine the mesh" in run[name][1]
    md = run["md"]
    assert md.index("## Warnings") < md.index("## Simulated model")  # before any number
    assert "refine the mesh" in md.split("## Simulated model")[0]
    assert "mesh systematic error of moduli and Σc (not in the SEs)" in md
    assert "warning: refine the mesh" in run["report"][1]


def test_parallel_dashpot_is_shown_and_counted_in_the_sum(run) -> None:
    fit = run["free.yaml"]
    params = fit["fit"]["force"]["parameters"]
    assert "c_d" in params
    branches = fit["material"]["branches"]
    assert [b["type"] for b in branches].count("dashpot") == (1 if params["c_d"]["value"] > 0
                                                              else 0)
    stdout = run["free"][0]
    assert "c_d (parallel dashpot)" in stdout and "Σc = c₁+…+cₙ + c_d" in stdout
    md = run["md"]
    table = md.split("## Table I")[1].split("##")[0]
    first = next(line for line in table.splitlines() if line.startswith("|"))
    header = [h.strip() for h in first.strip("|").split("|")]
    assert header[1].startswith("c₁+…+cₙ + c_d (") and header[-2].startswith("c_d (")
    row = next(line for line in table.splitlines() if "free.yaml" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    c = fit["fit"]["force"]["c"]

    def number(cell: str, head: str) -> float:  # a cell in its column's power of ten
        power = head.split("(")[1].split()[0]
        exp = int(power[2:].translate(str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789"))) \
            if power.startswith("10") else 0
        return float(cell) * 10.0**exp

    # Σc includes c_d
    assert number(cells[1], header[1]) == pytest.approx(sum(c) + params["c_d"]["value"], 1e-3)
    assert number(cells[-2], header[-2]) == pytest.approx(params["c_d"]["value"], rel=1e-3)
    # the fixed-Σc fit had no dashpot: its c_d cell is a dash, not a zero
    row = next(line for line in table.splitlines() if "sum.yaml" in line)
    assert [c.strip() for c in row.strip("|").split("|")][-2] == "–"
    stats = md.split("`free.yaml`):")[1]
    assert "| c_d (parallel dashpot), Pa·s |" in stats.split("Model selection")[0]


def test_sum_used_against_the_shape_files_and_its_uncertainty(run) -> None:
    shape = run["shape.yaml"]["fit"]["shape"]
    assert shape["correction_se"] > 0  # the correction's SE is part of Σc's
    assert shape["viscosity_sum_se"] >= shape["viscosity_sum_se_uncorrected"]
    fit = run["sum.yaml"]["fit"]
    assert fit["viscosity_sum_shape"] == pytest.approx(shape["viscosity_sum"], rel=1e-12)
    total = sum(b["c"] for b in run["sum.yaml"]["material"]["branches"])
    assert fit["viscosity_sum_used"] == pytest.approx(total, rel=1e-9)  # the Σc the fit held
    assert fit["viscosity_sum_used_se"] > 0
    assert "Σc used (fixed)" in run["sum"][0] and "shape file:" in run["sum"][0]
    md = run["md"]
    assert "Σc used (fixed), Pa·s" in md and "Σc of the shape fit file, Pa·s" in md
    assert "finite-time correction of Σc (its SE is in Σc's)" in md


def test_log_space_intervals_and_dual_rule(run) -> None:
    for name in ("free", "sum", "dual"):
        force = run[f"{name}.yaml"]["fit"]["force"]
        assert force["ci95_method"] == "log-space"
        for key, p in force["parameters"].items():  # log-space intervals stay positive
            assert 0 <= p["ci95"][0] <= p["value"] <= p["ci95"][1]
            # ... and reach 0 only where the profile likelihood opens them below (the free
            # fit's c_d, undetermined: SE ≈ 5 × its value)
            assert p["ci95"][0] > 0 or (key in force["ci95_profiled"] and any(
                f"{key} is bounded only from above" in w
                for w in run[f"{name}.yaml"]["fit"]["warnings"]))
    assert "95 % interval (log-space)" in run["md"]
    assert "95 % interval (log-space; profile likelihood for" in run["md"]
    dual = run["dual.yaml"]["fit"]["dual"]
    assert dual["rule"] in run["md"] and "Rule splitting c_i+α_i" in run["md"]
    assert dual["rule_description"] in run["md"]


def test_continuum_constants_are_shown_with_their_mesh_uncertainty(tmp_path) -> None:
    """fit.mesh: continuum (the default): the fit file, summary and report give the continuum g
    beside the given mesh's, the observed order and the mesh uncertainties of γ, Σc, moduli."""
    coarse = [a for a in COARSE if a != "fit.mesh=as-given"][:-1]
    stdout, _ = _run(["fit-shape", CLAY, "-o", tmp_path / "shape.yaml", *coarse])
    fit = yaml.safe_load((tmp_path / "shape.yaml").read_text())["fit"]
    block, shape = fit["mesh_check"], fit["shape"]
    assert block["method"].startswith("continuum") and len(block["g_levels"]) == 3
    assert block["g_given_mesh"] > block["g"]  # the 12 × 4 mesh is too stiff
    assert shape["mesh"] == "continuum" and shape["poisson_mesh_se"] > 0
    assert "g on the given mesh / continuum" in stdout and "(with the mesh's ±" in stdout
    _run(["fit-force", CLAY, "-o", tmp_path / "free.yaml", "--shape-fit", tmp_path / "shape.yaml",
          "--free", "-q", *coarse])
    fit_force = yaml.safe_load((tmp_path / "free.yaml").read_text())["fit"]
    force = fit_force["force"]
    # the FE check runs on the given (stiffer) mesh: the fit file says by how much
    stiff = fit_force["selfcheck"]["given_mesh_stiffness"]
    assert stiff == pytest.approx(block["g_given_mesh"] / block["g"] - 1, rel=1e-9) and stiff > 0
    assert force["mesh_rel_se"] == pytest.approx(block["mesh_systematic_rel"])
    assert "mesh_rel_se" in force["ci95_rule"]
    for p in force["parameters"].values():  # the intervals include the mesh uncertainty
        assert p["ci95"][1] / p["value"] - 1 > 1.9 * force["mesh_rel_se"]
