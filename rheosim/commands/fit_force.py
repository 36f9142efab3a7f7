"""``rheosim fit-force``: E_i, c_i from the plate force (paper §IV-B, §V; Eqs. 31-33, 35-37),
in the mode the options and the config choose; schedules go to
:mod:`rheosim.commands.fit_force_schedule`.

Fit files are YAML with a ``material:`` block that a config can use as is (``simulate
--material FIT.yaml``) and a ``fit:`` block with the statistics::

    fit:
      kind: shape | force
      mode: free | viscosity-sum | dual | joint      (force fits)
      route: analytic | fe-in-the-loop, why_route     (fits of a schedule of steps)
      poisson: γ used for g, poisson_source: where it came from
      shape: {...}   ShapeFit.to_dict()               (shape fits)
      force: {...}   ForceFit.to_dict()               (force fits)
      dual: {...}    DualFit.to_dict()                (dual-moduli fits)
      joint: {...}   JointFit.to_dict()               (joint fits)
      layer_selection: {...}  free fits n = 1..4 with AIC/BIC (with --compare-layers)
      selfcheck: {...}        FE re-simulation errors (null with --no-check, and then
      selfcheck_skipped: why  a sentence saying that the check was skipped)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from rheosim.commands.common import (
    Progress,
    Summary,
    check_mesh_size,
    fmt,
    import_rows,
    input_files,
    stage,
)
from rheosim.commands.fit_checks import (
    LayerCheck,
    layer_count_reasons,
    misfit_warnings,
    push_hold_facts,
    push_hold_status,
    recording_numeric_warnings,
    systematic_misfit,
)
from rheosim.commands.fitting import (
    check_shape_fit_experiment,
    depth_rel_se,
    finish_fit,
    fit_header,
    fit_options,
    force_fit,
    mesh_check_block,
    mesh_rows,
    parameter_rows,
    rmse_row,
    sum_label,
)
from rheosim.commands.force_run import ForceRequest, ForceRun, force_run
from rheosim.commands.regions import refuse_regions
from rheosim.commands.strain import is_finite, small_strain_warnings
from rheosim.errors import ConfigError, FitError, naming_the_config
from rheosim.io.config import (
    load_config,
    material_block,
)
from rheosim.io.results import check_output_file, write_yaml

MAX_SELECT_LAYERS = 4


SELFCHECK_ROWS = (("fe_force_rmse", "force RMSE up to release", "N"),
                  ("fe_force_rmse_relative", "force RMSE up to release / peak", ""),
                  ("fe_held_rms", "held-shape RMS marker error", "m"),
                  ("fe_final_rms", "final-shape RMS marker error", "m"),
                  ("fe_residual_depth_error", "residual depth error (relative)", ""))


SELFCHECK_SKIPPED = ("skipped (--no-check): the fitted model was not re-simulated with the FE "
                     "engine, so the surrogate's force and shape errors are unchecked")


@recording_numeric_warnings
@naming_the_config
def run_fit_force(config: Path | str, output: Path | str, shape_fit: Path | str | None = None,
                  request: ForceRequest = ForceRequest(), overrides: Sequence[str] = (),
                  progress: Progress = None) -> Summary:
    """``rheosim fit-force``: E_i, c_i from the plate force (Eqs. 31-33), as in Table I/II.

    Modes: free (Table I, first set); viscosity-sum (Σc fixed, from ``shape_fit`` or
    ``request.viscosity_sum``: Table I, second set); dual (free loading fit, then c_i − α_i from
    the residual shape: Table II); joint (force and residual shape with ``fit.weights``).
    γ comes from ``shape_fit`` when given, else from the config's ``material.poisson``.
    ``request.selfcheck`` (CLI: on unless ``--no-check``): FE re-simulation of the fitted model;
    when off, ``fit.selfcheck`` is null and ``fit.selfcheck_skipped`` says so.
    ``request.compare_layers`` (CLI ``--compare-layers``, off by default: the n = 3, 4 fits are
    over-parametrised and cost ~1.5 s): free fits with n = 1..``MAX_SELECT_LAYERS`` and their
    AIC/BIC in ``fit.layer_selection``, in any mode.
    """
    loaded = load_config(config, overrides)
    if is_finite(loaded):  # the finite-strain FE model in the loop
        from rheosim.commands.fit_force_finite import run_finite_fit

        check_output_file(output, "--output", input_files(loaded, shape_fit), kind="yaml")
        check_shape_fit_experiment(loaded, shape_fit)
        return run_finite_fit(loaded, output, shape_fit, request, progress)
    if loaded.config.fit.region is not None:  # one region's constants, FE in the loop
        from rheosim.commands.fit_force_region import run_region_fit

        check_output_file(output, "--output", input_files(loaded), kind="yaml")
        return run_region_fit(loaded, output, request, progress)
    refuse_regions(loaded, "fit-force", "; set fit.region: NAME to fit one region's "
                   "constants with the FE in the loop")
    check_output_file(output, "--output", input_files(loaded, shape_fit), kind="yaml")
    check_mesh_size(loaded, None, steps=request.selfcheck)
    check_shape_fit_experiment(loaded, shape_fit)
    if loaded.config.protocol.is_schedule:  # any plate schedule: its own routes
        from rheosim.commands.fit_force_schedule import run_schedule_fit

        return run_schedule_fit(loaded, output, shape_fit, request, progress)
    run = force_run(loaded, shape_fit, request)
    run, dating = _dated_contact(run)
    if progress:
        progress(0.1)
    cfg = loaded.config
    fit: dict = {**fit_header(loaded, "force"), "mode": run.mode, "poisson": float(run.gamma),
                 "poisson_source": str(shape_fit) if run.shape is not None else "config"}
    ff = _with_dating(_FORCE_FITS[run.mode if run.mode == "viscosity-sum" else "other"](
        run, request), dating)
    if run.mode == "viscosity-sum":
        fit["viscosity_sum_used"] = float(ff.viscosity_sum)
        fit["viscosity_sum_used_se"] = float(ff.viscosity_sum_se)
        fit["viscosity_sum_shape"] = (float(run.shape.viscosity_sum) if run.shape is not None
                                      and request.viscosity_sum is None else None)
    fit["force"] = {**ff.to_dict(),
                    **({"contact_dating": dating.to_dict()} if dating is not None else {})}
    fit["mesh_check"] = mesh_check_block(ff)
    warnings = list(ff.warnings) + list(ff.bound_notes)
    if progress:
        progress(0.3)
    if request.compare_layers:
        free = (ff,) if run.mode != "viscosity-sum" else ()  # the main fit is the free one
        fit["layer_selection"] = _layer_selection(run, stage(progress, 0.3, 0.5), free)
    model, extra = ff.model, None
    if run.mode in _SHAPE_STEPS:
        key, extra = _SHAPE_STEPS[run.mode](run, ff)
        model = extra.model
        fit[key] = extra.to_dict()
    if progress:
        progress(0.5)
    if request.selfcheck:
        fit["selfcheck"] = _selfcheck(run, model, stage(progress, 0.5, 1.0))
        given = getattr(run.shape, "g_given_mesh", None)
        if getattr(run.shape, "mesh", None) == "continuum" and given:
            # the check runs on the given mesh, whose g (hence force) is this much stiffer
            # than the continuum's that the constants were fitted with
            fit["selfcheck"]["given_mesh_stiffness"] = float(given / run.g - 1.0)
    else:
        fit["selfcheck"] = None
        fit["selfcheck_skipped"] = SELFCHECK_SKIPPED
    fit["warnings"] = warnings
    finish_fit(fit, loaded, input_files(loaded, shape_fit), ff, run.prep.force)
    reasons = push_hold_status(ff, run.prep.force, run.prep.protocol.release_time, run.mode)
    misfit, layer_reasons = _misfit(run, ff)
    reasons = reasons + layer_reasons
    fit["warnings"] += misfit + small_strain_warnings(loaded, run.prep.protocol)
    fit["warnings"] += [r for r in reasons if r not in fit["warnings"]]
    fit["status"], fit["status_reasons"] = ("poor" if reasons else "ok"), reasons
    material = material_block(model, cfg.material.density, run.gamma)
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force ({run.mode}) of {loaded.path}")
    rows = [*_force_rows(run, fit, ff, extra, request.selfcheck), *import_rows(loaded),
            ("fit status", fit["status"])]
    return Summary(f"fit-force ({run.mode})", rows, [Path(output)], fit["warnings"],
                   status=fit["status"])


def _misfit(run: ForceRun, ff) -> tuple[list[str], list[str]]:
    """(warnings, status reasons) of a systematic misfit of the free force fit
    (fit_checks.misfit_warnings, layer_count_reasons), with the free fit of one layer more
    that says whether the layer count is the cause (always run: it is decisive also where the
    RMSE does not stand out from the noise). None with Σc fixed: the
    constraint's misfit is the paper's force-shape contradiction (§V)."""
    if run.mode == "viscosity-sum":
        return [], []
    facts = push_hold_facts(ff, run.prep.force, run.prep.protocol.release_time)
    if facts is None:
        return [], []
    more = None  # always tried: decisive also where the RMSE does not stand out (fit_checks)
    if run.n < MAX_SELECT_LAYERS:
        try:
            # a check, never reported: its delta-method SEs suffice (no profile likelihood)
            f2 = force_fit(run.prep, replace(fit_options(run.loaded, run.n + 1), profile=False),
                           run.g)
        except FitError:
            f2 = None
        if f2 is not None and f2.n_samples == ff.n_samples:
            more = LayerCheck.of(run.n + 1, f2.bic - ff.bic, {"force": float(f2.rmse)}, f2)
    return (misfit_warnings(facts, run.n, more) if systematic_misfit(facts) else [],
            layer_count_reasons(facts, run.n, more))


def _sum_fit(run: ForceRun, request: ForceRequest):
    """Σc fixed: to --viscosity-sum, or to the shape fit's Σc (iterated, see below)."""
    from rheosim.fit.force import ForceErrors

    options = fit_options(run.loaded, run.n)
    if request.viscosity_sum is not None:
        return force_fit(run.prep, options, run.g, request.viscosity_sum,
                          errors=ForceErrors(g_se=run.g_se, g_mesh_se=run.g_mesh_se))
    from rheosim.fit.pipeline import fit_force_with_shape

    # Σc of the shape fit was corrected for the finite measurement time with a free fit's
    # recovery curve; the constrained model recovers differently: this iterates the two
    force = run.prep.force
    return fit_force_with_shape(force.time, force.force, run.shape, run.prep.protocol, options)


def _dated_contact(run: ForceRun):
    """(run, Dating or None): a cut approach's contact instant profiled with free fits
    (``rheosim.commands.contact_dating``; the schedule routes' rule), the run re-dated by δ̂;
    the force samples every shift keeps are those within (4σ_t, release − 4σ_t)."""
    from rheosim.commands.contact_dating import (
        GUARD_PRIOR,
        date_contact,
        fixed_chi2,
        needs_dating,
        shifted_force,
    )
    from rheosim.fit.fe_loop import FORCE, observed_noise

    force = run.prep.force
    if not needs_dating(force):
        return run, None
    guard = GUARD_PRIOR * float(force.start.time_se)
    release = float(run.prep.protocol.release_time)
    keep = (force.time > guard) & (force.time < release - guard)
    if int(keep.sum()) < 10:
        return run, None
    t_fix = force.time[keep]
    sigma = np.full(t_fix.size, observed_noise(force.force[force.time <= release]))
    options = replace(fit_options(run.loaded, run.n), profile=False)

    def refit(delta: float, tare: float):
        return force_fit(replace(run.prep, force=shifted_force(force, delta, tare)), options,
                         run.g)

    dating = date_contact(force, refit, fixed_chi2(
        run.g, lambda d: run.prep.protocol, t_fix, force.force[keep],
        np.full(t_fix.size, FORCE), sigma, 0.0))
    if dating.shift == 0.0:
        return run, dating
    return replace(run, prep=replace(run.prep, force=shifted_force(force, dating.shift))), dating


def _with_dating(ff, dating):
    """The ForceFit with each constant's SE and interval widened by the profile's relative
    dθ/dδ·σ_δ (``rheosim.commands.contact_dating``); as it is without a dating."""
    from rheosim.fit.stats import t_quantile, widened

    if dating is None:
        return ff
    rel = np.array([dating.systematic.get(n, 0.0) for n in ff.parameter_names])
    v = np.asarray(ff.values, float)
    q = t_quantile(max(int(ff.n_samples) - int(ff.n_free), 1))
    lo, hi = widened(v, ff.ci95_low, ff.ci95_high, q, rel)
    return replace(ff, standard_errors=np.hypot(ff.standard_errors, rel * np.abs(v)),
                   ci95_low=lo, ci95_high=hi)


def _free_fit(run: ForceRun, request: ForceRequest):
    """The free force fit (modes free, dual and joint start from it)."""
    from rheosim.fit.force import ForceErrors

    return force_fit(run.prep, fit_options(run.loaded, run.n), run.g, shape=run.shape,
                      errors=ForceErrors(g_se=run.g_se, g_mesh_se=run.g_mesh_se))


_FORCE_FITS = {"viscosity-sum": _sum_fit, "other": _free_fit}


def _layer_selection(run: ForceRun, progress: Progress = None, known=()) -> dict:
    """AIC/BIC of free fits with n = 1..MAX_SELECT_LAYERS layers (``known``: the free fit
    already made, not repeated)."""
    from rheosim.fit.force import select_layers

    force = run.prep.force
    sel = select_layers(force.time, force.force, run.g, run.prep.protocol,
                        fit_options(run.loaded, run.n), max_layers=MAX_SELECT_LAYERS,
                        progress=progress, known=known)
    return {k: v for k, v in sel.to_dict().items() if k != "fits"}


def _dual_step(run: ForceRun, ff):
    """Table II: c_i − α_i from the residual shape, after the free loading fit."""
    from rheosim.fit.dual import fit_dual

    shape = run.shape
    return "dual", fit_dual(ff, shape.residual_depth_measured, final_time=shape.final_time,
                            residual_depth_se=depth_rel_se(shape)
                            * shape.residual_depth_measured)


def _joint_step(run: ForceRun, ff):
    """Force and residual shape together, weighted by fit.weights."""
    from rheosim.fit.joint import JointErrors, fit_joint

    loaded, shape, force = run.loaded, run.shape, run.prep.force
    w = loaded.config.fit.weights
    if w.force + w.shape <= 0:
        raise ConfigError(f"{loaded.where(('fit', 'weights'))}: expected force + shape > 0")
    return "joint", fit_joint(ff, force.time, force.force, shape.residual_depth_measured,
                              final_time=shape.final_time, weight=w.shape / (w.force + w.shape),
                              errors=JointErrors(depth_rel_se(shape)
                                                 * shape.residual_depth_measured, run.g_se))


_SHAPE_STEPS = {"dual": _dual_step, "joint": _joint_step}


def _force_rows(run: ForceRun, fit: dict, ff, extra, selfcheck: bool) -> list:
    """The summary rows of fit-force."""
    mode = run.mode
    model = ff.model if extra is None else extra.model
    rows = [("mode", mode), ("Poisson's ratio γ (for g)", f"{run.gamma:.4f}"),
            ("plate-force factor g", fmt(run.g, "m")), *mesh_rows(ff)]
    # joint: the model written is the joint fit's, so are the parameters and errors shown
    rows += parameter_rows((extra if mode == "joint" else ff).estimates, loading=mode == "dual")
    if mode == "dual":
        rows += _dual_rows(model, extra, fit)
    rows.append((sum_label(model.dashpot > 0 or run.loaded.config.fit.dashpot),
                 fmt(model.viscosity_sum, "Pa·s")))
    if mode == "viscosity-sum":
        used = fmt(ff.viscosity_sum, "Pa·s", ff.viscosity_sum_se)
        if fit["viscosity_sum_shape"] is not None:
            used += f" (shape file: {fmt(fit['viscosity_sum_shape'], 'Pa·s')})"
        rows.append(("Σc used (fixed)", used))
    rows += _cost_rows(ff, extra if mode == "joint" else None)
    if "layer_selection" in fit:
        ls = fit["layer_selection"]
        rows.append(("layers preferred by AIC / BIC", f"{ls['best_aic']} / {ls['best_bic']}"))
    check = fit.get("selfcheck") or {}
    if not selfcheck:
        rows.append(("FE re-simulation", "skipped (--no-check)"))
    for key, label, unit in SELFCHECK_ROWS:
        if key in check:
            rows.append((f"FE re-simulation: {label}", fmt(check[key], unit)))
    if "given_mesh_stiffness" in check:
        rows.append(("FE re-simulation runs on the given mesh",
                     f"its g is {100 * check['given_mesh_stiffness']:+.2f} % off the continuum "
                     "constants' (part of the errors above)"))
    return rows


def _dual_rows(model, dual, fit: dict) -> list:
    """Summary rows of the dual-moduli fit: c_i, α_i with SEs, the rule, the SE note."""
    from rheosim.commands.numbers import value

    rows = []
    estimates = dual.estimates
    for i, c in enumerate(model.c, start=1):
        a = estimates[f"alpha{i}"]
        rows.append((f"layer {i}: c{i}, α{i} (dual moduli)", f"{value(c)}, "
                     f"{value(a.value, a.standard_error)}"
                     + ("" if a.standard_error is not None else " (no SE)") + f" {a.unit}"))
    rows.append(("dual-moduli rule", fit["dual"]["rule"]))
    given = any(v is not None for v in dual.alpha_se)
    rows.append(("α standard errors", ("delta method through the residual constraint"
                                       if given else "none") + " (fit.dual.se_note says "
                 "how, and why not where missing)"))
    return rows


def _cost_rows(ff, joint) -> list:
    """Summary rows of the cost, RMSE, R² and the starts (of the joint fit when given)."""
    if joint is not None:
        rows = [("e(θ) (Eq. 33)", fmt(joint.force_cost, "N²")),
                rmse_row(joint.force_rmse, joint.r_squared),
                ("residual depth error (relative)", f"{100 * joint.residual_depth_error:+.2f} %"),
                ("free starting fit: e(θ)", fmt(ff.cost, "N²"))]
    else:
        rows = [("e(θ) (Eq. 33)", fmt(ff.cost, "N²")),
                rmse_row(ff.rmse, ff.r_squared)]
    rows.append(("starts reaching the best fit" + (" (free start)" if joint is not None else ""),
                 f"{ff.n_reached_best} of {ff.n_starts}"))
    return rows


def _selfcheck(run: ForceRun, model, progress) -> dict:
    """FE re-simulation of the fitted model: force and shape errors beside the surrogate's.

    With markers this is :func:`rheosim.fit.selfcheck.selfcheck` (the protocol run until the
    final shape's time); without, only the force is compared (the FE run of the config's
    protocol against the measured force up to release).
    """
    loaded, mesh, gamma = run.loaded, run.prep.mesh, run.gamma
    force, markers = run.prep.force, run.prep.markers
    if markers is not None:
        from rheosim.commands.common import build_body, solver_options
        from rheosim.fit.selfcheck import selfcheck

        # the config's mass matrix too (it was dropped here: the check ran lumped always)
        check = selfcheck(build_body(loaded, mesh), model,
                          gamma, force.time, force.force, markers,
                          run.prep.protocol.with_recovery(markers.final_time),
                          solver_options(loaded), progress=progress,
                          projection=run.prep.projection)
        return check.to_dict()
    from rheosim.commands.common import simulate_config
    from rheosim.fit import stats

    _, sim, _ = simulate_config(loaded, mesh, progress=progress, model=model, poisson=gamma,
                                protocol=run.prep.protocol,
                                sink=lambda j, u: None)  # only the force is compared
    keep = force.time <= run.prep.protocol.release_time
    err = sim.force_at(force.time[keep]) - force.force[keep]
    rmse = stats.rmse(err)  # RMSE_NAMES["force-release"]
    return {"fe_force_rmse": rmse, "fe_force_cost": float(err @ err),
            "fe_force_rmse_relative": rmse / float(np.max(np.abs(force.force[keep])))}
