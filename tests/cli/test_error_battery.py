"""Issue 17, items 4-5: impossible runs refused before the work, and every user error (or the
machine's state) a one-line message naming its file or key, exit 2. Each case through the CLI:
the exit code, one line starting ``error:`` with the expected words, no traceback, no output
file and no temporary left."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from .conftest import ROOT, TINY, copy_data, invoke, start_simulate

runner = CliRunner()
MESH = ["--set", "geometry.mesh.nx=8", "--set", "geometry.mesh.ny=4", "--set", "solver.dt=0.25",
        "-q"]




def no_temporaries(folder: Path) -> bool:
    return not [p for p in folder.rglob(".*") if ".tmp" in p.name or p.name.endswith(".old")]


def one_line_error(args: list, *words: str, env: dict | None = None,
                   folder: Path | None = None) -> str:
    """Run; assert exit 2, one line ``error: ...`` holding ``words``, nothing left behind."""
    code, err = invoke(args, env)
    assert code == 2, err
    assert err.count("\n") == 0 and err.startswith("error: ") and len(err) < 500, err
    assert "Traceback" not in err and "internal error" not in err, err
    for w in words:
        assert w in err, (w, err)
    if folder is not None:
        assert no_temporaries(folder), list(folder.rglob(".*"))
    return err


@pytest.fixture
def lab(tmp_path: Path) -> Path:
    """configs/clay.yaml in tmp_path with its data copied to tmp_path/clay/."""
    copy_data(tmp_path)
    text = (ROOT / "configs" / "clay.yaml").read_text().replace("../sample_data/clay/", "clay/")
    (tmp_path / "clay.yaml").write_text(text)
    return tmp_path


def _edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


# ----------------------------------------------------------- config values (schema, magnitudes)
CONFIG_CASES = {
    "bool for a number": ("width: 0.06", "width: yes", ["geometry.width", ":4:", "booleans"]),
    "bool in a list": ("{type: maxwell, E: 3.1753e4", "{type: maxwell, E: on",
                       ["material.branches[0].E", "booleans"]),
    "hold time zero": ("hold_time: 60.0", "hold_time: 0", ["protocol.hold_time", ":25:", "> 0"]),
    "speed in mm/s": ("speed: 1.0e-3", "speed: 1.0", ["protocol.speed", "did you mean mm/s",
                                                       "SI (m/s)"]),
    "geometry in mm": ("width: 0.06", "width: 60", ["geometry.width", "did you mean mm"]),
    "absurd modulus": ("E: 3.1753e4", "E: 1.0e300", ["material.branches[0].E", "stiffer"]),
    "tiny viscosity": ("c: 1.3291e7", "c: 1.0e-300", ["material.branches[0].c",
                                                      "no dashpot"]),
    "absurd wave speed": ("density: 1800.0", "density: 1.0e-12", ["material.density",
                                                                  "wave speed"]),
    "density 1e300": ("density: 1800.0", "density: 1.0e300", ["material.density",
                                                              "denser than any material"]),
    "platen of 60 m": ("{width: 0.02, center: 0.03", "{width: 60.0, center: 30.0",
                       ["protocol.plate.width", "did you mean mm"]),
    "platen off the whole top": ("{width: 0.02, center: 0.03", "{width: 0.08, center: 0.015",
                                 ["protocol.plate.center", "whole top"]),
}


@pytest.mark.parametrize("old, new, words", CONFIG_CASES.values(), ids=CONFIG_CASES)
def test_config_values(lab: Path, old: str, new: str, words: list) -> None:
    cfg = _edit(lab / "clay.yaml", old, new)
    out = lab / "r.h5"
    one_line_error(["simulate", cfg, "-o", out, *MESH], str(cfg), *words, folder=lab)
    assert not out.exists()


HOLDS = ", ".join(["{hold: 1}"] * 10001)
SET_CASES = {
    "force grid of 1e9 samples a s": (["solver.force_interval=1e-9"],
                                      ["solver.force_interval", "limit"]),
    "shapes stored every ns": (["solver.output_interval=1e-9"],
                               ["solver.output_interval", "stored shapes", "limit"]),
    "10,001 steps": ([f"protocol={{plate: {{width: 0.02}}, steps: [{HOLDS}]}}"],
                     ["protocol.steps", "at most 1000"]),
    "a million sine cycles": (["protocol={plate: {width: 0.02}, steps: [{move: 0.001, speed: "
                               "0.001}, {sine: {amplitude: 1.0e-4, frequency: 1, cycles: 1.0e6}}"
                               "]}", "solver.dt=null"],
                              ["protocol.steps[1].sine.cycles", "error-controlled time steps",
                               "exceed the limit"]),
    "a fixed-step sine of 1e4 cycles": (["protocol={plate: {width: 0.02}, steps: [{move: 0.001, "
                                         "speed: 0.001}, {sine: {amplitude: 1.0e-4, frequency: "
                                         "10, cycles: 1.0e4}}]}", "solver.dt=1.0e-5"],
                                        ["solver.dt", "time steps", "larger dt"]),
    # (without the clay record: its force is not the creep step's 1e9 N, which the data
    # check would refuse first)
    "creep through the body": (["protocol={plate: {width: 0.02}, steps: [{force: 1.0e9, time: "
                                "120}, {release: 10}]}", "experiment=null"],
                               ["protocol.steps[0].force", "would push the plate", "90%"]),
    "move in mm": (["protocol={plate: {width: 0.02}, steps: [{move: 5, speed: 0.001}]}"],
                   ["protocol.steps[0].move", "did you mean mm"]),
    "alias bomb": (["fit.weights={a: &a [1,1,1,1,1,1,1,1,1], b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], "
                    "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b], d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c], "
                    "e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d], f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]}"],
                   ["--set fit.weights", "alias bomb"]),
}


@pytest.mark.parametrize("sets, words", SET_CASES.values(), ids=SET_CASES)
def test_runs_refused_before_the_work(lab: Path, sets: list, words: list) -> None:
    out = lab / "r.h5"
    extra = [x for s in sets for x in ("--set", s)]
    t = time.perf_counter()
    one_line_error(["simulate", lab / "clay.yaml", "-o", out, *TINY, *extra], *words,
                   folder=lab)
    assert time.perf_counter() - t < 30 and not out.exists()  # no stepping: YAML and schema


def test_stepping_time_limit_names_its_variable(lab: Path) -> None:
    one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY,
                    "--set", "solver.dt=0.001"], "solver.dt", "RHEOSIM_MAX_HOURS",
                   env={"RHEOSIM_MAX_HOURS": "1e-6"}, folder=lab)


# ----------------------------------------------------------------- input files of every kind
def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _loop(path: Path) -> Path:
    os.symlink(path.name, path)
    return path


SPECIAL = {"fifo": (_fifo, "is a FIFO"), "folder": (lambda p: (p.mkdir(), p)[1], "is a folder"),
           "symlink loop": (_loop, "symbolic link loop"),
           "device": (lambda p: Path("/dev/zero"), "is a character device")}


@pytest.mark.parametrize("kind", SPECIAL)
def test_special_files_as_config_and_csv(lab: Path, kind: str) -> None:
    make, words = SPECIAL[kind]
    special = make(lab / "special")
    one_line_error(["simulate", special, "-o", lab / "r.h5", *TINY], str(special), words)
    cfg = _edit(lab / "clay.yaml", "clay/force.csv", str(special))
    one_line_error(["simulate", cfg, "-o", lab / "r.h5", *TINY], str(special), words,
                   folder=lab)
    assert not (lab / "r.h5").exists()


@pytest.mark.parametrize("cell, words", [("1_0", "digit separators"), ("nan", "finite"),
                                         ("inf", "finite"), ("x" * 300, "300 characters"),
                                         ("1e300", "out of range")])
def test_csv_numbers_are_strict(lab: Path, cell: str, words: str) -> None:
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line[:1].isdigit())
    parts = lines[k].split(",")
    parts[1] = cell
    lines[k] = ",".join(parts)
    force.write_text("\n".join(lines) + "\n")
    err = one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY],
                         f"{force}:{k + 1}: column force_N", words, folder=lab)
    assert "x" * 30 not in err  # never the file's content


@pytest.mark.parametrize("content, words", [
    (b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0\n", "not a readable Gmsh mesh"),
    (b"garbage\x00\x01", "not a readable Gmsh mesh"),
])
def test_garbage_gmsh_file(lab: Path, content: bytes, words: str) -> None:
    (lab / "m.msh").write_bytes(content)
    cfg = _edit(lab / "clay.yaml", "mesh: {nx: 40, ny: 20, pattern: crossed}",
                "mesh: {file: m.msh}")
    one_line_error(["simulate", cfg, "-o", lab / "r.h5", "-q"], "m.msh", words, folder=lab)


def test_mesh_h5_with_text_nodes(lab: Path) -> None:
    with h5py.File(lab / "m.h5", "w") as f:
        f["mesh/nodes"] = np.array([[b"a", b"b"]] * 3)
        f["mesh/triangles"] = np.array([[0, 1, 2]])
    cfg = _edit(lab / "clay.yaml", "mesh: {nx: 40, ny: 20, pattern: crossed}",
                "mesh: {file: m.h5}")
    one_line_error(["simulate", cfg, "-o", lab / "r.h5", "-q"], "m.h5", "/mesh/nodes holds",
                   folder=lab)


@pytest.mark.parametrize("scale, words", [(0.0, "zero everywhere")])
def test_force_a_fit_cannot_use(lab: Path, scale: float, words: str) -> None:
    """(Compression written as negative force is no longer refused: the reader flips it with a
    note, tests/cli/test_exports.py.)"""
    force = lab / "clay" / "force.csv"
    rows = [line.split(",") for line in force.read_text().splitlines()]
    text = "\n".join(",".join([r[0], repr(float(r[1]) * scale), *r[2:]]) if r[0][:1].isdigit()
                     else ",".join(r) for r in rows)
    force.write_text(text + "\n")
    one_line_error(["fit-force", lab / "clay.yaml", "-o", lab / "f.yaml", *TINY], str(force),
                   words, folder=lab)
    assert not (lab / "f.yaml").exists()


# -------------------------------------------------------------------------------- outputs
def test_output_names_and_plot_folders(lab: Path, monkeypatch) -> None:
    cfg = lab / "clay.yaml"
    long = lab / ("r" * 300 + ".h5")
    one_line_error(["simulate", cfg, "-o", long, *TINY], "--output", "303 bytes", folder=lab)
    out = lab / "r.h5"
    one_line_error(["simulate", cfg, "-o", out, "--plots", out, *TINY], "--plots",
                   "also the --output", folder=lab)
    (lab / "run").mkdir()
    monkeypatch.chdir(lab / "run")
    for plots in (".", ".."):
        one_line_error(["simulate", cfg, "-o", out, "--plots", plots, *TINY],
                       f"--plots {plots}", "current folder", folder=lab)
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["simulate", "clay.yaml", "-o", "r.txt"], ["--output r.txt", ".h5 or .hdf5", "r.h5"]),
    (["mesh", "clay.yaml", "-o", "m.csv"], ["--output m.csv", "HDF5", "m.h5"]),
    (["mesh", "clay.yaml", "-o", "m.h5", "--plot", "m.jpg"], ["--plot m.jpg", ".png"]),
    (["fit-force", "clay.yaml", "-o", "fit.h5"], ["--output fit.h5", ".yaml or .yml"]),
    (["fit-shape", "clay.yaml", "-o", "shape.csv"], ["--output shape.csv", "fit file"]),
    (["table", "clay.yaml", "-o", "fits.txt"], ["--output fits.txt", ".csv"]),
    (["table", "clay.yaml", "-o", "fits.csv", "--format", "json"], ["fits.csv", ".json"]),
])
def test_an_output_named_as_another_kind_of_file(lab: Path, monkeypatch, args: list,
                                                 words: list) -> None:
    """A results file named r.txt or a fit file named fit.h5 is a mix-up of arguments (the next
    command reading it by name would refuse it): refused before any work, nothing written."""
    monkeypatch.chdir(lab)
    one_line_error([*args, "-q"], *words, folder=lab)
    assert not any((lab / a).exists() for a in args if "." in a and a != "clay.yaml")


def test_output_onto_a_fifo_is_refused(lab: Path) -> None:
    fifo = _fifo(lab / "out.h5")
    one_line_error(["simulate", lab / "clay.yaml", "-o", fifo, *TINY], f"--output {fifo}",
                   "is a FIFO", folder=lab)
    assert fifo.is_fifo()


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A results file and a force fit of the tiny clay run."""
    d = tmp_path_factory.mktemp("made")
    cfg = ROOT / "configs" / "clay.yaml"
    for args in (["simulate", cfg, "-o", d / "r.h5"], ["fit-force", cfg, "-o", d / "ff.yaml"]):
        code, err = invoke([*args, *TINY, "--set", "fit.starts=1"])
        assert code == 0, err
    return d


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device", str(args[-1]))


def test_disk_full_in_report_and_fit_force(made: Path, tmp_path: Path, monkeypatch) -> None:
    import rheosim.io.outputs as outputs

    monkeypatch.setattr(outputs.os, "replace", _no_space)
    one_line_error(["report", made / "r.h5", made / "ff.yaml", "-o", tmp_path / "rep", "-q"],
                   "no space left on the device (ENOSPC)", folder=tmp_path)
    assert not (tmp_path / "rep").exists()
    one_line_error(["fit-force", ROOT / "configs" / "clay.yaml", "-o", tmp_path / "f.yaml",
                    *TINY, "--no-check"], "f.yaml", "(ENOSPC)", folder=tmp_path)
    assert not (tmp_path / "f.yaml").exists()


EDITS = {  # where to edit, the value put there (None: removed), the key the message names
    "text for a number": (("fit", "force", "rmse_N"), "lots", "fit.force.rmse_N"),
    "text for a standard error": (("fit", "force", "parameters", "E1", "standard_error"), "big",
                                  "fit.force.parameters.E1.standard_error"),
    "text for an interval": (("fit", "force", "parameters", "c1", "ci95"), "wide",
                             "fit.force.parameters.c1.ci95"),
    "a list for the mode": (("fit", "mode"), ["free"], "fit.mode"),
    "list for a mapping": (("fit", "force"), [1, 2], "fit.force"),
    "a key removed": (("fit", "force", "E"), None, "fit.force.E missing"),
    "another version": (("fit", "rheosim_version"), "9.0.0",
                        "fit.rheosim_version: a fit file of rheosim 9.0.0"),
}


@pytest.mark.parametrize("keys, value, named", EDITS.values(), ids=EDITS)
def test_hand_edited_fit_files_in_report(made: Path, tmp_path: Path, keys: tuple, value,
                                         named: str) -> None:
    data = yaml.safe_load((made / "ff.yaml").read_text())
    node = data
    for k in keys[:-1]:
        node = node[k]
    assert keys[-1] in node, keys
    if value is None:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    fit = tmp_path / "edited.yaml"
    fit.write_text(yaml.safe_dump(data))
    one_line_error(["report", made / "r.h5", fit, "-o", tmp_path / "rep", "-q"],
                   f"{fit}: {named}", folder=tmp_path)
    assert not (tmp_path / "rep").exists()


# -------------------------------------------------------------------------------- signals
def test_sighup_is_a_clean_interrupt(tmp_path: Path) -> None:
    proc = start_simulate(tmp_path, tmp_path / "r.h5")
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGHUP, err
    assert err.strip() == "terminated (SIGHUP); no output written"
    assert list(tmp_path.iterdir()) == []


def test_config_text_over_64_kb_is_written(lab: Path) -> None:
    """HDF5's oldest format refuses attributes over 64 kB after the run; the 1.8 format holds
    them (the config text, with its comments, is a root attribute)."""
    cfg = lab / "clay.yaml"
    cfg.write_text(cfg.read_text() + "# a long note\n" * 8000)
    code, err = invoke(["simulate", cfg, "-o", lab / "r.h5", *TINY])
    assert code == 0, err
    with h5py.File(lab / "r.h5") as f:
        assert len(f.attrs["config_text"]) > 100_000


def test_sighup_stays_ignored_under_nohup(tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    args = [sys.executable, "-m", "rheosim", "simulate", str(ROOT / "configs" / "clay.yaml"),
            "-o", str(out), *TINY]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    deadline = time.time() + 60
    while proc.poll() is None and not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        assert time.time() < deadline
        time.sleep(0.02)
    if proc.poll() is None:
        proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert out.exists()


# ------------------------------------------------------------------------- a platen (wide)
def test_platen_wider_than_the_body_is_full_contact(tmp_path: Path) -> None:
    cfg = ROOT / "configs" / "clay.yaml"
    force = {}
    for width in (0.06, 0.12):
        out = tmp_path / f"w{width}.h5"
        code, err = invoke(["simulate", cfg, "-o", out, *TINY, "--set",
                            f"protocol.plate={{width: {width}}}"])
        assert code == 0, err
        with h5py.File(out) as f:
            force[width] = np.asarray(f["plate_force"])
    assert np.array_equal(force[0.06], force[0.12])


def test_plate_passing_the_floor_stops_the_run() -> None:
    """The run-time guard of a creep step (the estimate before the run is bypassed here)."""
    from rheosim.errors import ProtocolError
    from rheosim.fe.mesh import rectangle_mesh
    from rheosim.fe.protocol import Phase, Protocol
    from rheosim.fe.solver import Body, SolverOptions, simulate
    from rheosim.physics.models import ParallelModel

    mesh = rectangle_mesh(0.06, 0.02, 8, 4, "crossed")
    protocol = Protocol((Phase("sink", 10.0, plate_force=1e6),), 0.06, 0.03, unilateral=True)
    with pytest.raises(ProtocolError, match="through the body"):
        simulate(Body(mesh, 0.03, 1000.0), ParallelModel(E=(1e3,), c=(1e3,)), 0.3, protocol,
                 SolverOptions(dt=0.5))


@pytest.mark.parametrize("first", ["root:x:0:0:root:/root:/bin/bash",
                                   "tt,this column name is far too long to be any real name"])
def test_file_content_is_never_echoed(lab: Path, first: str) -> None:
    """A file read as CSV whose first line is no list of column names: the message says what
    the line is, never what it holds."""
    force = lab / "clay" / "force.csv"
    force.write_text(first + "\n" + "".join(f"{k},{k}\n" for k in range(30)))
    code, err = invoke(["fit-force", lab / "clay.yaml", "-o", lab / "f.yaml", *TINY])
    assert code == 2 and err.count("\n") <= 1, err
    assert "root:x" not in err and "far too long" not in err, err


# ------------------------------------------------------------ the battery of issue 19 (found)
def test_set_without_a_value(lab: Path) -> None:
    """``--set solver.dt=`` (the value forgotten) was read as null and ran silently."""
    one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY,
                    "--set", "solver.dt="], "--set solver.dt", "no value after '='",
                   folder=lab)
    assert not (lab / "r.h5").exists()


@pytest.mark.parametrize("args, words", [
    (["simulate", "{cfg}"], ["Missing option '--output'", "simulate --help"]),
    (["simulate", "{cfg}", "-o", "{out}", "--frobnicate"], ["No such option: --frobnicate"]),
    (["fit-force", "{cfg}", "-o", "{out}", "--layers", "two"], ["'--layers'", "integer"]),
    (["simulat", "{cfg}"], ["No such command 'simulat'"]),
])
def test_usage_mistakes_are_one_line(lab: Path, args: list, words: list) -> None:
    """click's usage errors were four lines (usage, hint, blank, ``Error: ...``)."""
    out = lab / "r.h5"
    args = [str(a).format(cfg=lab / "clay.yaml", out=out) for a in args]
    one_line_error(args, *words, folder=lab)
    assert not out.exists()


def test_output_in_a_pseudo_file_system(lab: Path) -> None:
    """/proc lets root write by its mode but creates no file (ENOENT): was an internal error."""
    one_line_error(["mesh", lab / "clay.yaml", "-o", "/proc/rheosim_mesh.h5", *MESH],
                   "--output /proc/rheosim_mesh.h5", "takes no new files", folder=lab)


def _replaced(name: str, data):
    def edit(f) -> None:
        del f[name]
        f[name] = data
    return edit


@pytest.mark.parametrize("edit, words", [
    (lambda f: f.__delitem__("experiment/force"), ["/experiment/time", "no /experiment/force"]),
    (_replaced("plate_force", [1.0]), ["/plate_force has shape (1,)", "/time"]),
    (_replaced("shapes/held", [[0.0]]), ["/shapes/held has shape (1, 1)"]),
    (_replaced("model/E", np.array([b"x", b"y"])), ["/model/E holds 'S'-type data, not numbers"]),
    (lambda f: f["time"].write_direct(np.asarray(f["time"])[::-1].copy()),
     ["/time goes back in time at sample 1"]),
    # a NaN force drew a report with NaN figures, exit 0; an inf node position stopped in
    # matplotlib ("Axis limits cannot be NaN or Inf")
    (lambda f: f["plate_force"].__setitem__(5, np.nan), ["/plate_force holds NaN or inf"]),
    (lambda f: f["shapes/held"].__setitem__((3, 0), np.inf), ["/shapes/held holds NaN"]),
    # each of these was an internal error in export (KeyError, TypeError of a 0-d array or of
    # text frames) or exported as if nothing were wrong, exit 0 (a battery of 2,000 inputs)
    (lambda f: f["model"].attrs.__delitem__("poisson"), ["/model has no poisson attribute"]),
    (_replaced("model/E", 1.0), ["/model/E ()", "one E_i and c_i"]),
    (_replaced("output_time", 1.0), ["/output_time has shape ()"]),
    (_replaced("displacement", 1.0), ["/displacement has shape ()"]),
    (lambda f: _replaced("displacement", np.asarray(f["displacement"]).astype("S12"))(f),
     ["/displacement holds 'S'-type data"]),
    (lambda f: f["model"].attrs.__setitem__("strain", "bogus"), ["/model's strain is 'bogus'"]),
    (lambda f: f["model"].attrs.__setitem__("poisson", 0.7), ["/model's poisson is 0.7"]),
    (lambda f: f["output_time"].__setitem__(2, f["output_time"][1]),
     ["/output_time repeats a time at sample 2"]),
    (lambda f: f.attrs.__setitem__("rheosim_version", "9.0.0"),
     ["a results file of rheosim 9.0.0"]),
    (lambda f: f["mesh"].attrs.__setitem__("thickness", -1.0), ["/mesh's thickness is -1.0"]),
    (lambda f: _replaced("plate_force", np.asarray(f["plate_force"]).astype(np.int8))(f),
     ["/plate_force holds int8 numbers; expected float64"]),  # was exported truncated to 0 N
])
def test_results_file_with_datasets_edited(made: Path, tmp_path: Path, edit, words) -> None:
    """A results file whose datasets do not fit together was an internal error in export
    (ValueError of np.column_stack) and blamed 'the fit files' in report."""
    import shutil

    res = tmp_path / "r.h5"
    shutil.copy(made / "r.h5", res)
    with h5py.File(res, "r+") as f:
        edit(f)
    for cmd in ("export", "report"):
        one_line_error([cmd, res, "-o", tmp_path / cmd, "-q"], str(res), *words,
                       folder=tmp_path)
        assert not (tmp_path / cmd).exists()


def test_report_names_the_results_file_it_cannot_read(made: Path, tmp_path: Path) -> None:
    """A results file without its protocol attributes: report blamed 'the fit files' (none
    given)."""
    import shutil

    res = tmp_path / "r.h5"
    shutil.copy(made / "r.h5", res)
    with h5py.File(res, "r+") as f:
        for key in list(f["protocol"].attrs):
            del f["protocol"].attrs[key]
    one_line_error(["report", res, "-o", tmp_path / "rep", "-q"], f"{res}: key push_time",
                   "expected a results file written by rheosim simulate", folder=tmp_path)


@pytest.mark.parametrize("shift", [1.0e4])
def test_force_record_off_the_protocol_clock(lab: Path, shift: float) -> None:
    """A force record whose times miss the protocol's span was simulated and stored without a
    word (fit-force said only 'got 0 samples')."""
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    force.write_text("\n".join([lines[0], *(f"{float(t) + shift!r},{f}" for t, f in
                                            (line.split(",") for line in lines[1:]))]) + "\n")
    for cmd, out in (("simulate", "r.h5"), ("fit-force", "f.yaml")):
        one_line_error([cmd, lab / "clay.yaml", "-o", lab / out, *TINY], str(force),
                       "do not overlap", "experiment.time_offset", folder=lab)
        assert not (lab / out).exists()


def test_force_record_in_other_time_units(lab: Path) -> None:
    """A record in s whose header says ms covers 0.1 % of the test (1 % of the shortened one
    here): fit-force went on to a poor fit ('RMSE 60 × the noise'), simulate stored it without
    a word."""
    force = lab / "clay" / "force.csv"
    text = force.read_text()
    force.write_text(text.replace("time_s", "time_ms", 1))
    for cmd, out in (("simulate", "r.h5"), ("fit-force", "f.yaml")):
        one_line_error([cmd, lab / "clay.yaml", "-o", lab / out, *TINY], str(force),
                       "covers 0.265 s of the 25 s protocol", "'time_ms'", folder=lab)
        assert not (lab / out).exists()


def test_a_single_sample_spike_in_the_force_is_refused(lab: Path) -> None:
    """A force 20 × its neighbours (a glitch, a mistyped row) made fits poor with a misleading
    diagnosis ('RMSE 35 × the noise: another layer count ...') and biased every constant: it is
    named by its line before any work."""
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    t, f = lines[1001].split(",")
    lines[1001] = f"{t},{20 * float(f)!r}"
    force.write_text("\n".join(lines) + "\n")
    for cmd, out in (("simulate", "r.h5"), ("fit-force", "f.yaml")):
        one_line_error([cmd, lab / "clay.yaml", "-o", lab / out, *TINY], f"{force}:1002",
                       "single-sample spike", "noise SDs off its neighbours", folder=lab)
        assert not (lab / out).exists()


@pytest.mark.parametrize("shape", ["kink", "fracture", "ringing", "step"])
def test_sharp_but_real_force_features_are_not_spikes(shape: str) -> None:
    """What a real curve has that a spike check must let pass: a contact kink, a fracture drop
    (a peak, then a fall within a sample), ringing after an impact, a step in the force."""
    from rheosim.io.data import _refuse_spikes

    t = np.arange(0.0, 2.0, 0.002)
    rng = np.random.default_rng(0)
    f = {"kink": np.maximum(t - 1.0, 0.0) * 20.0,
         "fracture": np.where(t < 1.0, 20.0 * t, 2.0),
         "ringing": np.where(t < 1.0, 0.0, 10.0 + 5.0 * np.cos(2 * np.pi * 250.0 * (t - 1.0))
                             * np.exp(-(t - 1.0) / 0.02)),
         "step": np.where(t < 1.0, 1.0, 15.0)}[shape]
    f = f + rng.normal(0.0, 0.002, t.size)
    _refuse_spikes(Path("curve.csv"), f, list(range(2, t.size + 2)), "force_N")


def test_csv_row_with_more_values_than_columns(lab: Path) -> None:
    """A row with a value more than the header (two lines merged, a shifted row) was read
    from its first columns, silently."""
    force = lab / "clay" / "force.csv"
    lines = force.read_text().splitlines()
    lines[100] += ",7.5"
    lines[101] += ","  # an empty trailing cell is no value
    force.write_text("\n".join(lines) + "\n")
    one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY],
                   f"{force}:101: 3 values", "header has 2 columns", folder=lab)


@pytest.mark.parametrize("name, edit, words", [
    ("force.csv", lambda lines: lines[1:], [":1: the file starts with rows of numbers",
                                            "time_s,force_N"]),
    ("markers.csv", lambda lines: lines[1:], [":1: the file starts with rows of numbers",
                                              "x0_m,y0_m"]),
    ("force.csv", lambda lines: [*lines[:50], lines[0], *lines[50:]],
     [":51: column time_s: expected a number, got 'time_s' (the header line again?)"]),
])
def test_csv_header_missing_or_repeated(lab: Path, name: str, edit, words: list) -> None:
    """A CSV without its header line was 'no header line found' naming no line (markers:
    'header has:' and the file's numbers); a header line repeated inside the rows was 'digit
    separators are not accepted'."""
    path = lab / "clay" / name
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")
    one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY], str(path),
                   *words, folder=lab)


SHAPE_EDITS = {  # fit.shape key, value, words
    "text for γ": ("poisson", "abc", "fit.shape.poisson: expected a number, got 'abc'"),
    "no g": ("g", None, "fit.shape.g: expected a number, got 'None'"),
    "γ over 0.5": ("poisson", 0.7, "fit.shape.poisson: 0.7 is outside (0, 0.5)"),
    "another version": ("rheosim_version", "9.0.0", "a fit file of rheosim 9.0.0"),
}


@pytest.mark.parametrize("key, value, words", SHAPE_EDITS.values(), ids=SHAPE_EDITS)
def test_hand_edited_shape_fit(lab: Path, key: str, value, words: str) -> None:
    """--shape-fit read fit.shape unchecked: text or null was an internal error (ValueError,
    TypeError) deep in the force fit, γ = 0.7 or a fit file of another version was used."""
    shape = {"poisson": 0.29, "g": 0.05, "viscosity_sum": 1.4e7}
    fit = {"kind": "shape", "shape": shape}
    (fit if key == "rheosim_version" else shape)[key] = value
    material = yaml.safe_load((lab / "clay.yaml").read_text())["material"]
    path = lab / "shape.yaml"
    path.write_text(yaml.safe_dump({"material": material, "fit": fit}))
    one_line_error(["fit-force", lab / "clay.yaml", "-o", lab / "f.yaml", *TINY, "--free",
                    "--shape-fit", path], str(path), words, folder=lab)
    assert not (lab / "f.yaml").exists()


def test_material_from_a_fit_file_of_another_version(made: Path, lab: Path) -> None:
    """simulate --material took the material of a fit file of any rheosim version."""
    data = yaml.safe_load((made / "ff.yaml").read_text())
    data["fit"]["rheosim_version"] = "9.0.0"
    fit = lab / "ff.yaml"
    fit.write_text(yaml.safe_dump(data))
    one_line_error(["simulate", lab / "clay.yaml", "-o", lab / "r.h5", *TINY, "--material", fit],
                   f"{fit}: fit.rheosim_version: a fit file of rheosim 9.0.0", folder=lab)


SMALL_TPA = ["--set", "geometry.mesh.nx=6", "--set", "geometry.mesh.ny=3", "--set",
             "solver.dt=0.25", "-q"]


def _tpa_with(tmp_path: Path, old: str, new: str, record=None) -> Path:
    """configs/tpa.yaml in tmp_path with one protocol line edited (and its record rewritten by
    ``record(time, distance_mm, force)`` when given)."""
    data = ROOT / "sample_data" / "tpa" / "tpa.csv"
    if record is not None:
        t, d, f = np.loadtxt(data, delimiter=",", skiprows=1, unpack=True)
        t, d, f = record(t, d, f)
        data = tmp_path / "tpa.csv"
        np.savetxt(data, np.column_stack([t, d, f]), delimiter=",", fmt="%.6f",
                   header="time_s,distance_mm,force_N", comments="")
    text = (ROOT / "configs" / "tpa.yaml").read_text().replace("../sample_data/tpa/tpa.csv",
                                                               str(data))
    assert old in text, old
    cfg = tmp_path / "tpa.yaml"
    cfg.write_text(text.replace(old, new, 1))
    return cfg


@pytest.mark.parametrize(("old", "new"), [
    ("    - {move: -0.005, speed: 1.0e-3}\n\n", "    - {move: 0.002, speed: 1.0e-3}\n\n"),
    ("    - {move: 0.005, speed: 1.0e-3}    # first", "    - {move: 0.008, speed: 1.0e-3}  #"),
])
def test_a_record_of_another_program_is_refused(tmp_path: Path, old: str, new: str) -> None:
    """A protocol whose plate path the record's distance column does not follow (the last
    stroke reversed: the plate 7 mm deep where the record has it back at the top; a first bite
    of 8 mm over a record of 5 mm) was simulated and fitted as if run — in finite strain a
    fit-force of 80 s ending 'poor' for the wrong reason."""
    cfg = _tpa_with(tmp_path, old, new)
    for cmd, out in (("simulate", "r.h5"), ("fit-force", "f.yaml")):
        one_line_error([cmd, cfg, "-o", tmp_path / out, *SMALL_TPA], "tpa.csv", "distance_mm",
                       "puts it at", "expected the protocol the test ran", folder=tmp_path)
        assert not (tmp_path / out).exists()


def test_a_record_near_its_protocol_is_used(tmp_path: Path) -> None:
    """What a real export adds to the planned path is not a different program: distance noise
    of 20 µm, a clock 0.4 s late (0.4 mm at 1 mm/s, 8 % of the depth) and a frame compliance
    of 3 % of the travel."""
    rng = np.random.default_rng(2)

    def real(t, d, f):
        return t + 0.4, 0.97 * d + 0.02 * rng.standard_normal(d.size), f

    cfg = _tpa_with(tmp_path, "speed: 1.0e-3}    # first", "speed: 1.0e-3}  # first", real)
    code, err = invoke(["simulate", cfg, "-o", tmp_path / "r.h5", *SMALL_TPA])
    assert code == 0, err


CREEP_SMALL = ["--set", "geometry.mesh.nx=8", "--set", "geometry.mesh.ny=4", "-q"]


@pytest.mark.parametrize("held", [10.0, 0.5, 1.2])
def test_a_creep_protocol_holding_another_force_than_the_record_is_refused(tmp_path: Path,
                                                                           held: float):
    """configs/creep.yaml's record holds 1 N: a protocol holding 10 N (or 0.5, or 1.2) made
    the fit's constants 10 × (2 ×, 1.2 ×) too stiff with exit 0 (the engine applies the
    protocol's force, not the record's; the finite-strain creep fuzz)."""
    steps = f"protocol.steps=[{{force: {held}, time: 120.0}}, {{release: 60.0}}]"
    for cmd, out in (("simulate", "r.h5"), ("fit-force", "f.yaml")):
        one_line_error([cmd, ROOT / "configs" / "creep.yaml", "-o", tmp_path / out, "--set",
                        steps, *CREEP_SMALL], "creep.csv", "force_N", f"holds {held:.4g} N",
                       "the record's force is 1 N", folder=tmp_path)
        assert not (tmp_path / out).exists()


def test_a_creep_protocol_within_5_percent_of_the_record_is_used(tmp_path: Path) -> None:
    """A protocol of 1.02 N over the 1 N record (a set force of 104 g read as 1.02 N, 2 %) is
    the same test."""
    steps = "protocol.steps=[{force: 1.02, time: 120.0}, {release: 60.0}]"
    code, err = invoke(["simulate", ROOT / "configs" / "creep.yaml", "-o", tmp_path / "r.h5",
                        "--set", steps, *CREEP_SMALL])
    assert code == 0, err


def test_a_step_shorter_than_the_clock_resolves_is_nothing(tmp_path: Path) -> None:
    """A 1e-30 s hold between two bites at finite strain (after 7 s the clock cannot tell it
    from none) ended in 'internal error: ZeroDivisionError' (its first step was 0/0): it is run
    as the protocol without it."""
    cfg = yaml.safe_load((ROOT / "configs" / "tpa_large.yaml").read_text())
    cfg.pop("experiment")
    small = ["--set", "geometry.mesh.nx=4", "--set", "geometry.mesh.ny=4", "-q"]
    runs = {}
    for name, steps in (("tiny", [*cfg["protocol"]["steps"][:2], {"hold": 1e-30},
                                  *cfg["protocol"]["steps"][3:]]),
                        ("none", [*cfg["protocol"]["steps"][:2],
                                  *cfg["protocol"]["steps"][3:]])):
        cfg["protocol"]["steps"] = steps
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        code, err = invoke(["simulate", path, "-o", tmp_path / f"{name}.h5", *small])
        assert code == 0, err
        with h5py.File(tmp_path / f"{name}.h5") as f:
            runs[name] = (np.asarray(f["time"]), np.asarray(f["plate_force"]))
    (t1, f1), (t0, f0) = runs["tiny"], runs["none"]
    assert t1[-1] == pytest.approx(t0[-1], rel=1e-12)
    assert np.interp(t0, t1, f1) == pytest.approx(f0, abs=1e-9 * np.abs(f0).max())


@pytest.mark.parametrize(("peak_sds", "refused"), [(0.0, True), (6.0, True), (40.0, False)])
def test_a_tpa_record_of_noise_alone_is_refused(tmp_path: Path, peak_sds: float,
                                                refused: bool) -> None:
    """A TPA whose force is noise alone (±3 mN, the probe never touching) was fitted: E ≈ 1e-6
    Pa, 293 lines of fit file and exit 3. Refused in one line (exit 2) while the force's
    range is within MIN_SIGNAL_SDS noise SDs; a weak test rising 40 SDs is fitted."""
    import numpy as np

    cfg_text = (ROOT / "configs" / "tpa.yaml").read_text()
    data = tmp_path / "tpa.csv"
    # the sample TPA's own time and distance columns, its force replaced
    t, d = np.loadtxt(ROOT / "sample_data" / "tpa" / "tpa.csv", delimiter=",", skiprows=1,
                      usecols=(0, 1), unpack=True)
    rng = np.random.default_rng(2)
    sd = 1e-3
    f = peak_sds * sd * np.clip(d, 0.0, None) / d.max() + rng.normal(0.0, sd, t.size)
    data.write_text("time_s,distance_mm,force_N\n" + "".join(
        f"{a:.3f},{b:.5f},{c:.6f}\n" for a, b, c in zip(t, d, f, strict=True)))
    cfg = tmp_path / "tpa.yaml"
    cfg.write_text(cfg_text.replace("../sample_data/tpa/tpa.csv", str(data)))
    code, err = invoke(["fit-force", str(cfg), "-o", str(tmp_path / "f.yaml"), "--no-check",
                        "--set", "geometry.mesh.nx=4", "--set", "geometry.mesh.ny=2", "-q"])
    if refused:
        assert code == 2 and "noise alone" in err, err
        assert err.strip().count("\n") == 0 and not (tmp_path / "f.yaml").exists()
    else:
        assert "noise alone" not in err and code in (0, 3), err


def test_a_plate_path_deeper_than_the_body_names_its_file_and_column(tmp_path: Path) -> None:
    """A {file: ...} step written in mm under a displacement_m header pushed "2 m deep" with a
    hint about speed·push_time, keys a file step has not, naming neither file nor column."""
    import numpy as np

    t = np.arange(0.0, 10.01, 0.05)
    d_mm = 2.0 * np.minimum(t, 10.0 - t) / 5.0   # up to 2: mm meant, written as m
    path = tmp_path / "path.csv"
    path.write_text("time_s,displacement_m\n" + "".join(
        f"{a:.3f},{b:.6f}\n" for a, b in zip(t, d_mm, strict=True)))
    text = (ROOT / "configs" / "tpa.yaml").read_text()
    start = text.index("  steps:")
    end = text.index("\n\n", start)
    cfg = tmp_path / "tpa.yaml"
    cfg.write_text(text[:start] + f"  steps:\n    - {{file: {path}}}" + text[end:])
    code, err = invoke(["simulate", str(cfg), "-o", str(tmp_path / "r.h5"), "-q",
                        "--set", "geometry.mesh.nx=4", "--set", "geometry.mesh.ny=2"])
    assert code == 2 and err.strip().count("\n") == 0, err
    assert "path.csv" in err and "displacement_m" in err and "geometry.height" in err, err
    assert not (tmp_path / "r.h5").exists()
