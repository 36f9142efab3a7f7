"""``rheosim fit-force`` with ``material.strain: finite``: every branch's constants (and the
Mooney–Rivlin fraction w) fitted with the finite-strain FE model in the loop (issue 20 §4).

Steps:

1. the small-strain fit of the same record by its route (``fit_force_schedule.
   small_strain_fit``: analytic, or the 1D contact model when the plate lifts off), which gives
   the specimen's small-strain constants;
2. both models on the given mesh: the FE plate force of the small-strain fit (moduli scaled by
   g/g_mesh, so the mesh reproduces the specimen's plate-force factor, as the schedule fits'
   FE re-simulation does) and the finite-strain fit started there
   (``rheosim.fit.finite_fit``, Levenberg–Marquardt with direct-differentiation
   sensitivities of the finite-strain engine);
3. the finite-strain constants on the mesh scaled back by g_mesh/g (the specimen's), with the
   model comparison: χ², RMSE, AIC and BIC of both models on the same samples and mesh, so
   the report shows when large deformation matters.

The linear elastic mesh factor corrects the mesh's stiffness to first order in the strain (at
finite strain the mesh error changes a little with the deformation: stated in the fit file).
Only the free mode: Σc from a shape fit, dual moduli and the joint fit rest on the paper's
small-strain relations (Eqs. 31-37). Creep records (force-controlled steps) fit their plate
position (its sensitivities from the engine's force-controlled steps; no rescaled start, LM
damping × 2 on a rejected step: ``rheosim.fit.finite_fit``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rheosim.commands import numbers
from rheosim.commands.common import Summary, fmt, import_rows, input_files, stage, status_text
from rheosim.commands.fit_checks import fit_quality, schedule_fit_facts
from rheosim.commands.fitting import finish_fit, fit_header, parameter_rows
from rheosim.commands.force_run import ForceRequest, ForceRun, force_run
from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig, material_block
from rheosim.io.results import write_yaml

#: the fit's steps: at most this relative local error (its rtol) whatever the config asks,
#: so a forward run takes seconds (the step sequence then changes little with the constants)
FIT_RTOL = 1e-4
#: a move to the continuum beyond these (and beyond 2 SE) makes the fit poor: one refinement's
#: first-order extrapolation is only trusted near the asymptotic range; on the cylinder of
#: configs/tpa_large.yaml the 10 × 10 mesh moves the moduli by ≤ 4 % and w by 0.07, while 6 × 6
#: and 4 × 4 moved them by 8-9 % and w by 0.26-0.40 and the extrapolated constants left their
#: intervals
MESH_MOVE_POOR = 0.05      # relative, moduli and viscosities
MESH_MOVE_POOR_W = 0.1     # absolute, the Mooney–Rivlin fraction w


def loop_options(max_iter: int):
    """LM's stops for the finite-strain fit: each iteration is an FE run of seconds, so it
    stops at what the data can tell apart — a relative cost decrease below 1e-6 (Δχ² ~ 1e-3
    on a 1000-sample record) or a scaled gradient below 2e-4 (the cosine between residual and
    a Jacobian column: a step of ~0.01 SE for an uncorrelated parameter, cos·√N SE), not the
    1e-8 the cheap 1D fits afford."""
    from rheosim.fit.fe_loop import LoopOptions

    return LoopOptions(max_iter=max_iter, ftol=1e-6, gtol=2e-4)


@dataclass(frozen=True, eq=False)
class FiniteFEForward:
    """The finite-strain FE forward model of the fit: ``simulate_finite`` with sensitivities
    on ``body`` (the given mesh) under ``protocol``, sampled at the observation times:
    ``forward(law) -> (plate force (N,), d force/dθ (N, k))``."""

    body: object
    protocol: object
    solver: object
    friction: float | None
    time: np.ndarray
    kind: np.ndarray

    def __call__(self, law) -> tuple[np.ndarray, np.ndarray]:
        from rheosim.fe.finite.solver import simulate_finite
        from rheosim.fe.solver import OutputOptions
        from rheosim.fit.fe_loop import sampled_observables

        sim = simulate_finite(self.body, (law, law), self.protocol, self.solver,
                              OutputOptions(every=10**9), friction=self.friction,
                              sensitivities=True)
        f = sampled_observables(sim, self.time, self.kind)
        S, D = sim.plate_force_sensitivity, sim.plate_position_sensitivity
        cols = [sampled_observables(replace(sim, plate_force=S[:, j], plate_position=D[:, j]),
                                    self.time, self.kind) for j in range(S.shape[1])]
        return f, np.column_stack(cols)


def run_finite_fit(loaded: LoadedConfig, output: Path | str, shape_fit: Path | str | None,
                   request: ForceRequest, progress=None) -> Summary:
    """The finite-strain branch of ``run_fit_force`` (module docstring)."""
    from rheosim.commands.common import build_body, solver_options
    from rheosim.commands.fit_force_schedule import observations, small_strain_fit
    from rheosim.commands.strain import finite_laws
    from rheosim.fit.fe_loop import FORCE, POSITION
    from rheosim.fit.finite_fit import (
        W_START,
        fit_finite,
        information_criteria,
        open_above,
        separated_layers,
        with_stiffening_start,
    )

    if loaded.config.material.regions:
        raise ConfigError(f"{loaded.where(('material', 'regions'))}: fit-force at finite strain "
                          "fits one material; with material regions it is not available yet "
                          "(simulate runs them): expected one material, or material.strain: "
                          "small with fit.region")
    if request.compare_layers:
        raise ConfigError("--compare-layers compares layer counts on the small-strain routes; "
                          f"at {loaded.where(('material', 'strain'))} finite fit each count "
                          "with --layers N and compare the fits' AIC and BIC in the report")
    run = force_run(loaded, shape_fit, request)
    if run.mode != "free":
        raise ConfigError(f"fit mode '{run.mode}' rests on the paper's small-strain relations "
                          "(Σc from the residual shape, dual moduli: Eqs. 31-37); at "
                          f"{loaded.where(('material', 'strain'))} finite the constants are "
                          "fitted free: use --free (or material.strain: small)")
    protocol = run.prep.protocol
    data = observations(protocol, run.prep.force)
    small = small_strain_fit(run, request, data, stage(progress, 0.0, 0.1))
    g_mesh = float(run.prep.quasi.plate_force_factor(run.gamma))
    scale = run.g / g_mesh  # specimen → mesh constants
    body = build_body(loaded, run.prep.mesh, protocol)
    solver = replace(solver_options(loaded), rtol=max(solver_options(loaded).rtol, FIT_RTOL))
    cfg = loaded.config
    forward = FiniteFEForward(body, protocol, solver, cfg.protocol.plate.friction,
                              data.time, data.kind)
    small_fe = _small_strain_on_mesh(run, _scaled(small.model, scale), data,
                                     stage(progress, 0.1, 0.2))
    # the small-strain fit's layers, made distinct where it collapsed them (one start only)
    start = finite_laws(cfg.material, _scaled(separated_layers(
        small.model, cfg.fit.bounds.relaxation_time), scale), run.gamma)[0]
    stiffening = cfg.material.stiffening
    if stiffening is not None and stiffening.law == "mooney-rivlin":
        start = with_stiffening_start(start, stiffening.w or W_START)
    finite = fit_finite(forward, data, start, loop_options(40),
                        progress=stage(progress, 0.2, 0.75))
    finite, data, time_block = _time_step_check(forward, data, finite,
                                                stage(progress, 0.75, 0.8))
    limits = slow_layer_limits(forward, data, finite, stage(progress, 0.8, 0.9))
    mesh_block, mesh_warn, mesh_reasons = None, [], []
    if cfg.fit.mesh == "continuum":
        converged = bool(finite.loop.converged)
        mesh_block, mesh_warn, mesh_reasons, finite = _mesh_check(run, body, forward, finite, data,
                                                    stage(progress, 0.9, 0.99))
        mesh_warn = [w + _cell_shape_note(loaded) for w in mesh_warn]
        if not converged and mesh_reasons:
            # from an unconverged fit the refit to the continuum moves on along the valley the
            # fit stopped in: that move is not the mesh's (a 2 × 2 mesh exact for homogeneous
            # compression "moved" 15-82 % and was told to refine); the fit is poor for not
            # converging (fit_quality)
            mesh_reasons = []
            mesh_warn = [w + " (but the fit on the given mesh did not converge: the move is "
                         "the unconverged fit's, not the mesh's)" for w in mesh_warn]
    for limit in limits:
        finite = open_above(finite, limit)
    finite = _w_at_zero(forward, data, finite, stage(progress, 0.99, 1.0))
    loop = _to_specimen(finite.loop, 1.0 / scale)
    law = finite.law
    p_small, p_finite = len(small.model.E) * 2 + (small.model.dashpot > 0) \
        + (small.model.spring > 0), loop.values.size
    # the record's observable: the plate force, or under force control (creep) its position
    kind = FORCE if FORCE in loop.rmse else POSITION
    rmse_key, unit = ("force_rmse_N", "N") if kind == FORCE else ("position_rmse_m", "m")
    comparison = {
        "small": {"chi2": small_fe["chi2"], rmse_key: small_fe["rmse"],
                  "n_parameters": int(p_small),
                  **information_criteria(small_fe["chi2"], data.time.size, p_small)},
        "finite": {"chi2": float(loop.cost), rmse_key: float(loop.rmse[kind]),
                   "n_parameters": int(p_finite),
                   **information_criteria(loop.cost, data.time.size, p_finite)},
        "n_samples": int(data.time.size),
        "note": "both on the given mesh (moduli × g/g_mesh), the same samples and noise: "
                "χ² = Σ((F − F_measured)/σ)², AIC = χ² + 2p, BIC = χ² + p ln N",
    }
    fit: dict = {**fit_header(loaded, "force"), "mode": "free", "poisson": float(run.gamma),
                 "poisson_source": str(shape_fit) if run.shape is not None else "config",
                 "protocol": "schedule" if cfg.protocol.is_schedule else "push-hold",
                 "route": "fe-in-the-loop", "strain": "finite",
                 "why_route": "material.strain: finite (the finite-strain FE model in the "
                              "loop, direct-differentiation sensitivities)",
                 "force": {**finite.to_dict(), **_block(loop),
                           "mesh_scale": float(1.0 / scale),  # g_mesh/g, as the FE loop's
                           "time_step_check": time_block},
                 "small_strain": {"route": small.route, **small.force_block},
                 **({"mesh_check": mesh_block} if mesh_block is not None else {}),
                 "model_comparison": comparison}
    estimates = loop.estimates
    dating = _contact_systematic(run, data, finite)
    if dating is not None:
        from rheosim.commands.contact_dating import widened_estimates
        from rheosim.fit.estimate import to_block
        from rheosim.fit.stats import t_quantile

        estimates = widened_estimates(estimates, dating["relative_systematic"],
                                      t_quantile(max(data.time.size - len(estimates), 1)))
        fit["force"]["parameters"] = to_block(estimates)
        fit["force"]["contact_dating"] = dating
    facts = schedule_fit_facts(loop, data)
    warnings, reasons = fit_quality(facts, cfg.fit.bounds.relaxation_time, None)
    reasons = reasons + mesh_reasons
    fit["warnings"], fit["status"] = warnings + mesh_warn, "poor" if reasons else "ok"
    fit["status_reasons"] = reasons
    finish_fit(fit, loaded, input_files(loaded, shape_fit))
    material = material_block(loop.model, cfg.material.density, run.gamma)
    material["strain"] = "finite"
    if law.stiffening.law == "mooney-rivlin":
        material["stiffening"] = {"law": "mooney-rivlin", "w": float(law.stiffening.w)}
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force (free, finite strain, fe-in-the-loop) of {loaded.path}")
    rows = [("mode / route", "free / fe-in-the-loop (finite strain)"),
            ("Poisson's ratio γ", f"{run.gamma:.4f}"), ("plate-force factor g", fmt(run.g, "m")),
            *parameter_rows(estimates),
            (f"{rmse_key.split('_')[0]} RMSE over the fitted samples / noise",
             f"{fmt(loop.rmse[kind], unit)} / {fmt(loop.noise[kind], unit)}"),
            (f"small-strain fit on the mesh: {rmse_key.split('_')[0]} RMSE",
             fmt(small_fe["rmse"], unit)),
            ("AIC small / finite strain", f"{numbers.value(comparison['small']['aic'])} / "
                                          f"{numbers.value(comparison['finite']['aic'])}"),
            ("stop", f"{loop.stop_reason} after {loop.n_iterations} iterations"
                     + ("" if loop.converged else ", NOT converged")),
            ("FE runs / wall time", f"{loop.n_fe_runs} / {fmt(loop.wall_time, 's')}"),
            *import_rows(loaded),
            ("fit status", status_text(fit["status"], reasons))]
    return Summary("fit-force (free, finite strain)", rows, [Path(output)], fit["warnings"],
                   status=fit["status"])


def _w_at_zero(forward: FiniteFEForward, data, finite, progress=None):
    """The fit with w's interval from 0 when its interval starts below W_ZERO_TEST and the
    neo-Hookean law (w = 0) fits the data within the 95 % quantile²
    (``rheosim.fit.finite_fit.neo_hookean_limit``); as it is otherwise."""
    from rheosim.fit.finite_fit import W_ZERO_TEST, neo_hookean_limit, open_at_zero

    names = list(finite.loop.parameter_names)
    if "w" not in names or not finite.loop.ci95_low[names.index("w")] < W_ZERO_TEST:
        return finite
    return open_at_zero(finite, neo_hookean_limit(forward, data, finite, loop_options(8),
                                                  progress))


def _contact_systematic(run: ForceRun, data, finite) -> dict | None:
    """The fit file's ``contact_dating`` block of a finite fit whose record had its approach
    cut (None otherwise): the contact instant's and the tare's uncertainty carried into the
    constants linearly, with the fit's own Jacobian J (scaled residuals in x = log θ, logit w):
    δx = J⁺ ∂r/∂ν · σ_ν for ν the instant (∂y/∂δ = the fitted curve's slope, less the approach
    speed for a plate position) and the tare (∂y/∂b = −1 for a force). The record is not
    re-dated: the small-strain route's profile would take the stiffening that a linear model
    misses for a later contact (on a 30 % bite it moved contact 3 prior SDs, w then 5 SEs off);
    a ``{file: ...}`` path cut at the same instant moves with the record, so only the tare
    counts there."""
    from rheosim.commands.contact_dating import needs_dating, tare_se
    from rheosim.fit.fe_loop import POSITION
    from rheosim.fit.finite_fit import FiniteLayout

    force = run.prep.force
    if not needs_dating(force) or finite.jacobian is None:
        return None
    start = force.start
    steps = run.loaded.config.protocol.steps or []
    own_path = any(getattr(st, "file", None) is not None for st in steps)
    f_fit = data.values + finite.residuals * data.sigma
    slope = np.gradient(f_fit, data.time)
    is_pos = data.kind == POSITION
    d_delta = np.where(is_pos, slope - start.approach_speed, slope)   # ∂y/∂δ
    d_tare = np.where(is_pos, 0.0, -1.0)                               # ∂y/∂b
    J = finite.jacobian
    pinv = np.linalg.pinv(J)
    layout = FiniteLayout.of(finite.law)
    theta = layout.values(finite.law)
    rel_of_x = layout.dtheta_dx(layout.vector(finite.law)) / np.where(theta != 0, theta, 1.0)
    parts = {}
    for name, dy, sigma in (("instant", d_delta, 0.0 if own_path else start.time_se),
                            ("tare", d_tare, tare_se(force))):
        # r = (f − y)/σ: a data change dy·σ_ν moves the fit by J⁺ (dy/σ) σ_ν
        parts[name] = np.abs(pinv @ (dy / data.sigma) * sigma * rel_of_x)
    total = np.hypot(parts["instant"], parts["tare"])
    names = finite.loop.parameter_names
    return {"shift_s": 0.0, "prior_se_s": float(start.time_se),
            "tare_se_N": float(tare_se(force)),
            "relative_systematic": {n: float(v) for n, v in zip(names, total, strict=True)},
            "instant_relative_systematic": {n: float(v) for n, v in
                                            zip(names, parts["instant"], strict=True)},
            "tare_relative_systematic": {n: float(v) for n, v in
                                         zip(names, parts["tare"], strict=True)},
            "note": "the cut approach's contact instant (its dating's SE) and the tare carried "
                    "into the constants linearly with the fit's Jacobian, in quadrature with "
                    "the SEs; the record is not re-dated at finite strain"
                    + (" (the plate path is the record's own: only the tare)" if own_path
                       else "")}


#: the time steps' error of a finite fit is measured by one run at this fraction of its rtol
#: (BDF2 with error-per-step control: the global error scales with rtol, so the converged
#: model is F + (F_tight − F)/(1 − TIME_CHECK_RTOL)) ...
TIME_CHECK_RTOL = 0.1
#: ... and corrected when that defect's RMS exceeds this share of the noise
TIME_DEFECT_MIN = 0.02
#: the correction's own standard uncertainty, a share of its move (tolerance proportionality
#: holds only roughly), in the 95 % intervals
TIME_SHARE = 0.2


def _time_step_check(forward: FiniteFEForward, data, finite, progress=None):
    """(fit, observations, the fit file's ``time_step_check`` block): the fitted law run once
    at TIME_CHECK_RTOL × the fit's rtol; where the steps' error, so measured, exceeds
    TIME_DEFECT_MIN of the noise, the fit is refitted to the data less it
    (``rheosim.fit.finite_fit.defect_corrected``) and the observations returned are those
    less it (what the fit's residuals are against). Measured by an independent check
    (homogeneous compression, 0.1 % noise, rtol 5e-4): the constants were 0.25-0.44 % off,
    4-9 SEs with status ok, four of five intervals missing the truth."""
    from rheosim.fe.finite.solver import simulate_finite
    from rheosim.fe.solver import OutputOptions
    from rheosim.fit.fe_loop import sampled_observables
    from rheosim.fit.finite_fit import LINEAR_MOVE_SE, FiniteLayout, defect_corrected

    tight = replace(forward.solver, rtol=forward.solver.rtol * TIME_CHECK_RTOL)
    sim = simulate_finite(forward.body, (finite.law, finite.law), forward.protocol, tight,
                          OutputOptions(every=10**9), friction=forward.friction,
                          progress=stage(progress, 0.0, 0.5))
    f_tight = sampled_observables(sim, forward.time, forward.kind)
    f_fit = data.values + finite.residuals * data.sigma
    defect = (f_tight - f_fit) / (1.0 - TIME_CHECK_RTOL)
    rms = float(np.sqrt(np.mean((defect / data.sigma) ** 2)))
    block = {"rtol": float(forward.solver.rtol), "check_rtol": float(tight.rtol),
             "defect_rms_in_noise": rms, "corrected": False,
             "note": "the fitted law rerun at a tenth of the fit's rtol; the fit is refitted "
                     "to the data less the steps' error when it exceeds "
                     f"{TIME_DEFECT_MIN:g} of the noise (RMS), {TIME_SHARE:g} of the move "
                     "in the 95 % intervals"}
    if not rms > TIME_DEFECT_MIN:
        return finite, data, block
    # a move within LINEAR_MOVE_SE is one Gauss–Newton step on the fit's Jacobian (no FE run:
    # configs/tpa_large.yaml's moved ≤ 0.5 SE, where the LM refit took two runs, ~9 s)
    moved, _ = defect_corrected(forward, data, finite, defect, TIME_SHARE, loop_options(8),
                                stage(progress, 0.5, 1.0), linear_within=LINEAR_MOVE_SE)
    layout = FiniteLayout.of(finite.law)
    before, after = layout.values(finite.law), layout.values(moved.law)
    names = finite.loop.parameter_names
    linear = moved.loop.n_fe_runs == finite.loop.n_fe_runs
    block.update(corrected=True, by=("one Gauss-Newton step on the fit's Jacobian (every "
                                     f"move within {LINEAR_MOVE_SE:g} SE)") if linear
                 else "a refit (Levenberg-Marquardt, FE runs with sensitivities)", move={
        n: float(a - b) if n == "w" else float(a / b - 1.0)
        for n, a, b in zip(names, after, before, strict=True)})
    return moved, replace(data, values=data.values - defect), block


def slow_layer_limits(forward: FiniteFEForward, data, fit, progress=None) -> list:
    """The spring limit (``rheosim.fit.finite_fit.spring_limit``) of every Maxwell layer whose
    relaxation time exceeds SLOW_LAYER × the record (the layers the record sees nearly as
    springs, whose c_i the data may bound from below only), on the given mesh and data."""
    from rheosim.commands.fit_checks import SLOW_LAYER
    from rheosim.fit.finite_fit import spring_limit

    m = fit.law.model
    record = float(data.time.max() - data.time.min())
    slow = [i + 1 for i in range(m.n) if m.c[i] / m.E[i] > SLOW_LAYER * record]
    return [spring_limit(forward, data, fit, i, loop_options(8),
                         stage(progress, k / len(slow), (k + 1) / len(slow)))
            for k, i in enumerate(slow)]


def mesh_move_reasons(names, move, values, standard_errors) -> list[str]:
    """The status reason (none or one) of a move to the continuum (``move``, in the units of
    ``values``) beyond MESH_MOVE_POOR of a modulus or MESH_MOVE_POOR_W of w and beyond 2 SE
    (a weakly determined constant, e.g. a layer far slower than the record, may move freely)."""
    too_far = [n for n, d, v, se in zip(names, move, values, standard_errors, strict=True)
               if abs(d) > 2 * se
               and (abs(d) > MESH_MOVE_POOR_W if n == "w" else abs(d) > MESH_MOVE_POOR * abs(v))]
    if not too_far:
        return []
    return [f"the mesh is too coarse for this strain: the move to the continuum of "
            f"{', '.join(too_far)} exceeds what one refinement can extrapolate (5 % of a "
            "modulus, 0.1 of w); refine geometry.mesh"]


def _mesh_check(run: ForceRun, body, forward: FiniteFEForward, finite, data, progress=None):
    """The fit moved from the given mesh to the continuum (``fit.mesh: continuum``): the fitted
    law run once on the uniformly refined mesh (its constants mapped to that mesh by the
    small-strain factors g_mesh/g_refined), then refitted on the given mesh to the data less
    twice the refinement's defect (a first-order mesh error;
    ``rheosim.fit.finite_fit.to_continuum``), half the move added to the 95 % intervals.
    The linear factor g_mesh/g removes the mesh's small-strain stiffness
    exactly; this removes what is left of the mesh error at finite strain (the contact edge,
    the bulge, the stiffening), which moved w by ~0.07 on the 10 × 10 cylinder of
    configs/tpa_large.yaml. Returns (the fit file's ``mesh_check`` block, warnings, status
    reasons — a move beyond MESH_MOVE_POOR —, the extrapolated fit)."""
    from rheosim.fe.finite.solver import simulate_finite
    from rheosim.fe.solver import OutputOptions
    from rheosim.fit.fe_loop import sampled_observables
    from rheosim.fit.finite_fit import FiniteLayout, to_continuum
    from rheosim.physics.finite_strain import FiniteLaw

    g_mesh = float(run.prep.quasi.plate_force_factor(run.gamma))
    g_fine = float(run.prep.quasi.refined().plate_force_factor(run.gamma))
    law = finite.law
    fine_law = FiniteLaw(_scaled(law.model, g_mesh / g_fine), law.poisson, law.stiffening)
    sim = simulate_finite(body.refined(), (fine_law, fine_law), forward.protocol,
                          forward.solver, OutputOptions(every=10**9),
                          friction=forward.friction, progress=stage(progress, 0.0, 0.6))
    f_fine = sampled_observables(sim, forward.time, forward.kind)
    moved, _ = to_continuum(forward, data, finite, f_fine, loop_options(8),
                            stage(progress, 0.6, 1.0))
    layout = FiniteLayout.of(law)
    dtheta = layout.values(moved.law) - layout.values(law)
    loop = finite.loop
    names = loop.parameter_names
    is_w = np.array([n == "w" for n in names])
    spec = np.where(is_w, 1.0, g_mesh / run.g)  # mesh → specimen units
    rel = np.where(is_w, dtheta, dtheta / loop.values)
    warnings = []

    def moved_by(name: str, r: float) -> str:
        return (("+" if r > 0 else "") + numbers.value(r) if name == "w"
                else numbers.percent(r, signed=True))

    big = [f"{n} {moved_by(n, r)} ({abs(d) / se:.1f} SE)" for n, r, d, se in
           zip(names, rel, dtheta, loop.standard_errors, strict=True) if abs(d) > 2 * se]
    reasons = mesh_move_reasons(names, dtheta, loop.values, loop.standard_errors)
    if big:
        warnings.append("the given mesh is coarse for this strain: from it to the continuum "
                        "(one uniform refinement, first-order extrapolation) the constants "
                        "moved by " + ", ".join(big) + "; the fit gives the extrapolated "
                        "constants with half the move in their 95 % intervals, a finer "
                        "geometry.mesh makes them surer")
    block = {"method": "the fitted law once on one uniform refinement of the mesh; the "
                       "constants refitted to the data less twice that defect (first-order "
                       "mesh error, defect correction); half the move is in the 95 % "
                       "intervals",
             "g_mesh": g_mesh, "g_refined": g_fine,
             "given_mesh": {n: float(v * f) for n, v, f in
                            zip(names, loop.values, spec, strict=True)},
             "shift_to_continuum": {n: float(d * f) for n, d, f in
                                    zip(names, dtheta, spec, strict=True)},
             "refined_force_change_rms_N": float(np.sqrt(np.mean(
                 (f_fine - (data.values + finite.residuals * data.sigma)) ** 2))),
             "note": "constants in the specimen's units (the mesh's × g_mesh/g); the fit's "
                     "RMSE, χ² and AIC are those of the given mesh at its own constants"}
    return block, warnings, reasons, moved


#: cells longer than this in one direction than in the other get the note below
CELL_ASPECT_NOTE = 1.5


def _cell_shape_note(loaded: LoadedConfig) -> str:
    """A sentence for the coarse-mesh warning when the structured mesh's cells are far from
    square: at finite strain such cells converge slower than square ones (measured on
    configs/tpa_large.yaml's cylinder, benchmarks/bench_finite_mesh.py: the peak force of
    40 × 20, cells 1 : 2, 4.3 % from the continuum, as far as 10 × 10's 4.1 %, where 20 × 20 is
    2.75 %); '' otherwise (and for a mesh file)."""
    geo = loaded.config.geometry
    if geo.mesh.nx is None or geo.mesh.ny is None:
        return ""
    dx, dy = geo.extent / geo.mesh.nx, geo.height / geo.mesh.ny
    aspect = max(dx, dy) / min(dx, dy)
    if aspect <= CELL_ASPECT_NOTE:
        return ""
    return (f"; its cells are {dx * 1e3:.3g} × {dy * 1e3:.3g} mm ({aspect:.1f} : 1), and at "
            "finite strain cells far from square converge slower than square ones (README, "
            f"mesh convergence): {loaded.where(('geometry', 'mesh'))} with nx : ny ≈ "
            f"{geo.extent / geo.height:.3g} gives about square cells")


def _scaled(model, scale: float):
    """The model with every modulus (E_i, c_i, c_d, E_s) times ``scale``."""
    return replace(model, E=tuple(scale * e for e in model.E),
                   c=tuple(scale * c for c in model.c), dashpot=scale * model.dashpot,
                   spring=scale * model.spring, alpha=tuple(scale * a for a in model.alpha),
                   dashpot_alpha=scale * model.dashpot_alpha)


def _to_specimen(loop, factor: float):
    """A LoopFit of mesh constants as the specimen's: moduli, viscosities, their SEs and
    intervals × ``factor`` (g_mesh/g); w unchanged."""
    keep = np.array([n == "w" for n in loop.parameter_names])
    f = np.where(keep, 1.0, factor)
    return replace(loop, model=_scaled(loop.model, factor), values=loop.values * f,
                   standard_errors=loop.standard_errors * f, ci95_low=loop.ci95_low * f,
                   ci95_high=loop.ci95_high * f)


def _block(loop) -> dict:
    """The specimen's constants for the fit file's force block (overriding the mesh's)."""
    from rheosim.fit.estimate import to_block

    m = loop.model
    return {"E": [float(v) for v in m.E], "c": [float(v) for v in m.c],
            "dashpot": float(m.dashpot), "spring": float(m.spring),
            "parameters": to_block(loop.estimates)}


def _small_strain_on_mesh(run: ForceRun, mesh_model, data, progress=None) -> dict:
    """χ² and RMSE of the small-strain model (its mesh constants) by the small-strain FE
    engine on the given mesh, at the observation times."""
    from rheosim.commands.common import build_body, solver_options
    from rheosim.fe.solver import OutputOptions, simulate
    from rheosim.fit import stats
    from rheosim.fit.fe_loop import sampled_observables

    body = build_body(run.loaded, run.prep.mesh, run.prep.protocol)
    sim = simulate(body, mesh_model, run.gamma, run.prep.protocol, solver_options(run.loaded),
                   OutputOptions(every=10**9), progress=progress)
    err = sampled_observables(sim, data.time, data.kind) - data.values
    return {"chi2": float(np.sum((err / data.sigma) ** 2)), "rmse": stats.rmse(err)}
