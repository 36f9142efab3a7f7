"""``rheosim fit-force`` on a schedule of steps (``protocol.steps``): the route each fit takes.

* **analytic** — every step displacement-controlled and the fitted model's 1D stress never
  tensile (the whole plate stays in contact): F(t) = g · σ_1D(d(t)), the paper's Eqs. 31-33
  generalised to any plate history (``rheosim.fit.force.fit_force_schedule``), g at the
  continuum (``fit.mesh: continuum``) or on the given mesh;
* **fe-in-the-loop** — the plate lifts off (the fitted 1D stress turns tensile) or a step is
  force-controlled (creep): Levenberg-Marquardt with the FE model on the given mesh in the
  loop (``rheosim.fit.fe_loop``), warm-started by the analytic fit to the curve before the
  first lift-off or, for creep, by the 1D creep fit. The observables are the plate force where
  the plate is displacement-controlled and the plate position (the force file's ``distance``
  column) where it is force-controlled; samples after a release carry no information and are
  left out. The moduli fitted on the given mesh are then scaled by g_mesh/g (g: the continuum's
  in ``fit.mesh: continuum``), the factor by which the mesh is too stiff, so that they are the
  specimen's constants; the mesh uncertainty of g enters the 95 % intervals.

Modes: free (the default) and ``--viscosity-sum`` (analytic route only). The dual-moduli and
joint fits and Σc from a shape fit need the paper's push-hold test and are refused.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from rheosim.commands.common import Summary, fmt, input_files
from rheosim.commands.fit_force import ForceRequest, _force_run, _ForceRun
from rheosim.commands.fitting import (
    finish_fit,
    fit_header,
    fit_options,
    mesh_check_block,
    parameter_rows,
)
from rheosim.errors import ConfigError, DataError, FitError
from rheosim.io.config import LoadedConfig, material_block
from rheosim.io.results import write_yaml

#: Most layers of an FE-in-the-loop fit (each costs two FE runs per Jacobian).
MAX_LOOP_LAYERS = 3
#: A force step rings: the dynamic body (Eq. 29) vibrates at its lowest elastic mode, period
#: ~4H/c with c = √(E_inst/ρ), until the steps' damping removes it (measured: < 1e-3 of the
#: creep depth after ~12 periods). Its amplitude depends on the mesh and on how fast the
#: instrument really applied the force, not on the material's viscous constants: plate-position
#: samples within this many periods after a force step starts are left out of the fit.
RINGING_PERIODS = 15.0


def run_schedule_fit(loaded: LoadedConfig, output: Path | str, shape_fit: Path | str | None,
                     request: ForceRequest, progress=None) -> Summary:
    """The schedule branch of ``run_fit_force`` (module docstring); config already loaded and
    the output checked."""
    run = _force_run(loaded, shape_fit, request)
    if run.mode not in ("free", "viscosity-sum"):
        raise ConfigError(f"fit mode '{run.mode}' needs the paper's push-hold test (protocol "
                          "speed, push_time, hold_time, recovery_time); this config runs a "
                          f"schedule of steps ({loaded.where(('protocol', 'steps'))}): use "
                          "--free or --viscosity-sum VALUE")
    protocol = run.prep.protocol
    data = _observations(run)
    fit: dict = {**fit_header(loaded, "force"), "mode": run.mode, "poisson": float(run.gamma),
                 "poisson_source": str(shape_fit) if run.shape is not None else "config",
                 "protocol": "schedule"}
    analytic = None
    if protocol.is_displacement_controlled:
        analytic = _analytic(run, request)
    if progress:
        progress(0.2)
    if analytic is not None and analytic.contact.full_contact:
        model, rows, force_block, warnings = _analytic_result(run, analytic)
        fit["route"] = "analytic"
        fit["selfcheck"] = _selfcheck(run, model, data) if request.selfcheck else None
        rows += _selfcheck_rows(fit["selfcheck"], request.selfcheck)
    else:
        if request.viscosity_sum is not None:
            raise ConfigError("--viscosity-sum: the plate lifts off or a step is force-"
                              "controlled, so the fit needs the FE model in the loop, which "
                              "fits Σc freely; drop --viscosity-sum")
        loop, scale, excluded = _fe_loop(run, data, analytic, progress)
        model, rows, force_block, warnings = _loop_result(run, loop, scale)
        fit["route"] = "fe-in-the-loop"
        if excluded["n_samples"]:
            fit["excluded_after_force_steps"] = excluded
            rows.append(("samples left out after force steps (ringing)",
                         f"{excluded['n_samples']} in {excluded['window_s']:.3g} s"))
    fit["force"] = force_block
    fit["why_route"] = _why(protocol, analytic)
    fit["warnings"] = warnings
    finish_fit(fit, loaded, input_files(loaded, shape_fit))
    material = material_block(model, loaded.config.material.density, run.gamma)
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force ({run.mode}, {fit['route']}) of {loaded.path}")
    rows = [("mode / route", f"{run.mode} / {fit['route']}"), ("why this route", fit["why_route"]),
            ("Poisson's ratio γ", f"{run.gamma:.4f}"), ("plate-force factor g", fmt(run.g, "m")),
            *rows]
    return Summary(f"fit-force ({run.mode}, {fit['route']})", rows, [Path(output)], warnings)


def _why(protocol, analytic) -> str:
    if not protocol.is_displacement_controlled:
        names = ", ".join(p.name for p in protocol.phases if p.kind == "force")
        return f"force-controlled steps ({names}): the plate position is an unknown"
    if analytic is not None and analytic.contact.full_contact:
        return "every step displacement-controlled and the plate never lifts off"
    when = getattr(analytic.contact, "lift_off_time", None)
    return ("the fitted model's 1D stress turns tensile"
            + (f" at t = {when:.4g} s" if when is not None else "") + ": the plate lifts off")


def _observations(run: _ForceRun):
    """The measured observables: force where the plate is displacement-controlled, plate
    position where force-controlled; nothing after a release."""
    from rheosim.fit.fe_loop import FORCE, POSITION, Observations

    protocol, force = run.prep.protocol, run.prep.force
    t = force.time
    ends = protocol.phase_end_times
    k = np.minimum(np.searchsorted(ends, t * (1 - 1e-12), side="left"), ends.size - 1)
    kinds = np.array([p.kind for p in protocol.phases])[k]
    use = (kinds != "release") & (t <= ends[-1])
    creep = kinds == "force"
    if np.any(creep & use) and force.distance is None:
        raise DataError(f"{force.path}: the protocol has force-controlled steps (creep), whose "
                        "measured quantity is the plate position; expected a distance_mm (or "
                        "distance_m) column")
    values = np.where(creep, force.distance if force.distance is not None else 0.0,
                      force.force)
    kind = np.where(creep, POSITION, FORCE)
    try:
        return Observations.build(t[use], values[use], kind[use])
    except FitError as exc:
        raise DataError(f"{force.path}: {exc}") from None


def _selfcheck(run: _ForceRun, model, data) -> dict:
    """FE re-simulation of an analytic fit on the given mesh: its force against the measured
    one where it was fitted (the analytic route assumes the whole plate in contact; this shows
    what the FE model, with its unilateral contact and inertia, makes of the fitted model)."""
    from rheosim.commands.common import simulate_config

    _, sim, _ = simulate_config(run.loaded, run.prep.mesh, model=model, poisson=run.gamma,
                                protocol=run.prep.protocol, sink=lambda j, u: None)
    err = sim.force_at(data.time) - data.values
    rmse = float(np.sqrt(np.mean(err**2)))
    g_mesh = float(run.prep.quasi.plate_force_factor(run.gamma))
    return {"fe_force_rmse": rmse,
            "fe_force_rmse_relative": rmse / float(np.max(np.abs(data.values))),
            "given_mesh_stiffness": g_mesh / run.g - 1.0}


def _selfcheck_rows(check: dict | None, asked: bool) -> list[tuple[str, str]]:
    if check is None:
        return [("FE re-simulation", "skipped (--no-check)" if not asked else "none")]
    return [("FE re-simulation: force RMSE", fmt(check["fe_force_rmse"], "N")),
            ("FE re-simulation: force RMSE / peak", f"{check['fe_force_rmse_relative']:.4g}"),
            ("FE re-simulation runs on the given mesh",
             f"its g is {100 * check['given_mesh_stiffness']:+.2f} % off the continuum "
             "constants' (part of the error above)")]


def _analytic(run: _ForceRun, request: ForceRequest):
    """The analytic route's fit (lift-off allowed: checked by the caller)."""
    from rheosim.fit.force import ForceErrors, fit_force_schedule

    force = run.prep.force
    keep = force.time <= run.prep.protocol.release_time
    return fit_force_schedule(force.time[keep], force.force[keep], run.g, run.prep.protocol,
                              fit_options(run.loaded, run.n), request.viscosity_sum,
                              ForceErrors(g_se=run.g_se, g_mesh_se=run.g_mesh_se),
                              allow_lift_off=True)


def _analytic_result(run: _ForceRun, ff):
    rows = [*parameter_rows(ff), ("force RMSE / R²", f"{ff.rmse:.4g} N / {ff.r_squared:.6f}"),
            ("starts reaching the best fit", f"{ff.n_reached_best} of {ff.n_starts}")]
    block = ff.to_dict()
    check = mesh_check_block(ff)
    if check is not None:
        block["mesh_check"] = check
    return ff.model, rows, block, list(ff.warnings)


def _fe_loop(run: _ForceRun, data, analytic, progress=None):
    """The FE-in-the-loop fit on the given mesh and the factor g_mesh/g of its moduli."""
    from rheosim.fe.solver import Body, SolverOptions
    from rheosim.fit.fe_loop import FEForward, LoopOptions, fit_force_fe

    cfg = run.loaded.config
    if run.n > MAX_LOOP_LAYERS:
        raise ConfigError(f"{run.loaded.where(('fit', 'layers'))}: {run.n} layers; the FE-in-"
                          f"the-loop fit takes at most {MAX_LOOP_LAYERS}")
    start = _start(run, data, analytic)
    data, excluded = _without_ringing(run, data, start)
    s = cfg.solver
    forward = FEForward(Body(run.prep.mesh, cfg.geometry.thickness, cfg.material.density),
                        run.gamma, run.prep.protocol,
                        SolverOptions(dt=s.dt, rtol=s.rtol, atol=s.atol, mass=s.mass),
                        data.time, data.kind)
    loop = fit_force_fe(forward, data, _within_record(start, data.time), LoopOptions(),
                        (lambda f: progress(0.2 + 0.75 * f)) if progress else None)
    g_mesh = float(run.prep.quasi.plate_force_factor(run.gamma))
    return loop, g_mesh / run.g, excluded


def _within_record(model, time: np.ndarray):
    """The start model with its relaxation times clipped to what the record can show, between
    two sample intervals and its length (a warm start fitted to part of the curve may put a
    layer's τ far beyond: a start that far off the rest of the curve stalls the FE loop)."""
    from dataclasses import replace as _replace

    dt = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    tau = np.clip(np.asarray(model.c) / np.asarray(model.E), 2.0 * dt, float(np.ptp(time)))
    return _replace(model, c=tuple(np.asarray(model.E) * tau))


def _without_ringing(run: _ForceRun, data, start):
    """The observations without the plate positions of the first RINGING_PERIODS periods of
    the lowest elastic mode after each force step's start (period from the start model's
    instantaneous modulus and the density); (observations, {window_s, n_samples})."""
    from rheosim.fit.fe_loop import POSITION, Observations

    cfg = run.loaded.config
    e_inst = float(np.sum(start.E) + start.spring)
    period = 4.0 * cfg.geometry.height / np.sqrt(e_inst / cfg.material.density)
    window = RINGING_PERIODS * period
    protocol = run.prep.protocol
    starts = np.concatenate([[0.0], protocol.phase_end_times[:-1]])
    drop = np.zeros(data.time.size, dtype=bool)
    for phase, t0 in zip(protocol.phases, starts, strict=True):
        if phase.kind == "force":
            drop |= (data.kind == POSITION) & (data.time >= t0) & (data.time < t0 + window)
    kept = Observations(data.time[~drop], data.values[~drop], data.kind[~drop],
                        data.sigma[~drop])
    return kept, {"window_s": float(window), "n_samples": int(drop.sum()),
                  "why": "the ringing of the body after a force step (lowest elastic mode, "
                         f"{RINGING_PERIODS:g} periods of 4H/√(E_inst/ρ))"}


def _start(run: _ForceRun, data, analytic):
    """Start model for the FE loop: the analytic fit to the curve before the first lift-off;
    for a schedule that starts with a force step, the 1D creep fit of that step; for one that
    reaches its first force step through displacement-controlled steps, the analytic fit to
    those (its relaxation times then clipped to the record by the caller)."""
    from rheosim.fit.fe_loop import warm_start
    from rheosim.fit.schedule import DisplacementSchedule

    protocol, force = run.prep.protocol, run.prep.force
    options = fit_options(run.loaded, run.n)
    if analytic is not None:
        return warm_start(force.time, force.force, run.g, protocol, options)
    ends = protocol.phase_end_times
    if protocol.phases[0].kind == "force":
        return _creep_start(run, data, float(ends[0]))
    k = next(i for i, p in enumerate(protocol.phases) if p.kind == "force")
    t0 = float(ends[k - 1])
    keep = force.time < t0
    if keep.sum() < 20:
        raise DataError(f"{force.path}: {int(keep.sum())} force samples before the first force "
                        f"step ({protocol.phases[k].name}, t = {t0:g} s); the FE-in-the-loop "
                        "fit starts from an analytic fit to them and needs at least 20")
    knots = np.union1d(np.linspace(0.0, t0, 513), ends[:k])
    schedule = DisplacementSchedule(knots, protocol.plate_displacement(knots))
    return warm_start(force.time[keep], force.force[keep], run.g, schedule, options)


def _creep_start(run: _ForceRun, data, duration: float):
    """A 1D creep fit (``OneDForward``: the position under the measured force, applied from
    rest) to the first step, a force step of ``duration`` s, from moduli set by the
    instantaneous compliance and relaxation times spread over the step."""
    from rheosim.fit.fe_loop import POSITION, LoopOptions, Observations, OneDForward, fit_force_fe
    from rheosim.physics.models import ParallelModel

    force = run.prep.force
    sel = (data.kind == POSITION) & (data.time <= duration)
    t, d = data.time[sel], data.values[sel]
    f = np.interp(t, force.time, force.force)
    d0 = max(float(np.median(d[: max(3, d.size // 50)])), 1e-12)
    total = float(np.median(f)) / (run.g * d0)  # Σ E_i from the instantaneous compliance
    tau = np.geomspace(duration / 30.0, 3.0 * duration, run.n)
    start = ParallelModel(E=tuple(total / run.n * np.ones(run.n)),
                          c=tuple(total / run.n * tau))
    one_d = OneDForward(run.g, t, np.full(t.size, POSITION), plate_force=f)
    fit = fit_force_fe(one_d, Observations(t, d, data.kind[sel], data.sigma[sel]), start,
                       LoopOptions(max_iter=60))
    return fit.model


def _loop_result(run: _ForceRun, loop, scale: float):
    """The loop's model scaled to the specimen's constants, rows and the fit-file block."""
    model = _scaled(loop.model, scale)
    mesh_rel = run.g_mesh_se / run.g if run.g > 0 else 0.0
    rel = np.hypot(loop.standard_errors / loop.values, run.g_se / run.g)
    values = loop.values * scale
    # log-normal intervals (the fit is in log θ), widened by the mesh uncertainty of g
    width = np.exp(1.959964 * np.hypot(rel, mesh_rel))
    lows, highs = values / width, values * width
    rows = []
    for name, v, r, lo, hi in zip(loop.parameter_names, values, rel, lows, highs, strict=True):
        unit = "Pa" if name.startswith("E") else "Pa·s"
        rows.append((name, f"{v:.4e} ± {r * v:.2e} {unit}  [95 %: {lo:.4e}, {hi:.4e}]"))
    for kind, value in loop.rmse.items():
        rows.append(("force RMSE" if kind == 0 else "plate-position RMSE",
                     fmt(value, "N" if kind == 0 else "m")))
    rows += [("FE runs / LM iterations", f"{loop.n_fe_runs} / {loop.n_iterations}"
              + ("" if loop.converged else " (not converged)")),
             ("wall time of the FE-in-the-loop fit", f"{loop.wall_time:.3g} s"),
             ("mesh stiffness g_mesh/g (moduli scaled by it)", f"{scale:.6g}")]
    block = loop.to_dict()
    block.update(E=[float(v) for v in model.E], c=[float(v) for v in model.c],
                 dashpot=float(model.dashpot), spring=float(model.spring),
                 mesh_scale=float(scale), mesh_rel_se=float(mesh_rel), g=float(run.g),
                 parameters={n: {"value": float(v), "standard_error": float(r * v),
                                 "ci95": [float(lo), float(hi)]}
                             for n, v, r, lo, hi in zip(loop.parameter_names, values, rel, lows,
                                                        highs, strict=True)},
                 note="parameters fitted on the given mesh with the FE model in the loop, "
                      "then scaled by mesh_scale = g_mesh/g (the mesh's excess stiffness); "
                      "standard errors include g's (from γ), intervals also the mesh's")
    return model, rows, block, list(loop.warnings)


def _scaled(model, scale: float):
    """The model with every modulus (E_i, c_i, α_i, c_d, E_s) times ``scale``."""
    return replace(model, E=tuple(scale * e for e in model.E),
                   c=tuple(scale * c for c in model.c),
                   alpha=tuple(scale * a for a in model.alpha),
                   dashpot=scale * model.dashpot, dashpot_alpha=scale * model.dashpot_alpha,
                   spring=scale * model.spring)
