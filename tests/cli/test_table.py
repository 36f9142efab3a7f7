"""``rheosim table`` and the typed fit-file reader (issue 19, items 2, 7 and 9): fit files of
every mode, written by the real commands on tiny meshes (the schedule routes on a 6 × 3
mesh: the 1D-contact route), a glob of 200 files, and one-line errors for malformed files."""

from __future__ import annotations

import csv
import json
import shutil
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.errors import DataError
from rheosim.io.fitfiles import Estimate, read_fit_file

from .conftest import ROOT

runner = CliRunner()
CLAY, TPA = str(ROOT / "configs" / "clay.yaml"), str(ROOT / "configs" / "tpa.yaml")
TINY = ["--set", "solver.dt=0.25", "--set", "fit.starts=4", "--set", "geometry.mesh.nx=12",
        "--set", "geometry.mesh.ny=4", "--set", "fit.mesh=as-given", "-q"]
TPA_TINY = ["--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=3", "--set",
            "fit.mesh=as-given", "-q"]


def _ok(args: list) -> None:
    # fits on these tiny meshes and cut protocols may be poor (exit 3 otherwise): the table
    # reads their status as written
    fit = args[0] in ("fit-shape", "fit-force")
    r = runner.invoke(app, [str(a) for a in args] + (["--accept-poor"] if fit else []))
    assert r.exit_code == 0, r.output


@pytest.fixture(scope="module")
def fits(tmp_path_factory) -> dict[str, Path]:
    """One fit file per kind, mode and route."""
    d = tmp_path_factory.mktemp("fits")
    out = {m: d / f"{m}.yaml" for m in ("shape", "free", "viscosity-sum", "dual", "joint",
                                        "schedule-analytic", "schedule-fe")}
    _ok(["fit-shape", CLAY, "-o", out["shape"], *TINY])
    shape = ["--shape-fit", out["shape"], "--no-check"]
    _ok(["fit-force", CLAY, "-o", out["free"], "--free", "--no-check", *TINY])
    _ok(["fit-force", CLAY, "-o", out["viscosity-sum"], *shape, *TINY])
    _ok(["fit-force", CLAY, "-o", out["dual"], "--dual-moduli", *shape, *TINY])
    _ok(["fit-force", CLAY, "-o", out["joint"], "--set", "fit.mode=joint", *shape, *TINY])
    _ok(["fit-force", TPA, "-o", out["schedule-analytic"], "--no-check", "--set",
         "protocol.steps=[{move: 0.005, speed: 1.0e-3}]", *TPA_TINY])  # the first push
    _ok(["fit-force", TPA, "-o", out["schedule-fe"], *TPA_TINY])
    return out


def _rows(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    return rows[0], [dict(zip(rows[0], r, strict=True)) for r in rows[1:]]


def test_every_mode_in_one_table(fits: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "fits.csv"
    _ok(["table", *fits.values(), "-o", out, "-q"])
    header, rows = _rows(out)
    assert len(header) == len(set(header))  # no column twice
    assert [r["mode"] for r in rows] == ["shape", "free", "viscosity-sum", "dual", "joint",
                                         "free", "free"]
    assert [r["route"] for r in rows][-2:] == ["analytic", "1d-contact"]
    assert all(r["status"] in ("ok", "poor") for r in rows)
    for col in ("E1 [Pa]", "E1_se [Pa]", "E1_ci95_low [Pa]", "c2_ci95_high [Pa·s]",
                "poisson [1]", "viscosity_sum [Pa·s]", "rmse_force [N]", "noise_force [N]",
                "alpha1 [Pa·s]", "poisson_se [1]", "config_sha256", "data_sha256"):
        assert col in header, col
    by_mode = {r["file"]: r for r in rows}
    free = yaml.safe_load(fits["free"].read_text())["fit"]
    row = by_mode[str(fits["free"])]
    p = free["force"]["parameters"]["c1"]
    assert float(row["c1 [Pa·s]"]) == p["value"]  # full precision: the same float
    assert float(row["c1_ci95_low [Pa·s]"]) == p["ci95"][0]
    assert float(row["rmse_force [N]"]) == free["force"]["rmse_N"]
    inputs = free["provenance"]["inputs"]
    assert row["data_sha256"].split(";") == [inputs[p] for p in row["data_files"].split(";")]
    shape = by_mode[str(fits["shape"])]
    assert shape["E1 [Pa]"] == "" and shape["poisson_se [1]"] != ""  # blanks where absent
    assert by_mode[str(fits["schedule-fe"])]["noise_force [N]"] != ""


def test_json_and_status(fits: dict[str, Path], tmp_path: Path) -> None:
    edited = tmp_path / "poor.yaml"
    data = yaml.safe_load(fits["free"].read_text())
    data["fit"].update(status="poor", status_reasons=["RMSE > 3 × noise", "E1 at its bound"])
    edited.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "fits.json"
    _ok(["table", edited, fits["dual"], "-o", out, "-q"])  # JSON by the name
    table = json.loads(out.read_text())
    units = {c["name"]: c["unit"] for c in table["columns"]}
    assert units["E1"] == "Pa" and units["c1_se"] == "Pa·s"
    first, second = table["rows"]
    assert first["status"] == "poor" and "E1 at its bound" in first["status_reasons"]
    dual = yaml.safe_load(fits["dual"].read_text())["fit"]
    assert second["status"] == dual["status"] and second["alpha1"] is not None


def test_two_hundred_files_from_a_glob(fits: dict[str, Path], tmp_path: Path) -> None:
    sources = list(fits.values())
    for i in range(200):
        shutil.copy(sources[i % len(sources)], tmp_path / f"fit_{i:03d}.yaml")
    out = tmp_path / "all.csv"
    start = time.perf_counter()
    _ok(["table", *sorted(tmp_path.glob("fit_*.yaml")), "-o", out, "-q"])
    assert time.perf_counter() - start < 10.0  # ≈ 2 ms per file with libyaml: 1 s when quiet
    assert len(_rows(out)[1]) == 200


def test_estimate_round_trip() -> None:
    e = Estimate(1.5e4, 12.0, (1.4e4, 1.6e4), "Pa")
    assert Estimate.from_dict(e.to_dict()) == e


#: where each mode's fit file holds its estimates (written by the fit result's ``estimates``)
BLOCKS = {"free": ("force",), "viscosity-sum": ("force",), "joint": ("joint",),
          "dual": ("force", "dual"), "schedule-analytic": ("force",), "schedule-fe": ("force",)}


@pytest.mark.parametrize("mode", ["shape", *BLOCKS])
def test_estimates_round_trip_in_every_mode(fits: dict[str, Path], mode: str) -> None:
    """The one estimate type both ways: what the fit wrote is ``Estimate.to_dict`` of what the
    reader gives (same keys, same floats), and ``from_dict(to_dict(e)) == e`` for every one."""
    from rheosim.fit.estimate import from_block, to_block

    typed = read_fit_file(fits[mode])
    assert typed.parameters
    for e in typed.parameters.values():
        assert isinstance(e, Estimate) and Estimate.from_dict(e.to_dict(), e.unit) == e
    raw = yaml.safe_load(fits[mode].read_text())["fit"]
    if mode == "shape":  # flat keys; the reader's rule is ShapeFit.estimates'
        from rheosim.fit.shape import ShapeFit

        assert ShapeFit(**raw["shape"]).estimates == typed.parameters
        return
    written = {}
    for block in BLOCKS[mode]:
        written.update(raw[block]["parameters"])
    assert to_block(typed.parameters) == written
    assert from_block(written) == typed.parameters
    assert all(e.unit in ("Pa", "Pa·s") for e in typed.parameters.values())


@pytest.mark.parametrize(("edit", "part"), [
    (lambda d: d["fit"]["force"]["parameters"]["E1"].pop("value"), "fit.force.parameters.E1"),
    (lambda d: d["fit"].update(rheosim_version="9.0.0"), "fit file of rheosim 9.0.0"),
    (lambda d: d["fit"].update(kind="mesh"), "fit.kind: 'mesh' is not one of"),
    (lambda d: d["fit"]["force"].update(rmse_N="about 0.1"), "fit.force.rmse_N: expected a "
     "number"),
    (lambda d: d.pop("fit"), "no fit: block"),
    # a NaN constant was tabulated and reported as a number, exit 0
    (lambda d: d["fit"]["force"]["parameters"]["E1"].update(value=float("nan")),
     "fit.force.parameters.E1.value: expected a finite number"),
    # each of these was an internal error (exit 1) or tabulated as written, exit 0 (a battery
    # of 2,000 mutated fit files through table and report)
    (lambda d: d["fit"]["force"].update(n_samples=float("inf")),
     "fit.force.n_samples: expected a finite number"),
    (lambda d: d["fit"]["force"].update(n_samples=12.5), "fit.force.n_samples: expected a "
     "whole number"),
    (lambda d: d["fit"].update(poisson=float("nan")), "fit.poisson: expected a finite number"),
    (lambda d: d["fit"].update(poisson=0.7), "fit.poisson: expected a number (-1, 0.5)"),
    (lambda d: d["fit"]["force"].update(rmse_N=-0.1), "fit.force.rmse_N: expected a number ≥ 0"),
    (lambda d: d["fit"]["force"]["parameters"]["E1"].update(value=-3.0e4),
     "fit.force.parameters.E1.value: expected a value ≥ 0 Pa"),
    (lambda d: d["fit"]["force"]["parameters"]["E1"].update(standard_error=float("nan")),
     "fit.force.parameters.E1.standard_error: expected a number ≥ 0"),
    (lambda d: d["fit"]["force"]["parameters"]["E1"].update(ci95=[2.0, 1.0]),
     "fit.force.parameters.E1.ci95: expected [low, high] with low ≤ high"),
    (lambda d: d["fit"]["force"]["parameters"]["c1"].update(unit="kPa·s"),
     "fit.force.parameters.c1.unit: expected 'Pa·s'"),
    (lambda d: d["fit"].update(mode=None), "fit.mode: None is not one of"),
    (lambda d: d["fit"].update(status=[1, 2]), "fit.status: [1, 2] is not one of ok, poor"),
    (lambda d: d["fit"].update(status="poor"), "fit.status_reasons: status poor with 0"),
    (lambda d: d["fit"].pop("status_reasons"), "fit.status_reasons: missing"),
    (lambda d: d["fit"]["provenance"].pop("experiment_id"), "fit.provenance.experiment_id"),
    (lambda d: d["fit"]["force"]["parameters"].pop("E1"), "fit.force.parameters.E1: missing"),
], ids=["no value", "other version", "other kind", "text for a number", "a config",
        "NaN value", "infinite count", "fractional count", "NaN poisson", "poisson 0.7",
        "negative RMSE", "negative modulus", "NaN SE", "reversed interval", "other unit",
        "no mode", "status a list", "poor without reasons", "no reasons",
        "no experiment id", "a layer without E"])
def test_malformed_files_are_one_line_errors(fits, tmp_path: Path, edit, part) -> None:
    data = yaml.safe_load(fits["free"].read_text())
    edit(data)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(DataError, match="bad.yaml"):
        read_fit_file(bad)
    r = runner.invoke(app, ["table", str(fits["free"]), str(bad), "-o", str(tmp_path / "t.csv")])
    assert r.exit_code == 2 and part in r.stderr and r.stderr.strip().count("\n") == 0
    assert not (tmp_path / "t.csv").exists()


def test_repeated_keys_and_a_file_cut_short(fits, tmp_path: Path) -> None:
    """YAML keeps a repeated key's last value silently (a hand-edited RMSE of 99 N was
    tabulated); a file cut short after its parameters parsed and was tabulated with an empty
    status, exit 0."""
    text = fits["free"].read_text()
    dup = tmp_path / "dup.yaml"
    dup.write_text(text.replace("\n  mode: free\n", "\n  mode: free\n  mode: dual\n", 1))
    line = dup.read_text().splitlines().index("  mode: dual") + 1
    with pytest.raises(DataError, match=rf"dup.yaml:{line}: fit.mode: the key appears twice"):
        read_fit_file(dup)
    cut = tmp_path / "cut.yaml"
    cut.write_text(text[: text.index("  provenance:")])
    with pytest.raises(DataError, match="cut.yaml: fit.status: missing"):
        read_fit_file(cut)
    bomb = tmp_path / "bomb.yaml"  # aliases are walked once each, not expanded
    levels = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"] + [
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    bomb.write_text("\n".join(levels) + "\nfit: {kind: force}\n")
    with pytest.raises(DataError, match="bomb.yaml: fit"):  # 10⁹ leaves if expanded: a hang
        read_fit_file(bomb)


def test_a_file_given_twice_is_one_row(fits, tmp_path: Path) -> None:
    """Overlapping globs gave the same fit two rows, exit 0 without a word."""
    out = tmp_path / "t.csv"
    same = fits["free"].parent / ".." / fits["free"].parent.name / fits["free"].name
    r = runner.invoke(app, ["table", str(fits["free"]), str(fits["dual"]), str(same), "-o",
                            str(out)])
    assert r.exit_code == 0, r.output
    _, rows = _rows(out)
    assert len(rows) == 2 and "1 fit file(s) given more than once, tabulated once" in r.stderr


def test_not_yaml(tmp_path: Path) -> None:
    bad = tmp_path / "x.yaml"
    bad.write_text("fit: [unclosed\n")
    with pytest.raises(DataError, match="x.yaml:.*not valid YAML"):
        read_fit_file(bad)


@pytest.mark.parametrize(("w", "ok"), [(0.0, True), (0.35, True), (1.0, False), (1.5, False),
                                       (-0.1, False)])
def test_a_fit_files_w_is_a_fraction_below_one(w: float, ok: bool) -> None:
    """w = 1 (no neo-Hookean part left) is refused by material.stiffening.w and never fitted
    (logit), yet a fit file with it was tabulated and reported (``1.000 ± 0.013`` beside its
    interval [0.270, 0.416]), exit 0."""
    from rheosim.fit.estimate import Estimate
    from rheosim.io.fitfiles import _implausible

    bad = _implausible("w", Estimate(w, 0.013, (0.27, 0.416), "1"))
    assert (bad is None) is ok, bad
    if not ok:
        assert bad[0] == "value" and "[0, 1)" in bad[1]
