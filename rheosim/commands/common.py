"""Plain functions behind each command: config → engine → output files.

Each ``run_*`` function can be called and tested without the CLI. It reads and validates its
inputs first (so bad input fails before any long computation), computes, and writes every output
atomically at the end, so a failure never leaves a partial file. It returns a :class:`Summary`
that the CLI prints as a table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rheosim.errors import ConfigError, DataError
from rheosim.io.textfiles import check_regular

if TYPE_CHECKING:  # the config schema (pydantic), the CSV readers (SciPy) and HDF5 are imported
    # by the functions that use them: `table` and `export` need none of them
    from rheosim.commands.runsize import RunSize
    from rheosim.io.config import LoadedConfig
    from rheosim.io.data import ForceData, MarkerFile
    from rheosim.io.results import Results

Progress = Callable[[float], None] | None


def status_text(status: str, reasons: list[str]) -> str:
    """A fit's status for a summary row: ``ok``, or ``poor (1 reason)`` / ``poor (3 reasons)``."""
    if not reasons:
        return status
    return f"{status} ({len(reasons)} reason{'' if len(reasons) == 1 else 's'})"


def stage(progress: Progress, lo: float, hi: float) -> Progress:
    """The share [lo, hi] of a command's progress that one long stage (an FE run, a fit's
    starts) fills: the stage's own fraction f in [0, 1] is reported as lo + (hi − lo)·f, so
    the bar moves through the stage instead of jumping at its end (None without progress)."""
    if progress is None:
        return None

    def report(fraction: float) -> None:
        progress(min(lo + (hi - lo) * min(max(float(fraction), 0.0), 1.0), hi))

    return report


PLOT_NAMES = ("force.png", "shapes.png", "mesh.png", "force_distance.png")  # the last: schedules


@dataclass(frozen=True)
class Summary:
    """What a command did: (quantity, value) rows for the summary table, the files written and
    warnings (shown in the table and on stderr)."""

    title: str
    rows: list[tuple[str, str]] = field(default_factory=list)
    outputs: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    status: str = "ok"  # a fit's fit.status: "poor" exits 3 (unless --accept-poor)


# ----------------------------------------------------------------------------- building blocks
def build_mesh(loaded: LoadedConfig, protocol=None):
    """The body's triangle mesh (``rheosim.fe.mesh.TriMesh``) from ``geometry.mesh``.

    A mesh file must span [0, W] × [0, H] of ``geometry`` (the protocol is placed on it).
    ``protocol``: the config's :func:`build_protocol` value when already resolved;
    ``state_sink``: the finite-strain engine's output events (``simulate_finite``; unused at
    small strain).
    """
    from rheosim.commands.protocol import build_protocol
    from rheosim.errors import PlateEdgeError
    from rheosim.fe.grid import plate_edges
    from rheosim.fe.mesh import PATTERNS, node_sets, rectangle_mesh

    g = loaded.config.geometry
    protocol = build_protocol(loaded) if protocol is None else protocol
    # a platen wider than the body covers its whole top: its edges are the body's
    edges = tuple(min(max(e, 0.0), g.extent)
                  for e in plate_edges(protocol.plate_width, protocol.plate_center))
    if g.mesh.file is None:
        if g.mesh.pattern not in PATTERNS:
            raise ConfigError(f"{loaded.where(('geometry', 'mesh', 'pattern'))}: expected one of "
                              f"{', '.join(PATTERNS)}, got {g.mesh.pattern!r}")
        # grid lines through the plate edges: the discrete contact is then exactly the plate
        # (an edge between nodes would end the contact at the last node inside, changing g)
        return rectangle_mesh(g.extent, g.height, g.mesh.nx, g.mesh.ny, g.mesh.pattern,
                              x_breaks=edges)
    from rheosim.fe.mesh_io import read_mesh

    path = loaded.resolve(g.mesh.file)
    try:
        check_regular(path, ConfigError, "mesh")
    except ConfigError as exc:
        raise ConfigError(f"{loaded.where(('geometry', 'mesh', 'file'))}: {exc}") from None
    mesh = read_mesh(path)
    x0, y0, x1, y1 = mesh.bounding_box
    tol = 1e-6 * max(g.extent, g.height)
    if max(abs(x0), abs(y0), abs(x1 - g.extent), abs(y1 - g.height)) > tol:
        raise ConfigError(
            f"{loaded.where(('geometry', 'mesh', 'file'))}: the mesh spans "
            f"[{x0:g}, {x1:g}] × [{y0:g}, {y1:g}] m, expected [0, {g.extent_key} = {g.extent:g}] "
            f"× [0, geometry.height = {g.height:g}] m"
        )
    try:  # an imported mesh must have top nodes at the plate edges (checked by node_sets)
        node_sets(mesh, protocol.plate_width, protocol.plate_center)
    except PlateEdgeError as exc:
        raise ConfigError(f"{loaded.where(('geometry', 'mesh', 'file'))}: mesh {path} does not "
                          f"fit protocol.plate: {exc.fact} (or use geometry.mesh: {{nx, ny}}, "
                          "whose grid follows the plate)") from None
    return mesh


def build_body(loaded: LoadedConfig, mesh=None, protocol=None):
    """The discretised body of the config (``rheosim.fe.body.Body``: mesh, section, density,
    material regions), built once per command and kept with the config."""
    body = loaded.derived.get("body")
    if body is None or (mesh is not None and body.mesh is not mesh):
        from rheosim.commands.regions import build_regions
        from rheosim.fe.body import Body

        cfg = loaded.config
        mesh = build_mesh(loaded, protocol) if mesh is None else mesh
        g = cfg.geometry
        body = Body(mesh, g.thickness, cfg.material.density, g.section,
                    build_regions(loaded, mesh))
        loaded.derived["body"] = body
    return body


def load_experiment(loaded: LoadedConfig, mesh, need_force: bool = False,
                    need_markers: bool = False) -> tuple[ForceData | None, MarkerFile | None]:
    """Read and validate the experiment files named in the config (markers against the mesh)."""
    from rheosim.io.data import read_force, read_markers, read_options

    exp = loaded.config.experiment
    for need, key in ((need_force, "force"), (need_markers, "markers")):
        if need and (exp is None or getattr(exp, key) is None):
            raise ConfigError(f"{loaded.path}: experiment.{key} is required for this command "
                              f"(a {key} CSV, relative to the config file)")
    force = markers = None
    if exp is not None and exp.force is not None:
        force = read_force(loaded.resolve(exp.force), options=read_options(exp))
        force = _aligned(loaded, force)
        _check_overlap(loaded, force)
        _check_travel(loaded, force)
        _check_creep_force(loaded, force)
        _check_height(loaded, force)
        loaded.derived.setdefault("data_import", {})["experiment.force"] = {
            "file": str(force.path), **force.source}
        if need_force:
            check_compressive(force)
            from rheosim.commands.protocol import build_protocol

            if build_protocol(loaded).is_displacement_controlled:
                # the force is the observable: noise alone is no test (under force control the
                # applied force is flat by design and the plate position is observed)
                from rheosim.io.data import refuse_noise_only

                refuse_noise_only(force.path, force.force)
    if exp is not None and exp.markers is not None:
        markers = read_markers(loaded.resolve(exp.markers))
        if loaded.config.geometry.axisymmetric:
            markers = silhouette(markers)
        markers = check_marker_positions(markers, mesh, exp.marker_tolerance)
    return force, markers


def silhouette(markers: MarkerFile) -> MarkerFile:
    """Markers of a cylinder seen by a side camera, on the r–z section: x is the distance from
    the axis, so markers on the left of the silhouette (x < 0) are mirrored to |x| — in every
    state, so a marker keeps its side of the axis through the test."""
    from dataclasses import replace

    m = markers.markers
    mirror = (m.initial[:, 0] < 0)[:, None]
    flip = np.where(mirror, [-1.0, 1.0], [1.0, 1.0])
    return replace(markers, markers=replace(m, initial=m.initial * flip, held=m.held * flip,
                                            final=m.final * flip))


def _aligned(loaded: LoadedConfig, force: ForceData) -> ForceData:
    """The force record on the protocol's clock: ``experiment.time_offset`` added; without it,
    a schedule that starts with a plate-path file other than the force file must see the force
    record start at the protocol's start (t = 0, first touch), as the plate path does."""
    from dataclasses import replace

    offset = loaded.config.experiment.time_offset
    if offset is not None:
        return replace(force, time=force.time + offset)
    p = loaded.config.protocol
    if not p.is_schedule or p.steps[0].kind != "file":
        return force
    plate = loaded.resolve(p.steps[0].file)
    if plate.resolve() == force.path.resolve():
        return force
    dt = float(np.median(np.diff(force.time))) if force.time.size > 1 else 0.0
    if abs(force.time[0]) > 2.0 * dt + 1e-9:
        raise DataError(f"{force.path}: the force record starts at t = {force.time[0]:.6g} s, "
                        f"but the plate path {plate} (protocol.steps[0]) starts at 0 s (first "
                        "touch); expected the same time zero, or set experiment.time_offset "
                        f"(s added to the force times, e.g. {-force.time[0]:.6g})")
    return force


#: a force record covering less than this share of its protocol is a time-unit mix-up (a record
#: in s read as ms covers 0.1 %, in min read as s 1.7 %), not a test stopped early: a record cut
#: short is judged by the fits (poor: "the force record ends at ... but the hold ends at ...")
MIN_RECORD_SHARE = 0.025


def _check_overlap(loaded: LoadedConfig, force: ForceData) -> None:
    """The force record must be on the protocol's clock: at least two samples within the
    protocol's time span (t = 0 at first touch to its end)."""
    from rheosim.commands.protocol import build_protocol

    end = build_protocol(loaded).total_time
    t = force.time
    if np.count_nonzero((t >= 0.0) & (t <= end)) < 2:
        raise DataError(f"{force.path}: the force record spans t = {t[0]:.6g} to {t[-1]:.6g} s, "
                        f"the protocol of {loaded.path} 0 to {end:.6g} s: they do not overlap; "
                        "expected the record on the protocol's clock (t = 0 at first touch), "
                        "or set experiment.time_offset (s added to the force times)")
    covered = min(float(t[-1]), end) - max(float(t[0]), 0.0)
    if covered < MIN_RECORD_SHARE * end:
        column = (force.source.get("columns") or {}).get("time", "time")
        raise DataError(f"{force.path}: the force record covers {covered:.4g} s of the "
                        f"{end:.6g} s protocol ({covered / end:.2%}): is '{column}' in other "
                        "units? Expected times in the unit the header names (time_s, time_ms "
                        "or time_min)")


#: a record whose distance column leaves the protocol's plate path by more than this share of
#: the deepest travel (at least TRAVEL_FLOOR m) at over TRAVEL_SAMPLES of its samples is the
#: record of another program (a stroke reversed, another depth): a fit would fit a test that
#: was not run. The share leaves room for a clock ~1 s off at 1 mm/s over 3.5 mm, frame
#: compliance and a contact found a few samples early or late.
TRAVEL_SHARE = 0.25
TRAVEL_FLOOR = 5e-5
TRAVEL_SAMPLES = 0.01


def _check_travel(loaded: LoadedConfig, force: ForceData) -> None:
    """The record's plate travel (its distance column) must follow the protocol's plate path
    where the plate is displacement-controlled."""
    from rheosim.commands.protocol import build_protocol

    if force.distance is None:
        return
    protocol = build_protocol(loaded)
    t = force.time
    inside = (t >= 0.0) & (t <= protocol.total_time)
    planned = protocol.plate_displacement(t[inside])
    measured = force.distance[inside]
    known = np.isfinite(planned)       # force and release phases have no prescribed position
    if np.count_nonzero(known) < 2:
        return
    deepest = max(float(np.max(np.abs(planned[known]))), protocol.deepest_displacement)
    tol = max(TRAVEL_SHARE * deepest, TRAVEL_FLOOR)
    gap = np.abs(measured[known] - planned[known])
    off = gap > tol
    if np.count_nonzero(off) <= TRAVEL_SAMPLES * gap.size:
        return
    k = int(np.argmax(gap))
    at = t[inside][known][k]
    column = (force.source.get("columns") or {}).get("distance", "distance")
    raise DataError(f"{force.path}: column {column}: at t = {at:.6g} s the record's plate is at "
                    f"{measured[known][k] * 1e3:.4g} mm, but the protocol of {loaded.path} puts it "
                    f"at {planned[known][k] * 1e3:.4g} mm ({np.count_nonzero(off) / gap.size:.0%} "
                    f"of the samples differ by more than {tol * 1e3:.3g} mm); expected the "
                    "protocol the test ran (protocol.steps: depths, speeds, holds, their order)")


#: a creep step's recorded force (its median over the step: robust to the instrument's ramp to
#: the set force and to spikes) may differ from the protocol's by this share at most: the
#: engine applies the protocol's force, so the fitted moduli scale with any mismatch (5 %
#: passes a set force of 100 g written as 1 N, 2 %; a unit slip is 9.8 × or 1000 ×)
CREEP_FORCE_SHARE = 0.05


def _check_creep_force(loaded: LoadedConfig, force: ForceData) -> None:
    """The record's force must be the protocol's where the plate is force-controlled (creep):
    a protocol that holds 10 N over a record at 1 N fits constants 10 × too stiff, exit 0."""
    from rheosim.commands.protocol import build_protocol

    protocol = build_protocol(loaded)
    ends = protocol.phase_end_times
    starts = np.concatenate([[0.0], ends[:-1]])
    for phase, t0, t1 in zip(protocol.phases, starts, ends, strict=True):
        if phase.kind != "force":
            continue
        inside = (force.time > t0) & (force.time <= t1)
        if np.count_nonzero(inside) < 3:
            continue
        held = float(np.median(force.force[inside]))
        target = float(phase.plate_force)
        if abs(held - target) <= CREEP_FORCE_SHARE * abs(target):
            continue
        column = (force.source.get("columns") or {}).get("force", "force")
        raise DataError(f"{force.path}: column {column}: over {phase.name} ({t0:.6g}-{t1:.6g} s) "
                        f"the record's force is {held:.4g} N (median), but the protocol of "
                        f"{loaded.path} holds {target:.4g} N there; expected the force the test "
                        "held (protocol.steps: force, N, and the steps' order and times)")


def _check_height(loaded: LoadedConfig, force: ForceData) -> None:
    """A specimen height the file records must be geometry.height within 5 %."""
    h, height = force.specimen_height, loaded.config.geometry.height
    if h is not None and abs(h - height) > 0.05 * height:
        raise DataError(f"{force.path}: the file records a specimen height of {h * 1e3:.4g} mm, "
                        f"but geometry.height is {height * 1e3:.4g} mm "
                        f"({loaded.where(('geometry', 'height'))}); expected them within "
                        "5 % (the specimen of this export?)")


def import_rows(loaded: LoadedConfig) -> list[tuple[str, str]]:
    """Summary rows of how the experiment's records were read (instrument, columns, contact,
    tare, sign); none for rheosim's own format read as written."""
    from rheosim.io.contact import describe_source

    rows = []
    for key, source in loaded.derived.get("data_import", {}).items():
        rows += [(f"{key}: {label}", text) for label, text in describe_source(source)]
    return rows


def check_compressive(force: ForceData) -> None:
    """Refuse a force record a fit cannot use: no compressive (positive) force at all, or one
    whose largest magnitude is negative (compression written as negative)."""
    f = force.force
    peak, low = float(np.max(f)), float(np.min(f))
    if peak <= 0 and low == 0:
        raise DataError(f"{force.path}: the force column is zero everywhere; expected the "
                        "measured plate force, N (positive in compression)")
    if peak <= 0 or -low > 2 * peak:
        raise DataError(f"{force.path}: the force is mostly negative (from {low:.4g} to "
                        f"{peak:.4g} N); expected the plate force positive in compression "
                        "(flip the sign of the column)")


def marker_error(markers: MarkerFile, exc) -> DataError:
    """A fit layer's MarkerOutsideError as a one-line error naming the markers file's row."""
    k = exc.index
    line = markers.lines[k] if k < len(markers.lines) else f"marker {k + 1}"
    x, y = markers.markers.initial[k]
    return DataError(f"{markers.path}:{line}: columns x0,y0: marker at ({x:g}, {y:g}) m: {exc}")


def check_marker_positions(markers: MarkerFile, mesh, tolerance: float | None) -> MarkerFile:
    """Project the markers onto the body once and refuse those farther outside than
    ``experiment.marker_tolerance`` (m); returns the file with its ``projection`` set, which
    every fit step of the command then uses.

    Without a configured tolerance only gross outliers (farther than ``GROSS_FRACTION`` of the
    body's smaller side: a unit or coordinate mistake) are refused here; fit-shape then applies
    the tolerance derived from the marker noise (``rheosim.fit.markers``).
    """
    from dataclasses import replace

    from rheosim.errors import MarkerOutsideError
    from rheosim.fit.markers import GROSS_FRACTION, project_markers

    proj = project_markers(mesh, markers.markers.initial)
    x0, y0, x1, y1 = mesh.bounding_box
    _check_marker_span(markers, (x1 - x0, y1 - y0))
    try:
        if tolerance is not None:
            proj.check(float(tolerance), "experiment.marker_tolerance")
        else:
            proj.check(GROSS_FRACTION * min(x1 - x0, y1 - y0),
                       f"{GROSS_FRACTION:g} of the body's smaller side")
    except MarkerOutsideError as exc:
        raise marker_error(markers, exc) from None
    return replace(markers, projection=proj)


#: the markers' initial positions must span at least this share of the body's width or
#: height: markers in metres under a header in millimetres sat in a 60 µm × 20 µm patch of a
#: 60 × 20 mm block, all "inside" it, and fit-shape ran on them
MIN_MARKER_SPAN = 0.01


def _check_marker_span(markers: MarkerFile, body: tuple[float, float]) -> None:
    """DataError when the markers cover less than MIN_MARKER_SPAN of the body both across and
    up (two or more markers): a unit mistake, not a marker layout."""
    from rheosim.commands.numbers import quantity

    xy = np.asarray(markers.markers.initial, dtype=float)
    if xy.shape[0] < 2:
        return
    span = np.ptp(xy, axis=0)
    if np.all(span < MIN_MARKER_SPAN * np.asarray(body)):
        raise DataError(f"{markers.path}: the markers' initial positions span "
                        f"{quantity(float(span[0]), 'm')} × {quantity(float(span[1]), 'm')} of "
                        f"a {quantity(body[0], 'm')} × {quantity(body[1], 'm')} body; expected "
                        "them spread over it — are the columns' units right (a header in mm "
                        "over values in m?)")


def input_files(loaded: LoadedConfig, *extra: Path | str | None) -> list[Path]:
    """Every file a command reads: the config, its mesh and experiment files, and ``extra``."""
    c = loaded.config
    files = [loaded.path, *(Path(e) for e in extra if e is not None)]
    if c.geometry.mesh.file is not None:
        files.append(loaded.resolve(c.geometry.mesh.file))
    if c.experiment is not None:
        files += [loaded.resolve(p) for p in (c.experiment.force, c.experiment.markers)
                  if p is not None]
    return files


def fmt(value: float, unit: str, se: float | None = None, resolution: float = 0.0) -> str:
    """A summary value with its unit, as the report writes it (:func:`rheosim.commands.numbers.
    quantity`: an SI prefix for m, s, N, Pa, J; |value| below ``resolution`` as 0)."""
    from rheosim.commands.numbers import quantity

    return quantity(value, unit, se, resolution)


def check_mesh_size(loaded: LoadedConfig, mesh=None, steps: bool = True,
                    output: Path | str | None = None, solve: bool = True,
                    refine: int = 0) -> RunSize | None:
    """The run-size check (:mod:`rheosim.commands.runsize`): from the grid before the mesh is built
    (``mesh`` None), from the node count of a mesh read from a file after; ``refine``: the
    solve is on that many uniform refinements (continuum fits)."""
    from rheosim.commands.runsize import check_run_size

    from_file = loaded.config.geometry.mesh.file is not None
    if from_file != (mesh is not None):
        return None
    return check_run_size(loaded, None if mesh is None else mesh.n_nodes, steps, output, solve,
                          refine)


def stamp_h5(path: Path, loaded: LoadedConfig, inputs: list[Path]) -> None:
    """Add the provenance attributes (:mod:`rheosim.io.provenance`) to an HDF5 file's root."""
    import h5py

    from rheosim.io.provenance import hdf5_attrs

    with h5py.File(path, "a") as f:
        for key, value in hdf5_attrs(loaded, inputs).items():
            f.attrs[key] = value


def solver_options(loaded: LoadedConfig):
    """The config's ``solver:`` block as the FE engine's SolverOptions (the one place: every
    run of a config, simulate and the fits' checks, steps the same way, mass matrix included)."""
    from rheosim.fe.solver import SolverOptions

    s = loaded.config.solver
    return SolverOptions(dt=s.dt, rtol=s.rtol, atol=s.atol, mass=s.mass)


def simulate_config(loaded: LoadedConfig, mesh=None, progress: Progress = None, model=None,
                    poisson: float | None = None, sink=None, protocol=None, state_sink=None):
    """Run the FE simulation of a loaded config; return (mesh, SimulationResult, model).

    ``model`` (a ParallelModel) and ``poisson`` replace the config's material when given;
    ``sink`` receives the displacements instead of the result (``solver.simulate``);
    ``protocol``: the config's :func:`build_protocol` value when already resolved.
    """
    from rheosim.commands.protocol import build_protocol
    from rheosim.fe.solver import OutputOptions, simulate
    from rheosim.io.config import material_model

    cfg = loaded.config
    protocol = build_protocol(loaded) if protocol is None else protocol
    mesh = build_mesh(loaded, protocol) if mesh is None else mesh
    model = material_model(cfg.material) if model is None else model
    from rheosim.commands.feasibility import check_creep_depth

    check_creep_depth(loaded, protocol, build_body(loaded, mesh, protocol), model,
                      cfg.material.poisson if poisson is None else poisson)
    s = cfg.solver
    exp = cfg.experiment
    body = build_body(loaded, mesh, protocol)
    gamma = cfg.material.poisson if poisson is None else poisson
    output = OutputOptions(interval=s.output_interval,
                           final_time=_final_time(loaded, protocol,
                                                  exp.final_time if exp is not None else None))
    if cfg.material.strain == "finite":
        from rheosim.commands.strain import simulate_finite_config

        result = simulate_finite_config(loaded, (body, model, gamma, protocol),
                                        solver_options(loaded), output, progress, sink,
                                        state_sink)
        return mesh, result, model
    result = simulate(body, model, gamma, protocol, solver_options(loaded), output,
                      progress=progress, displacement_sink=sink)
    return mesh, result, model


def _final_time(loaded: LoadedConfig, protocol, final_time: float | None) -> float | None:
    """experiment.final_time, checked against the protocol's end (None: the end)."""
    end = protocol.total_time
    if final_time is not None and final_time > end * (1 + 1e-12):
        raise ConfigError(f"{loaded.where(('experiment', 'final_time'))}: final_time = "
                          f"{final_time:g} s is after the end of the protocol ({end:g} s)")
    return None if final_time is None else min(final_time, end)


def protocol_attrs(loaded: LoadedConfig, protocol) -> dict:
    """The protocol's numbers (SI) for results files and plots (``protocol``: its value):
    its kind, plate, phases and, for the paper's push-hold-release, its four numbers."""
    p = loaded.config.protocol
    out = {"kind": "schedule" if p.is_schedule else "push-hold",
           "plate_width": protocol.plate_width, "plate_center": protocol.plate_center,
           "phase_names": list(protocol.phase_names),
           "phase_kinds": [_kind(ph) for ph in protocol.phases],
           "phase_switches": [bool(ph.viscosity_switch) for ph in protocol.phases],
           "phase_end_times": np.asarray(protocol.phase_end_times, dtype=float)}
    if not p.is_schedule:
        out.update(speed=p.speed, push_time=p.push_time, hold_time=p.hold_time,
                   recovery_time=p.recovery_time)
    return out


def _kind(phase) -> str:
    """A phase's kind for results and plots: move split by direction ("down", "up")."""
    if phase.kind == "move":
        return "down" if phase.plate_velocity > 0 else "up"
    return phase.kind


def model_attrs(model, material) -> dict:
    """A parallel model's parameters (SI) for results files, with the strain measure it ran
    at (``strain``: small | finite) and, at finite strain, the springs' law."""
    out = {"E": list(model.E), "c": list(model.c), "alpha": list(model.alpha),
           "dashpot": model.dashpot, "dashpot_alpha": model.dashpot_alpha,
           "spring": model.spring, "poisson": material.poisson, "density": material.density,
           "strain": material.strain}
    if material.strain == "finite":
        st = material.stiffening
        out["stiffening_law"] = st.law if st is not None else "neo-hookean"
        out["stiffening_w"] = float(st.w) if st is not None else 0.0
    return out


def simulated_markers(res: Results) -> dict[str, np.ndarray] | None:
    """Simulated held and final positions of the measured markers, m, shape (M, 2) each.

    The FE displacement of the held and final shapes, interpolated with the element shape
    functions at the markers' measured initial positions (None without markers).
    """
    if res.markers is None:
        return None
    from rheosim.fe.mesh import TriMesh
    from rheosim.fit.markers import marker_operator, project_markers

    mesh = TriMesh(res.nodes, res.triangles)
    x0 = res.markers["initial"]
    W = marker_operator(mesh, project_markers(mesh, x0).points)  # projected once, both shapes
    return {key: x0 + W @ (shape - res.nodes)
            for key, shape in (("held", res.held_shape), ("final", res.final_shape))}


def write_plots(directory: Path | str, res: Results, stem: str = "",
                markers: dict[str, np.ndarray] | None = None) -> list[Path]:
    """Force (a schedule: force and plate position, and force against travel), shapes and mesh
    PNGs of a results object into ``directory``; the paths written. ``markers``: the
    simulated markers (:func:`simulated_markers`) when the caller has them already."""
    from rheosim.commands.plots import (
        plot_force,
        plot_force_distance,
        plot_mesh,
        plot_schedule,
        plot_shapes,
    )

    d = Path(directory)
    p = res.protocol
    schedule = p.get("kind") == "schedule"
    axisymmetric = res.section.get("kind") == "axisymmetric"
    extra = []
    if schedule:
        force = plot_schedule(d / f"{stem}force.png", res.time, res.plate_force,
                              res.plate_position, schedule_spans(p),
                              (res.experiment_time, res.experiment_force,
                               res.experiment_distance))
        if res.plate_position is not None:
            extra.append(plot_force_distance(d / f"{stem}force_distance.png",
                                             res.plate_position, res.plate_force,
                                             _measured_travel(res)))
    else:
        force = plot_force(d / f"{stem}force.png", res.time, res.plate_force, p["push_time"],
                           p["hold_time"], (res.experiment_time, res.experiment_force))
    return [
        force,
        plot_shapes(d / f"{stem}shapes.png", res.triangles, res.initial_shape,
                    _middle_shapes(res) if schedule else res.held_shape, res.final_shape,
                    res.markers, simulated_markers(res) if markers is None else markers,
                    title=("Initial, most compressed and final shapes" if schedule
                           else "Initial, held and final shapes", axisymmetric)),
        plot_mesh(d / f"{stem}mesh.png", res.nodes, res.triangles,
                  plate=(p["plate_center"] - p["plate_width"] / 2,
                         p["plate_center"] + p["plate_width"] / 2), axisymmetric=axisymmetric),
        *extra,
    ]


def _middle_shapes(res: Results) -> list[tuple[str, str, np.ndarray]]:
    """A schedule's outlines between initial and final: the most compressed shape, and the
    held one (at the release) where it differs from the final and the most compressed."""
    out = []
    deepest = most_compressed(res)
    if deepest is not None:
        out.append(("compressed", *deepest))
    size = float(np.ptp(res.nodes)) or 1.0
    others = [res.final_shape] + ([deepest[1]] if deepest is not None else [])
    if all(np.max(np.abs(res.held_shape - o)) > 1e-9 * size for o in others):
        out.append(("held", "held (at the release)", res.held_shape))
    return out


def _measured_travel(res: Results) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(measured plate travel m, measured force N): the file's distance column, else the
    simulated plate position at the measured times; (None, None) without measured force."""
    if res.experiment_time is None or res.experiment_force is None:
        return None, None
    if res.experiment_distance is not None:
        return res.experiment_distance, res.experiment_force
    if res.plate_position is None:
        return None, None
    return (np.interp(res.experiment_time, res.time, res.plate_position),
            res.experiment_force)


def most_compressed(res: Results) -> tuple[str, np.ndarray] | None:
    """(label, node positions m) of the most compressed stored shape of a schedule: the phase
    end (``/shapes/steps``) with the largest plate displacement, if within 10 % of the
    record's deepest; else the stored displacement frame at the largest plate displacement
    (the label says so); None if neither is stored."""
    if res.plate_position is None:
        return None
    depth = np.where(np.isfinite(res.plate_position), res.plate_position, -np.inf)
    ends = [float(e) for e in res.protocol["phase_end_times"]] if res.phase_shapes else []
    at = np.interp(ends, res.time, depth) if ends else np.array([])
    deepest = float(np.max(depth, initial=-np.inf))
    # a phase end is the most compressed shape only near the deepest point of the record (a
    # {file: ...} path is one phase, whose end may be the plate lifted clear of the top)
    if at.size and np.isfinite(np.max(at)) and np.max(at) >= 0.9 * deepest > 0:
        top = float(np.max(at))
        # the first of equal depths (a path that ends above the top has every phase end < 0)
        k = int(np.flatnonzero(at >= top - 1e-9 * max(abs(top), 1e-12))[0])
        name = list(res.phase_shapes)[k]
        return (f"most compressed (end of {name}, d = {1e3 * at[k]:.3g} mm)",
                res.phase_shapes[name])
    if res.displacement is not None and len(res.displacement):
        at = np.interp(res.output_time, res.time, depth)
        k = int(np.argmax(at))
        return (f"most compressed stored frame (t = {res.output_time[k]:.3g} s, d = "
                f"{1e3 * at[k]:.3g} mm)", res.nodes + res.displacement[k])
    return None


def schedule_spans(protocol: dict) -> list[tuple[str, str, float, float]]:
    """(name, kind, start, end) of every phase of a results file's protocol attrs."""
    ends = [float(e) for e in protocol["phase_end_times"]]
    return list(zip(protocol["phase_names"], protocol["phase_kinds"], [0.0, *ends[:-1]], ends,
                    strict=True))
