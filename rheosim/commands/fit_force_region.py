"""``rheosim fit-force`` with ``fit.region: NAME``: one material region's constants by the FE in
the loop (:class:`rheosim.fit.fe_loop.RegionFEForward`), every other material held at the
config's values.

A body with regions has no one plate-force factor g nor one relaxation structure, so the
analytic and 1D-contact routes do not apply: each residual is an FE run of the config's body
(the given mesh) with the region's trial constants, on fixed steps (``solver.dt``, or
DEFAULT_STEPS per shortest phase) so the observables are smooth in the parameters. The fitted
layout (Maxwell layers, parallel dashpot, spring) is the region's ``branches`` in the config,
which are also the start. Observables as the schedule routes': plate force where the plate is
displacement-controlled, plate position where force-controlled, nothing after a release. The
constants are the FE model's on this mesh (``fit.mesh`` continuum is not extrapolated here).
"""

from __future__ import annotations

from pathlib import Path

from rheosim.commands import numbers
from rheosim.commands.common import (
    Summary,
    build_body,
    build_mesh,
    fmt,
    import_rows,
    input_files,
    load_experiment,
    solver_options,
    status_text,
)
from rheosim.commands.fit_checks import fit_quality, schedule_fit_facts
from rheosim.commands.fitting import finish_fit, fit_header
from rheosim.commands.protocol import build_protocol
from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig, branches_model, material_block, material_model
from rheosim.io.results import write_yaml

#: fixed steps per shortest phase when the config sets no ``solver.dt``
DEFAULT_STEPS = 20


def run_region_fit(loaded: LoadedConfig, output: Path | str, request, progress=None) -> Summary:
    """The ``fit.region`` branch of ``run_fit_force`` (module docstring); config loaded and the
    output checked. ``request``: the command's ``ForceRequest`` (free fits only)."""
    from dataclasses import replace

    from rheosim.commands.fit_force_schedule import observations
    from rheosim.fit.fe_loop import FEForward, LoopOptions, RegionFEForward, fit_force_fe

    cfg = loaded.config
    name = cfg.fit.region
    specs = cfg.material.regions or []
    index = next((k for k, r in enumerate(specs) if r.name == name), None)
    if index is None:
        raise ConfigError(f"{loaded.where(('fit', 'region'))}: no region {name!r}; expected "
                          f"one of material.regions' names {[r.name for r in specs]}")
    if request.viscosity_sum is not None or request.dual_moduli or cfg.fit.mode not in (
            "auto", "free"):
        raise ConfigError(f"{loaded.where(('fit', 'region'))}: a region's constants are fitted "
                          "freely (FE in the loop); expected fit.mode auto or free, no "
                          "--viscosity-sum or --dual-moduli")
    protocol = build_protocol(loaded)
    mesh = build_mesh(loaded, protocol)
    force, _ = load_experiment(loaded, mesh, need_force=True)
    body = build_body(loaded, mesh, protocol)
    data = observations(protocol, force)
    solver = solver_options(loaded)
    if solver.dt is None:
        solver = replace(solver, dt=min(p.duration for p in protocol.phases) / DEFAULT_STEPS)
    start = branches_model(specs[index].branches)
    forward = RegionFEForward(FEForward(body, cfg.material.poisson, protocol, solver, data.time,
                                        data.kind), name, material_model(cfg.material))
    loop = fit_force_fe(forward, data, start, LoopOptions(), progress)
    fit: dict = {**fit_header(loaded, "force"), "mode": "free", "route": "fe-in-the-loop",
                 "region": name, "poisson": float(specs[index].poisson),
                 "poisson_source": "config", "protocol": "schedule" if
                 cfg.protocol.is_schedule else "push-hold",
                 "why_route": "material regions: no one plate-force factor g or relaxation "
                              f"structure; region {name!r} fitted with the FE in the loop, the "
                              "other materials held", "dt": float(solver.dt)}
    fit["force"] = {**loop.to_dict(), "note": "the FE model's constants of the region on the "
                    "given mesh (no continuum extrapolation), the other materials held"}
    fit["selfcheck"] = None
    warnings, reasons = fit_quality(schedule_fit_facts(loop, data),
                                    cfg.fit.bounds.relaxation_time, None)
    fit["warnings"] = warnings
    fit["status"] = "poor" if reasons else "ok"
    fit["status_reasons"] = reasons
    finish_fit(fit, loaded, input_files(loaded))
    material = cfg.material.model_dump(exclude_none=True)
    block = material_block(loop.model, specs[index].density, specs[index].poisson)
    material["regions"][index]["branches"] = block["branches"]
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force (region {name}, fe-in-the-loop) of {loaded.path}")
    rows = [("mode / route", f"free / fe-in-the-loop (region {name})"),
            ("why this route", fit["why_route"])]
    for pname, v, se in zip(loop.parameter_names, loop.values, loop.standard_errors,
                            strict=True):
        rows.append((pname, f"{numbers.value(v, se)} {'Pa' if pname.startswith('E') else 'Pa·s'}"))
    for kind, value in loop.rmse.items():
        label, unit = ("force", "N") if kind == 0 else ("plate-position", "m")
        rows.append((f"{label} RMSE / noise", f"{fmt(value, unit)} / "
                     f"{fmt(loop.noise[kind], unit)}"))
    rows += [("FE runs / wall time", f"{loop.n_fe_runs} / {fmt(loop.wall_time, 's')}"),
             *import_rows(loaded),
             ("fit status", status_text(fit["status"], reasons))]
    return Summary(f"fit-force (region {name}, fe-in-the-loop)", rows, [Path(output)],
                   fit["warnings"], status=fit["status"])
