"""The report's sections for plate schedules: texture profile analysis (measured beside
simulated) and the fits of schedule experiments (their route, parameters and intervals)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rheosim.io.fitfiles import FitFile
from rheosim.io.results import Results

#: (TextureProfile field, label, unit, definition with its source) — the report's definition
#: lines; the docstring of :mod:`rheosim.fit.texture_profile` says the same at length.
TPA_ROWS = (
    ("hardness", "hardness", "N", "peak force of bite 1 [B78; SMS]"),
    ("fracturability", "fracturability", "N",
     "first significant peak before the hardness in bite 1: a drop of more than 3 σ_F + 1 % "
     "of the hardness follows it [B78; SMS]; – when there is none"),
    ("cohesiveness", "cohesiveness", "–",
     "A₂/A₁, Aₖ = ∫F dt of bite k from its contact (the trigger) to its release (F back to 0 "
     "after the peak), holds at the bottom included [B78; SMS]"),
    ("springiness", "springiness", "–",
     "plate travel from contact to peak of bite 2 over that of bite 1, a distance ratio [B78; "
     "SMS: distance (at constant speed, time) of compression 2 over compression 1]"),
    ("resilience", "resilience", "–",
     "∫F dt of bite 1 from its peak to its release (a hold after the peak included) over ∫F dt "
     "from its contact to its peak [SMS]"),
    ("adhesiveness", "adhesiveness", "N·s",
     "magnitude of the negative force-time area from bite 1's release to the end of its "
     "upstroke and the wait after it, up to bite 2's downstroke [B78 (A₃); SMS]"),
    ("gumminess", "gumminess", "N", "hardness × cohesiveness [B78]"),
    ("chewiness", "chewiness", "N", "gumminess × springiness [B78; SMS]"),
)
TPA_SOURCES = ("[B78] Bourne 1978, Food Technol. 32(7):62-66, 72; [SMS] Stable Micro Systems, "
               "Exponent TPA macro and help page; Friedman, Whitney & Szczesniak 1963, J. Food "
               "Sci. 28:390; Bourne, Food Texture and Viscosity, 2nd ed., 2002, ch. 4")


def is_schedule_fit(fit: FitFile) -> bool:
    """True for a fit-force file of a schedule experiment (``protocol.steps``) or of the FE in
    the loop (a material region's constants, ``fit.region``): the loop fits' layout."""
    return fit.kind == "force" and (fit.protocol == "schedule" or fit.route == "fe-in-the-loop")


def schedule_fit_keys(fit: dict) -> list[tuple[str, ...]]:
    """The keys the report reads from a schedule fit file."""
    return [("poisson",), ("mode",), ("route",), ("force", "E"), ("force", "c"),
            ("force", "parameters")]


def _texture(time, distance, force, measured: bool = False, trigger: float | None = None,
             force_unit: str = "N"):
    """The texture profile of a curve (None and why if it is not a two-cycle compression); a
    measured one with its force noise (robust SD of the sampled force) for the trigger, the
    standard errors and what is 0 within noise; ``force_unit``: the export's ("g": also
    adhesiveness in g·s)."""
    from rheosim.fit.stats import noise_level
    from rheosim.fit.texture_profile import TextureProfileError, texture_profile

    ok = np.isfinite(distance)
    noise = noise_level(force[ok]) if measured else 0.0
    try:
        return texture_profile(time[ok], distance[ok], force[ok], trigger_force=trigger,
                               force_noise=noise, force_unit=force_unit), None
    except TextureProfileError as exc:
        return None, str(exc)


def export_force_unit(res: Results) -> str:
    """The unit the measured force was exported in ("N" unless the results file's provenance
    says the export was read in grams-force, "g")."""
    import json

    try:
        source = json.loads(res.attrs.get("provenance", "{}"))["data_import"]["experiment.force"]
        unit = str(source.get("units", {}).get("force", "N"))
    except (KeyError, TypeError, ValueError, AttributeError):
        return "N"
    return "g" if unit.lower() in ("g", "gf") else "N"


def _measured_distance(res: Results) -> np.ndarray | None:
    """The measured plate travel: the file's distance column, else the simulated (prescribed)
    plate position at the measured times."""
    if res.experiment_distance is not None:
        return res.experiment_distance
    if res.plate_position is None:
        return None
    return np.interp(res.experiment_time, res.time, res.plate_position)


def _tpa_cells(key: str, meas, sim) -> list[str]:
    """Measured (± SE, or 0 within noise), simulated and their relative difference."""
    from rheosim.commands.numbers import DASH, percent, value
    from rheosim.fit.texture_profile import GRAMS_PER_NEWTON

    # adhesiveness in g·s is the N·s figure scaled: its SE and "0 within noise" too
    base, scale = ("adhesiveness", GRAMS_PER_NEWTON) if key == "adhesiveness_g_s" else (key, 1.0)
    s = getattr(sim, base)
    s = None if s is None else s * scale
    m = None if meas is None else getattr(meas, base)
    se = None if meas is None or meas.se.get(base) is None else meas.se[base] * scale
    if m is None:
        cell_m = DASH
    elif base in meas.within_noise:
        cell_m = f"{value(0.0, se)} (0 within noise)"
    else:
        m *= scale
        cell_m = value(m, se)
    diff = DASH if m is None or s is None or m == 0 else percent(s / m - 1, signed=True)
    return [cell_m, value(s), diff]


def texture_section(res: Results, mesh_scale: float | None = None) -> str:
    """The TPA figures of the measured and of the simulated curve side by side (a two-cycle
    compression schedule), with a definition line per figure, or '' for another test.
    ``mesh_scale``: g_mesh/g of the fit whose constants were simulated (the given mesh's excess
    stiffness, noted under the table). Both curves are analysed with the measured curve's
    trigger (5 force-noise SDs), so that contact is the same event in both."""
    if res.protocol.get("kind") != "schedule" or res.plate_position is None:
        return ""
    meas, why = None, "no measured force in the results file"
    distance = _measured_distance(res) if res.experiment_time is not None else None
    if distance is not None:
        meas, why = _texture(res.experiment_time, distance, res.experiment_force, measured=True,
                             force_unit=export_force_unit(res))
    sim, _ = _texture(res.time, res.plate_position, res.plate_force,
                      trigger=None if meas is None else meas.trigger_force)
    if sim is None:
        return ""  # not a two-cycle compression: no texture profile
    rows = [[label, unit, *_tpa_cells(key, meas, sim)] for key, label, unit, _ in TPA_ROWS]
    if meas is not None and meas.force_unit == "g":  # instruments' and tables' unit, beside
        i = next(k for k, r in enumerate(TPA_ROWS) if r[0] == "adhesiveness")
        rows.insert(i + 1, ["adhesiveness (the export's unit)", "g·s",
                            *_tpa_cells("adhesiveness_g_s", meas, sim)])
    head = ("\n## Texture profile analysis\n\nThe two-bite compression's texture-profile "
            "figures as Bourne (1978) and instrument software define them: force-time areas, "
            "holds included. Measured values with their standard error from the measured noise "
            "(value ± SE, first-order propagation of the force and distance noise, "
            "`rheosim.fit.texture_profile`); the simulation is noise-free.\n\n")
    trig = "" if meas is None else (
        f"Contact trigger {value_of(meas.trigger_force)} N (5 × the force noise SD "
        f"{value_of(meas.force_noise)} N); distance noise SD "
        f"{value_of(meas.distance_noise * 1e6)} µm.\n")
    note = "" if meas is not None else f"\nMeasured curve: not analysed ({why}).\n"
    if mesh_scale is not None and abs(mesh_scale - 1.0) > 1e-6:
        note += (f"\nThe simulation runs the specimen's constants on the given mesh, which is "
                 f"{100 * (mesh_scale - 1):+.2f} % stiffer than the continuum (g_mesh/g): its "
                 "forces, hence hardness, gumminess and chewiness, are that much higher than "
                 "the specimen's; the ratios are not affected.\n")
    table = ["| figure | unit | measured | simulated | simulated / measured − 1 |",
             "|---|---|---|---|---|"] + ["| " + " | ".join(r) + " |" for r in rows]
    defs = ["", "Definitions:", ""] + [f"* **{label}**: {text}." for _, label, _, text in
                                       TPA_ROWS] + ["", f"Sources: {TPA_SOURCES}.", ""]
    return head + "\n".join(table) + "\n\n" + trig + "\n".join(defs) + note


def value_of(x: float) -> str:
    """A number without SE in the report's notation."""
    from rheosim.commands.numbers import value

    return value(x)


def simulated_mesh_scale(res: Results, fits: list[tuple[Path, dict, FitFile]]) -> float | None:
    """g_mesh/g of the schedule fit whose material the results file simulated, if any."""
    used = res.attrs.get("material_file") or ""
    for path, fit, _ in fits:
        if used and Path(used).resolve() == path.resolve():
            if "mesh_scale" in fit["force"]:                 # files of rheosim <= 0.1 (FE loop)
                return fit["force"]["mesh_scale"]
            stiff = (fit.get("selfcheck") or {}).get("given_mesh_stiffness")
            return None if stiff is None or stiff != stiff else 1.0 + float(stiff)
    return None


def _selfcheck_lines(check: dict | None) -> list[str]:
    """The FE re-simulation of a schedule fit: its RMSE per observable on the given mesh."""
    if not check:
        return []
    if "error" in check:
        return [f"FE re-simulation of the fitted model failed: {check['error']}\n"]
    from rheosim.commands.numbers import percent, quantity
    from rheosim.fit.stats import RMSE_NAMES

    parts = []
    if "fe_force_rmse" in check:
        parts.append(f"{RMSE_NAMES['force-fit']} {quantity(check['fe_force_rmse'], 'N')} "
                     f"({percent(check['fe_force_rmse_relative'])} of the peak)")
    if "fe_position_rmse" in check:
        parts.append(f"{RMSE_NAMES['position-fit']} "
                     f"{quantity(check['fe_position_rmse'], 'm')}")
    scale, stiff = check.get("moduli_scale"), check["given_mesh_stiffness"]
    note = (f"; moduli × {scale:.6g} so that the mesh, {percent(stiff, signed=True)} stiffer "
            "than the continuum, has the specimen's plate-force factor"
            if scale is not None else f"; the mesh is {percent(stiff, signed=True)} stiffer "
            "than the continuum the constants are of")
    return ["FE re-simulation of the fitted model on the given mesh: " + ", ".join(parts)
            + note + ".\n"]


def strain_comparison_lines(comparison: dict | None, force: dict) -> list[str]:
    """The small- and finite-strain fits of one record side by side (a finite-strain fit
    file's ``model_comparison``): parameters, χ², force (or creep position) RMSE, AIC, BIC,
    and which the criteria prefer (Burnham & Anderson 2002: a difference above ~10 is
    decisive)."""
    if not comparison:
        return []
    from rheosim.commands.numbers import quantity, value

    stiff = force.get("stiffening") or {}
    law = ("Mooney–Rivlin, w = " + value(stiff.get("w"))) if stiff.get("law") == \
        "mooney-rivlin" else "neo-Hookean"
    rows, names = [], {"small": "small strain (Eq. 29)", "finite": f"finite strain ({law})"}
    # the record's observable: the plate force, or under force control (creep) its position
    what, key_rmse, unit = (("position", "position_rmse_m", "m")
                            if "position_rmse_m" in comparison["finite"]
                            else ("force", "force_rmse_N", "N"))
    for key in ("small", "finite"):
        m = comparison[key]
        rows.append(f"| {names[key]} | {int(m['n_parameters'])} | {value(m['chi2'])} | "
                    f"{quantity(m[key_rmse], unit)} | {value(m['aic'])} | "
                    f"{value(m['bic'])} |")
    d_aic = comparison["small"]["aic"] - comparison["finite"]["aic"]
    d_bic = comparison["small"]["bic"] - comparison["finite"]["bic"]
    if d_aic > 10 and d_bic > 10:
        verdict = ("both criteria prefer the finite-strain model decisively (ΔAIC = "
                   f"{value(d_aic)}, ΔBIC = {value(d_bic)}): large deformation matters here")
    elif d_aic < -10 and d_bic < -10:
        extra = comparison["finite"]["n_parameters"] > comparison["small"]["n_parameters"]
        verdict = ("both criteria prefer the small-strain model"
                   + (" (its extra constants buy nothing)" if extra else
                      " (it fits these data better with as many constants)")
                   + ": the linear model suffices at this strain")
    else:
        verdict = (f"the criteria do not separate the models decisively (ΔAIC = "
                   f"{value(d_aic)}, ΔBIC = {value(d_bic)}, small − finite)")
    return ["", f"Small and finite strain on the same {int(comparison['n_samples'])} samples "
            "and mesh (χ² of the noise-scaled residuals; AIC = χ² + 2p, BIC = χ² + p ln N; "
            "lower is better):", "",
            f"| model | parameters p | χ² | {what} RMSE | AIC | BIC |",
            "|---|---|---|---|---|---|",
            *rows, "", f"So {verdict}.", ""]


def schedule_fit_section(fits: list[tuple[Path, dict, FitFile]], sci=None) -> str:
    """One table per schedule fit: route (and why), γ, parameters with unit, value (to the digit
    of its SE), SE and 95 % interval (``sci``: unused, kept for callers). Estimates, RMSEs,
    status: the typed fit file; route details and the FE re-simulation: its block."""
    from rheosim.commands.numbers import estimate, quantity
    from rheosim.fit.stats import RMSE_NAMES

    if not fits:
        return ""
    out = ["\n## Fits of the schedule experiment\n"]
    for path, fit, typed in fits:
        ff = fit["force"]
        stats = typed.statistics
        rmse = [f"; {RMSE_NAMES[name]} {quantity(*stats[key])}"
                for key, name in (("rmse_force", "force-fit"), ("rmse_position", "position-fit"))
                if key in stats]
        out.append(f"**{typed.mode}, route {typed.route}** (`{path.name}`): "
                   f"{fit.get('why_route', '')}; γ = {typed.poisson:.4f}" + "".join(rmse)
                   + (f"; {ff['n_forward_runs']} model runs in {quantity(ff['wall_time_s'], 's')}, "
                      f"{ff['n_starts_reaching_best']} of {ff['n_starts']} starts reaching the "
                      f"best fit, stopped by {ff['stop_reason']}"
                      if "n_forward_runs" in ff else "") + ".\n")
        rows = [f"| {name} | {e.unit} | "
                + " | ".join(estimate(e.value, e.standard_error, e.ci95)) + " |"
                for name, e in typed.parameters.items()]
        out += ["| parameter | unit | value ± standard error | 95 % interval |",
                "|---|---|---|---|", *rows, ""]
        out += _selfcheck_lines(fit.get("selfcheck"))
        out += strain_comparison_lines(fit.get("model_comparison"), fit.get("force") or {})
        if typed.status:
            out.append(f"Fit status: **{typed.status}**" + (
                "" if typed.status == "ok" else ": " + "; ".join(typed.status_reasons)) + ".\n")
    return "\n".join(out) + "\n"
