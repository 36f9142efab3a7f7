"""What ``rheosim fit-shape`` and ``rheosim fit-force`` share: the data a fit reads from a
config (mesh, protocol, quasi-static solver, force and markers), the fit options, the fit file's
header, mesh-check block and checks, and the summary rows of parameters and of the mesh check.
The fit file's layout is described in :mod:`rheosim.commands.fit_force`."""

from __future__ import annotations

from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

from rheosim import __version__
from rheosim.commands.common import (
    build_body,
    build_mesh,
    check_mesh_size,
    load_experiment,
)
from rheosim.commands.fit_checks import (
    force_fit_warnings,
    numeric_warnings,
)
from rheosim.commands.numbers import quantity
from rheosim.commands.protocol import build_protocol
from rheosim.errors import ConfigError
from rheosim.io.config import (
    LoadedConfig,
    load_fit_file,
)


def prepare(loaded: LoadedConfig, need_markers: bool):
    """Mesh, the test's protocol, quasi-static solver, force data and (fit-layer) marker data."""
    from rheosim.fe.quasistatic import QuasiStatic

    cfg = loaded.config
    protocol = build_protocol(loaded)
    mesh = build_mesh(loaded, protocol)
    check_mesh_size(loaded, mesh, steps=False, refine=2 if cfg.fit.mesh == "continuum" else 0)
    force, markers = load_experiment(loaded, mesh, need_force=True, need_markers=need_markers)
    quasi = QuasiStatic.for_protocol(build_body(loaded, mesh, protocol), protocol)
    fit_markers = projection = None
    if markers is not None:
        projection = markers.projection
        t_final = cfg.experiment.final_time if cfg.experiment.final_time is not None \
            else protocol.total_time
        tau = t_final - protocol.release_time
        if tau <= 0:
            raise ConfigError(f"{loaded.where(('experiment', 'final_time'))}: the final shape "
                              f"must be measured after release (t_p + t_h = "
                              f"{protocol.release_time:g} s), got {t_final:g} s")
        fit_markers = replace(markers.markers, final_time=tau)
    return Prepared(mesh, protocol, quasi, force, fit_markers, projection)


@dataclass(frozen=True, eq=False)
class Prepared:
    """What the fit commands read from a config: mesh, protocol (resolved once, by
    ``rheosim.commands.protocol.build_protocol``), quasi-static solver, force and marker data,
    and the markers' projection onto the body (made once, when they were read)."""

    mesh: object
    protocol: object
    quasi: object
    force: object
    markers: object
    projection: object = None


def fit_header(loaded: LoadedConfig, kind: str) -> dict:
    return {"kind": kind, "config": str(loaded.path), "rheosim_version": __version__,
            "created": datetime.now(UTC).isoformat(timespec="seconds")}


def fit_options(loaded: LoadedConfig, layers: int):
    """The config's force-fit options (``rheosim.fit.options.FitOptions``) with n layers."""
    from rheosim.fit.options import FitOptions

    f = loaded.config.fit
    return FitOptions(n_layers=layers, dashpot=f.dashpot, seed=f.seed, n_starts=f.starts,
                      bounds=f.bounds.relaxation_time)


def force_fit(prep: Prepared, options, g: float, viscosity_sum=None, shape=None, errors=None):
    """Eq. 33 fit with the config's fit options; ``errors`` (ForceErrors) propagates γ's
    uncertainty and ``shape`` (the ShapeFit g came from) carries its mesh check and warnings
    into the result."""
    from rheosim.fit.force import ForceErrors, fit_force

    return fit_force(prep.force.time, prep.force.force, g, prep.protocol, options, viscosity_sum,
                     shape=shape, errors=ForceErrors() if errors is None else errors)


def _plate_force_factor(quasi, gamma: float, shape, mesh: str) -> tuple[float, float]:
    """g (m) for the force fit and its mesh standard uncertainty (m).

    From the shape fit when one is given (its g is the continuum's or the given mesh's, as that
    fit was run); else at the config's γ: continuum by refinement and extrapolation
    (``fit.mesh: continuum``) or on the given mesh (``as-given``, no mesh uncertainty).
    """
    if shape is not None:
        return float(shape.g), 0.0  # fit_force takes the mesh uncertainty from the shape fit
    if mesh == "continuum":
        from rheosim.fe.extrapolate import RefinementLevels

        cp = RefinementLevels.build(quasi).push(gamma)
        return cp.g, cp.g_uncertainty
    return float(quasi.plate_force_factor(gamma)), 0.0


def depth_rel_se(shape) -> float:
    """Relative SE of the measured residual depth s_m for the joint and dual-moduli fits.

    The shape fit's relative SE of the uncorrected Σc = ∫F dt/(g s_m) (Eq. 34): the marker noise
    on s_m, γ̂ through g·s_m and the force integral's noise. A proxy for s_m's own SE (the shape
    file does not carry that one); g's SE also enters the force fit, their correlation is
    neglected.
    """
    return float(shape.viscosity_sum_se_uncorrected / shape.viscosity_sum_uncorrected)


def mesh_check_block(result) -> dict | None:
    """The mesh-discretisation check of g (from a ShapeFit or ForceFit) for the fit: block."""
    if getattr(result, "mesh", None) == "continuum":
        return {"method": "continuum: g, v̂ at the markers and Σc from the given mesh and two "
                          "nested uniform refinements, Richardson-extrapolated (h^1, h^2 "
                          "eliminated); mesh uncertainty = |two-term − first-order estimate|",
                "g": float(result.g), "g_mesh_se": float(result.g_mesh_se),
                "g_given_mesh": float(result.g_given_mesh),
                "g_levels": [float(v) for v in result.g_levels],
                "g_order": float(result.g_order),
                "mesh_systematic_rel": float(result.mesh_systematic_rel),
                "poisson_mesh_se": float(result.poisson_mesh_se),
                "viscosity_sum_mesh_se": float(result.viscosity_sum_mesh_se)}
    if getattr(result, "mesh_rel_se", 0.0) > 0.0:
        return {"method": "continuum (see the shape fit)", "g": float(result.g),
                "mesh_systematic_rel": float(result.mesh_rel_se),
                "note": "relative mesh uncertainty of every modulus, combined with the standard "
                        "errors in the 95 % intervals"}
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
    if getattr(result, "mesh", None) == "continuum":
        return [("g on the given mesh / continuum",
                 f"{quantity(result.g_given_mesh, 'm')} / {quantity(result.g, 'm')} "
                 f"(observed order {result.g_order:.2f})"),
                ("mesh uncertainty of moduli (in the 95 % intervals)",
                 f"± {100 * result.mesh_systematic_rel:.3f} %")]
    if getattr(result, "mesh_rel_se", 0.0) > 0.0:
        return [("mesh uncertainty of moduli (in the 95 % intervals)",
                 f"± {100 * result.mesh_rel_se:.3f} %")]
    if getattr(result, "g_mesh_change", None) is None:
        return []
    return [("g change under mesh refinement", f"{100 * result.g_mesh_change:+.2f} %"),
            ("mesh systematic (moduli, Σc; not in SEs)",
             f"± {100 * result.mesh_systematic_rel:.2f} %")]


def sum_label(dashpot: bool) -> str:
    """The Σc label, saying whether the parallel dashpot c_d is part of the sum (Eq. 34)."""
    return "Σc = c₁+…+cₙ + c_d" if dashpot else "Σc = c₁+…+cₙ"


def parameter_rows(estimates, loading: bool = False) -> list[tuple[str, str]]:
    """One summary row per fitted parameter: value ± SE [95 % interval], with units, in the
    report's format (:func:`rheosim.commands.numbers.estimate`).

    ``estimates``: name → :class:`rheosim.fit.estimate.Estimate` (a fit result's
    ``estimates``). ``loading``: the c_i of a dual-moduli fit's force fit are the loading
    viscosities c_i+α_i.
    """
    from rheosim.commands.numbers import estimate

    rows = []
    for name, e in estimates.items():
        if name == "c_d":
            label = "c_d (parallel dashpot)"
        elif loading and name.startswith("c"):
            label = f"{name}+α{name[1:]} (loading)"
        else:
            label = name
        cell, ci = estimate(e.value, e.standard_error, e.ci95)  # the report's format
        unit = "" if e.unit == "1" else f" {e.unit}"   # a ratio (γ, w) has no unit to print
        rows.append((label, f"{cell}{unit}, 95 % {ci}"))
    return rows


def rmse_row(rmse: float, r2: float, label: str = "") -> tuple[str, str]:
    """The summary row of a fit's force RMSE over its fitted samples and its R², in the one
    number format (:mod:`rheosim.commands.numbers`); ``label`` prefixes the row's name."""
    from rheosim.commands.numbers import quantity, r_squared
    from rheosim.fit.stats import RMSE_NAMES

    return (f"{label}{RMSE_NAMES['force-fit']} / R²", f"{quantity(rmse, 'N')} / {r_squared(r2)}")


def finish_fit(fit: dict, loaded: LoadedConfig, inputs: list[Path], ff=None,
               force=None, label: str = "") -> None:
    """Add the checks of the fit (:mod:`rheosim.commands.fit_checks`) to ``fit["warnings"]``
    (in place) and its provenance (:mod:`rheosim.io.provenance`) to ``fit["provenance"]``."""
    from rheosim.io.provenance import provenance

    found = []
    if ff is not None:
        found += [label + w for w in force_fit_warnings(
            ff, force.time, loaded.config.fit.bounds.relaxation_time, str(loaded.path))]
    found += numeric_warnings()
    fit["warnings"] += [w for w in found if w not in fit["warnings"]]
    fit["provenance"] = provenance(loaded, inputs)


def check_shape_fit_experiment(loaded: LoadedConfig, shape_fit: Path | str | None) -> None:
    """A --shape-fit of another experiment (geometry, protocol, data) than the config's is
    refused: its γ and Σc belong to another test. Older files (no provenance) pass."""
    from rheosim.io.provenance import experiment_id

    if shape_fit is None or not Path(shape_fit).is_file():
        return
    prov = (load_fit_file(shape_fit).fit.get("provenance") or {})
    theirs, ours = prov.get("experiment_id"), experiment_id(loaded)
    if theirs is not None and theirs != ours:
        raise ConfigError(f"--shape-fit {shape_fit}: fit of experiment {theirs} (config "
                          f"{prov.get('config_file', '?')}), but {loaded.path} is of experiment "
                          f"{ours}; expected a shape fit of the same geometry, protocol and data")
