"""rheosim's command-line interface (Typer). Thin: each command calls one ``workflow`` function.

Exit codes: 0 success; 2 a user error (any :class:`rheosim.errors.RheosimError`: config, data,
model, mesh, protocol, fit; or bad arguments) or the machine's state (disk full, file name too
long, no permission, out of memory: :func:`rheosim.errors.machine_error`); 3 a fit that ran but
failed its checks (``fit.status: poor``; its fit file is written, the reasons printed;
``--accept-poor`` makes it 0); 1 an internal error (a bug: a short message, and the traceback
only with ``RHEOSIM_DEBUG=1``). :func:`_guarded` is the one place that maps exceptions to
messages and exit codes.

No ``from __future__ import annotations`` here: typer reads every command's signature at each
start, and string annotations it would evaluate (twice, ~200 ``eval`` calls: ~10 ms a start).
"""

import os
import signal
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup

from rheosim import __version__
from rheosim.errors import RheosimError, machine_error

try:  # typer >= 0.16 carries its own copy of click
    from typer._click.exceptions import NoArgsIsHelpError, UsageError
except ImportError:  # pragma: no cover - older typer on click
    from click.exceptions import NoArgsIsHelpError, UsageError


class _UsageLine(UsageError):
    """A usage mistake (a missing, unknown or bad option or argument) shown like every other
    user error: one line ``error: ...`` naming the option and the command's --help, exit 2."""

    def show(self, file=None) -> None:  # noqa: ARG002 (click's signature; always stderr)
        hint = f" (see '{self.ctx.command_path} --help')" if self.ctx is not None else ""
        typer.echo(f"error: {one_line(self.format_message()).rstrip('.')}{hint}", err=True)


class _Group(TyperGroup):
    """The command group: click's usage errors (usage text, a hint and ``Error: ...`` on four
    lines) become :class:`_UsageLine`; a bare ``rheosim`` still prints the help."""

    def make_context(self, *args: Any, **kwargs: Any):
        try:
            return super().make_context(*args, **kwargs)
        except UsageError as exc:
            raise _usage_line(exc) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UsageError as exc:
            raise _usage_line(exc) from None


def _usage_line(exc: UsageError) -> UsageError:
    if isinstance(exc, NoArgsIsHelpError | _UsageLine):
        return exc
    return _UsageLine(exc.format_message(), exc.ctx)


app = typer.Typer(
    cls=_Group,
    name="rheosim",
    help="Rheological objects on 2D FE meshes: simulate push-hold-release tests and fit "
    "parameters (Wang & Hirai). Run 'rheosim COMMAND --help' for a worked example.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

EXIT_USER, EXIT_INTERNAL, EXIT_POOR = 2, 1, 3

Quiet = Annotated[bool, typer.Option(
    "--quiet", "-q", help="No progress bars, no summary and no warnings (a poor fit still "
                          "prints its reasons).")]
AcceptPoor = Annotated[bool, typer.Option(
    "--accept-poor", help="Exit 0 also when the fit fails its checks (fit.status: poor; the "
    "fit file and its reasons are written either way). Default: exit 3.")]
Sets = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="KEY=VALUE",
                 help="Override a config value, e.g. --set solver.dt=0.1, a list item by "
                      "index: --set material.branches.0.E=4e4 (repeatable)."),
]


MESSAGE_LIMIT = 500  # characters of a one-line message (long paths included)


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """A message as one line of at most ``limit`` characters (the middle cut out if longer)."""
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    half = (limit - 5) // 2
    return f"{text[:half]} ... {text[-half:]}"


def _guarded(work: Callable[[], Any]) -> Any:
    """Run ``work``; map user errors to exit 2 and anything else to exit 1, one line each.

    SIGTERM and SIGHUP are handled like SIGINT (exit 128 + signal number): the outputs are
    staged, so nothing new is left (rheosim.io.outputs).
    """
    import warnings

    from rheosim.io.outputs import Terminated, handle_signals

    try:
        with handle_signals(), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            result = work()
        # NumPy/SciPy warnings outside the fits (those are in the fit files): one line each
        for text in dict.fromkeys(str(w.message).splitlines()[0] for w in caught
                                  if issubclass(w.category, RuntimeWarning)):
            typer.echo(f"warning: numerical: {one_line(text, 160)}", err=True)
        return result
    except RheosimError as exc:
        typer.echo(f"error: {one_line(exc)}", err=True)
        raise typer.Exit(EXIT_USER) from None
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Terminated) else 2
        what = "interrupted" if signum == 2 else f"terminated ({signal.Signals(signum).name})"
        done = isinstance(exc, Terminated) and exc.written
        typer.echo(f"{what}; " + ("the outputs were written" if done else "no output written"),
                   err=True)
        raise typer.Exit(128 + signum) from None
    except (OSError, MemoryError, RuntimeError) as exc:  # the machine's state, else a bug
        text = machine_error(exc)
        if text is None:
            _internal(exc)
        typer.echo(f"error: {one_line(text)}", err=True)
        raise typer.Exit(EXIT_USER) from None
    except Exception as exc:  # an internal error: short message, traceback only on request
        _internal(exc)


def _internal(exc: BaseException) -> None:
    """Report an internal error (a bug) in one line and exit 1."""
    if os.environ.get("RHEOSIM_DEBUG"):
        traceback.print_exc(file=sys.stderr)
    first = one_line(str(exc).splitlines()[0], 160) if str(exc) else ""
    typer.echo(f"internal error: {type(exc).__name__}: {first} (this is a bug in rheosim; "
               "rerun with RHEOSIM_DEBUG=1 for a traceback)", err=True)
    raise typer.Exit(EXIT_INTERNAL) from None


def _run(work: Callable[[Callable[[float], None] | None], Any], quiet: bool,
         label: str, accept_poor: bool = True) -> None:
    """Run a workflow function with a progress bar (unless quiet) and print its summary; a
    summary of status "poor" (a fit that failed its checks) exits 3 unless ``accept_poor``."""
    err = None
    if not quiet:  # rich only when something is shown (its import is ~35 ms of every start)
        from rich.console import Console

        err = Console(stderr=True)
    if err is None or not err.is_terminal:  # no bar in logs and pipes (make, CI)
        summary = _guarded(lambda: work(None))
    else:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(TextColumn("{task.description}"), BarColumn(),
                      TextColumn("{task.percentage:>5.1f}%"), TimeElapsedColumn(),
                      console=err, transient=True) as bar:
            task = bar.add_task(label, total=1.0)
            reached = [0.0]  # the bar never moves back (a stage's first call may lag)

            def progress(fraction: float) -> None:
                reached[0] = max(reached[0], min(max(float(fraction), 0.0), 1.0))
                bar.update(task, completed=reached[0])

            summary = _guarded(lambda: work(progress))
    poor = getattr(summary, "status", "ok") == "poor"
    if not quiet:
        _print_summary(summary)
    elif poor:  # quiet keeps stderr empty, but a fit that exits 3 says why in the log
        for text in summary.warnings:
            typer.echo(f"warning: {one_line(text)}", err=True)
    if poor:
        where = ", ".join(str(p) for p in summary.outputs)
        typer.echo(f"fit status: poor (the reasons are the warnings above and fit."
                   f"status_reasons in {where})"
                   + ("; --accept-poor: exit 0" if accept_poor else ""), err=True)
        if not accept_poor:
            raise typer.Exit(EXIT_POOR)


def _print_summary(summary) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"rheosim {summary.title}", title_justify="left", show_header=True)
    table.add_column("quantity")
    table.add_column("value", overflow="fold")
    for key, value in summary.rows:
        table.add_row(key, value)
    for path in summary.outputs:
        table.add_row("wrote", str(path))
    for text in summary.warnings:
        table.add_row("WARNING", text, style="bold")
    Console(soft_wrap=False, highlight=False, markup=False).print(table)
    for text in summary.warnings:  # also on stderr, so that logs and pipes keep them
        typer.echo(f"warning: {one_line(text)}", err=True)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"rheosim {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version_callback,
                                          is_eager=True, help="Print the version.")] = False,
) -> None:
    """rheosim: spring-dashpot models on 2D FE meshes (Wang & Hirai)."""


class _Command(TyperCommand):
    """A command whose arguments show their metavar (CONFIG.yaml, FIT.yaml...) without typer's
    type label (``<path>``, ``<list[Path]>``): the metavar already says what to give."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            if isinstance(param, TyperArgument) and param.metavar is not None:
                param.display_type_rich = lambda ctx: None  # type: ignore[method-assign]


def _examples(*lines: str) -> str:
    """An epilog click prints verbatim (the \\b marker stops its re-wrapping)."""
    return "\b\nExample:\n" + "\n".join(f"  {line}" for line in lines)


def _output(metavar: str, text: str):
    """The ``--output/-o`` option of a command: what it writes (metavar) and a help line."""
    return typer.Option("--output", "-o", metavar=metavar, help=text)


SHORT = {  # the one-line help of each command in `rheosim --help` (whole phrases: click
           # cuts a docstring at its first period, e.g. after "Eq.")
    "mesh": "Build a config's triangle mesh (HDF5, optional PNG).",
    "simulate": "Simulate a config's test with the FE model (HDF5 results).",
    "fit-shape": "Fit Poisson's ratio and Σc to the measured shapes.",
    "export": "Fields for ParaView (XDMF) and curves (CSV) of results.",
    "fit-force": "Fit E_i, c_i to the plate force (analytic or FE in the loop).",
    "report": "Write a report folder: report.md with tables, and PNGs.",
    "table": "One row per fit file (CSV or JSON), for many fits.",
}


Config = Annotated[Path, typer.Argument(help="YAML config file (see the README).",
                                        metavar="CONFIG.yaml", show_default=False)]


@app.command("mesh", cls=_Command, short_help=SHORT["mesh"], epilog=_examples(
    "rheosim mesh configs/clay.yaml -o out/clay/mesh.h5 --plot out/clay/mesh.png"))
def mesh_cmd(
    config: Config,
    output: Annotated[Path, _output("MESH.h5", "HDF5 mesh file to write.")],
    plot: Annotated[Path | None, typer.Option(metavar="MESH.png",
                                              help="Also draw the mesh into this PNG.")] = None,
    overrides: Sets = None,
    quiet: Quiet = False,
) -> None:
    """Build the body's triangle mesh from a config and write it (HDF5, optional PNG)."""
    from rheosim.commands.mesh import run_mesh

    _run(lambda progress: run_mesh(config, output, plot, overrides or ()), quiet, "mesh")


@app.command("simulate", cls=_Command, short_help=SHORT["simulate"], epilog=_examples(
    "rheosim simulate configs/clay.yaml -o out/clay/results.h5 --plots out/clay/plots",
    "rheosim simulate configs/clay.yaml -o out/clay/refit.h5 \\",
    "    --material out/clay/force_fit_free.yaml --fields out/clay/refit_fields",
    "rheosim simulate configs/clay.yaml -o out/clay/fast.h5 --set solver.dt=0.25"))
def simulate_cmd(
    config: Config,
    output: Annotated[Path, _output("RESULTS.h5", "HDF5 results file to write.")],
    plots: Annotated[Path | None, typer.Option(metavar="DIR",
                                               help="Folder for force/shape/mesh PNGs.")] = None,
    material: Annotated[Path | None, typer.Option(
        metavar="FIT.yaml", help="Fit file whose material: block replaces the config's material."
    )] = None,
    fields: Annotated[Path | None, typer.Option(
        metavar="DIR", help="Folder for the ParaView fields (XDMF + HDF5) and curve CSVs, as "
        "'rheosim export' writes them.")] = None,
    overrides: Sets = None,
    quiet: Quiet = False,
) -> None:
    """Simulate the test of a config with the FE model (Eq. 29): the paper's push-hold-release
    or a schedule of steps (unilateral contact, creep)."""
    from rheosim.commands.simulate import run_simulate

    _run(lambda progress: run_simulate(config, output, plots, material, overrides or (),
                                       progress, fields), quiet, "simulating")


@app.command("export", cls=_Command, short_help=SHORT["export"], epilog=_examples(
    "rheosim export out/clay/results.h5 -o out/clay/fields"))
def export_cmd(
    results: Annotated[Path, typer.Argument(help="HDF5 results file from 'rheosim simulate'.",
                                            metavar="RESULTS.h5", show_default=False)],
    output: Annotated[Path, _output("DIR", "Folder to write (replaced as a whole).")],
    quiet: Quiet = False,
) -> None:
    """Export a results file for ParaView and spreadsheets: fields.xdmf + fields.h5 (mesh,
    displacement, strain, stress and each branch's stress at every output time; a
    finite-strain run: F, J, Hencky strain, Cauchy stresses and each branch's b_e) and
    curves.csv (time, plate force, plate position, contact width; units in the header)."""
    from rheosim.commands.export import run_export

    _run(lambda progress: run_export(results, output), quiet, "exporting")


@app.command("fit-shape", cls=_Command, short_help=SHORT["fit-shape"], epilog=_examples(
    "rheosim fit-shape configs/clay.yaml -o out/clay/shape_fit.yaml",
    "rheosim fit-shape configs/sweets.yaml -o out/sweets/shape_fit.yaml"))
def fit_shape_cmd(
    config: Config,
    output: Annotated[Path, _output("SHAPE_FIT.yaml", "Fit file (YAML) to write.")],
    accept_poor: AcceptPoor = False,
    overrides: Sets = None,
    quiet: Quiet = False,
) -> None:
    """Fit Poisson's ratio to the held shape and Σc to the residual shape (Eq. 34).

    Needs experiment.force and experiment.markers in the config. The written file has a
    material: block (the config's branches with the fitted γ) and a fit: block with γ, Σc,
    their standard errors, the finite-measurement-time correction and the RMS shape errors.
    """
    from rheosim.commands.fit_shape import run_fit_shape

    _run(lambda progress: run_fit_shape(config, output, overrides or (), progress), quiet,
         "fitting the shape", accept_poor)


@app.command("fit-force", cls=_Command, short_help=SHORT["fit-force"], epilog=_examples(
    "# Table I, first set (free), with γ from the shape fit:",
    "rheosim fit-force configs/clay.yaml -o out/clay/force_fit_free.yaml \\",
    "    --shape-fit out/clay/shape_fit.yaml --free",
    "# Table I, second set (Σc from the residual shape):",
    "rheosim fit-force configs/clay.yaml -o out/clay/force_fit_sum.yaml \\",
    "    --shape-fit out/clay/shape_fit.yaml",
    "# Table II (dual moduli):",
    "rheosim fit-force configs/sweets.yaml -o out/sweets/dual_fit.yaml \\",
    "    --shape-fit out/sweets/shape_fit.yaml --dual-moduli"))
def fit_force_cmd(  # noqa: PLR0913 -- Typer: one parameter per command-line option
    config: Config,
    output: Annotated[Path, _output("FORCE_FIT.yaml", "Fit file (YAML) to write.")],
    shape_fit: Annotated[Path | None, typer.Option(
        metavar="SHAPE_FIT.yaml",
        help="Shape fit file: γ for g, and Σc (fixed) unless --free or --dual-moduli.")] = None,
    viscosity_sum: Annotated[float | None, typer.Option(
        metavar="PA_S", help="Fix Σc to this value, Pa·s (excludes --shape-fit).")] = None,
    layers: Annotated[int | None, typer.Option(
        metavar="N", help="Number of Maxwell layers (default: fit.layers of the config).")] = None,
    dual_moduli: Annotated[bool, typer.Option(
        "--dual-moduli", help="Dual-moduli fit (Eqs. 35-37): loading viscosities from the "
        "force, unloading ones from the residual shape (needs --shape-fit).")] = False,
    free: Annotated[bool, typer.Option(
        "--free", help="Free fit of all E_i, c_i (Table I, first set), even with --shape-fit."
    )] = False,
    compare_layers: Annotated[bool, typer.Option(
        "--compare-layers", help="Also fit n = 1..4 free layers and report AIC/BIC "
        "(fit.layer_selection; ~1.5 s more: the n = 3, 4 fits are over-parametrised).")] = False,
    no_check: Annotated[bool, typer.Option(
        "--no-check", help="Skip the FE re-simulation of the fitted model (batch work; most "
        "of the run time). The fit file then says that the check was skipped.")] = False,
    accept_poor: AcceptPoor = False,
    overrides: Sets = None,
    quiet: Quiet = False,
) -> None:
    """Fit E_i and c_i to the plate force with the analytic Eqs. 31-33 (no FE in the loop);
    for a schedule of steps with lift-off or creep, with the FE model in the loop.

    The mode comes from the options (--dual-moduli, --viscosity-sum, --free), else from fit.mode
    of the config; its default 'auto' fixes Σc to the shape fit's value when --shape-fit is
    given and fits freely otherwise. --shape-fit also gives γ (else material.poisson). Every fit
    is checked by an FE re-simulation (unless --no-check); its force and shape errors are in the
    fit file. --compare-layers adds the layer-count comparison (AIC/BIC of n = 1..4).
    """
    from rheosim.commands.fit_force import ForceRequest, run_fit_force

    request = ForceRequest(viscosity_sum=viscosity_sum, layers=layers, dual_moduli=dual_moduli,
                           free=free, selfcheck=not no_check, compare_layers=compare_layers)
    _run(lambda progress: run_fit_force(config, output, shape_fit, request, overrides or (),
                                        progress),
         quiet, "fitting the force", accept_poor)


@app.command("report", cls=_Command, short_help=SHORT["report"], epilog=_examples(
    "rheosim report out/clay/results.h5 out/clay/shape_fit.yaml \\",
    "    out/clay/force_fit_free.yaml out/clay/force_fit_sum.yaml -o out/clay/report"))
def report_cmd(
    results: Annotated[Path, typer.Argument(help="HDF5 results file from 'rheosim simulate'.",
                                            metavar="RESULTS.h5", show_default=False)],
    fits: Annotated[list[Path] | None, typer.Argument(
        help="Fit files from fit-shape / fit-force (any number).", metavar="FIT.yaml",
        show_default=False)] = None,
    output: Annotated[Path, _output("DIR", "Report folder to write.")] = ...,
    mixed: Annotated[bool, typer.Option(
        "--mixed", help="Report fit files of another experiment than the results file side "
        "by side (refused otherwise).")] = False,
    quiet: Quiet = False,
) -> None:
    """Write a report folder: force/shape/mesh PNGs and report.md with Table I/II-style tables,
    fit statistics and FE re-simulation errors. The folder is replaced as a whole."""
    from rheosim.commands.report import write_report

    _run(lambda progress: write_report(results, fits or [], output, mixed), quiet, "report")


@app.command("table", cls=_Command, short_help=SHORT["table"], epilog=_examples(
    "rheosim table out/clay/shape_fit.yaml out/clay/force_fit_free.yaml \\",
    "    out/clay/force_fit_sum.yaml -o out/clay/fits.csv",
    "rheosim table out/*/*fit*.yaml -o out/fits.json"))
def table_cmd(
    fits: Annotated[list[Path], typer.Argument(
        help="Fit files from fit-shape / fit-force (any number; a shell glob works).",
        metavar="FIT.yaml", show_default=False)],
    output: Annotated[Path, _output("TABLE.csv", "Table to write (CSV, or JSON).")],
    fmt: Annotated[str | None, typer.Option(
        "--format", metavar="csv|json", show_default=False,
        help="Output format [default: by the output's name: .json JSON, else CSV].")] = None,
    quiet: Quiet = False,
) -> None:
    """One row per fit file: every parameter's value, standard error and 95 % interval (units
    in the header, full precision), γ, Σc, RMSE, noise, status, route/mode, TPA figures and
    the provenance (config, data file hashes). Files of different modes: the union of the
    columns, blanks where a file has none."""
    from rheosim.commands.table import run_table

    _run(lambda progress: run_table(fits, output, fmt), quiet, "table")


#: Variables that set the BLAS thread count; when none is set, a command runs one BLAS thread.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "GOTO_NUM_THREADS")


def main() -> None:
    """Console-script entry point.

    BLAS runs one thread unless the environment sets a count (``BLAS_THREAD_VARS``, read when
    NumPy loads, which no command has done yet): the FE engine solves single-threaded anyway
    (``rheosim.fe.linsys``) and the fits' matrices are a few columns wide, so BLAS threads only
    spin; beside a second process (``make -j2``) or on a busy machine they made a fit 2-4
    times slower.

    The interpreter's exit runs full garbage collections over every object of NumPy, SciPy,
    pydantic and h5py (~0.15 s of a run); :func:`gc.freeze` first moves them out of the
    collector's sight. Exit handlers and reference-counted clean-up still run: outputs are
    written and closed before ``app()`` returns.
    """
    import gc

    if not any(os.environ.get(name) for name in BLAS_THREAD_VARS):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        app()
    finally:
        gc.freeze()
