"""rheosim's command-line interface (Typer). Thin: it only wires config → engine → output."""

from __future__ import annotations

import typer

from rheosim import __version__

app = typer.Typer(
    name="rheosim",
    help="Rheological objects on 2D FE meshes: simulate push-hold-release tests and fit parameters.",
    no_args_is_help=True,
    add_completion=False,
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"rheosim {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Print the version."
    ),
) -> None:
    """rheosim: spring-dashpot models on 2D FE meshes (Wang & Hirai)."""


def main() -> None:
    """Console-script entry point."""
    app()
