"""Issue 12, inputs: encodings, limits, alias bombs, repeated keys and columns, octal-looking
numbers, --set sources, run sizes, fits at bounds. Each through the CLI: exit code, the one-line
message naming its source, and nothing written."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import CLAY, ROOT, TINY, copy_data, invoke

runner = CliRunner()


def user_error(args: list, env: dict | None = None) -> str:
    code, err = invoke(args, env)
    assert code == 2, err
    assert err.count("\n") == 0 and err.startswith("error: ") and len(err) < 500, err
    assert "Traceback" not in err and "internal error" not in err
    return err


@pytest.fixture
def lab(tmp_path: Path) -> Path:
    """A config in tmp_path whose data files are copies in tmp_path/clay/."""
    copy_data(tmp_path)
    text = CLAY.read_text().replace("../sample_data/clay/", "clay/")
    (tmp_path / "clay.yaml").write_text(text)
    return tmp_path


def _simulate_error(cfg: Path, *extra, env: dict | None = None) -> str:
    out = cfg.parent / "out.h5"
    err = user_error(["simulate", cfg, "-o", out, *TINY, *extra], env)
    assert not out.exists() and not list(cfg.parent.glob(".out.h5*"))
    return err


# ------------------------------------------------------------------------------------ YAML
def test_billion_laughs_is_refused_fast(tmp_path: Path) -> None:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"a{i}: &a{i} [{','.join(['*a' + str(i - 1)] * 9)}]" for i in range(1, 10)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\n")
    t = time.perf_counter()
    err = _simulate_error(bomb)
    assert time.perf_counter() - t < 5
    assert f"{bomb}:" in err and "aliases expand to more than 100000" in err


def test_bom_config_and_csv_are_accepted(lab: Path) -> None:
    cfg = lab / "clay.yaml"
    cfg.write_bytes(b"\xef\xbb\xbf" + cfg.read_bytes())
    force = lab / "clay" / "force.csv"
    force.write_bytes(b"\xef\xbb\xbf" + force.read_bytes())
    code, err = invoke(["simulate", cfg, "-o", lab / "r.h5", *TINY])
    assert code == 0, err


@pytest.mark.parametrize("encoding, expected", [
    ("utf-16", "is UTF-16 encoded; expected UTF-8"),
    ("latin-1", ":1: byte 0xb5 is not UTF-8 (latin-1 or Windows-1252?)"),
])
def test_config_in_another_encoding(lab: Path, encoding: str, expected: str) -> None:
    cfg = lab / "clay.yaml"
    text = cfg.read_text()
    cfg.write_bytes(("# µ\n").encode(encoding) + text.encode("utf-8" if encoding == "latin-1"
                                                              else encoding)[2 if encoding ==
                                                                             "utf-16" else 0:])
    assert expected in _simulate_error(cfg)


@pytest.mark.parametrize("encoding", ["utf-16", "latin-1"])
def test_csv_in_another_encoding_is_read(lab: Path, encoding: str) -> None:
    # instruments write UTF-16 (with its BOM) or latin-1: data files are read in either
    force = lab / "clay" / "force.csv"
    force.write_bytes(("# µN\n" + force.read_text()).encode(encoding))
    code, err = invoke(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY])
    assert code == 0, err


def test_dev_zero_as_config_and_as_data(lab: Path) -> None:
    t = time.perf_counter()
    err = _simulate_error(Path("/dev/zero"))
    assert "/dev/zero: is a character device; expected a config file" in err
    cfg = lab / "clay.yaml"
    cfg.write_text(cfg.read_text().replace("clay/force.csv", "/dev/zero"))
    err = _simulate_error(cfg)
    assert "/dev/zero: is a character device; expected a force file" in err
    assert time.perf_counter() - t < 30


def test_nul_bytes_in_config(lab: Path) -> None:
    cfg = lab / "clay.yaml"
    cfg.write_bytes(cfg.read_bytes().replace(b"geometry:", b"geo\0metry:"))
    err = _simulate_error(cfg)
    assert f"{cfg}:3: contains NUL bytes" in err


def test_huge_field_in_csv(lab: Path) -> None:
    force = lab / "clay" / "force.csv"
    force.write_text(force.read_text() + "1" * 200_000 + ",1\n")
    err = _simulate_error(lab / "clay.yaml")
    assert f"{force}: not a readable CSV file (field larger than field limit" in err


@pytest.mark.parametrize("sep", [";", "\t"])
def test_semicolon_or_tab_separated_csv_is_read(lab: Path, sep: str) -> None:
    force = lab / "clay" / "force.csv"
    force.write_text(force.read_text().replace(",", sep))
    code, err = invoke(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY])
    assert code == 0, err


def test_repeated_csv_column(lab: Path) -> None:
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    force.write_text("\n".join([lines[0] + ",time_s"] + [x + ",0" for x in lines[1:]]) + "\n")
    err = _simulate_error(lab / "clay.yaml")
    assert f"{force}:1: column time_s appears twice (columns 1 and 3)" in err


def test_markers_in_metres_under_a_millimetre_header(lab: Path) -> None:
    """All 37 markers then sat in a 60 µm × 18 µm patch of the 60 × 20 mm block, inside it:
    fit-shape ran on them (γ = 0.052 at the search's floor, exit 0; later exit 3 for a 'too
    coarse mesh')."""
    markers = lab / "clay" / "markers.csv"
    lines = markers.read_text().splitlines()
    markers.write_text("\n".join([lines[0].replace("_m", "_mm")] + lines[1:]) + "\n")
    out = lab / "shape.yaml"
    err = user_error(["fit-shape", lab / "clay.yaml", "-o", out, *TINY])
    assert f"{markers}: the markers' initial positions span 60.07 µm × 18.07 µm" in err
    assert "units" in err and not out.exists()


def test_repeated_yaml_key(lab: Path) -> None:
    cfg = lab / "clay.yaml"
    cfg.write_text(cfg.read_text().replace("  mass: lumped", "  mass: lumped\n  mass: consistent"))
    err = _simulate_error(cfg)
    assert f"{cfg}:" in err and "solver.mass: key repeated (first on line" in err


def test_octal_looking_integer(lab: Path) -> None:
    cfg = lab / "clay.yaml"
    text = cfg.read_text()
    cfg.write_text(text.replace("seed: 0", "seed: 012"))
    err = _simulate_error(cfg)
    assert f"{cfg}:41: fit.seed: 012 is read by YAML as the octal number 10" in err
    cfg.write_text(text)
    err = _simulate_error(lab / "clay.yaml", "--set", "fit.layers=02")
    assert err.startswith("error: --set fit.layers: 02 is read by YAML as the octal")


def test_a_number_of_thousands_of_digits(lab: Path) -> None:
    """Python refuses to read an integer of more than 4,300 digits: an internal error (exit 1)
    from a config or a --set."""
    cfg = lab / "clay.yaml"
    text = cfg.read_text()
    cfg.write_text(text.replace("seed: 0", "seed: " + "9" * 5000))
    err = _simulate_error(cfg)
    assert f"{cfg}:41: fit.seed: a number of 5000 characters" in err
    cfg.write_text(text)
    err = _simulate_error(cfg, "--set", "fit.seed=" + "9" * 5000)
    assert err.startswith("error: --set fit.seed: a number of 5000 characters")
    err = _simulate_error(cfg, "--set", "fit.layers=[" + "9" * 5000 + "]")
    assert err.startswith("error: --set fit.layers: the value cannot be read")


def test_negative_seed_names_the_set(lab: Path) -> None:
    err = _simulate_error(lab / "clay.yaml", "--set", "fit.seed=-1")
    assert err.startswith("error: --set fit.seed (over ") and "expected a number >= 0" in err


def test_unknown_set_key_is_blamed_on_the_set(lab: Path) -> None:
    err = _simulate_error(lab / "clay.yaml", "--set", "foo.bar=1")
    assert err.startswith("error: --set foo.bar (over ") and ":3:" not in err


def test_huge_values_are_truncated(lab: Path) -> None:
    err = _simulate_error(lab / "clay.yaml", "--set", "solver.dt=" + "x" * 1_000_000)
    assert "characters)" in err and len(err) < 300
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    force.write_text("\n".join([lines[0], "y" * 100_000 + ",1", *lines[2:]]) + "\n")
    err = _simulate_error(lab / "clay.yaml")
    assert f"{force}:2: column time_s: expected a number" in err


def test_corrupt_results_file_names_it(tmp_path: Path) -> None:
    bad = tmp_path / "r.h5"
    with h5py.File(bad, "w") as f:
        f["time"] = np.zeros(3)
    err = user_error(["report", bad, "-o", tmp_path / "rep", "-q"])
    assert f"{bad}: not a rheosim results file" in err and not (tmp_path / "rep").exists()


# --------------------------------------------------------------------------------- run size
def test_huge_mesh_is_refused_before_work(lab: Path) -> None:
    t = time.perf_counter()
    err = _simulate_error(lab / "clay.yaml", "--set", "geometry.mesh.nx=1000",
                          "--set", "geometry.mesh.ny=1000")
    assert time.perf_counter() - t < 5
    assert err.startswith("error: --set geometry.mesh.nx (over ") and "× ny" in err
    assert "GB of memory for 2,002,001 nodes" in err and "RHEOSIM_MAX_MEMORY_MB" in err
    err = user_error(["mesh", lab / "clay.yaml", "-o", lab / "m.h5", *TINY,
                      "--set", "geometry.mesh.nx=1000", "--set", "geometry.mesh.ny=1000"],
                     env={"RHEOSIM_MAX_MEMORY_MB": "1000"})  # a mesh alone needs ~3 GB
    assert "GB of memory for 2,002,001 nodes" in err and not (lab / "m.h5").exists()


def test_tiny_dt_is_refused_before_work(lab: Path) -> None:
    err = _simulate_error(lab / "clay.yaml", "--set", "solver.dt=1e-6")
    assert "solver.dt: 25,000,000 time steps" in err and "exceed the limit" in err
    err = user_error(["fit-force", lab / "clay.yaml", "-o", lab / "f.yaml", *TINY,
                      "--set", "solver.dt=1e-7"])
    assert "time steps" in err and not (lab / "f.yaml").exists()


def test_memory_limit_names_the_displacements(lab: Path) -> None:
    many = ["--set", "geometry.mesh.nx=60", "--set", "geometry.mesh.ny=20",
            "--set", "solver.dt=0.01", "--set", "solver.output_interval=0.01"]  # ~100 MB
    err = _simulate_error(lab / "clay.yaml", *many,
                          env={"RHEOSIM_MAX_MEMORY_MB": "100", "RHEOSIM_STREAM_MB": "1000"})
    assert "outputs: solver.output_interval" in err and "the limit is 100 MB" in err
    r = runner.invoke(app, ["simulate", str(lab / "clay.yaml"), "-o", str(lab / "r.h5"),
                            *TINY[:-1], *many], env={"RHEOSIM_MAX_MEMORY_MB": "100"})
    assert r.exit_code == 0 and "(displacements streamed" in r.stdout, r.output
    with h5py.File(lab / "r.h5") as f:
        assert f["displacement"].shape[:2] == (2501, f["mesh/nodes"].shape[0])


def test_streamed_displacements_equal_held_ones(tmp_path: Path) -> None:
    for name, env in (("held.h5", {}), ("streamed.h5", {"RHEOSIM_STREAM_MB": "0"})):
        r = runner.invoke(app, ["simulate", str(CLAY), "-o", str(tmp_path / name),
                                *TINY[:-1]], env=env)
        assert r.exit_code == 0, r.output
        assert ("(displacements streamed" in r.stdout) == bool(env)
    with h5py.File(tmp_path / "held.h5") as a, h5py.File(tmp_path / "streamed.h5") as b:
        assert a["displacement"].shape == b["displacement"].shape
        assert np.array_equal(a["displacement"][()], b["displacement"][()])


# ------------------------------------------------------------------------------------- fits
def test_fit_at_absurd_bounds_is_flagged(tmp_path: Path) -> None:
    out = tmp_path / "f.yaml"
    r = runner.invoke(app, ["fit-force", str(CLAY), "-o", str(out), *TINY[:-1],
                            "--set", "fit.bounds.relaxation_time=[1e-300, 1e300]"])
    assert r.exit_code == 3, r.output   # written, flagged poor, exit 3
    fit = yaml.safe_load(out.read_text())["fit"]
    assert any("physically implausible" in w for w in fit["warnings"]), fit["warnings"]
    assert fit["status"] == "poor" and fit["status_reasons"]
    lines = r.stderr.splitlines()
    assert all(ln.startswith(("warning: ", "fit status: poor")) for ln in lines), r.stderr
    assert "RuntimeWarning" not in r.stderr
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", *TINY])
    assert code == 0, err
    code, err = invoke(["report", tmp_path / "r.h5", out, "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    assert "physically implausible" in (tmp_path / "rep" / "report.md").read_text()


def test_non_finite_fit_is_no_fit(tmp_path: Path, monkeypatch) -> None:
    from rheosim.fit import force as force_mod

    real = force_mod.fit_force

    def nan_fit(*args, **kwargs):
        ff = real(*args, **kwargs)
        values = ff.values.copy()
        values[0] = np.nan
        return type(ff)(**{**ff.__dict__, "values": values})

    monkeypatch.setattr(force_mod, "fit_force", nan_fit)
    err = user_error(["fit-force", CLAY, "-o", tmp_path / "f.yaml", *TINY])
    assert "no valid force fit: E1 = nan" in err and list(tmp_path.iterdir()) == []


def test_yaml_still_reads_the_sample_configs() -> None:
    from rheosim.io.config import load_config

    for cfg in sorted((ROOT / "configs").glob("*.yaml")):
        assert load_config(cfg).overrides == ()


def test_data_check_after_reading_names_the_config(lab: Path) -> None:
    markers = lab / "clay" / "markers.csv"
    lines = markers.read_text().splitlines()
    rows = [r.split(",") for r in lines[1:]]
    markers.write_text("\n".join([lines[0]] + [",".join(r[:2] * 3) for r in rows]) + "\n")
    err = user_error(["fit-shape", lab / "clay.yaml", "-o", lab / "s.yaml", *TINY])
    assert err.startswith(f"error: {lab / 'clay.yaml'} (config and its experiment data): ")
    assert not (lab / "s.yaml").exists()


def test_corrupt_mesh_file_and_incomplete_fit_file_are_named(lab: Path) -> None:
    bad = lab / "m.h5"
    bad.write_text("not hdf5")
    err = _simulate_error(lab / "clay.yaml", "--set", f"geometry.mesh={{file: {bad}}}")
    assert f"{bad}: not a readable HDF5 mesh" in err
    code, err = invoke(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY])
    assert code == 0, err
    fit = lab / "f.yaml"
    fit.write_text("material: {density: 1, poisson: 0.3, branches: [{type: spring, E: 1}]}\n"
                   "fit: {kind: force, poisson: 0.3, mode: free}\n")
    err = user_error(["report", lab / "r.h5", fit, "-o", lab / "rep", "-q"])
    assert f"{fit}: fit.force.E missing" in err and not (lab / "rep").exists()
