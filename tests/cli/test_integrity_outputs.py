"""Issue 12, outputs: protections kept, multi-file outputs as one unit, signals, stale temporaries,
inputs of one experiment, provenance. Every case through the CLI, asserting the exit code, the
one-line message and the files left (none new, old ones byte-identical, modes unchanged)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import yaml
from typer.testing import CliRunner

from rheosim.cli import app

from .conftest import CLAY, ROOT, TINY, invoke, start_simulate

runner = CliRunner()


def snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``folder`` (hidden ones too): sha256 and mode."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                         p.stat().st_mode)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def user_error(args: list) -> str:
    code, err = invoke(args)
    assert code == 2, err
    assert err.count("\n") == 0 and err.startswith("error: ") and len(err) < 500, err
    return err


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A results file and a force fit of the tiny clay run (with overrides)."""
    d = tmp_path_factory.mktemp("made")
    code, err = invoke(["simulate", CLAY, "-o", d / "r.h5", *TINY])
    assert code == 0, err
    code, err = invoke(["fit-force", CLAY, "-o", d / "ff.yaml", *TINY])
    assert code == 0, err
    return d


# ------------------------------------------------------------------------------ protections
@pytest.mark.parametrize("command", ["mesh", "simulate", "fit-force"])
def test_read_only_output_is_refused(command: str, tmp_path: Path) -> None:
    out = tmp_path / "protected.out"
    out.write_bytes(b"precious result")
    out.chmod(0o444)
    before = snapshot(tmp_path)
    err = user_error([command, CLAY, "-o", out, *TINY])
    assert f"--output {out}: is read-only (mode 0444)" in err
    assert snapshot(tmp_path) == before and oct(out.stat().st_mode & 0o777) == "0o444"


def test_read_only_report_file_and_plot_are_refused(made: Path, tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "report.md").write_text("old report")
    (rep / "report.md").chmod(0o444)
    before = snapshot(tmp_path)
    err = user_error(["report", made / "r.h5", made / "ff.yaml", "-o", rep, "-q"])
    assert f"{rep / 'report.md'}: is read-only (mode 0444)" in err
    assert snapshot(tmp_path) == before
    png = tmp_path / "m.png"
    png.write_bytes(b"old png")
    png.chmod(0o444)
    before = snapshot(tmp_path)
    err = user_error(["mesh", CLAY, "-o", tmp_path / "m.h5", "--plot", png, *TINY])
    assert f"--plot {png}: is read-only" in err and snapshot(tmp_path) == before


# --------------------------------------------------------------------------- one unit each
def test_failed_report_leaves_the_old_folder(made: Path, tmp_path: Path, monkeypatch) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "report.md").write_text("old report")
    (rep / "force.png").write_bytes(b"old png")
    before = snapshot(tmp_path)

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr("rheosim.commands.report._provenance_section", broken)  # after the PNGs
    code, err = invoke(["report", made / "r.h5", made / "ff.yaml", "-o", rep, "-q"])
    assert code == 1 and "disk on fire" in err and err.count("\n") == 0
    assert snapshot(tmp_path) == before  # no new PNG beside the old report, no temporary


def test_report_replaces_the_folder_keeping_other_files(made: Path, tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "report.md").write_text("old report")
    note = rep / "notes.txt"
    note.write_text("lab notes")
    note.chmod(0o444)
    inode = note.stat().st_ino
    code, err = invoke(["report", made / "r.h5", made / "ff.yaml", "-o", rep, "-q"])
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]  # no temporary left
    assert sorted(p.name for p in rep.iterdir()) == ["force.png", "mesh.png", "notes.txt",
                                                     "report.md", "shapes.png"]
    assert "old report" not in (rep / "report.md").read_text()
    assert note.read_text() == "lab notes" and note.stat().st_ino == inode
    assert oct(note.stat().st_mode & 0o777) == "0o444"


def test_simulate_plots_and_results_are_one_unit(tmp_path: Path, monkeypatch) -> None:
    plots = tmp_path / "plots"
    plots.mkdir()
    (plots / "force.png").write_bytes(b"old force plot")
    (tmp_path / "r.h5").write_bytes(b"old results")
    before = snapshot(tmp_path)

    def broken(*args, **kwargs):
        raise RuntimeError("no fonts")

    monkeypatch.setattr("rheosim.commands.plots.plot_mesh", broken)  # the last PNG fails
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", "--plots", plots, *TINY])
    assert code == 1 and "no fonts" in err
    assert snapshot(tmp_path) == before  # the results file is not written either
    monkeypatch.undo()
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", "--plots", plots, *TINY])
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plots", "r.h5"]
    assert sorted(p.name for p in plots.iterdir()) == ["force.png", "mesh.png", "shapes.png"]


# ------------------------------------------------------------------------------- experiments
def test_report_refuses_inputs_of_two_experiments(made: Path, tmp_path: Path) -> None:
    other = tmp_path / "other.h5"
    code, err = invoke(["simulate", CLAY, "-o", other, *TINY, "--set", "protocol.hold_time=12"])
    assert code == 0, err
    before = snapshot(tmp_path)
    err = user_error(["report", other, made / "ff.yaml", "-o", tmp_path / "rep", "-q"])
    assert f"{made / 'ff.yaml'}: fit of experiment" in err and f"but {other} is" in err
    assert "--mixed" in err and snapshot(tmp_path) == before
    code, err = invoke(["report", other, made / "ff.yaml", "-o", tmp_path / "rep", "--mixed",
                        "-q"])
    assert code == 0, err
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "another experiment" in md and "(--mixed)" in md


def test_report_refuses_inputs_whose_experiment_id_was_removed(made: Path,
                                                                tmp_path: Path) -> None:
    """A fit file or a results file without its experiment id was not compared: the clay fit
    was reported beside the TPA's results, exit 0."""
    import h5py
    import yaml

    fit = yaml.safe_load((made / "ff.yaml").read_text())
    del fit["fit"]["provenance"]["experiment_id"]
    bare_fit = tmp_path / "bare_fit.yaml"
    bare_fit.write_text(yaml.safe_dump(fit, allow_unicode=True))
    err = user_error(["report", made / "r.h5", bare_fit, "-o", tmp_path / "rep", "-q"])
    assert f"{bare_fit}: fit.provenance.experiment_id" in err
    bare_res = tmp_path / "bare.h5"
    bare_res.write_bytes((made / "r.h5").read_bytes())
    with h5py.File(bare_res, "a") as f:
        del f.attrs["experiment_id"]
    err = user_error(["report", bare_res, made / "ff.yaml", "-o", tmp_path / "rep", "-q"])
    assert "fit of experiment" in err and "not recorded" in err
    assert not (tmp_path / "rep").exists()


# -------------------------------------------------------------------------------- provenance
def test_overrides_recorded_in_every_output(made: Path, tmp_path: Path) -> None:
    sets = [a.split("=", 1)[0] + "=" + a.split("=", 1)[1] for a in TINY[1:-1:2]]
    with h5py.File(made / "r.h5") as f:
        assert json.loads(f.attrs["overrides"]) == sets
        eff = yaml.safe_load(f.attrs["config"])
        assert eff["solver"]["dt"] == 0.25 and eff["geometry"]["mesh"]["nx"] == 8
        assert f.attrs["config_text"] == CLAY.read_text()
        prov = json.loads(f.attrs["provenance"])
        assert prov["experiment_id"] == f.attrs["experiment_id"]
        assert prov["config_file_sha256"] == hashlib.sha256(CLAY.read_bytes()).hexdigest()
    fit = yaml.safe_load((made / "ff.yaml").read_text())["fit"]["provenance"]
    assert fit["overrides"] == sets and fit["effective_config"]["solver"]["dt"] == 0.25
    assert fit["experiment_id"] == prov["experiment_id"]
    code, err = invoke(["report", made / "r.h5", made / "ff.yaml", "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Provenance" in md and "`--set solver.dt=0.25`" in md


def test_mesh_file_records_provenance(tmp_path: Path) -> None:
    code, err = invoke(["mesh", CLAY, "-o", tmp_path / "m.h5", *TINY])
    assert code == 0, err
    with h5py.File(tmp_path / "m.h5") as f:
        assert "geometry.mesh.nx=8" in json.loads(f.attrs["overrides"])


# ---------------------------------------------------------------------------------- signals
def test_sigterm_is_a_clean_interrupt(tmp_path: Path) -> None:
    (tmp_path / "r.h5").write_bytes(b"old results")
    before = snapshot(tmp_path)
    proc = start_simulate(tmp_path, tmp_path / "r.h5")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip() == "terminated (SIGTERM); no output written"
    assert snapshot(tmp_path) == before  # no temporary, the old file untouched


def test_a_swallowed_signal_still_stops_the_command(tmp_path: Path, capsys) -> None:
    """A signal whose Terminated is raised where Python ignores exceptions (a weakref callback,
    a __del__: "Exception ignored in ...") was lost — a SIGHUP during a WeakValueDictionary
    callback let simulate run on, write its output and exit 0. The staged output is not
    committed after it, the block ends with it, and no "Exception ignored" traceback is
    printed."""
    import weakref

    from rheosim.io.outputs import OutputSet, Terminated, handle_signals

    class Node:
        pass

    def swallow_a_signal() -> None:
        # the handler runs inside a weakref callback: its exception is printed and dropped
        node = Node()
        weakref.finalize(node, lambda: os.kill(os.getpid(), signal.SIGHUP))
        del node

    target = tmp_path / "out.txt"
    with pytest.raises(Terminated) as caught, handle_signals():
        swallow_a_signal()
        with OutputSet() as out:
            out.file(target).write_text("half a result")
    assert caught.value.signum == signal.SIGHUP and not caught.value.written
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(Terminated), handle_signals():
        swallow_a_signal()          # no output at all: the block still ends with the signal
    with handle_signals():          # the next command starts clean
        pass
    assert "Traceback" not in capsys.readouterr().err


def test_stale_temporary_of_a_killed_run_is_removed(tmp_path: Path) -> None:
    proc = start_simulate(tmp_path, tmp_path / "r.h5")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".r.h5.")]
    assert len(stale) == 1 and not (tmp_path / "r.h5").exists()
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", *TINY])
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]


def test_live_temporary_of_another_writer_is_kept(tmp_path: Path) -> None:
    live = tmp_path / f".r.h5.{os.getppid()}.abcdefgh.tmp"  # a process that exists
    live.write_bytes(b"being written")
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "r.h5", *TINY])
    assert code == 0, err
    assert live.read_bytes() == b"being written"


def test_readme_provenance_example_runs(tmp_path: Path, monkeypatch, capsys) -> None:
    import re

    text = (ROOT / "README.md").read_text()
    section = text.split("## Reliability", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    monkeypatch.chdir(tmp_path)
    rc, err = invoke(["simulate", CLAY, "-o", "out/clay/results.h5", *TINY])
    assert rc == 0, err
    exec(compile(code, "README.md", "exec"), {})  # noqa: S102
    printed = capsys.readouterr().out
    assert str(CLAY) in printed and "solver.dt=0.25" in printed


def test_results_file_inside_the_plots_folder(tmp_path: Path) -> None:
    plots = tmp_path / "run"
    plots.mkdir()
    (plots / "notes.txt").write_text("keep me")
    code, err = invoke(["simulate", CLAY, "-o", plots / "r.h5", "--plots", plots, *TINY])
    assert code == 0, err
    assert sorted(p.name for p in plots.iterdir()) == ["force.png", "mesh.png", "notes.txt",
                                                       "r.h5", "shapes.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_read_only_plots_folder_and_report_into_the_current_folder(
        made: Path, tmp_path: Path, monkeypatch) -> None:
    plots = tmp_path / "plots"
    plots.mkdir()
    plots.chmod(0o555)
    before = snapshot(tmp_path)
    err = user_error(["simulate", CLAY, "-o", tmp_path / "r.h5", "--plots", plots, *TINY])
    assert f"--plots {plots}: is read-only (mode 0555)" in err and snapshot(tmp_path) == before
    plots.chmod(0o755)
    monkeypatch.chdir(plots)
    err = user_error(["report", made / "r.h5", "-o", ".", "-q"])
    assert "is the current folder or contains it" in err and list(plots.iterdir()) == []


def test_report_of_a_streamed_results_file(tmp_path: Path) -> None:
    r = runner.invoke(app, ["simulate", str(CLAY), "-o", str(tmp_path / "r.h5"), *TINY],
                      env={"RHEOSIM_STREAM_MB": "0"})
    assert r.exit_code == 0, r.output
    code, err = invoke(["report", tmp_path / "r.h5", "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    assert (tmp_path / "rep" / "report.md").is_file()


def test_failed_run_leaves_no_new_folder(tmp_path: Path, monkeypatch) -> None:
    def broken(*args, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr("rheosim.fe.solver._simulate", broken)
    code, err = invoke(["simulate", CLAY, "-o", tmp_path / "new" / "deep" / "r.h5",
                        "--plots", tmp_path / "p" / "plots", *TINY])
    assert code == 1 and "solver exploded" in err
    assert list(tmp_path.iterdir()) == []


def test_fit_force_refuses_a_shape_fit_of_another_experiment(made: Path, tmp_path: Path) -> None:
    shape = tmp_path / "shape.yaml"
    code, err = invoke(["fit-shape", CLAY, "-o", shape, *TINY, "--accept-poor"])  # 8 × 4: poor γ
    assert code == 0, err
    before = snapshot(tmp_path)
    err = user_error(["fit-force", CLAY, "-o", tmp_path / "f.yaml", "--shape-fit", shape,
                      *TINY, "--set", "protocol.hold_time=12"])
    assert f"--shape-fit {shape}: fit of experiment" in err and "same geometry" in err
    assert snapshot(tmp_path) == before


def test_stale_report_staging_of_a_dead_process_is_removed(made: Path, tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    stale = tmp_path / f".rep.{dead}.abcd1234.tmpdir"
    stale.mkdir()
    (stale / "force.png").write_bytes(b"half a plot")
    code, err = invoke(["report", made / "r.h5", "-o", tmp_path / "rep", "-q"])
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
