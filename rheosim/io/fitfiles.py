"""Typed reading of fit files (``fit-shape``, ``fit-force``): what ``table`` and ``report`` read.

A fit file is YAML with a ``material:`` block and a ``fit:`` block (rheosim.commands.fit_shape,
rheosim.commands.fit_force). :func:`read_fit_file` parses it into a frozen :class:`FitFile`:
kind (shape | force), mode (shape; free | viscosity-sum | dual | joint; schedule fits: their
mode) and route (analytic | fe-in-the-loop), the estimated parameters as
:class:`rheosim.fit.estimate.Estimate` values (SI, with their units: the one estimate type the
fit results write), the fit statistics, the status (``fit.status``,
``fit.status_reasons`` when the file has them), TPA figures (``fit.texture_profile`` when
present) and the provenance. A malformed or hand-edited file, a file of another rheosim version
or of another kind raises one :class:`rheosim.errors.DataError` line naming the file and the key
(exit 2).

Parsing uses libyaml's C loader when available (≈ 2 ms per file: a table of hundreds of fit
files reads in about a second); the line-numbered validation of configs is not needed here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rheosim import __version__
from rheosim.errors import DataError
from rheosim.fit.estimate import UNITS, Estimate, FieldError, parameter_unit

__all__ = ["KINDS", "FORCE_MODES", "UNITS", "Estimate", "FieldError", "FitFile", "Provenance",
           "check_version", "parameter_unit", "parse_fit", "read_fit_block", "read_fit_file"]

KINDS = ("shape", "force")
FORCE_MODES = ("free", "viscosity-sum", "dual", "joint")
@dataclass(frozen=True)
class Provenance:
    """Where a fit came from: config file and its SHA-256, data files and theirs, experiment."""

    config_file: str = ""
    config_sha256: str = ""
    data_files: dict[str, str] = field(default_factory=dict)  # path → SHA-256
    experiment_id: str = ""


@dataclass(frozen=True)
class FitFile:
    """A fit file, typed (SI). ``statistics``: name → (value, unit); ``raw``: the ``fit:`` block
    as read, for the report's detailed sections."""

    path: Path
    kind: str
    mode: str
    route: str
    protocol: str
    poisson: float
    parameters: dict[str, Estimate]
    statistics: dict[str, tuple[float, str]]
    status: str = ""
    status_reasons: tuple[str, ...] = ()
    texture: dict[str, Estimate] = field(default_factory=dict)
    provenance: Provenance = Provenance()
    created: str = ""
    version: str = ""
    raw: dict = field(default_factory=dict, repr=False)


def _number(value) -> float:
    if isinstance(value, bool) or value is None:
        raise ValueError(f"expected a number, got {value!r}")
    out = float(value)
    return out


class _Reader:
    """Keyed access into one fit block with errors that name the file and the key."""

    def __init__(self, path: Path, fit: dict) -> None:
        self.path, self.fit = path, fit

    def error(self, keys: tuple, what: str) -> DataError:
        name = "fit." + ".".join(str(k) for k in keys)
        return DataError(f"{self.path}: {name}: {what}; expected a fit file written by rheosim "
                         f"fit-shape or fit-force {__version__}")

    def node(self, *keys, required: bool = True):
        node: Any = self.fit
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                if not required:
                    return None
                raise self.error(keys[: i + 1], "missing")
            node = node[k]
        return node

    def number(self, *keys, required: bool = True) -> float | None:
        value = self.node(*keys, required=required)
        if value is None and not required:
            return None
        try:
            return _number(value)
        except (TypeError, ValueError):
            raise self.error(keys, f"expected a number, got {value!r}") from None

    def estimates(self, *keys, finite: bool = True) -> dict[str, Estimate]:
        """The estimates under ``keys``; ``finite``: each value must be a finite number (a
        fitted constant always is; an SE or an interval end may be inf where the data do not
        bound it — a texture figure may be NaN where it is undefined: finite=False)."""
        block = self.node(*keys)
        if not isinstance(block, dict) or not block:
            raise self.error(keys, "expected a mapping of parameters")
        out = {}
        for name, item in block.items():
            try:
                out[str(name)] = Estimate.from_dict(item, parameter_unit(str(name)))
            except FieldError as exc:
                where = (*keys, name, exc.field) if exc.field else (*keys, name)
                raise self.error(where, str(exc)) from None
            except (TypeError, ValueError) as exc:
                raise self.error((*keys, name), str(exc)) from None
            if finite and not math.isfinite(out[str(name)].value):
                raise self.error((*keys, name, "value"),
                                 f"expected a finite number, got {out[str(name)].value!r} (a "
                                 "damaged or hand-edited fit file?)")
        return out


def _load(path: Path) -> dict:
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"{path}: fit file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read the fit file ({type(exc).__name__})") from None
    try:
        data = yaml.load(text, Loader=loader)  # noqa: S506 -- a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise DataError(f"{path}{where}: not valid YAML; expected a fit file written by "
                        "rheosim fit-shape or fit-force") from None
    if not isinstance(data, dict) or not isinstance(data.get("fit"), dict):
        raise DataError(f"{path}: no fit: block; expected a fit file written by rheosim "
                        "fit-shape or fit-force (a config is not a fit file)")
    return data


def _check_version(r: _Reader) -> str:
    """The file's rheosim version: another major.minor is refused; none (a hand-written
    file) is read as this version's."""
    version = r.node("rheosim_version", required=False)
    if version is None:
        return ""
    version = str(version)
    if version.split(".")[:2] != __version__.split(".")[:2]:
        raise DataError(f"{r.path}: fit.rheosim_version: a fit file of rheosim {version}; this "
                        f"is rheosim {__version__} (rerun the fit, or use that version)")
    return version


def check_version(path: Path | str, fit: dict) -> str:
    """The rheosim version of a ``fit:`` block (DataError for another major.minor): for the
    commands that take a fit file's material or shape (``--material``, ``--shape-fit``)."""
    return _check_version(_Reader(Path(path), fit))


def read_fit_file(path: Path | str) -> FitFile:
    """Read and check a fit file (see the module docstring).

    Raises
    ------
    DataError
        Missing or unreadable file, invalid YAML, another kind or version, or a missing or
        malformed key (one line: ``FILE: fit.KEY: what; expected …``).
    """
    path = Path(path)
    return parse_fit(path, _load(path)["fit"])


def read_fit_block(path: Path | str) -> dict:
    """The ``fit:`` block of a fit file after the checks of its kind and rheosim version (one
    DataError line each), before any other key is read: what ``report`` checks first."""
    path = Path(path)
    fit = _load(path)["fit"]
    _kind_and_version(_Reader(path, fit))
    return fit


def _kind_and_version(r: _Reader) -> tuple[str, str]:
    kind = r.node("kind")
    if kind not in KINDS:
        raise r.error(("kind",), f"{kind!r} is not one of {', '.join(KINDS)}")
    return kind, _check_version(r)


def parse_fit(path: Path, fit: dict) -> FitFile:
    """The typed value of a ``fit:`` block already parsed from ``path`` (see
    :func:`read_fit_file`; the report re-reads edited copies of a block to find a bad key)."""
    if not isinstance(fit, dict):
        raise DataError(f"{path}: no fit: block; expected a fit file written by rheosim "
                        "fit-shape or fit-force")
    r = _Reader(path, fit)
    kind, version = _kind_and_version(r)
    parts = _shape(r) if kind == "shape" else _force(r)
    reasons = fit.get("status_reasons") or []
    return FitFile(path=path, kind=kind, version=version, created=str(fit.get("created", "")),
                   poisson=r.number("poisson"), status=str(fit.get("status") or ""),
                   status_reasons=tuple(str(x) for x in (
                       reasons if isinstance(reasons, list) else [reasons])),
                   texture=_texture(r), provenance=_provenance(r), raw=fit, **parts)


def _shape(r: _Reader) -> dict:
    """γ, Σc and g by the rule of ``ShapeFit.estimates`` (SE and mesh uncertainty in
    quadrature; the mesh uncertainties are 0 in files without them)."""
    params = {}
    for name in ("poisson", "viscosity_sum", "g"):
        mesh_se = r.number("shape", f"{name}_mesh_se", required=False)
        params[name] = Estimate.normal(r.number("shape", name), r.number("shape", f"{name}_se"),
                                       mesh_se or 0.0, UNITS[name])
    stats = {"rmse_held_shape": (r.number("shape", "held_rms"), "m"),
             "rmse_final_shape": (r.number("shape", "final_rms"), "m")}
    noise = r.number("shape", "marker_noise", required=False)
    if noise is not None:
        stats["noise_markers"] = (noise, "m")
    stats["n_markers"] = (int(r.number("shape", "n_markers")), "1")
    return {"mode": "shape", "route": "", "protocol": "push-hold", "parameters": params,
            "statistics": stats}


def _force(r: _Reader) -> dict:
    fit = r.fit
    mode = str(r.node("mode"))
    protocol = str(fit.get("protocol", "push-hold"))
    route = str(r.node("force", "route", required=False) or fit.get("route") or "analytic")
    if protocol != "schedule" and mode not in FORCE_MODES:
        raise r.error(("mode",), f"{mode!r} is not one of {', '.join(FORCE_MODES)}")
    block = ("joint",) if mode == "joint" else ("force",)
    params = r.estimates(*block, "parameters")
    stats: dict[str, tuple[float, str]] = {}
    if mode == "dual":
        params.update(_dual(r))
    if isinstance(r.node("force", "rmse", required=False), dict):  # FE in the loop
        for group in ("rmse", "noise"):
            values = r.node("force", group)
            if not isinstance(values, dict):
                raise r.error(("force", group), "expected a mapping observable_unit: value")
            for key in values:
                name, _, unit = str(key).rpartition("_")
                stats[f"{group}_{name}"] = (r.number("force", group, key), unit)
    elif mode == "joint":
        stats["rmse_force"] = (r.number("joint", "force_rmse_N"), "N")
        stats["noise_force"] = (r.number("joint", "force_noise_N"), "N")
        stats["r_squared"] = (r.number("joint", "r_squared"), "1")
    else:
        stats["rmse_force"] = (r.number("force", "rmse_N"), "N")
        stats["r_squared"] = (r.number("force", "r_squared"), "1")
    stats["n_samples"] = (int(r.number(*block, "n_samples")), "1")
    fe = r.number("selfcheck", "fe_force_rmse", required=False)
    if fe is not None:
        stats["rmse_force_fe_check"] = (fe, "N")
    c = [e.value for k, e in params.items() if k.startswith("c") and k[1:].isdigit()]
    total = r.number("viscosity_sum_used", required=False)
    stats["viscosity_sum"] = (total if total is not None else float(math.fsum(c)), "Pa·s")
    return {"mode": mode, "route": route, "protocol": protocol, "parameters": params,
            "statistics": stats}


def _dual(r: _Reader) -> dict[str, Estimate]:
    """α_i and c_i⁻ of a dual-moduli fit (``fit.dual.parameters``, ``DualFit.estimates``); a
    file without that block: α_i (with SEs where the fit gives them) from ``alpha``/``alpha_se``."""
    if r.node("dual", "parameters", required=False) is not None:
        return r.estimates("dual", "parameters")
    alpha = r.node("dual", "alpha")
    se = r.node("dual", "alpha_se", required=False) or [None] * len(alpha)
    if not isinstance(alpha, list) or len(se) < len(alpha):
        raise r.error(("dual", "alpha"), "expected one α_i (and SE) per layer")
    out = {}
    for i, (a, s) in enumerate(zip(alpha, se, strict=False)):
        try:
            out[f"alpha{i + 1}"] = Estimate(_number(a), None if s is None else _number(s),
                                            None, "Pa·s")
        except (TypeError, ValueError) as exc:
            raise r.error(("dual", "alpha", i), str(exc)) from None
    return out


def _texture(r: _Reader) -> dict[str, Estimate]:
    """TPA figures: ``estimates`` (``TextureProfile.to_dict``) where given, else the plain
    numbers with ``units`` (and an estimate mapping in place of a number)."""
    block = r.node("texture_profile", required=False)
    if not isinstance(block, dict):
        return {}
    if isinstance(block.get("estimates"), dict):
        return r.estimates("texture_profile", "estimates", finite=False)
    units = block.get("units") if isinstance(block.get("units"), dict) else {}
    out = {}
    for key, value in block.items():
        if isinstance(value, int | float) and not isinstance(value, bool):
            out[str(key)] = Estimate(float(value), None, None, str(units.get(key, "")))
        elif isinstance(value, dict) and "value" in value:  # an estimate with its SE
            try:
                out[str(key)] = Estimate.from_dict(value, str(units.get(key, "")))
            except FieldError as exc:
                raise r.error(("texture_profile", key), str(exc)) from None
    return out


def _provenance(r: _Reader) -> Provenance:
    prov = r.node("provenance", required=False)
    if not isinstance(prov, dict):
        return Provenance(config_file=str(r.fit.get("config", "")))
    config = str(prov.get("config_file") or r.fit.get("config", ""))
    inputs = prov.get("inputs") if isinstance(prov.get("inputs"), dict) else {}
    data = {str(p): str(h) for p, h in inputs.items()
            if Path(str(p)) != Path(config) and not str(p).endswith((".yaml", ".yml"))}
    return Provenance(config_file=config, config_sha256=str(prov.get("config_file_sha256", "")),
                      data_files=data, experiment_id=str(prov.get("experiment_id", "")))
