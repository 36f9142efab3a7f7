"""``rheosim fit-shape``: γ from the held shape, Σc from the residual shape (paper §IV-B,
Eq. 34)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from rheosim.commands import numbers
from rheosim.commands.common import (
    Progress,
    Summary,
    check_mesh_size,
    input_files,
    marker_error,
)
from rheosim.commands.fit_checks import (
    recording_numeric_warnings,
    shape_fit_status,
)
from rheosim.commands.fitting import (
    finish_fit,
    fit_header,
    fit_options,
    mesh_check_block,
    mesh_rows,
    prepare,
)
from rheosim.commands.numbers import percent, quantity
from rheosim.commands.regions import refuse_regions
from rheosim.commands.strain import refuse_finite_strain
from rheosim.errors import MarkerOutsideError, naming_the_config
from rheosim.io.config import (
    LoadedConfig,
    load_config,
)
from rheosim.io.results import check_output_file, write_yaml


@recording_numeric_warnings
@naming_the_config
def run_fit_shape(config: Path | str, output: Path | str, overrides: Sequence[str] = (),
                  progress: Progress = None) -> Summary:
    """``rheosim fit-shape``: γ from the held shape, Σc from the residual shape (Eq. 34).

    The final shape is usually measured before recovery is complete; the finite-time correction
    uses the recovery curve of a free force fit (``fit.layers`` layers, at the fitted γ).
    """
    from rheosim.fit.options import ShapeOptions
    from rheosim.fit.pipeline import shape_with_correction

    loaded = load_config(config, overrides)
    refuse_regions(loaded, "fit-shape")
    refuse_finite_strain(loaded, "fit-shape", "estimates γ and Σc with the small-strain "
                         "relations of the paper (Eqs. 31-34)", "run it with material.strain: "
                         "small (the shape at small strain), then fit-force at finite strain")
    check_output_file(output, "--output", input_files(loaded), kind="yaml")
    cfg = loaded.config
    refine = 2 if cfg.fit.mesh == "continuum" else 1  # the levels / the as-given mesh check
    check_mesh_size(loaded, None, steps=False, refine=refine)
    if progress:
        progress(0.05)
    prep = prepare(loaded, need_markers=True)  # the quasi-static solves on every level
    if progress:
        progress(0.4)
    force, protocol = prep.force, prep.protocol
    options = ShapeOptions(poisson_bounds=cfg.fit.bounds.poisson, mesh=cfg.fit.mesh,
                           marker_tolerance=cfg.experiment.marker_tolerance)
    try:  # the paper's steps 1-2, as rheosim.fit.pipeline runs them
        # (the correction model's intervals are not reported: no profile likelihood)
        shape, recovery = shape_with_correction(prep.quasi, prep.markers, force.time,
                                                force.force, protocol, options,
                                                replace(fit_options(loaded, cfg.fit.layers),
                                                        profile=False),
                                                (lambda f: progress(0.4 + 0.6 * f))
                                                if progress else None, prep.projection)
    except MarkerOutsideError as exc:
        raise marker_error(_marker_file(loaded), exc) from None
    if progress:
        progress(1.0)
    material = cfg.material.model_dump(exclude_none=True)
    material["poisson"] = float(shape.poisson)
    fit = {**fit_header(loaded, "shape"), "poisson": float(shape.poisson),
           "viscosity_sum": float(shape.viscosity_sum), "shape": shape.to_dict(),
           "correction_model": {"E": [float(v) for v in recovery.model.E],
                                "c": [float(v) for v in recovery.model.c],
                                "note": "free force fit whose recovery curve corrects Σc for "
                                        "the finite measurement time"},
           "mesh_check": mesh_check_block(shape), "warnings": list(shape.warnings)}
    finish_fit(fit, loaded, input_files(loaded), recovery, force,
               label="correction model (free force fit): ")
    reasons = shape_fit_status(shape, prep.markers)
    fit["warnings"] += [r for r in reasons if r not in fit["warnings"]]
    fit["status"], fit["status_reasons"] = ("poor" if reasons else "ok"), reasons
    write_yaml(output, {"material": material, "fit": fit},
               header=f"rheosim fit-shape of {loaded.path} (material: config's branches with "
                      "the fitted Poisson's ratio)")
    rows = [("Poisson's ratio γ", _with_mesh(shape, "poisson", "")),
            ("Σc (Eq. 34)", _with_mesh(shape, "viscosity_sum", "Pa·s")),
            ("finite-time correction of Σc",
             f"{percent(shape.correction, shape.correction_se, signed=True)} (SE in Σc's)"),
            ("residual depth (measured → limit)",
             f"{quantity(shape.residual_depth_measured, 'm')} → "
             f"{quantity(shape.residual_depth, 'm')}"),
            ("held / final RMS marker error",
             f"{quantity(shape.held_rms, 'm')} / {quantity(shape.final_rms, 'm')}"),
            ("markers (projected onto the outline; farthest)",
             f"{shape.n_markers} ({shape.n_projected}; "
             f"{quantity(shape.max_projection_distance, 'm')})"),
            ("marker noise σ̂ / projection tolerance",
             f"{quantity(shape.marker_noise, 'm')} / {quantity(shape.marker_tolerance, 'm')}"),
            ("plate-force factor g", _with_mesh(shape, "g", "m")),
            *mesh_rows(shape), ("fit status", fit["status"])]
    return Summary("fit-shape", rows, [Path(output)], list(fit["warnings"]),
                   status=fit["status"])


def _with_mesh(shape, name: str, unit: str) -> str:
    """"value ± SE, 95 % [lo, hi] (with the mesh's ± u)" of a continuum shape fit, else
    "value ± SE", in the one number format (rheosim.commands.numbers: the value to the digit of
    its SE; lengths with an SI prefix)."""
    value, se = getattr(shape, name), getattr(shape, f"{name}_se")
    scale, unit = numbers.si_prefix(max(abs(value), se), unit)
    value, se = value / scale, se / scale
    if getattr(shape, "mesh", "as-given") != "continuum":
        return _unit(numbers.value(value, se), unit)
    mesh_se = getattr(shape, f"{name}_mesh_se") / scale
    total = float(np.hypot(se, mesh_se))
    half = 1.959964 * total
    exp = numbers.power(max(abs(value), se))
    cell, ci = numbers.value(value, se, exponent=exp), numbers.interval(
        value - half, value + half, total, exponent=exp)
    return (f"{_unit(cell, unit)}, 95 % {ci} (with the mesh's ± "
            f"{numbers.uncertainty(mesh_se, exponent=exp)})")


def _unit(text: str, unit: str) -> str:
    return f"{text} {unit}".strip()


def _marker_file(loaded: LoadedConfig):
    """The markers CSV of a config as read by the edge (for error rows)."""
    from rheosim.io.data import read_markers

    return read_markers(loaded.resolve(loaded.config.experiment.markers))
