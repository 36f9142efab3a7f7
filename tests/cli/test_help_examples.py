"""Every ``Example:`` line of every command's ``--help`` runs as written (issue 19, item 6),
in a temporary copy of the repository's configs/ and sample_data/, commands in workflow order;
the top-level help is not cut mid-phrase; the version matches pyproject.toml."""

from __future__ import annotations

import glob
import re
import shlex
import shutil
import tomllib
from pathlib import Path

from typer.testing import CliRunner

import rheosim
from rheosim.cli import app

from .conftest import ROOT

runner = CliRunner()
ORDER = ("mesh", "fit-shape", "fit-force", "simulate", "report", "export", "table")


def _examples(command: str) -> list[list[str]]:
    """The example commands of ``rheosim COMMAND --help`` (continuations joined, comments out)."""
    text = runner.invoke(app, [command, "--help"], env={"COLUMNS": "200"}).stdout
    assert "Example:" in text, command
    lines, joined = text.split("Example:", 1)[1].splitlines(), []
    for line in (x.strip() for x in lines):
        if not line or line.startswith("#"):
            continue
        if joined and joined[-1].endswith("\\"):
            joined[-1] = joined[-1][:-1] + " " + line
        else:
            joined.append(line)
    return [shlex.split(x) for x in joined if x.startswith("rheosim ")]


def _expand(args: list[str]) -> list[str]:
    out = []
    for a in args:
        out += sorted(glob.glob(a)) if "*" in a else [a]
    return out


def test_every_help_example_runs_as_written(tmp_path: Path, monkeypatch) -> None:
    names = {c.name for c in app.registered_commands}
    assert names == set(ORDER), "a new command: add it to ORDER (and give it an example)"
    for folder in ("configs", "sample_data"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    monkeypatch.chdir(tmp_path)
    for command in ORDER:
        for args in _examples(command):
            assert args[:2] == ["rheosim", command], args
            r = runner.invoke(app, [*_expand(args[1:]), "-q"])
            assert r.exit_code == 0, (" ".join(args), r.output)


def test_top_level_help_is_not_cut() -> None:
    text = runner.invoke(app, ["--help"], env={"COLUMNS": "80"}).stdout
    commands = text.split("Commands:", 1)[1]
    for line in commands.strip().splitlines():
        assert line.rstrip().endswith("."), line
        assert not line.rstrip().endswith("..."), line


def test_version_is_the_package_version() -> None:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert rheosim.__version__ == meta["project"]["version"]
    assert re.fullmatch(r"\d+\.\d+\.\d+", rheosim.__version__)
