"""``rheosim report``: a folder with the plots and a ``report.md`` for one experiment.

The report holds parameter tables shaped like the paper's Table I (c1+c2, γ, E_i, c_i, e(θ)) and
Table II (dual moduli E_i, c_i, α_i), the fit statistics (standard errors, 95 % intervals, starts,
AIC/BIC, shape-fit errors), the FE re-simulation errors of every fit, and the errors of the
results file's own simulation against the experiment.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rheosim import __version__
from rheosim.commands.common import PLOT_NAMES, Summary, simulated_markers, write_plots
from rheosim.commands.numbers import (
    column,
    estimate,
    percent,
    quantity,
    r_squared,
    uncertainty,
    value,
)
from rheosim.commands.report_schedule import (
    is_schedule_fit,
    schedule_fit_keys,
    schedule_fit_section,
    simulated_mesh_scale,
    texture_section,
)
from rheosim.errors import ConfigError
from rheosim.io.config import load_fit_file
from rheosim.io.fitfiles import FitFile
from rheosim.io.outputs import OutputSet
from rheosim.io.results import Results, check_output_dir, read_results

MODE_TITLES = {"free": "free (Table I, set 1)", "viscosity-sum": "Σc fixed (Table I, set 2)",
               "dual": "dual moduli (Table II)", "joint": "joint force + shape"}


def sci(x: float | None, digits: int = 4) -> str:
    """A value in the report's one notation (:mod:`rheosim.commands.numbers`: 4 significant
    digits, ``1.329×10⁷``); ``digits`` < 4 marks a standard error (two significant digits)."""
    return uncertainty(x) if digits < 4 else value(x)


SECTION_MEANING = {
    "plane-strain": "a long block of this cross-section between walls that stop it from "
                    "straining along its length (ε_zz = 0): stiffer than a free cylinder or "
                    "block of the same shape, by about 1/(1−γ²) under slip platens",
    "plane-stress": "a thin slab free on its faces (σ_zz = 0)",
    "axisymmetric": "a cylinder (body of revolution): the mesh is its r–z half-section, x the "
                    "radius from the axis",
}


def section_sentence(section: dict) -> str:
    """The report's statement of the 2D assumption (results' /mesh attributes)."""
    kind = section.get("kind", "plane-strain")
    thick = section.get("thickness")
    size = f", thickness {thick * 1e3:.4g} mm" if thick else ""
    return f"\n**Section: {kind}**{size} — the model is {SECTION_MEANING[kind]}.\n"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _load_fits(paths: Sequence[Path | str]) -> list[tuple[Path, dict, FitFile]]:
    """(path, the ``fit:`` block as read, its typed value) of every fit file.

    Kind and rheosim version are checked first (:func:`rheosim.io.fitfiles.read_fit_block`):
    a fit file of another version or kind is one DataError line (exit 2). Then the material
    block, the keys the report reads (named), and the typed value
    (:func:`rheosim.io.fitfiles.parse_fit`: estimates, statistics; a malformed estimate is
    one line too). The parameter tables and RMSEs of the report come from the typed value; its
    detailed sections (dual rule, model selection, mesh check, FE re-simulation) from the
    block (``FitFile.raw``).
    """
    from rheosim.io.fitfiles import parse_fit, read_fit_block

    fits = []
    for p in paths:
        read_fit_block(p)
        f = load_fit_file(p)  # the material block too
        _check_fit_keys(Path(p), f.fit)  # the keys of the detailed sections, named first
        fits.append((Path(p), f.fit, parse_fit(Path(p), f.fit)))
    return fits


_FIT_KEYS = {
    "shape": ("poisson", "poisson_se", "viscosity_sum", "viscosity_sum_se",
              "viscosity_sum_uncorrected", "correction", "residual_depth_measured",
              "residual_depth", "held_rms", "final_rms", "n_markers", "g"),
    "force": ("E", "c", "cost_N2", "parameters", "rmse_N", "r_squared", "n_samples",
              "n_free_parameters", "n_reached_best", "n_starts", "n_evaluations", "wall_time_s"),
}


def _check_fit_keys(path: Path, fit: dict) -> None:
    """The keys the report reads must be there (ConfigError naming the file and the key)."""
    kind = fit["kind"]
    need = [("poisson",)] + ([("mode",)] if kind == "force" else [])
    if kind == "force" and fit.get("mode") in ("dual", "joint"):
        need.append((fit["mode"],))
    need += [(kind, key) for key in _FIT_KEYS[kind]]
    if fit.get("kind") == "force" and (fit.get("protocol") == "schedule"
                                       or fit.get("route") == "fe-in-the-loop"):
        need = schedule_fit_keys(fit)  # the loop fits' layout (is_schedule_fit)
    for keys in need:
        node = fit
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                raise ConfigError(f"{path}: fit.{'.'.join(map(str, keys))} missing; expected a "
                                  f"fit file written by rheosim fit-{kind} (of this version)")
            node = node[k]


def _dashpot(fit: dict) -> float | None:
    """The parallel dashpot c_d of a force fit, Pa·s (None when the model has none)."""
    model = fit["joint"] if fit["mode"] == "joint" else fit["force"]
    c_d = model.get("dashpot", fit["force"].get("dashpot", 0.0))
    fitted = "c_d" in fit["force"].get("parameters", {})
    return float(c_d) if fitted or float(c_d) > 0 else None


def _columns(names_units: Sequence[tuple[str, str]], columns: Sequence[Sequence],
             ses: Sequence[Sequence | None] | None = None) -> tuple[list[str], list[list[str]]]:
    """Headers 'name (10ⁿ unit)' and cells of numeric columns, one power of ten per column."""
    ses = ses or [None] * len(columns)
    heads, cells = [], []
    for (name, unit), col, se in zip(names_units, columns, ses, strict=True):
        head, c = column(col, unit, se)
        heads.append(f"{name} ({head})" if head else name)
        cells.append(c)
    return heads, [list(r) for r in zip(*cells, strict=True)]


def table_one(force_fits: list[tuple[Path, dict, FitFile]]) -> str:
    """Table I layout: one row per linear force fit (free, Σc fixed, joint), each column in one
    power of ten (in its header).

    With a parallel dashpot (``fit.dashpot: true``) a c_d column is added and the Σc column says
    that it includes c_d (Σc = c₁+…+cₙ + c_d is what Eq. 34 measures).
    """
    n = max(len(f["force"]["E"]) for _, f, _ in force_fits)
    dashpots = [_dashpot(f) for _, f, _ in force_fits]
    has_cd = any(d is not None for d in dashpots)
    names = [("c₁+…+cₙ + c_d" if has_cd else "c₁+…+cₙ", "Pa·s"),
             *[(f"E{i}", "Pa") for i in range(1, n + 1)],
             *[(f"c{i}", "Pa·s") for i in range(1, n + 1)],
             *([("c_d", "Pa·s")] if has_cd else []), ("e(θ)", "N²")]
    labels, gammas, data = [], [], []
    for (path, fit, typed), c_d in zip(force_fits, dashpots, strict=True):
        model = fit["joint"] if typed.mode == "joint" else fit["force"]
        E, c = list(model["E"]), list(model["c"])
        E += [None] * (n - len(E))
        c += [None] * (n - len(c))
        cost = fit["joint"]["force_cost_N2"] if typed.mode == "joint" else fit["force"]["cost_N2"]
        total = sum(v for v in c if v is not None) + (c_d or 0.0)
        labels.append(f"{MODE_TITLES.get(typed.mode, typed.mode)} `{path.name}`")
        gammas.append(f"{typed.poisson:.4f}")
        data.append([total, *E, *c, *([c_d] if has_cd else []), cost])
    heads, cells = _columns(names, [list(col) for col in zip(*data, strict=True)])
    header = ["fit", heads[0], "γ", *heads[1:]]
    rows = [[lab, row[0], g, *row[1:]] for lab, g, row in zip(labels, gammas, cells, strict=True)]
    return _table(header, rows)


def table_two(path: Path, fit: dict) -> str:
    """Table II layout (dual moduli) with the loading and unloading viscosities, each column in
    one power of ten (in its header); α_i and c_i−α_i with their SEs where the fit has them."""
    d = fit["dual"]
    n = len(d["E"])
    has_se = bool(d.get("se_note"))  # fit files before issue 8 carry no α SEs
    a_se = list(d.get("alpha_se") or [None] * n) if has_se else [None] * n
    u_se = list(d.get("unloading_c_se") or [None] * n) if has_se else [None] * n
    names = [("E_i", "Pa"), ("c_i", "Pa·s"), ("α_i ± SE" if has_se else "α_i", "Pa·s"),
             ("c_i+α_i (loading)", "Pa·s"),
             ("c_i−α_i (unloading) ± SE" if has_se else "c_i−α_i (unloading)", "Pa·s")]
    cols = [d["E"], d["c"], d["alpha"], d["loading_c"], d["unloading_c"]]
    heads, cells = _columns(names, [list(c)[:n] for c in cols],
                            [None, None, a_se[:n], None, u_se[:n]])
    for row, ase, use in zip(cells, a_se, u_se, strict=False):
        if has_se and ase is None:
            row[2] += " (no SE, see below)"
        if has_se and use is None:
            row[4] += " (no SE, see below)"
    rows = [[str(i), *row] for i, row in enumerate(cells, start=1)]
    rule = d["rule"] + (f": {d['rule_description']}" if d.get("rule_description") else "")
    note = f"Standard errors: {d['se_note']}.\n\n" if has_se else ""
    return (f"From `{path.name}` (γ = {fit['poisson']:.4f}; residual depth "
            f"{quantity(d['residual_depth_model_m'], 'm')} modelled vs "
            f"{quantity(d['residual_depth_target_m'], 'm')} measured).\n\n"
            f"Rule splitting c_i+α_i into c_i and α_i: {rule}.\n\n"
            + _table(["layer i", *heads], rows) + ("\n" + note if note else ""))


def _parameter_label(name: str, dual: bool) -> str:
    if name == "c_d":
        return "c_d (parallel dashpot), Pa·s"
    if dual and name.startswith("c"):
        return f"c{name[1:]}+α{name[1:]} (loading), Pa·s"
    return f"{name}, {'Pa' if name.startswith('E') else 'Pa·s'}"


def _mesh_row(block: dict | None) -> list[list[str]]:
    """(quantity, value) rows of a fit's mesh check."""
    if not block:
        return []
    if "g_mesh_change" not in block:  # continuum constants (fit.mesh: continuum)
        rows = [["mesh uncertainty of moduli (in the 95 % intervals)",
                 f"± {percent(block['mesh_systematic_rel'])}"]]
        if "g_given_mesh" in block:
            rows.insert(0, ["g on the given mesh → continuum (observed order)",
                            f"{quantity(block['g_given_mesh'], 'm')} → "
                            f"{quantity(block['g'], 'm', block['g_mesh_se'])} "
                            f"({block['g_order']:.2f})"])
            rows += [["mesh uncertainty of γ", f"± {uncertainty(block['poisson_mesh_se'])}"],
                     ["mesh uncertainty of Σc, Pa·s",
                      f"± {uncertainty(block['viscosity_sum_mesh_se'])}"]]
        return rows
    return [["g change under uniform mesh refinement",
             percent(block["g_mesh_change"], signed=True)],
            ["mesh systematic error of moduli and Σc (not in the SEs)",
             f"± {percent(block['mesh_systematic_rel'])}"]]


def _rmse_r2(typed: FitFile) -> str:
    """'force RMSE over the fitted samples = … N, R² = …' of a force fit (typed statistics)."""
    from rheosim.fit.stats import RMSE_NAMES

    rmse, unit = typed.statistics["rmse_force"]
    return (f"{RMSE_NAMES['force-fit']} = {quantity(rmse, unit)}, "
            f"R² = {r_squared(typed.statistics['r_squared'][0])}")


def _joint_header(path: Path, fit: dict, typed: FitFile) -> str:
    """The joint fit's own errors (its model is the one written), then its free start's."""
    j, ff = fit["joint"], fit["force"]
    return (f"**{MODE_TITLES['joint']}** (`{path.name}`, weight λ = {j['weight']:.3g}): e(θ) = "
            f"{sci(j['force_cost_N2'])} N², {_rmse_r2(typed)}, "
            f"residual depth error {percent(j['residual_depth_error'], signed=True)}"
            f"; standard errors from the joint Jacobian ({j['se_method']}). Free starting fit: "
            f"e(θ) = {sci(ff['cost_N2'])} N², {ff['n_reached_best']} of {ff['n_starts']} starts "
            "reached its best fit.\n\n")


#: Estimates of a dual-moduli fit file that are not its force fit's (``DualFit.estimates``).
DUAL_ESTIMATES = ("alpha", "unloading_c")


def _force_statistics(path: Path, fit: dict, typed: FitFile) -> str:
    ff = fit["force"]
    dual = typed.mode == "dual"
    joint = typed.mode == "joint"
    rows = [[_parameter_label(name, dual), *estimate(e.value, e.standard_error, e.ci95)]
            for name, e in typed.parameters.items() if not name.startswith(DUAL_ESTIMATES)]
    what = " force fit of the loading viscosities c_i+α_i:" if dual else ""
    out = _joint_header(path, fit, typed) if joint else (
           f"**{MODE_TITLES.get(typed.mode, typed.mode)}** (`{path.name}`):{what} e(θ) = "
           f"{sci(ff['cost_N2'])} N², {_rmse_r2(typed)}, "
           f"{ff['n_samples']} samples, {ff['n_free_parameters']} free parameters; "
           f"{ff['n_reached_best']} of {ff['n_starts']} starts reached the best fit; "
           f"{ff['n_evaluations']} evaluations in {ff['wall_time_s'] * 1e3:.0f} ms.\n\n")
    method = ff.get("ci95_method")
    if method and ff.get("ci95_profiled"):
        method += f"; profile likelihood for {', '.join(ff['ci95_profiled'])}"
    out += _table(["parameter, unit", "value ± standard error",
                   "95 % interval" + (f" ({method})" if method else "")], rows)
    extra = []
    if fit.get("viscosity_sum_used") is not None:
        extra.append(["Σc used (fixed), Pa·s",
                      value(fit["viscosity_sum_used"], fit.get("viscosity_sum_used_se"))])
        if fit.get("viscosity_sum_shape") is not None:
            extra.append(["Σc of the shape fit file, Pa·s", value(fit["viscosity_sum_shape"])])
    extra += _mesh_row(fit.get("mesh_check"))
    if extra:
        out += "\n" + _table(["quantity, unit", "value ± standard error"], extra)
    if "layer_selection" in fit:
        ls = fit["layer_selection"]
        out += "\nModel selection (lower is better):\n\n" + _table(
            ["layers n", "e(θ) (N²)", "AIC", "BIC"],
            [[str(k), sci(c), f"{a:.1f}", f"{b:.1f}"] for k, c, a, b in
             zip(ls["n_layers"], ls["cost_N2"], ls["aic"], ls["bic"], strict=True)])
        out += f"\nAIC prefers n = {ls['best_aic']}, BIC prefers n = {ls['best_bic']}.\n"
    return out + "\n"


def _shape_statistics(path: Path, fit: dict, typed: FitFile) -> str:
    s = fit["shape"]
    gamma, vsum, g = (typed.parameters[k] for k in ("poisson", "viscosity_sum", "g"))

    def um(x):
        return value((x or 0.0) * 1e6, resolution=1e-6)

    rows = [["Poisson's ratio γ", value(gamma.value, gamma.standard_error)],
            ["Σc (Eq. 34), Pa·s", value(vsum.value, vsum.standard_error)],
            ["Σc before the finite-time correction, Pa·s", value(s["viscosity_sum_uncorrected"])],
            ["finite-time correction of Σc (its SE is in Σc's)",
             percent(s["correction"], s.get("correction_se"))],
            ["residual depth measured / limit", f"{quantity(s['residual_depth_measured'], 'm')}"
             f" / {quantity(s['residual_depth'], 'm')}"],
            ["held / final RMS marker error", f"{quantity(s['held_rms'], 'm')} / "
             f"{quantity(s['final_rms'], 'm')}"],
            ["markers (projected onto the outline; farthest, µm)",
             f"{s['n_markers']} ({s.get('n_projected', 0)}; "
             f"{um(s.get('max_projection_distance'))})"],
            ["marker noise σ̂ / projection tolerance, µm",
             f"{um(s.get('marker_noise'))} / {um(s.get('marker_tolerance'))}"],
            ["plate-force factor g", quantity(g.value, g.unit, g.standard_error)],
            *_mesh_row(fit.get("mesh_check"))]
    return (f"**Shape fit** (`{path.name}`):\n\n"
            + _table(["quantity, unit", "value ± standard error"], rows) + "\n")


def _selfcheck_table(force_fits: list[tuple[Path, dict, FitFile]]) -> str:
    rows = []
    for _, fit, typed in force_fits:
        c = fit.get("selfcheck")
        if not c:
            if fit.get("selfcheck_skipped"):
                rows.append([MODE_TITLES.get(typed.mode, typed.mode),
                             "skipped (--no-check)", *["–"] * 6])
            continue

        def get(k, scale=1.0, fmt=None, c=c):
            if k not in c:
                return "–"
            return value(c[k] * scale) if fmt is None else fmt.format(c[k] * scale)

        rows.append([f"{MODE_TITLES.get(typed.mode, typed.mode)}",
                     get("fe_force_rmse"), get("surrogate_force_rmse"),
                     get("fe_force_rmse_relative", 100, "{:.2f} %"),
                     get("fe_held_rms", 1e6), get("fe_final_rms", 1e6),
                     get("fe_residual_depth_error", 100, "{:+.2f} %"),
                     get("surrogate_residual_depth_error", 100, "{:+.2f} %")])
    if not rows:
        return "No fit file carries an FE re-simulation.\n"
    return _table(["fit", "FE force RMSE up to release (N)",
                   "surrogate force RMSE up to release (N)", "FE RMSE / peak",
                   "FE held RMS (µm)", "FE final RMS (µm)", "FE residual depth error",
                   "surrogate residual depth error"], rows)


def results_errors(res: Results, simulated: dict[str, np.ndarray] | None = None
                   ) -> list[tuple[str, str]]:
    """The results file's simulation against its experiment data (force; markers, whose
    simulated positions ``simulated`` are :func:`rheosim.commands.common.simulated_markers`)."""
    from rheosim.fit.stats import RMSE_NAMES, rmse

    rows = []
    if res.experiment_time is not None:
        peak = float(np.max(np.abs(res.experiment_force)))
        if res.simulated_force is not None:  # written by simulate: its interpolant, once
            err, label = rmse(res.simulated_force, res.experiment_force), RMSE_NAMES["force-run"]
        else:  # a results file of an earlier build: chords between the stored steps
            err = rmse(np.interp(res.experiment_time, res.time, res.plate_force),
                       res.experiment_force)
            label = RMSE_NAMES["force-run"] + " (linear between the stored steps)"
        rows += [(label, f"{value(err)} N ({percent(err / peak)} of the peak)"),
                 ("peak force simulated / measured",
                  f"{value(np.max(res.plate_force))} / {value(peak)} N")]
    if res.markers is not None:
        if simulated is None:
            simulated = simulated_markers(res)
        for key in ("held", "final"):
            sim = simulated[key]
            rms = float(np.sqrt(np.mean(np.sum((sim - res.markers[key]) ** 2, axis=1))))
            rows.append((f"{key}-shape RMS marker error", quantity(rms, "m")))
    return rows


def fit_warnings(fits: Sequence[tuple[Path, dict, FitFile]]) -> dict[str, list[str]]:
    """Every distinct warning of the fit files → the names of the files that carry it."""
    out: dict[str, list[str]] = {}
    for path, fit, _ in fits:
        found = list(fit.get("warnings") or [])
        for key in ("shape", "force"):
            found += list((fit.get(key) or {}).get("warnings") or [])
        for w in dict.fromkeys(found):
            out.setdefault(str(w), []).append(path.name)
    return out


REPORT_NAMES = (*PLOT_NAMES, "report.md")


def _experiment_of_results(res: Results) -> tuple[str | None, str]:
    """(experiment id, config file) recorded in a results file (id None before provenance)."""
    return res.attrs.get("experiment_id") or None, str(res.attrs.get("config_path", "?"))


def _experiment_of_fit(typed: FitFile) -> tuple[str | None, str]:
    prov = typed.provenance
    return prov.experiment_id or None, prov.config_file or "?"


def check_same_experiment(results: Path | str, res: Results,
                          fits: Sequence[tuple[Path, dict, FitFile]], mixed: bool) -> list[str]:
    """Refuse fit files of another experiment than the results file (ConfigError naming both).

    With ``mixed`` (``report --mixed``) they are reported side by side, with a warning.
    Every fit file records its experiment (rheosim.io.fitfiles); a results file without one
    (its provenance removed) is compared as of an unknown experiment: refused beside fits.
    """
    ref, ref_cfg = _experiment_of_results(res)
    notes = []
    for path, _, typed in fits:
        exp, cfg = _experiment_of_fit(typed)
        if exp is None or exp == ref:
            continue
        if ref is None:
            ref = "not recorded"
        if not mixed:
            raise ConfigError(
                f"{path}: fit of experiment {exp} (config {cfg}), but {results} is of "
                f"experiment {ref} (config {ref_cfg}); expected inputs of one experiment, or "
                "--mixed to report them side by side")
        notes.append(f"{path.name} is of another experiment ({exp}, config {cfg}) than the "
                     f"results file ({ref}, config {ref_cfg}): reported side by side (--mixed)")
    return notes


def _provenance_section(results: Path | str, res: Results,
                        fits: Sequence[tuple[Path, dict, FitFile]]) -> str:
    """Where each input came from: config, --set overrides, experiment id."""
    import json

    try:
        overrides = json.loads(res.attrs.get("overrides", "[]"))
    except ValueError:
        overrides = []
    rows = [[f"`{Path(results).name}`", f"`{res.attrs.get('config_path', '?')}`",
             ", ".join(f"`--set {o}`" for o in overrides) or "none",
             str(res.attrs.get("experiment_id", "not recorded"))]]
    for path, fit, _ in fits:
        prov = fit.get("provenance") or {}
        rows.append([f"`{path.name}`", f"`{prov.get('config_file', fit.get('config', '?'))}`",
                     ", ".join(f"`--set {o}`" for o in prov.get("overrides", [])) or "none",
                     str(prov.get("experiment_id", "not recorded"))])
    return ("\n## Provenance\n\nEach input with its config, the `--set` overrides it was run with "
            "and its experiment id (geometry, protocol and the data files' content); the full "
            "effective config is in each file (HDF5 attribute `config`, `fit.provenance`).\n\n"
            + _table(["file", "config", "overrides", "experiment"], rows))


def render_fit_sections(entry: tuple) -> None:
    """The report's sections of one fit file alone (raises what a malformed one raises)."""
    path, fit, typed = entry
    if is_schedule_fit(typed):
        schedule_fit_section([entry], sci)
    elif typed.kind == "shape":
        _shape_statistics(path, fit, typed)
    else:
        if typed.mode == "dual":
            table_two(path, fit)
        else:
            table_one([entry])
        _force_statistics(path, fit, typed)
        _selfcheck_table([entry])
    fit_warnings([entry])


def write_report(results: Path | str, fits: Sequence[Path | str], output: Path | str,
                 mixed: bool = False) -> Summary:
    """Write ``output/`` with force.png, shapes.png, mesh.png and report.md (as one unit: the
    folder is replaced whole, or left as it was)."""
    out = check_output_dir(output, "--output", REPORT_NAMES)
    _not_around_cwd(out)
    res = read_results(results, displacement=False)  # the report draws the three shapes only
    from rheosim.commands.report_errors import (
        MALFORMED,
        check_fits_render,
        load_fits_named,
        malformed_fit_error,
    )

    loaded = load_fits_named(_load_fits, fits)
    check_fits_render(loaded, render_fit_sections)  # a malformed fit before the plots
    try:
        notes = check_same_experiment(results, res, loaded, mixed)
    except MALFORMED as exc:
        raise malformed_fit_error(exc, loaded, render_fit_sections, results) from None
    staging = OutputSet()
    folder = staging.folder(out)
    try:
        return _write_report(results, res, loaded, out, folder, notes, staging)
    except MALFORMED as exc:
        staging.abort()
        raise malformed_fit_error(exc, loaded, render_fit_sections, results) from None
    except BaseException:
        staging.abort()
        raise


def _not_around_cwd(out: Path) -> None:
    """A report folder is replaced whole: never the current folder or one of its parents."""
    here = Path.cwd().resolve()
    if out.exists() and (out.resolve() == here or out.resolve() in here.parents):
        raise ConfigError(f"--output {out}: is the current folder or contains it; expected a "
                          "report folder of its own, e.g. report/")


def strain_sentence(model: dict) -> str:
    """What strain measure the results ran at (a results file's /model attrs)."""
    if model.get("strain") != "finite":
        return ("Small strain: the paper's linear model (Eq. 29), valid for compressions of a "
                "few % of the height.\n")
    law = model.get("stiffening_law", "neo-hookean")
    spring = (f"Mooney–Rivlin springs (w = {value(model.get('stiffening_w', 0.0))})"
              if law == "mooney-rivlin" else "compressible neo-Hookean springs")
    return ("Finite strain: every Maxwell branch F = F_e F_v with " + spring + " from E_i and "
            "γ, viscous flow with the paper's λ/μ split (Reese & Govindjee 1998; "
            "docs/finite_strain.md), total-Lagrangian triangles and the plate in contact in "
            "the deformed configuration.\n")


def _write_report(results, res, loaded, out: Path, folder: Path, notes: list[str],
                  staging: OutputSet) -> Summary:
    markers = simulated_markers(res)  # the markers projected once, for the plots and errors
    plots = [out / p.name for p in write_plots(folder, res, markers=markers)]
    shape_fits = [f for f in loaded if f[2].kind == "shape"]
    schedule_fits = [f for f in loaded if is_schedule_fit(f[2])]
    force_fits = [f for f in loaded if f[2].kind == "force" and not is_schedule_fit(f[2])]
    linear = [f for f in force_fits if f[2].mode != "dual"]
    dual = [f for f in force_fits if f[2].mode == "dual"]
    m = res.model
    md = [f"# rheosim report: `{Path(results).name}`\n",
          f"rheosim {__version__}; results created {res.attrs.get('created', '?')} from "
          f"`{res.attrs.get('config_path', '?')}`"
          + (f" with material `{res.attrs['material_file']}`" if res.attrs.get("material_file")
             else "") + ".\n",
          section_sentence(res.section),
          "## Simulated model\n",
          strain_sentence(m),
          _table(["γ", "density (kg/m³)", "E_i (Pa)", "c_i (Pa·s)", "α_i (Pa·s)"],
                 [[f"{m['poisson']:.4f}", f"{m['density']:g}", ", ".join(map(sci, m["E"])),
                   ", ".join(map(sci, m["c"])), ", ".join(map(sci, m["alpha"]))]]),
          "\n![plate force](force.png)\n\n"
          + ("![plate force against plate travel](force_distance.png)\n\n"
             if any(p.name == "force_distance.png" for p in plots) else "")
          + "![shapes](shapes.png)\n\n![mesh](mesh.png)\n",
          "## Simulation against the experiment\n"]
    errs = results_errors(res, markers)
    md.append(_table(["quantity", "value"], errs) if errs else "No experiment data in the "
              "results file.\n")
    warnings = fit_warnings(loaded)
    for note in notes:
        warnings[note] = [Path(results).name]
    if warnings:  # before the tables, so that nobody reads the numbers without them
        md[2:2] = ["## Warnings\n", "".join(f"* **{w}** ({', '.join(f'`{n}`' for n in names)})\n"
                                             for w, names in warnings.items())]
    md.append(texture_section(res, simulated_mesh_scale(res, schedule_fits)))
    md.append(schedule_fit_section(schedule_fits, sci))
    if linear:
        md += ["\n## Table I: linear force fits\n", table_one(linear)]
    for path, fit, _ in dual:
        md += ["\n## Table II: dual-moduli fit\n", table_two(path, fit)]
    if shape_fits or force_fits:
        md.append("\n## Fit statistics\n")
        md += [_shape_statistics(*entry) for entry in shape_fits]
        md += [_force_statistics(*entry) for entry in force_fits]
    if force_fits:
        md += ["## FE re-simulation of every fit\n",
               "Each fitted model simulated with the full dynamic FE model beside the analytic "
               "surrogate used in the fit (force up to release; shapes at the markers).\n\n",
               _selfcheck_table(force_fits)]
    md.append(_provenance_section(results, res, loaded))
    (folder / "report.md").write_text("\n".join(md), encoding="utf-8")
    staging.commit()
    rows = [("fit files", str(len(loaded))), *errs]
    return Summary("report", rows, [out / "report.md", *plots], list(warnings))
