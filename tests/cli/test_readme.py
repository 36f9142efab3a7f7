"""The README's CLI sections match the code: generated config reference, options, h5py example."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from typer.testing import CliRunner

from rheosim.cli import app
from rheosim.config import reference_markdown
from rheosim.results import Results, write_results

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
    block = re.search(r"```bash\n(.*?)```", _section("Command-line use"), flags=re.S).group(1)
    runner = CliRunner()
    for line in block.splitlines():
        args = shlex.split(line.split("#")[0])
        assert args[0] == "rheosim"
        if args[1].startswith("--"):
            assert runner.invoke(app, args[1:]).exit_code == 0
            continue
        help_text = runner.invoke(app, [args[1], "--help"]).stdout
        for opt in (a for a in args[2:] if a.startswith("-")):
            assert opt in help_text, (line, opt)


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
