"""One fit-force run resolved once: the command-line request, the mode, the shape fit read, the
prepared data, γ and g — shared by the push-hold command (:mod:`rheosim.commands.fit_force`) and
its schedule routes (:mod:`rheosim.commands.fit_force_schedule`), so neither imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rheosim.commands.fitting import Prepared, _plate_force_factor, prepare
from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig, load_fit_file


def shape_from_file(path: Path | str):
    """The ShapeFit of a fit-shape file (ConfigError for another kind or version)."""
    from rheosim.fit.shape import ShapeFit

    fit = load_fit_file(path).fit
    if fit.get("kind") != "shape" or not isinstance(fit.get("shape"), dict):
        raise ConfigError(f"{path}: not a fit-shape result (expected fit.kind: shape); write one "
                          "with 'rheosim fit-shape CONFIG -o shape_fit.yaml'")
    _check_shape_numbers(path, fit["shape"])
    try:
        return ShapeFit(**fit["shape"])
    except TypeError as exc:
        raise ConfigError(f"{path}: fit.shape does not match this rheosim version "
                          f"({exc})") from None


def _check_shape_numbers(path: Path | str, shape: dict) -> None:
    """Every number of a shape fit a number (a hand-edited ``fit.shape.g: big`` was an internal
    error deep in the force fit), γ in (0, 0.5), g and Σc positive (ConfigError)."""
    import dataclasses
    import math

    from rheosim.fit.shape import ShapeFit

    for f in dataclasses.fields(ShapeFit):
        kind, value = str(f.type), shape.get(f.name)
        if f.name not in shape or not kind.startswith(("float", "int")) or (
                value is None and "None" in kind):
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: fit.shape.{f.name}: expected a number, got "
                              f"{str(value)[:30]!r}; expected a shape fit written by rheosim "
                              "fit-shape (edited by hand?)")
    for name, low, high in (("poisson", 0.0, 0.5), ("g", 0.0, math.inf),
                            ("viscosity_sum", 0.0, math.inf)):  # Σc = inf: no residual shape
        value = shape.get(name)
        if value is not None and not (low < value < high or value == high == math.inf):
            raise ConfigError(f"{path}: fit.shape.{name}: {value!r} is outside ({low:g}, "
                              f"{high:g}); expected a shape fit written by rheosim fit-shape "
                              "(edited by hand?)")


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


@dataclass(frozen=True)
class ForceRequest:
    """The command-line choices of ``rheosim fit-force``
    (:func:`rheosim.commands.fit_force.run_fit_force`)."""

    viscosity_sum: float | None = None
    layers: int | None = None
    dual_moduli: bool = False
    free: bool = False
    selfcheck: bool = True
    compare_layers: bool = False


@dataclass(eq=False)
class ForceRun:
    """One fit-force run: the config, its prepared data, the shape fit, mode, n, γ and g."""

    loaded: LoadedConfig
    prep: Prepared
    shape: object
    mode: str
    n: int
    gamma: float
    g: float
    g_mesh_se: float
    g_se: float


def force_run(loaded: LoadedConfig, shape_fit, request: ForceRequest) -> ForceRun:
    """Check the request against the config, read the shape fit and the data; γ and g."""
    cfg = loaded.config
    mode = resolve_mode(cfg.fit.mode, None if shape_fit is None else Path(shape_fit),
                        request.viscosity_sum, request.dual_moduli, request.free)
    n = cfg.fit.layers if request.layers is None else int(request.layers)
    if not 1 <= n <= 6:
        raise ConfigError(f"--layers {n}: expected 1..6 Maxwell layers")
    vs = request.viscosity_sum
    if vs is not None and not (np.isfinite(vs) and vs > 0):
        raise ConfigError(f"--viscosity-sum {vs}: expected a positive Σc in Pa·s")
    shape = shape_from_file(shape_fit) if shape_fit is not None else None
    needs_shape = mode in ("dual", "joint") or (mode == "viscosity-sum" and vs is None)
    if needs_shape and shape is None:
        raise ConfigError(f"fit mode '{mode}' needs the residual shape: give --shape-fit "
                          "shape_fit.yaml (from 'rheosim fit-shape')"
                          + (" or --viscosity-sum VALUE" if mode == "viscosity-sum" else ""))
    prep = prepare(loaded, need_markers=False)  # markers if given
    gamma = shape.poisson if shape is not None else cfg.material.poisson
    g, g_mesh_se = _plate_force_factor(prep.quasi, gamma, shape, cfg.fit.mesh)
    g_se = float(shape.g_se) if shape is not None else 0.0  # γ given in the config: exact
    return ForceRun(loaded, prep, shape, mode, n, gamma, g, g_mesh_se, g_se)
