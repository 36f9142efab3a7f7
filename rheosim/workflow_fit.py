"""Plain functions behind ``rheosim fit-shape`` and ``rheosim fit-force`` (paper §IV-B, §V).

Fit files are YAML with a ``material:`` block that a config can use as is (``simulate
--material FIT.yaml``) and a ``fit:`` block with the statistics::

    fit:
      kind: shape | force
      mode: free | viscosity-sum | dual | joint      (force fits)
      poisson: γ used for g, poisson_source: where it came from
      shape: {...}   ShapeFit.to_dict()               (shape fits)
      force: {...}   ForceFit.to_dict()               (force fits)
      dual: {...}    DualFit.to_dict()                (dual-moduli fits)
      joint: {...}   JointFit.to_dict()               (joint fits)
      layer_selection: {...}  n = 1..4 with AIC/BIC   (free force fits)
      selfcheck: {...}        FE re-simulation errors (when available)
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from rheosim import __version__
from rheosim.config import (
    LoadedConfig,
    load_config,
    load_fit_file,
    material_block,
    material_model,
)
from rheosim.errors import ConfigError
from rheosim.results import check_output_file, write_yaml
from rheosim.workflow import (
    Progress,
    Summary,
    _fmt,
    build_mesh,
    input_files,
    load_experiment,
    plate_center,
)

MAX_SELECT_LAYERS = 4
SELFCHECK_ROWS = (("fe_force_rmse", "force RMSE", "N"),
                  ("fe_force_rmse_relative", "force RMSE / peak", ""),
                  ("fe_held_rms", "held-shape RMS marker error", "m"),
                  ("fe_final_rms", "final-shape RMS marker error", "m"),
                  ("fe_residual_depth_error", "residual depth error (relative)", ""))


def _prepare(loaded: LoadedConfig, need_markers: bool):
    """Mesh, quasi-static solver, force data and (fit-layer) marker data of a config."""
    from rheosim.fe.quasistatic import QuasiStatic
    from rheosim.fit.markers import MarkerData

    cfg = loaded.config
    mesh = build_mesh(loaded)
    force, markers = load_experiment(loaded, mesh, need_force=True, need_markers=need_markers)
    p = cfg.protocol
    quasi = QuasiStatic.build(mesh, cfg.geometry.thickness, p.plate.width, plate_center(loaded),
                              p.plate.contact, p.floor)
    fit_markers = None
    if markers is not None:
        t_final = cfg.experiment.final_time if cfg.experiment.final_time is not None \
            else p.end_time
        tau = t_final - (p.push_time + p.hold_time)
        if tau <= 0:
            raise ConfigError(f"{loaded.where(('experiment', 'final_time'))}: the final shape "
                              f"must be measured after release (t_p + t_h = "
                              f"{p.push_time + p.hold_time:g} s), got {t_final:g} s")
        fit_markers = MarkerData(markers.initial, markers.held, markers.final, final_time=tau)
    return mesh, quasi, force, fit_markers


def _header(loaded: LoadedConfig, kind: str) -> dict:
    return {"kind": kind, "config": str(loaded.path), "rheosim_version": __version__,
            "created": datetime.now(UTC).isoformat(timespec="seconds")}


def _force_fit(loaded: LoadedConfig, force, g: float, layers: int, viscosity_sum=None,
               g_se: float = 0.0, shape=None):
    """Eq. 33 fit with the config's fit options; ``g_se`` propagates γ's uncertainty and
    ``shape`` (the ShapeFit g came from) carries its mesh check and warnings into the result."""
    from rheosim.fit.force import fit_force

    cfg = loaded.config
    p, f = cfg.protocol, cfg.fit
    return fit_force(force.time, force.force, g, p.speed, p.push_time, p.hold_time,
                     n_layers=layers, dashpot=f.dashpot, viscosity_sum=viscosity_sum,
                     seed=f.seed, n_starts=f.starts, bounds=f.bounds.relaxation_time,
                     g_se=g_se, shape=shape)


def mesh_check_block(result) -> dict | None:
    """The mesh-discretisation check of g (from a ShapeFit or ForceFit) for the fit: block."""
    change = getattr(result, "g_mesh_change", None)
    if change is None:
        return None
    out = {"g_mesh_change": float(change),
           "mesh_systematic_rel": float(result.mesh_systematic_rel),
           "note": "g on the uniformly refined mesh vs this mesh; mesh_systematic_rel is the "
                   "implied systematic relative error of every modulus and of Σc (not in the "
                   "standard errors)"}
    for key in ("g", "g_refined", "g_extrapolated"):
        if getattr(result, key, None) is not None:
            out[key] = float(getattr(result, key))
    return out


def mesh_rows(result) -> list[tuple[str, str]]:
    """Summary rows of the mesh check (none when it was not run)."""
    if getattr(result, "g_mesh_change", None) is None:
        return []
    return [("g change under mesh refinement", f"{100 * result.g_mesh_change:+.2f} %"),
            ("mesh systematic (moduli, Σc; not in SEs)",
             f"± {100 * result.mesh_systematic_rel:.2f} %")]


def sum_label(dashpot: bool) -> str:
    """The Σc label, saying whether the parallel dashpot c_d is part of the sum (Eq. 34)."""
    return "Σc = c₁+…+cₙ + c_d" if dashpot else "Σc = c₁+…+cₙ"


def parameter_rows(ff, loading: bool = False) -> list[tuple[str, str]]:
    """One summary row per fitted parameter: value ± SE [95 % interval], with units.

    ``loading``: the c_i of a dual-moduli fit's force fit are the loading viscosities c_i+α_i.
    """
    rows = []
    for name, v, se, lo, hi in zip(ff.parameter_names, ff.values, ff.standard_errors,
                                   ff.ci95_low, ff.ci95_high, strict=True):
        unit = "Pa" if name.startswith("E") else "Pa·s"
        if name == "c_d":
            label = "c_d (parallel dashpot)"
        elif loading and name.startswith("c"):
            label = f"{name}+α{name[1:]} (loading)"
        else:
            label = name
        rows.append((label, f"{v:.4e} ± {se:.2e} {unit}  [95 %: {lo:.4e}, {hi:.4e}]"))
    return rows


def run_fit_shape(config: Path | str, output: Path | str, overrides: Sequence[str] = (),
                  progress: Progress = None) -> Summary:
    """``rheosim fit-shape``: γ from the held shape, Σc from the residual shape (Eq. 34).

    The final shape is usually measured before recovery is complete; the finite-time correction
    uses the recovery curve of a free force fit (``fit.layers`` layers, at the fitted γ).
    """
    from rheosim.fit.shape import correct_viscosity_sum, fit_shape

    loaded = load_config(config, overrides)
    check_output_file(output, "--output", input_files(loaded))
    cfg = loaded.config
    mesh, quasi, force, markers = _prepare(loaded, need_markers=True)
    p = cfg.protocol
    shape = fit_shape(quasi, markers, force.time, force.force, p.speed, p.push_time,
                      p.hold_time, poisson_bounds=cfg.fit.bounds.poisson)
    if progress:
        progress(0.5)
    recovery = _force_fit(loaded, force, shape.g, cfg.fit.layers)
    shape = correct_viscosity_sum(shape, recovery.model, p.push_time, p.hold_time,
                                  recovery_fit=recovery)
    if progress:
        progress(1.0)
    material = cfg.material.model_dump(exclude_none=True)
    material["poisson"] = float(shape.poisson)
    fit = {**_header(loaded, "shape"), "poisson": float(shape.poisson),
           "viscosity_sum": float(shape.viscosity_sum), "shape": shape.to_dict(),
           "correction_model": {"E": [float(v) for v in recovery.model.E],
                                "c": [float(v) for v in recovery.model.c],
                                "note": "free force fit whose recovery curve corrects Σc for "
                                        "the finite measurement time"},
           "mesh_check": mesh_check_block(shape), "warnings": list(shape.warnings)}
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-shape of {loaded.path} (material: config's branches with "
                      "the fitted Poisson's ratio)")
    rows = [("Poisson's ratio γ", f"{shape.poisson:.4f} ± {shape.poisson_se:.4f}"),
            ("Σc (Eq. 34)", f"{shape.viscosity_sum:.4e} ± {shape.viscosity_sum_se:.2e} Pa·s"),
            ("finite-time correction of Σc",
             f"{100 * shape.correction:+.2f} ± {100 * shape.correction_se:.2f} % (SE in Σc's)"),
            ("residual depth (measured → limit)",
             f"{shape.residual_depth_measured:.4e} → {shape.residual_depth:.4e} m"),
            ("held / final RMS marker error", f"{shape.held_rms:.3e} / {shape.final_rms:.3e} m"),
            ("markers", str(shape.n_markers)), ("plate-force factor g", _fmt(shape.g, "m")),
            *mesh_rows(shape)]
    return Summary("fit-shape", rows, [Path(output)], list(shape.warnings))


def _shape_from_file(path: Path | str):
    from rheosim.fit.shape import ShapeFit

    fit = load_fit_file(path).fit
    if fit.get("kind") != "shape" or not isinstance(fit.get("shape"), dict):
        raise ConfigError(f"{path}: not a fit-shape result (expected fit.kind: shape); write one "
                          "with 'rheosim fit-shape CONFIG -o shape_fit.yaml'")
    try:
        return ShapeFit(**fit["shape"])
    except TypeError as exc:
        raise ConfigError(f"{path}: fit.shape does not match this rheosim version "
                          f"({exc})") from None


def resolve_mode(config_mode: str, shape_fit: Path | None, viscosity_sum: float | None,
                 dual_moduli: bool, free: bool) -> str:
    """The force-fit mode from the command-line options and the config's ``fit.mode``.

    ``--dual-moduli``, ``--viscosity-sum`` and ``--free`` decide; else an explicit config
    ``fit.mode``; else (``auto``) Σc fixed to the shape fit's value when ``--shape-fit`` is given
    and free otherwise (the command line of the issue: ``[--shape-fit F | --viscosity-sum V]``).
    """
    if shape_fit is not None and viscosity_sum is not None:
        raise ConfigError("--shape-fit and --viscosity-sum exclude each other: Σc comes either "
                          "from a shape fit or from the given value")
    if sum([dual_moduli, viscosity_sum is not None, free]) > 1:
        raise ConfigError("give at most one of --dual-moduli, --viscosity-sum and --free")
    if dual_moduli:
        return "dual"
    if viscosity_sum is not None:
        return "viscosity-sum"
    if free:
        return "free"
    if config_mode != "auto":
        return config_mode
    return "viscosity-sum" if shape_fit is not None else "free"


def run_fit_force(config: Path | str, output: Path | str, shape_fit: Path | str | None = None,
                  viscosity_sum: float | None = None, layers: int | None = None,
                  dual_moduli: bool = False, free: bool = False, overrides: Sequence[str] = (),
                  progress: Progress = None, selfcheck: bool = True) -> Summary:
    """``rheosim fit-force``: E_i, c_i from the plate force (Eqs. 31-33), as in Table I/II.

    Modes: free (Table I, first set); viscosity-sum (Σc fixed, from ``shape_fit`` or
    ``viscosity_sum``: Table I, second set); dual (free loading fit, then c_i − α_i from the
    residual shape: Table II); joint (force and residual shape with ``fit.weights``).
    γ comes from ``shape_fit`` when given, else from the config's ``material.poisson``.
    """
    from rheosim.fit.force import select_layers

    loaded = load_config(config, overrides)
    check_output_file(output, "--output", input_files(loaded, shape_fit))
    cfg = loaded.config
    mode = resolve_mode(cfg.fit.mode, None if shape_fit is None else Path(shape_fit),
                        viscosity_sum, dual_moduli, free)
    n = cfg.fit.layers if layers is None else int(layers)
    if not 1 <= n <= 6:
        raise ConfigError(f"--layers {n}: expected 1..6 Maxwell layers")
    if viscosity_sum is not None and not (np.isfinite(viscosity_sum) and viscosity_sum > 0):
        raise ConfigError(f"--viscosity-sum {viscosity_sum}: expected a positive Σc in Pa·s")
    shape = _shape_from_file(shape_fit) if shape_fit is not None else None
    needs_shape = mode in ("dual", "joint") or (mode == "viscosity-sum" and viscosity_sum is None)
    if needs_shape and shape is None:
        raise ConfigError(f"fit mode '{mode}' needs the residual shape: give --shape-fit "
                          "shape_fit.yaml (from 'rheosim fit-shape')"
                          + (" or --viscosity-sum VALUE" if mode == "viscosity-sum" else ""))
    mesh, quasi, force, markers = _prepare(loaded, need_markers=False)  # markers if given
    p = cfg.protocol
    gamma = shape.poisson if shape is not None else cfg.material.poisson
    g = float(quasi.plate_force_factor(gamma))
    g_se = float(shape.g_se) if shape is not None else 0.0  # γ given in the config: exact
    fit: dict = {**_header(loaded, "force"), "mode": mode, "poisson": float(gamma),
                 "poisson_source": str(shape_fit) if shape is not None else "config"}
    if mode == "viscosity-sum" and viscosity_sum is not None:
        ff = _force_fit(loaded, force, g, n, viscosity_sum, g_se)
    elif mode == "viscosity-sum":
        from rheosim.fit.pipeline import fit_force_with_shape

        # Σc of the shape fit was corrected for the finite measurement time with a free fit's
        # recovery curve; the constrained model recovers differently: this iterates the two
        f = cfg.fit
        ff = fit_force_with_shape(force.time, force.force, shape, p.speed, p.push_time,
                                  p.hold_time, n_layers=n, dashpot=f.dashpot, seed=f.seed,
                                  n_starts=f.starts, bounds=f.bounds.relaxation_time)
    else:
        ff = _force_fit(loaded, force, g, n, g_se=g_se, shape=shape)
    model = ff.model
    if mode == "viscosity-sum":
        fit["viscosity_sum_used"] = float(ff.viscosity_sum)
        fit["viscosity_sum_used_se"] = float(ff.viscosity_sum_se)
        fit["viscosity_sum_shape"] = (float(shape.viscosity_sum) if shape is not None
                                      and viscosity_sum is None else None)
    fit["force"] = ff.to_dict()
    fit["mesh_check"] = mesh_check_block(ff)
    warnings = list(ff.warnings)
    if progress:
        progress(0.3)
    if mode == "free":
        sel = select_layers(force.time, force.force, g, p.speed, p.push_time, p.hold_time,
                            max_layers=MAX_SELECT_LAYERS, dashpot=cfg.fit.dashpot,
                            seed=cfg.fit.seed, n_starts=cfg.fit.starts,
                            bounds=cfg.fit.bounds.relaxation_time)
        fit["layer_selection"] = {k: v for k, v in sel.to_dict().items() if k != "fits"}
    elif mode == "dual":
        from rheosim.fit.dual import fit_dual

        dual = fit_dual(ff, shape.residual_depth_measured, final_time=shape.final_time)
        model = dual.model
        fit["dual"] = dual.to_dict()
    elif mode == "joint":
        from rheosim.fit.joint import fit_joint

        w = cfg.fit.weights
        if w.force + w.shape <= 0:
            raise ConfigError(f"{loaded.where(('fit', 'weights'))}: expected force + shape > 0")
        joint = fit_joint(ff, force.time, force.force, shape.residual_depth_measured,
                          final_time=shape.final_time, weight=w.shape / (w.force + w.shape))
        model = joint.model
        fit["joint"] = joint.to_dict()
    if progress:
        progress(0.5)
    if selfcheck:
        fit["selfcheck"] = _selfcheck(loaded, mesh, model, gamma, force, markers, progress)
    fit["warnings"] = warnings
    material = material_block(model, cfg.material.density, gamma)
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-force ({mode}) of {loaded.path}")
    rows = [("mode", mode), ("Poisson's ratio γ (for g)", f"{gamma:.4f}"),
            ("plate-force factor g", _fmt(g, "m")), *mesh_rows(ff)]
    rows += parameter_rows(ff, loading=mode == "dual")
    if mode == "dual":
        for i, (c, a) in enumerate(zip(model.c, model.alpha, strict=True), start=1):
            rows.append((f"layer {i}: c{i}, α{i} (dual moduli)", f"{c:.4e}, {a:.4e} Pa·s"))
        rows.append(("dual-moduli rule", fit["dual"]["rule"]))
    rows.append((sum_label(model.dashpot > 0 or cfg.fit.dashpot),
                 _fmt(model.viscosity_sum, "Pa·s")))
    if mode == "viscosity-sum":
        used = f"{ff.viscosity_sum:.4e} ± {ff.viscosity_sum_se:.2e} Pa·s"
        if fit["viscosity_sum_shape"] is not None:
            used += f" (shape file: {fit['viscosity_sum_shape']:.4e})"
        rows.append(("Σc used (fixed)", used))
    rows += [("e(θ) (Eq. 33)", _fmt(ff.cost, "N²")),
             ("force RMSE / R²", f"{ff.rmse:.4g} N / {ff.r_squared:.6f}"),
             ("starts reaching the best fit", f"{ff.n_reached_best} of {ff.n_starts}")]
    if "layer_selection" in fit:
        ls = fit["layer_selection"]
        rows.append(("layers preferred by AIC / BIC", f"{ls['best_aic']} / {ls['best_bic']}"))
    check = fit.get("selfcheck", {})
    for key, label, unit in SELFCHECK_ROWS:
        if key in check:
            rows.append((f"FE re-simulation: {label}", _fmt(check[key], unit)))
    return Summary(f"fit-force ({mode})", rows, [Path(output)], warnings)


def _selfcheck(loaded, mesh, model, gamma, force, markers, progress) -> dict:
    """FE re-simulation of the fitted model: force and shape errors beside the surrogate's.

    With markers this is :func:`rheosim.fit.selfcheck.selfcheck`; without, only the force is
    compared (the FE run of the config's protocol against the measured force up to release).
    """
    cfg = loaded.config
    p = cfg.protocol
    if markers is not None:
        from rheosim.fit.selfcheck import selfcheck

        check = selfcheck(mesh, cfg.geometry.thickness, cfg.material.density, model, gamma,
                          force.time, force.force, markers, p.speed, p.push_time, p.hold_time,
                          p.plate.width, plate_center(loaded), p.plate.contact, p.floor,
                          dt=cfg.solver.dt, rtol=cfg.solver.rtol, atol=cfg.solver.atol)
        return check.to_dict()
    from rheosim.workflow import simulate_config

    _, sim, _ = simulate_config(loaded, mesh, progress=progress, model=model, poisson=gamma)
    keep = force.time <= p.push_time + p.hold_time
    err = sim.force_at(force.time[keep]) - force.force[keep]
    rmse = float(np.sqrt(np.mean(err**2)))
    return {"fe_force_rmse": rmse, "fe_force_cost": float(err @ err),
            "fe_force_rmse_relative": rmse / float(np.max(np.abs(force.force[keep])))}


def material_of_fit(path: Path | str):
    """The parallel model of a fit file's material block (for reports)."""
    return material_model(load_fit_file(path).material)
