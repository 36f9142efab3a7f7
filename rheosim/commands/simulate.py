"""``rheosim simulate``: the FE push-hold-release (or any protocol) run of a config → HDF5 results
(+ PNG plots)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rheosim.commands.common import (
    PLOT_NAMES,
    Progress,
    Summary,
    build_body,
    build_mesh,
    check_mesh_size,
    fmt,
    import_rows,
    input_files,
    load_experiment,
    model_attrs,
    protocol_attrs,
    simulate_config,
    write_plots,
)
from rheosim.commands.export import (
    FIELD_NAMES,
    FiniteOutputs,
    close_fields,
    close_finite_fields,
    curve_columns,
    experiment_columns,
    material_parts,
    open_fields,
    open_finite_fields,
    switch_schedule,
)
from rheosim.commands.protocol import build_protocol
from rheosim.commands.regions import region_attrs
from rheosim.commands.strain import is_finite
from rheosim.errors import ConfigError, naming_the_config
from rheosim.io.config import load_config
from rheosim.io.outputs import OutputSet
from rheosim.io.results import (
    H5_LIBVER,
    DisplacementSink,
    Results,
    check_output_dir,
    check_output_file,
    write_results_into,
)


@naming_the_config
def run_simulate(config: Path | str, output: Path | str, plots: Path | str | None = None,
                 material: Path | str | None = None, overrides: Sequence[str] = (),
                 progress: Progress = None, fields: Path | str | None = None) -> Summary:
    """``rheosim simulate``: FE push-hold-release run → HDF5 results (+ PNG plots, + fields).

    ``material`` is a fit file whose ``material:`` block replaces the config's material;
    ``fields`` a folder for the ParaView fields and curve CSVs (:mod:`rheosim.commands.export`),
    written from the solver's output events beside the results file's displacements.
    """
    from rheosim.io.provenance import hdf5_attrs

    loaded = load_config(config, overrides, material=material)
    finite = is_finite(loaded)
    inputs = input_files(loaded, material)
    check_output_file(output, "--output", inputs, kind="hdf5")
    if plots is not None:
        check_output_dir(plots, "--plots", PLOT_NAMES)
        if os.path.realpath(plots) == os.path.realpath(output):
            raise ConfigError(f"--plots {plots}: is also the --output file; expected a folder "
                              "of its own for the PNGs, e.g. plots/")
    if fields is not None:
        check_output_dir(fields, "--fields", FIELD_NAMES)
    size = check_mesh_size(loaded, None, output=output)
    protocol = build_protocol(loaded)
    mesh = build_mesh(loaded, protocol)
    body = build_body(loaded, mesh, protocol)
    size = check_mesh_size(loaded, mesh, output=output) or size
    force, markers = load_experiment(loaded, mesh)  # data errors before the long run
    attrs = {"material_file": str(material or ""), **hdf5_attrs(loaded, inputs)}
    import h5py

    with OutputSet() as out:  # the results file, plots and fields folders: all or none
        plot_dir = out.folder(plots, "--plots") if plots is not None else None
        field_dir = out.folder(fields, "--fields") if fields is not None else None
        tmp = out.file(output)
        with h5py.File(tmp, "w", libver=H5_LIBVER) as f:  # large runs (and --fields) stream
            streamed = size is not None and size.streamed
            writer, states = None, None
            if finite:  # the states behind the shapes, for export; the fields as they come
                sink = DisplacementSink(f, mesh.n_nodes) if streamed else None
                writer = (open_finite_fields(field_dir, mesh, body.section_of) if field_dir
                          else None)
                states = FiniteOutputs(f, writer)
            else:
                sink = DisplacementSink(f, mesh.n_nodes) if streamed or field_dir else None
                writer = (open_fields(field_dir, mesh.nodes, mesh.triangles, body.section_of,
                                      loaded.config.material.poisson) if field_dir else None)
            try:
                mesh, sim, model = simulate_config(loaded, mesh, progress,
                                                   sink=_tee(sink, None if finite else writer),
                                                   protocol=protocol, state_sink=states)
            except BaseException:
                if writer is not None:
                    writer.close()
                raise
            res = Results(
                nodes=mesh.nodes, triangles=mesh.triangles, time=sim.time,
                plate_force=sim.plate_force, output_time=sim.output_time,
                displacement=sim.displacement, initial_shape=sim.initial_shape,
                held_shape=sim.held_shape, final_shape=sim.final_shape,
                model=model_attrs(model, loaded.config.material),
                protocol=protocol_attrs(loaded, protocol),
                experiment_time=None if force is None else force.time,
                experiment_force=None if force is None else force.force,
                markers=None if markers is None else {
                    "initial": markers.markers.initial, "held": markers.markers.held,
                    "final": markers.markers.final},
                attrs=attrs, **_force_grid(sim, loaded.config.solver.force_interval),
                plate_position=_plate_position(sim, protocol), contact_width=sim.contact_width,
                phase_shapes=None if sim.phase_shapes is None else dict(
                    zip(protocol.phase_names, sim.phase_shapes, strict=True)),
                experiment_distance=None if force is None else force.distance,
                section={"kind": body.section, "thickness": body.thickness},
                regions=region_attrs(body),
                # the force's own interpolant at the measured times, not a chord: what the
                # force RMSE over the whole run compares (here and in report)
                simulated_force=None if force is None else sim.force_at(force.time),
            )
            write_results_into(f, res, config_path=str(loaded.path))
        if writer is not None and finite:
            close_finite_fields(field_dir, writer, curve_columns(res), experiment_columns(res))
        elif writer is not None:
            close_fields(field_dir, writer, sim.output_time, (
                model, loaded.config.material.poisson, switch_schedule(
                    protocol.phase_end_times, [p.viscosity_switch for p in protocol.phases]),
                material_parts(model, loaded.config.material.poisson, res.regions,
                               mesh.n_elements)),
                curve_columns(res), experiment_columns(res))
        written = write_plots(plot_dir, res) if plot_dir is not None else []
    outputs = [Path(output)] + [Path(plots) / p.name for p in written]
    outputs += [Path(fields) / n for n in FIELD_NAMES[:3]] if fields else []
    top = np.max(mesh.nodes[:, 1])
    rows = [("section", body.section_of.describe()),
            ("nodes / triangles", f"{mesh.n_nodes} / {mesh.n_elements}"),
            ("time steps (rejected)", f"{sim.counts.accepted} ({sim.counts.rejected})"),
            ("peak plate force", fmt(float(np.max(sim.plate_force)), "N")),
            *(_step_rows(sim, protocol) if loaded.config.protocol.is_schedule
              else [("force at end of hold", fmt(_force_at(sim, protocol), "N"))]),
            ("residual depth (top, final)",
             fmt(float(top - np.min(sim.final_shape[mesh.nodes[:, 1] >= top - 1e-12, 1])), "m"))]
    if size is not None:
        rows.append(("memory estimated before the run",
                     f"{size.memory / 2**20:.4g} MB"
                     + (" (displacements streamed to the file)" if size.streamed else "")))
    if force is not None:
        from rheosim.fit.stats import RMSE_NAMES, rmse

        rows.append((RMSE_NAMES["force-run"], fmt(rmse(res.simulated_force, force.force), "N")))
    from rheosim.commands.strain import small_strain_warnings

    return Summary("simulate", [*rows, *import_rows(loaded)], outputs,
                   small_strain_warnings(loaded, protocol))


def _tee(*sinks):
    """One displacement sink feeding every given one (None: none given)."""
    given = [s for s in sinks if s is not None]
    if len(given) <= 1:
        return given[0] if given else None

    def sink(j: int, u: np.ndarray) -> None:
        for s in given:
            s(j, u)

    return sink


def _force_grid(sim, interval: float | None) -> dict:
    """The plate force on a uniform grid (solver.force_interval) for the results file."""
    if interval is None:
        return {}
    end = float(sim.time[-1])
    t = np.arange(0.0, end * (1 + 1e-12), interval)
    return {"force_grid_time": t, "force_grid": sim.force_at(t)}


def _force_at(sim, protocol) -> float:
    # just before the release: at t_p + t_h itself the stored sample may already be unloaded
    t = protocol.release_time * (1 - 1e-9)
    return float(sim.force_at(np.array([t]))[0])


def _plate_position(sim, protocol) -> np.ndarray:
    """The plate's displacement at the force samples, m (the engine's where it solved for it,
    else the prescribed history; NaN once the plate is taken away)."""
    if sim.plate_position is not None:
        return sim.plate_position
    return protocol.plate_displacement(sim.time)


#: plate positions below this fraction of the deepest are rounding noise (shown as 0)
LENGTH_ROUNDING = 1e-9
MAX_STEP_ROWS = 12  # a long schedule's summary shows its first steps; the file has them all


def _step_rows(sim, protocol) -> list[tuple[str, str]]:
    """Plate force, position and contact width at the end of each step (summary rows)."""
    rows = []
    ends = protocol.phase_end_times
    k = np.searchsorted(sim.time, ends * (1 - 1e-12), side="left")
    k = np.minimum(k, sim.time.size - 1)
    position = _plate_position(sim, protocol)
    width = sim.contact_width if sim.contact_width is not None else np.zeros_like(sim.time)
    finite = position[np.isfinite(position)]
    tiny = LENGTH_ROUNDING * max(float(np.max(np.abs(finite))) if finite.size else 0.0, 1e-300)
    for name, j in list(zip(protocol.phase_names, k, strict=True))[:MAX_STEP_ROWS]:
        d = position[j]
        where = "plate away" if not np.isfinite(d) else f"d = {fmt(d, 'm', resolution=tiny)}"
        rows.append((f"end of {name}", f"F = {fmt(sim.plate_force[j], 'N')}, {where}, contact "
                     f"{fmt(width[j], 'm')}"))
    if len(ends) > MAX_STEP_ROWS:
        rows.append(("further steps", f"{len(ends) - MAX_STEP_ROWS} (in the results file)"))
    return rows
