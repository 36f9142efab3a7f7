"""The README's CLI sections match the code: generated config reference, options, h5py example."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.io.config import reference_markdown
from rheosim.io.results import Results, write_results

from .conftest import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\s*$(.*?)(?=^## |\Z)", README, flags=re.M | re.S)
    assert m, f"README has no '## {title}' section"
    return m.group(1)


def test_configuration_reference_is_generated_from_the_schemas() -> None:
    sec = _section("Configuration reference")
    start = sec.index("-->\n") + 4
    assert sec[start:sec.index("<!-- end of generated reference -->")] == reference_markdown()


def test_command_examples_use_existing_commands_and_options() -> None:
    runner = CliRunner()
    for line in _command_block():
        args = shlex.split(line.split("#")[0])
        assert args[0] == "rheosim"
        if args[1].startswith("--"):
            assert runner.invoke(app, args[1:]).exit_code == 0
            continue
        help_text = runner.invoke(app, [args[1], "--help"]).stdout
        for opt in (a for a in args[2:] if a.startswith("-")):
            assert opt in help_text, (line, opt)


def _command_block() -> list[str]:
    block = re.search(r"```bash\n(.*?)```", _section("Command-line use"), flags=re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


# speed only (the commands are otherwise as written): coarse mesh and step, few starts
QUICK = ["--set", "geometry.mesh.nx=12", "--set", "geometry.mesh.ny=4", "--set",
         "solver.dt=0.25", "--set", "fit.starts=2", "-q"]


def test_command_sequence_runs_as_written(tmp_path: Path, monkeypatch) -> None:
    """QA: the README used out/sweets/shape_fit.yaml that no earlier command made. Run the
    block in a fresh folder holding only configs/ and sample_data/: every file a command reads
    must exist (from the repo or an earlier line) and every command must succeed."""
    import shutil

    for folder in ("configs", "sample_data"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    made: list[str] = []
    for n, line in enumerate(_command_block(), start=1):
        args = shlex.split(line.split("#")[0])[1:]
        if args[0].startswith("--"):
            assert runner.invoke(app, args).exit_code == 0
            continue
        outs = {args[i + 1] for i, a in enumerate(args) if a in ("-o", "--output", "--plot",
                                                                  "--plots")}
        for arg in args[1:]:
            if arg.endswith((".yaml", ".h5", ".csv")) and arg not in outs:
                assert Path(arg).is_file(), f"README line {n}: {arg} is made by no earlier line"
        quick = QUICK if args[0] not in ("report", "export", "table") else ["-q"]
        r = runner.invoke(app, [*args, *quick])
        assert r.exit_code == 0, (line, r.output)
        for out in outs:
            assert Path(out).exists(), (line, out)
        made += outs
    assert "out/sweets/dual.yaml" in made and "out/clay/report" in made


def test_h5py_example_runs(tmp_path: Path, monkeypatch) -> None:
    import numpy as np

    nodes = np.array([[0, 0], [1, 0], [1, 1]], float)
    res = Results(nodes=nodes, triangles=np.array([[0, 1, 2]]), time=np.arange(3.0),
                  plate_force=np.ones(3), output_time=np.arange(3.0),
                  displacement=np.zeros((3, 3, 2)), initial_shape=nodes, held_shape=nodes,
                  final_shape=nodes)
    (tmp_path / "out" / "clay").mkdir(parents=True)
    write_results(tmp_path / "out" / "clay" / "results.h5", res)
    code = re.search(r"```python\n(.*?)```", _section("HDF5 results layout"),
                     flags=re.S).group(1)
    assert len(code.strip().splitlines()) == 3  # the issue asks for a three-line example
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102
    assert namespace["force"].shape == (3,) and namespace["held"].shape == (3, 2)
