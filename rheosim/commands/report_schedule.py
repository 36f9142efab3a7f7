"""The report's sections for plate schedules: texture profile analysis (measured beside
simulated) and the fits of schedule experiments (their route, parameters and intervals)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rheosim.io.results import Results

#: (TextureProfile field, label, unit, display scale)
TPA_ROWS = (("hardness", "hardness", "N", 1.0), ("cohesiveness", "cohesiveness", "–", 1.0),
            ("springiness", "springiness (distance ratio)", "–", 1.0),
            ("resilience", "resilience", "–", 1.0), ("adhesiveness", "adhesiveness", "mJ", 1e3),
            ("gumminess", "gumminess", "N", 1.0), ("chewiness", "chewiness", "N", 1.0))
TPA_SOURCES = ("Friedman, Whitney & Szczesniak 1963, J. Food Sci. 28:390; Bourne 1978, Food "
               "Technol. 32(7):62; Bourne, Food Texture and Viscosity, 2002 (definitions in "
               "`rheosim.fit.texture_profile`)")


def is_schedule_fit(fit: dict) -> bool:
    """True for a fit-force file of a schedule experiment (``protocol.steps``)."""
    return fit.get("kind") == "force" and fit.get("protocol") == "schedule"


def schedule_fit_keys(fit: dict) -> list[tuple[str, ...]]:
    """The keys the report reads from a schedule fit file."""
    return [("poisson",), ("mode",), ("route",), ("force", "E"), ("force", "c"),
            ("force", "parameters")]


def _texture(time, distance, force, measured: bool = False):
    """The texture profile of a curve (None and why if it is not a two-cycle compression); a
    measured one with its force noise (robust SD of the sampled force) for adhesiveness."""
    from rheosim.fit.stats import noise_level
    from rheosim.fit.texture_profile import TextureProfileError, texture_profile

    ok = np.isfinite(distance)
    noise = noise_level(force[ok]) if measured else 0.0
    try:
        return texture_profile(time[ok], distance[ok], force[ok], force_noise=noise), None
    except TextureProfileError as exc:
        return None, str(exc)


def _measured_distance(res: Results) -> np.ndarray | None:
    """The measured plate travel: the file's distance column, else the simulated (prescribed)
    plate position at the measured times."""
    if res.experiment_distance is not None:
        return res.experiment_distance
    if res.plate_position is None:
        return None
    return np.interp(res.experiment_time, res.time, res.plate_position)


def texture_section(res: Results, mesh_scale: float | None = None) -> str:
    """The TPA figures of the measured and of the simulated curve side by side (a two-cycle
    compression schedule), or '' for another test. ``mesh_scale``: g_mesh/g of the fit whose
    constants were simulated (the given mesh's excess stiffness, noted under the table)."""
    if res.protocol.get("kind") != "schedule" or res.plate_position is None:
        return ""
    sim, why = _texture(res.time, res.plate_position, res.plate_force)
    if sim is None:
        return ""  # not a two-cycle compression: no texture profile
    meas, why = None, "no measured force in the results file"
    distance = _measured_distance(res) if res.experiment_time is not None else None
    if distance is not None:
        meas, why = _texture(res.experiment_time, distance, res.experiment_force, measured=True)
    rows = []
    for key, label, unit, scale in TPA_ROWS:
        s = getattr(sim, key) * scale
        m = None if meas is None else getattr(meas, key) * scale
        diff = "–" if m is None or m == 0 else f"{100 * (s / m - 1):+.2f} %"
        rows.append([label, unit, "–" if m is None else f"{m:.4g}", f"{s:.4g}", diff])
    head = ("\n## Texture profile analysis\n\nThe two-cycle compression's texture-profile "
            f"figures ({TPA_SOURCES}); areas as works ∫F|dd|, adhesiveness as a positive "
            "number.\n\n")
    note = "" if meas is not None else f"\nMeasured curve: not analysed ({why}).\n"
    if mesh_scale is not None and abs(mesh_scale - 1.0) > 1e-6:
        note += (f"\nThe simulation runs the specimen's constants on the given mesh, which is "
                 f"{100 * (mesh_scale - 1):+.2f} % stiffer than the continuum (g_mesh/g): its "
                 "forces, hence hardness, gumminess and chewiness, are that much higher than "
                 "the specimen's; the ratios are not affected.\n")
    table = ["| figure | unit | measured | simulated | simulated / measured − 1 |",
             "|---|---|---|---|---|"] + ["| " + " | ".join(r) + " |" for r in rows]
    return head + "\n".join(table) + "\n" + note


def simulated_mesh_scale(res: Results, fits: list[tuple[Path, dict, dict]]) -> float | None:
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
    parts = []
    if "fe_force_rmse" in check:
        parts.append(f"force RMSE {check['fe_force_rmse']:.4g} N "
                     f"({100 * check['fe_force_rmse_relative']:.2f} % of the peak)")
    if "fe_position_rmse" in check:
        parts.append(f"plate-position RMSE {1e6 * check['fe_position_rmse']:.3g} µm")
    scale = check.get("moduli_scale")
    note = (f"; moduli × {scale:.6g} so that the mesh, {100 * check['given_mesh_stiffness']:+.2f} "
            "% stiffer than the continuum, has the specimen's plate-force factor"
            if scale is not None else f"; the mesh is {100 * check['given_mesh_stiffness']:+.2f}"
            " % stiffer than the continuum the constants are of")
    return ["FE re-simulation of the fitted model on the given mesh: " + ", ".join(parts)
            + note + ".\n"]


def schedule_fit_section(fits: list[tuple[Path, dict, dict]], sci) -> str:
    """One table per schedule fit: route (and why), γ, parameters with SE and 95 % interval."""
    if not fits:
        return ""
    out = ["\n## Fits of the schedule experiment\n"]
    for path, fit, _ in fits:
        ff = fit["force"]
        rmse = ff.get("rmse_N")
        if rmse is None and isinstance(ff.get("rmse"), dict):
            rmse = ff["rmse"].get("force_N")
        pos = ff.get("rmse", {}).get("position_m") if isinstance(ff.get("rmse"), dict) else None
        out.append(f"**{fit['mode']}, route {fit['route']}** (`{path.name}`): "
                   f"{fit.get('why_route', '')}; γ = {fit['poisson']:.4f}"
                   + (f"; force RMSE {rmse:.4g} N" if rmse is not None else "")
                   + (f"; plate-position RMSE {pos * 1e6:.3g} µm" if pos is not None else "")
                   + (f"; {ff['n_forward_runs']} model runs in {ff['wall_time_s']:.3g} s, "
                      f"{ff['n_starts_reaching_best']} of {ff['n_starts']} starts reaching the "
                      f"best fit, stopped by {ff['stop_reason']}"
                      if "n_forward_runs" in ff else "") + ".\n")
        rows = [f"| {name} | {sci(p['value'])} | {sci(p['standard_error'], 3)} | "
                f"[{sci(p['ci95'][0])}, {sci(p['ci95'][1])}] |"
                for name, p in ff["parameters"].items()]
        out += ["| parameter | value | standard error | 95 % interval |", "|---|---|---|---|",
                *rows, ""]
        out += _selfcheck_lines(fit.get("selfcheck"))
        status = fit.get("status")
        if status:
            out.append(f"Fit status: **{status}**" + ("" if status == "ok" else ": " + "; ".join(
                fit.get("status_reasons", []))) + ".\n")
    return "\n".join(out) + "\n"
