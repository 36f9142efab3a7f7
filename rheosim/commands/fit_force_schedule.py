"""``rheosim fit-force`` on a schedule of steps (``protocol.steps``): the route each fit takes.

* **analytic** — every step displacement-controlled and the fitted model's 1D stress never
  tensile (the whole plate stays in contact): F(t) = g · σ_1D(d(t)), the paper's Eqs. 31-33
  generalised to any plate history (``rheosim.fit.force.fit_force_schedule``, variable
  projection over the relaxation rates);
* **1d-contact** — the plate lifts off (the fitted 1D stress turns tensile) or a step is
  force-controlled (creep): quasi-statically and with one Poisson ratio the FE plate force is
  still g × the 1D stress response, now with lift-off, free recovery, re-contact and force
  control (``rheosim.physics.unilateral``, exact), so the constants are fitted to that model
  (``rheosim.fit.contact_fit``: multi-start over the whole relaxation-time range, warm-started
  also by the analytic fit before the first lift-off), each evaluation a few ms. The observables
  are the plate force where the plate is displacement-controlled and the plate position (the
  force file's ``distance`` column) where it is force-controlled; samples after a release carry
  no information and are left out.

Both routes fit the specimen's constants with its g (the continuum's in ``fit.mesh:
continuum``); g's uncertainty (from γ) and its mesh uncertainty enter the intervals. One FE
re-simulation on the given mesh then checks the fit (inertia, contact on the mesh): the moduli
are scaled by g/g_mesh for it, so that the mesh's stiffness error does not hide in the check.
The FE model in the loop (``rheosim.fit.fe_loop``) is kept for what breaks the 1D structure
(regions of different Poisson ratios, large deformation).

Every route ends in the same checks (``rheosim.commands.fit_checks.fit_quality``): a fit that
fails them is written with ``fit.status: poor`` and its reasons, and the command exits 3.

Modes: free (the default) and ``--viscosity-sum`` (analytic route only). The dual-moduli and
joint fits and Σc from a shape fit need the paper's push-hold test and are refused.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rheosim.commands import numbers
from rheosim.commands.common import Summary, fmt, import_rows, input_files, stage, status_text
from rheosim.commands.fit_checks import (
    LayerCheck,
    fit_quality,
    layer_count_reasons,
    misfit_warnings,
    schedule_fit_facts,
    systematic_misfit,
)
from rheosim.commands.fitting import (
    finish_fit,
    fit_header,
    fit_options,
    mesh_check_block,
    parameter_rows,
    rmse_row,
)
from rheosim.commands.force_run import ForceRequest, ForceRun, force_run
from rheosim.commands.strain import small_strain_warnings
from rheosim.errors import ConfigError, DataError, FitError
from rheosim.io.config import LoadedConfig, material_block
from rheosim.io.results import write_yaml

#: A force step rings: the dynamic body (Eq. 29) vibrates at its lowest elastic mode, period
#: ~4H/c with c = √(E_inst/ρ), until the steps' damping removes it (measured: < 1e-3 of the
#: creep depth after ~12 periods). Its amplitude depends on the mesh and on how fast the
#: instrument really applied the force, not on the material's viscous constants: plate-position
#: samples within this many periods after a force step starts are left out of the fit.
RINGING_PERIODS = 15.0
#: Multi-start size of the 1D-contact fit per layer (at most ``fit.starts``).
CONTACT_STARTS_PER_LAYER = 3
#: Most layers of ``--compare-layers`` on a schedule.
MAX_COMPARE_LAYERS = 4


def run_schedule_fit(loaded: LoadedConfig, output: Path | str, shape_fit: Path | str | None,
                     request: ForceRequest, progress=None) -> Summary:
    """The schedule branch of ``run_fit_force`` (module docstring); config already loaded and
    the output checked."""
    run = force_run(loaded, shape_fit, request)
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
    # the shares of the bar: the fit, the layer comparison, the FE re-simulation
    fitted, compared = (0.45, 0.65) if request.compare_layers else (0.6, 0.6)
    small = small_strain_fit(run, request, data, stage(progress, 0.0, fitted))
    run, data, small = dated_contact(run, request, data, small, stage(progress, 0.0, fitted))
    model, rows, analytic, facts = small.model, list(small.rows), small.analytic, small.facts
    fit["route"] = small.route
    if small.excluded is not None:
        fit["excluded_after_force_steps"] = small.excluded
    if progress:
        progress(fitted)
    fit["force"] = small.force_block
    fit["why_route"] = _why(protocol, analytic)
    if request.compare_layers:
        fit["layer_selection"] = _layer_selection(run, data, analytic,
                                                  stage(progress, fitted, compared))
    # the re-simulation is judged on the fit's own samples: with the ringing after a force
    # step kept, a near noise-free creep's check blamed "inertia or the mesh" for it
    checked = (data if small.excluded is None
               else _without_ringing(run, data, 0.0, small.excluded["window_s"])[0])
    fit["selfcheck"] = (_checked(run, model, checked, stage(progress, compared, 0.95))
                        if request.selfcheck else None)
    rows += _selfcheck_rows(fit["selfcheck"], request.selfcheck)
    if progress:
        progress(0.95)
    warnings, reasons = fit_quality(facts, loaded.config.fit.bounds.relaxation_time,
                                    fit["selfcheck"])
    # one more layer, always (one more fit): it is decisive also where the RMSE does not stand
    # out from the noise (layer_count_reasons), and says whether it is the cause where it does
    more = _one_more_layer(run, data, small)
    warnings += misfit_warnings(facts, run.n, more) if systematic_misfit(facts) else []
    layer = layer_count_reasons(facts, run.n, more)
    reasons, warnings = reasons + layer, warnings + layer
    warnings += small_strain_warnings(loaded, protocol)
    fit["warnings"] = warnings
    fit["status"] = "poor" if reasons else "ok"
    fit["status_reasons"] = reasons
    finish_fit(fit, loaded, input_files(loaded, shape_fit))
    material = material_block(model, loaded.config.material.density, run.gamma)
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force ({run.mode}, {fit['route']}) of {loaded.path}")
    rows = [("mode / route", f"{run.mode} / {fit['route']}"), ("why this route", fit["why_route"]),
            ("Poisson's ratio γ", f"{run.gamma:.4f}"), ("plate-force factor g", fmt(run.g, "m")),
            *rows, *import_rows(loaded),
            ("fit status", status_text(fit["status"], reasons))]
    return Summary(f"fit-force ({run.mode}, {fit['route']})", rows, [Path(output)],
                   fit["warnings"], status=fit["status"])


@dataclass(frozen=True, eq=False)
class SmallStrainFit:
    """The small-strain fit of a schedule by its route (module docstring): the fitted
    ``model``, its summary ``rows``, the fit file's ``force_block``, the ``route``, the
    analytic fit (None when not tried), the quality facts and the samples left out after
    force steps (None when none)."""

    model: object
    rows: tuple
    force_block: dict
    route: str
    analytic: object
    facts: object
    excluded: dict | None
    #: (cost, free parameters, samples) of the fit: its information criteria
    information: tuple = ()


def small_strain_fit(run: ForceRun, request: ForceRequest, data, progress=None
                     ) -> SmallStrainFit:
    """The analytic or 1D-contact fit of the run's schedule (module docstring), what
    ``fit-force`` writes at small strain and the finite-strain fit starts from."""
    protocol = run.prep.protocol
    analytic = _analytic(run, request) if protocol.is_displacement_controlled else None
    if progress:
        progress(0.25)
    if analytic is not None and analytic.contact.full_contact:
        model, rows, force_block = _analytic_result(run, analytic)
        return SmallStrainFit(model, tuple(rows), force_block, "analytic", analytic,
                              schedule_fit_facts(analytic, data), None,
                              (analytic.cost, analytic.n_free, analytic.n_samples))
    if request.viscosity_sum is not None:
        raise ConfigError("--viscosity-sum: the plate lifts off or a step is force-"
                          "controlled, so the fit runs on the 1D contact model, which "
                          "fits Σc freely; drop --viscosity-sum")
    loop, excluded = _contact_fit(run, data, analytic, progress=stage(progress, 0.25, 1.0))
    model, rows, force_block = _contact_result(run, loop)
    if excluded["n_samples"]:
        rows.append(("samples left out after force steps (ringing)",
                     f"{excluded['n_samples']} in {fmt(excluded['window_s'], 's')}"))
    return SmallStrainFit(model, tuple(rows), force_block, "1d-contact", analytic,
                          schedule_fit_facts(loop, data),
                          excluded if excluded["n_samples"] else None,
                          (loop.cost, loop.values.size, loop.n_samples))


def dated_contact(run: ForceRun, request: ForceRequest, data, small: SmallStrainFit,
                  progress=None) -> tuple[ForceRun, object, SmallStrainFit]:
    """(run, observations, fit) with the contact instant of a cut approach profiled
    (``rheosim.commands.contact_dating``): the record re-dated by δ̂ and refitted there, the
    constants' SEs and intervals widened by dθ/dδ·σ_δ; unchanged for a record read as
    written."""
    from rheosim.commands.contact_dating import (
        GUARD_PRIOR,
        date_contact,
        fixed_chi2,
        needs_dating,
        shifted_force,
        shifted_protocol,
        widened_estimates,
    )
    from rheosim.fit.estimate import Estimate, to_block
    from rheosim.fit.stats import t_quantile

    force = run.prep.force
    path_too = _record_path_first(run)
    if not needs_dating(force) or path_too is None:
        return run, data, small
    prior = float(force.start.time_se)
    fixed = _fixed_samples(run, data, small, GUARD_PRIOR * prior)
    if fixed is None:
        return run, data, small
    speed = float(force.start.approach_speed)
    base = run  # the record as cut; every shift is from it (run is rebound below)

    def re_dated(delta: float, tare: float = 0.0) -> ForceRun:
        protocol = (shifted_protocol(base.prep.protocol, delta, speed) if path_too
                    else base.prep.protocol)
        return replace(base, prep=replace(base.prep, force=shifted_force(force, delta, tare),
                                          protocol=protocol))

    dating = date_contact(force, lambda d, b: _refit(re_dated(d, b), request, small),
                          fixed_chi2(base.g, lambda d: re_dated(d).prep.protocol, *fixed,
                                     speed))
    if dating.shift != 0.0:
        run = re_dated(dating.shift)
        data = _observations(run)
        small = small_strain_fit(run, request, data, progress)
    block = dict(small.force_block)
    estimates = {k: Estimate.from_dict(v) for k, v in block["parameters"].items()}
    n_free = len(estimates)
    wide = widened_estimates(estimates, dating.systematic,
                             t_quantile(max(int(data.time.size) - n_free, 1)))
    block["parameters"] = to_block(wide)
    block["contact_dating"] = dating.to_dict()
    rows = list(small.rows)
    rows[:n_free] = parameter_rows(wide)
    t0 = float(force.start.time)
    rows.append(("contact instant (approach cut)",
                 f"t = {t0 + dating.shift:.6g} s ± {fmt(dating.se, 's')} in the record (dated "
                 f"{t0:.6g} s ± {fmt(prior, 's')}, then profiled: {dating.refits} refits); its "
                 "and the tare's uncertainty are in the SEs"))
    return run, data, replace(small, rows=tuple(rows), force_block=block)


def _record_path_first(run: ForceRun) -> bool | None:
    """Whether the protocol's plate path is the record's own, cut at the same contact (a first
    ``{file: ...}`` step whose record had its approach cut: True; it is re-zeroed with the
    force), no file step at all (False), or another file step (None: not profiled; its
    path has a zero of its own)."""
    steps = run.loaded.config.protocol.steps or []
    files = [i for i, st in enumerate(steps) if getattr(st, "file", None) is not None]
    if not files:
        return False
    if files != [0] or run.prep.protocol.phases[0].kind != "path":
        return None
    source = run.loaded.derived.get("data_import", {}).get("protocol.steps[0].file", {})
    start = source.get("start") or {}
    return True if start.get("approach_cut") and start.get("contact_dating") else None


def _fixed_samples(run: ForceRun, data, small: SmallStrainFit, guard: float):
    """(times, values, kinds, sigmas) of the observations every shift within ``guard`` (s)
    keeps: after ``guard``, before the record's last observation − guard, outside each force
    step's ringing window ± guard (None when fewer than 10 are left)."""
    protocol = run.prep.protocol
    t = data.time
    keep = (t > guard) & (t < float(t.max()) - guard)
    window = small.excluded["window_s"] if small.excluded is not None else 0.0
    starts = np.concatenate([[0.0], protocol.phase_end_times[:-1]])
    kinds = [p.kind for p in protocol.phases]
    for k, (kind, t0) in enumerate(zip(kinds, starts, strict=True)):
        if kind == "force":
            keep &= ~((t >= t0 - guard) & (t < t0 + window + guard))
        if k > 0 and (kind in ("force", "release")) != (kinds[k - 1] in ("force", "release")):
            keep &= np.abs(t - t0) > guard  # samples would change between force and position
    if int(keep.sum()) < 10:
        return None
    return t[keep], data.values[keep], data.kind[keep], data.sigma[keep]


def _refit(run: ForceRun, request: ForceRequest, small: SmallStrainFit):
    """The main fit's route again on a re-dated record, without profile-likelihood
    intervals: its constants and model."""
    if small.route == "analytic":
        return _analytic(run, request, profile=False)
    window = small.excluded["window_s"] if small.excluded is not None else None
    return _contact_fit(run, _observations(run), None, window=window, profile=False,
                        near=small.model)[0]


def _why(protocol, analytic) -> str:
    if not protocol.is_displacement_controlled:
        names = ", ".join(p.name for p in protocol.phases if p.kind == "force")
        return f"force-controlled steps ({names}): the plate position is an unknown"
    if analytic is not None and analytic.contact.full_contact:
        return "every step displacement-controlled and the plate never lifts off"
    when = getattr(analytic.contact, "lift_off_time", None)
    return ("the fitted model's 1D stress turns tensile"
            + (f" at t = {when:.4g} s" if when is not None else "") + ": the plate lifts off")


def _observations(run: ForceRun):
    """:func:`observations` of the run's protocol and force data."""
    return observations(run.prep.protocol, run.prep.force)


def observations(protocol, force):
    """The measured observables (``rheosim.fit.fe_loop.Observations``) of a protocol's force
    data: force where the plate is displacement-controlled, plate position where
    force-controlled; nothing after a release."""
    from rheosim.fit.fe_loop import FORCE, POSITION, Observations

    t = force.time
    ends = protocol.phase_end_times
    k = np.minimum(np.searchsorted(ends, t * (1 - 1e-12), side="left"), ends.size - 1)
    kinds = np.array([p.kind for p in protocol.phases])[k]
    use = (kinds != "release") & (t <= ends[-1]) & (t > 0.0)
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


def _checked(run: ForceRun, model, data, progress=None) -> dict:
    """:func:`_selfcheck`, or the reason the FE model could not run the fitted model (the fit
    stands on the 1D model; the check's failure is reported, not fatal)."""
    from rheosim.errors import RheosimError

    try:
        return _selfcheck(run, model, data, progress)
    except RheosimError as exc:
        return {"error": str(exc).splitlines()[0][:300],
                "moduli_scale": float("nan"), "given_mesh_stiffness": float("nan")}


def _selfcheck(run: ForceRun, model, data, progress=None) -> dict:
    """FE re-simulation of the fit on the given mesh, its moduli scaled by g/g_mesh so that the
    mesh reproduces the specimen's plate-force factor: what is left of the misfit is the FE
    model's own (inertia, contact on the mesh), beside the fit's RMSE on the 1D model."""
    from rheosim.commands.common import simulate_config
    from rheosim.fit import stats
    from rheosim.fit.fe_loop import FORCE, sampled_observables

    g_mesh = float(run.prep.quasi.plate_force_factor(run.gamma))
    scale = run.g / g_mesh
    _, sim, _ = simulate_config(run.loaded, run.prep.mesh, progress, _scaled(model, scale),
                                poisson=run.gamma, protocol=run.prep.protocol,
                                sink=lambda j, u: None)
    err = sampled_observables(sim, data.time, data.kind) - data.values
    out = {"moduli_scale": float(scale), "given_mesh_stiffness": g_mesh / run.g - 1.0}
    for kind, name in ((FORCE, "force"), (1 - FORCE, "position")):
        sel = data.kind == kind
        if sel.any():
            rmse = stats.rmse(err[sel])
            out[f"fe_{name}_rmse"] = rmse
            out[f"fe_{name}_rmse_relative"] = rmse / float(np.max(np.abs(data.values[sel])))
            out[f"{name}_noise"] = float(data.sigma[sel][0])
    return out


def _selfcheck_rows(check: dict | None, asked: bool) -> list[tuple[str, str]]:
    if check is None:
        return [("FE re-simulation", "skipped (--no-check)" if not asked else "none")]
    if "error" in check:
        return [("FE re-simulation", f"failed: {check['error']}")]
    percent = numbers.percent
    from rheosim.fit.stats import RMSE_NAMES

    rows = []
    if "fe_force_rmse" in check:
        rows.append((f"FE re-simulation: {RMSE_NAMES['force-fit']}",
                     f"{fmt(check['fe_force_rmse'], 'N')} "
                     f"({percent(check['fe_force_rmse_relative'])} of the peak)"))
    if "fe_position_rmse" in check:
        rows.append((f"FE re-simulation: {RMSE_NAMES['position-fit']}",
                     fmt(check["fe_position_rmse"], "m")))
    rows.append(("FE re-simulation on the given mesh",
                 f"moduli × {numbers.value(check['moduli_scale'])} (the mesh is "
                 f"{percent(check['given_mesh_stiffness'], signed=True)} stiffer than the "
                 "continuum)"))
    return rows


def _analytic(run: ForceRun, request: ForceRequest, n: int | None = None,
              profile: bool = True):
    """The analytic route's fit (lift-off allowed: checked by the caller; ``profile``: the
    profile-likelihood intervals, off for a fit used only for its cost)."""
    from rheosim.fit.force import ForceErrors, fit_force_schedule

    force = run.prep.force
    keep = force.time <= run.prep.protocol.release_time
    options = replace(fit_options(run.loaded, run.n if n is None else n), profile=profile)
    return fit_force_schedule(force.time[keep], force.force[keep], run.g, run.prep.protocol,
                              options,
                              request.viscosity_sum,
                              ForceErrors(g_se=run.g_se, g_mesh_se=run.g_mesh_se),
                              allow_lift_off=True)


def _analytic_result(run: ForceRun, ff):
    rows = [*parameter_rows(ff.estimates), rmse_row(ff.rmse, ff.r_squared),
            ("starts reaching the best fit", f"{ff.n_reached_best} of {ff.n_starts}")]
    block = ff.to_dict()
    check = mesh_check_block(ff)
    if check is not None:
        block["mesh_check"] = check
    return ff.model, rows, block


def _contact_fit(run: ForceRun, data, analytic, n: int | None = None, progress=None,  # noqa: PLR0913
                 window: float | None = None, profile: bool = True, near=None,
                 extra_starts: tuple = (), n_random: int | None = None):
    """The 1D-contact fit (``rheosim.fit.contact_fit``) with the specimen's g, multi-start over
    the whole relaxation-time range, warm-started also by the analytic fit before the first
    lift-off (``profile`` as in :func:`_analytic`). Returns (LoopFit, the samples left out
    after force steps); ``window``: the ringing window (s) instead of the warm start's (another
    fit's samples exactly); ``near``: a fitted model of nearly the same data, the one start
    (a refit of a re-dated record); ``extra_starts`` more warm starts and ``n_random`` the
    number of random ones (default: CONTACT_STARTS_PER_LAYER per layer, at most fit.starts)."""
    from rheosim.fit.contact_fit import ContactForward, ContactOptions, fit_contact
    from rheosim.fit.schedule import plate_segments

    cfg = run.loaded.config
    n = run.n if n is None else n
    warm = _start(run, analytic, n) if near is None else near
    data, excluded = _without_ringing(run, data, _instantaneous_modulus(run, data, warm), window)
    forward = ContactForward(run.g, tuple(plate_segments(run.prep.protocol, run.g)),
                             data.time, data.kind)
    random = (min(int(cfg.fit.starts), CONTACT_STARTS_PER_LAYER * n) if n_random is None
              else n_random)
    options = ContactOptions(n_layers=n, dashpot=cfg.fit.dashpot,
                             n_starts=random if near is None else 0,
                             seed=cfg.fit.seed, bounds=cfg.fit.bounds.relaxation_time,
                             starts=(() if warm is None else (warm,)) + tuple(extra_starts),
                             profile=profile)
    return fit_contact(forward, data, options, progress), excluded


def _instantaneous_modulus(run: ForceRun, data, warm) -> float:
    """E_inst (Pa) for the ringing window: the warm start's, else F/(g e) from the first plate
    positions of the first force step."""
    from rheosim.fit.fe_loop import POSITION

    if warm is not None:
        return float(np.sum(warm.E) + warm.spring)
    protocol = run.prep.protocol
    k = next((i for i, p in enumerate(protocol.phases) if p.kind == "force"), None)
    if k is None:
        return 1e6
    t0 = float(np.concatenate([[0.0], protocol.phase_end_times])[k])
    sel = (data.kind == POSITION) & (data.time > t0)
    e = float(np.median(data.values[sel][:5])) if sel.any() else 0.0
    force = float(protocol.phases[k].plate_force)
    return force / (run.g * e) if e > 0 and force > 0 else 1e6


def _without_ringing(run: ForceRun, data, e_inst: float, window: float | None = None):
    """The observations without the plate positions of the first RINGING_PERIODS periods of
    the lowest elastic mode after each force step's start (period from the instantaneous
    modulus ``e_inst``, Pa, and the density, or the given ``window``, s); (observations,
    {window_s, n_samples})."""
    from rheosim.fit.fe_loop import POSITION, Observations

    cfg = run.loaded.config
    period = 4.0 * cfg.geometry.height / np.sqrt(max(e_inst, 1e-30) / cfg.material.density)
    window = RINGING_PERIODS * period if window is None else float(window)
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


def _start(run: ForceRun, analytic, n: int):
    """A warm start for the 1D-contact fit: the analytic fit to the curve before the first
    lift-off (displacement-controlled schedules); for a schedule that reaches its first force
    step through displacement-controlled steps, the analytic fit to those; None when the test
    starts with a force step (the multi-start alone then)."""
    from rheosim.fit.fe_loop import warm_start
    from rheosim.fit.schedule import DisplacementSchedule

    protocol, force = run.prep.protocol, run.prep.force
    options = fit_options(run.loaded, n)
    try:
        if analytic is not None:
            return warm_start(force.time, force.force, run.g, protocol, options)
        if protocol.is_displacement_controlled:
            return None
        if protocol.phases[0].kind == "force" or not _push_start_possible(protocol, force, n):
            return _creep_start(run, n)
        ends = protocol.phase_end_times
        k = next(i for i, p in enumerate(protocol.phases) if p.kind == "force")
        t0 = float(ends[k - 1])
        keep = force.time < t0
        knots = np.union1d(np.linspace(0.0, t0, 513), ends[:k])
        schedule = DisplacementSchedule(knots, protocol.plate_displacement(knots))
        return warm_start(force.time[keep], force.force[keep], run.g, schedule, options)
    except (FitError, DataError):
        return None   # the multi-start does without it


def _push_start_possible(protocol, force, n: int) -> bool:
    """Enough force samples before the first force step for an analytic warm start."""
    k = next(i for i, p in enumerate(protocol.phases) if p.kind == "force")
    t0 = float(protocol.phase_end_times[k - 1]) if k > 0 else 0.0
    return int(np.sum(force.time < t0)) >= 4 * n + 4


def _creep_start(run: ForceRun, n: int):
    """The creep-compliance start (``rheosim.fit.contact_fit.creep_start``) from the plate
    positions of the first force step."""
    from rheosim.fit.contact_fit import creep_start

    protocol, force = run.prep.protocol, run.prep.force
    if force.distance is None:
        return None
    k = next(i for i, p in enumerate(protocol.phases) if p.kind == "force")
    bounds = np.concatenate([[0.0], protocol.phase_end_times])
    t0, t1 = float(bounds[k]), float(bounds[k + 1])
    sel = (force.time > t0) & (force.time <= t1)
    before = force.distance[force.time <= t0]
    e0 = float(before[-1]) if before.size else 0.0
    return creep_start(force.time[sel] - t0, force.distance[sel],
                       float(protocol.phases[k].plate_force) / run.g, n,
                       run.loaded.config.fit.dashpot, e0)


def _contact_result(run: ForceRun, loop):
    """Rows and the fit-file block of a 1D-contact fit: intervals widened by g's standard
    error (from γ) and its mesh uncertainty (every modulus scales as 1/g)."""
    from rheosim.fit.estimate import from_arrays, to_block
    from rheosim.fit.stats import RMSE_NAMES, t_quantile, widened

    mesh_rel = run.g_mesh_se / run.g if run.g > 0 else 0.0
    values = loop.values
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.hypot(loop.standard_errors / values, run.g_se / run.g)
    # each side of the fit's own interval (log space: delta-method, or the profile likelihood
    # of a weakly determined constant, open where the data do not bound it) widened by g's
    # standard error and its mesh uncertainty in quadrature: exp(log θ ± q·√((SE/θ)² +
    # (s_g/g)² + u²)) for a delta-method one
    tq = t_quantile(max(loop.n_samples - values.size, 1))
    lows, highs = widened(values, loop.ci95_low, loop.ci95_high, tq,
                          np.hypot(run.g_se / run.g, mesh_rel))
    estimates = from_arrays(loop.parameter_names, values, rel * values, lows, highs)
    rows = parameter_rows(estimates)
    for kind, value in loop.rmse.items():
        name, unit = ("force-fit", "N") if kind == 0 else ("position-fit", "m")
        rows.append((f"{RMSE_NAMES[name]} / noise", f"{fmt(value, unit)} / "
                     f"{fmt(loop.noise[kind], unit)}"))
    rows += [("starts reaching the best fit", f"{loop.n_reached_best} of {loop.n_starts}"),
             ("stop", f"{loop.stop_reason} after {loop.n_iterations} iterations (scaled "
                      f"gradient {numbers.uncertainty(loop.gradient)})" + ("" if loop.converged
                                                          else ", NOT converged")),
             ("1D runs / wall time", f"{loop.n_fe_runs} / {fmt(loop.wall_time, 's')}")]
    block = loop.to_dict()
    block.update(mesh_rel_se=float(mesh_rel), g=float(run.g),
                 parameters=to_block(estimates),
                 note="the specimen's constants, fitted with its g to the exact 1D unilateral "
                      "model (lift-off, re-contact, force control); standard errors include "
                      "g's (from γ), intervals also g's mesh uncertainty")
    return loop.model, rows, block


def _free_fit_of(run: ForceRun, data, analytic, n: int, window: float | None = None,
                 grown_from=None):
    """(cost, free parameters, samples, fit) of a free n-layer fit on the route the main fit
    took (the analytic one when ``analytic`` kept full contact); ``window`` as _contact_fit.
    Its intervals are the delta method's: the fit is a check (its cost, whether every constant
    is determined), never reported, so the profile likelihood's runs would buy nothing."""
    if analytic is not None and analytic.contact.full_contact:
        ff = _analytic(run, ForceRequest(), n, profile=False)
        return ff.cost, ff.n_free, ff.n_samples, ff
    if grown_from is None:
        an = (_analytic(run, ForceRequest(), n, profile=False)
              if run.prep.protocol.is_displacement_controlled else None)
        loop, _ = _contact_fit(run, data, an, n, window=window, profile=False)
    else:
        # a check: the fit's own layers with one more as its starts (no analytic warm start:
        # 1.2 s of a TPA's), one layer's random ones — the 3-layer check of a 2-layer TPA fit
        # 5.4 → ~3 s, the same verdicts on the 2 %-noise records that needed it
        loop, _ = _contact_fit(run, data, None, n, window=window, profile=False,
                               extra_starts=_grown(grown_from),
                               n_random=min(int(run.loaded.config.fit.starts),
                                            CONTACT_STARTS_PER_LAYER))
    return loop.cost, loop.values.size, loop.n_samples, loop


def _grown(model) -> tuple:
    """Starts for a fit with one layer more than ``model``: its layers and a new one of a tenth
    of its total modulus, 10 × slower than its slowest, 10 × faster than its fastest, or
    between two neighbours (geometric mean of their τ)."""
    from rheosim.physics.models import ParallelModel

    E, c = np.asarray(model.E, dtype=float), np.asarray(model.c, dtype=float)
    if E.size == 0 or not np.all(E > 0):
        return ()
    tau = np.sort(c / E)
    taus = [10.0 * tau[-1], 0.1 * tau[0]] + [float(np.sqrt(a * b)) for a, b in
                                             zip(tau[:-1], tau[1:], strict=True)]
    e_new = 0.1 * float(E.sum())
    return tuple(ParallelModel(E=(*E, e_new), c=(*c, e_new * t), dashpot=model.dashpot,
                               spring=model.spring) for t in taus)


def _one_more_layer(run: ForceRun, data, small: SmallStrainFit) -> LayerCheck | None:
    """The free fit with one layer more than the main fit's, on its route and samples, as a
    :class:`LayerCheck` (None past MAX_COMPARE_LAYERS, on a failed fit, or when the two fits
    did not see the same samples: their BICs would not compare)."""
    from rheosim.fit.fe_loop import FORCE
    from rheosim.fit.stats import information_criteria

    n = run.n + 1
    if n > MAX_COMPARE_LAYERS:
        return None
    try:
        # the main fit's ringing window (none when it dropped no sample): the same samples
        window = small.excluded["window_s"] if small.excluded is not None else 0.0
        cost, k, samples, more = _free_fit_of(run, data, small.analytic, n, window,
                                              grown_from=small.model)
    except (FitError, DataError):
        return None
    cost0, k0, samples0 = small.information
    if samples != samples0:
        return None
    delta = information_criteria(cost, samples, k)[1] - information_criteria(cost0, samples0,
                                                                             k0)[1]
    rmse = (more.rmse if isinstance(more.rmse, dict) else {FORCE: more.rmse})
    return LayerCheck.of(n, delta, {("force" if key == FORCE else "position"): float(val)
                                    for key, val in rmse.items()}, more)


def _layer_selection(run: ForceRun, data, analytic, progress=None) -> dict:
    """``--compare-layers`` on a schedule: free fits of n = 1..MAX_COMPARE_LAYERS layers on
    the route the main fit took, with AIC/BIC on the noise-scaled residuals."""
    from rheosim.fit.stats import information_criteria

    rows = []
    for n in range(1, MAX_COMPARE_LAYERS + 1):
        try:
            # (only their costs count: no profile-likelihood intervals)
            cost, k, samples = _free_fit_of(run, data, analytic, n)[:3]
        except (FitError, DataError) as exc:
            rows.append({"layers": n, "error": str(exc)})
            continue
        finally:
            if progress:
                progress(n / MAX_COMPARE_LAYERS)
        aic, bic = information_criteria(cost, samples, k)
        rows.append({"layers": n, "cost": float(cost), "parameters": int(k),
                     "aic": aic, "bic": bic})
    scored = [r for r in rows if "bic" in r]
    best = min(scored, key=lambda r: r["bic"])["layers"] if scored else None
    return {"fits": rows, "best_by_bic": best,
            "note": "AIC/BIC of the same data and route; only differences mean anything"}


def _scaled(model, scale: float):
    """The model with every modulus (E_i, c_i, α_i, c_d, E_s) times ``scale``."""
    return replace(model, E=tuple(scale * e for e in model.E),
                   c=tuple(scale * c for c in model.c),
                   alpha=tuple(scale * a for a in model.alpha),
                   dashpot=scale * model.dashpot, dashpot_alpha=scale * model.dashpot_alpha,
                   spring=scale * model.spring)
