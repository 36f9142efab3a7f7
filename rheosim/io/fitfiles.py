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
ROUTES = ("analytic", "fe-in-the-loop", "1d-contact")
PROTOCOLS = ("push-hold", "schedule")
STATUSES = ("ok", "poor")
#: units whose quantities are never negative (moduli, viscosities, lengths)
_NON_NEGATIVE = ("Pa", "Pa·s", "m")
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

    def number(self, *keys, required: bool = True, low: float = -math.inf,
               high: float = math.inf, strict: bool = False) -> float | None:
        """A finite number within [low, high] ((low, high) when ``strict``): every number a
        fit writes outside the estimates' SEs and intervals is one (a NaN or an infinity there
        is a damaged or hand-edited file, which must not reach a table)."""
        value = self.node(*keys, required=required)
        if value is None and not required:
            return None
        try:
            out = _number(value)
        except (TypeError, ValueError):
            raise self.error(keys, f"expected a number, got {value!r}") from None
        if not math.isfinite(out):
            raise self.error(keys, f"expected a finite number, got {value!r} (a damaged or "
                                   "hand-edited fit file?)")
        inside = (low < out < high) if strict else (low <= out <= high)
        if not inside:
            span = (f"{'(' if strict else '['}{low:g}, {high:g}{')' if strict else ']'}"
                    if math.isfinite(high) else f"{'>' if strict else '≥'} {low:g}")
            raise self.error(keys, f"expected a number {span}, got {value!r}")
        return out

    def count(self, *keys, least: int = 1) -> int:
        """A whole number ≥ ``least`` (samples, markers)."""
        value = self.number(*keys, low=least)
        if value != int(value):
            raise self.error(keys, f"expected a whole number, got {self.node(*keys)!r}")
        return int(value)

    def text(self, *keys, choices: tuple[str, ...], required: bool = True,
             default: str | None = None) -> str:
        """One of ``choices`` (a missing optional key: ``default``)."""
        value = self.node(*keys, required=required)
        if value is None and not required:
            return default if default is not None else ""
        if not isinstance(value, str) or value not in choices:
            raise self.error(keys, f"{value!r} is not one of {', '.join(choices)}")
        return value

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
            if finite:
                bad = _implausible(str(name), out[str(name)])
                if bad is not None:
                    raise self.error((*keys, name, bad[0]), bad[1])
        return out


def _implausible(name: str, est: Estimate) -> tuple[str, str] | None:
    """(field, what is wrong) of a fitted parameter no fit writes, else None: another unit
    than the parameter's SI unit (a table would mix them), a negative modulus, viscosity or
    length, γ outside (−1, ½), w outside [0, 1), a NaN or negative SE (∞ is written where the
    data do not determine a parameter), a NaN interval end or low > high (∞ ends are open
    intervals)."""
    unit = parameter_unit(name)
    if unit and est.unit != unit:
        return "unit", f"expected {unit!r} (SI, as rheosim writes it), got {est.unit!r}"
    v = est.value
    if unit in _NON_NEGATIVE and v < 0:
        return "value", f"expected a value ≥ 0 {unit}, got {v!r}"
    if name == "poisson" and not -1.0 < v < 0.5:
        return "value", f"expected Poisson's ratio within (-1, 0.5), got {v!r}"
    if name == "w" and not 0.0 <= v < 1.0:  # as material.stiffening.w (1 is no spring left)
        return "value", f"expected the Mooney–Rivlin fraction within [0, 1), got {v!r}"
    se = est.standard_error
    if se is not None and not se >= 0:  # NaN fails too
        return "standard_error", f"expected a number ≥ 0 (inf where undetermined), got {se!r}"
    if est.ci95 is not None:
        lo, hi = est.ci95
        if not lo <= hi:  # NaN fails too
            return "ci95", f"expected [low, high] with low ≤ high, got [{lo!r}, {hi!r}]"
    return None


def _no_repeated_keys(node, path: Path, keys: tuple = ()) -> None:
    """A DataError at the first mapping key that appears twice (YAML keeps the last silently:
    a hand-edited file's second value would win unnoticed)."""
    import yaml

    stack, seen_nodes = [(node, keys)], set()
    while stack:
        node, keys = stack.pop()
        if id(node) in seen_nodes:  # an alias: its node is checked once (no alias bomb)
            continue
        seen_nodes.add(id(node))
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else None
                if name is not None and name in seen:
                    where = ".".join(str(k) for k in (*keys, name))
                    raise DataError(f"{path}:{key.start_mark.line + 1}: {where}: the key appears "
                                    "twice; expected each key once (a hand-edited fit file?)")
                seen.add(name)
                stack.append((value, (*keys, name)))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, (*keys, i)) for i, item in enumerate(node.value))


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
        parser = loader(text)
        try:
            node = parser.get_single_node()
            if node is not None:
                _no_repeated_keys(node, path)
            data = parser.construct_document(node) if node is not None else None
        finally:
            parser.dispose()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise DataError(f"{path}{where}: not valid YAML; expected a fit file written by "
                        "rheosim fit-shape or fit-force") from None
    except RecursionError:
        raise DataError(f"{path}: YAML nested too deeply; expected a fit file written by "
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
    status, reasons = _status(r)
    return FitFile(path=path, kind=kind, version=version, created=str(fit.get("created", "")),
                   poisson=r.number("poisson", low=-1.0, high=0.5, strict=True), status=status,
                   status_reasons=reasons, texture=_texture(r), provenance=_provenance(r),
                   raw=fit, **parts)


def _status(r: _Reader) -> tuple[str, tuple[str, ...]]:
    """``fit.status`` and its reasons, which every fit writes last (so a file cut short has
    neither): ok with no reason, or poor with at least one."""
    status = r.text("status", choices=STATUSES)
    reasons = r.node("status_reasons")
    if not isinstance(reasons, list) or not all(isinstance(x, str) for x in reasons):
        raise r.error(("status_reasons",), "expected a list of reasons (text)")
    if (status == "poor") != bool(reasons):
        raise r.error(("status_reasons",), f"status {status} with {len(reasons)} reason(s); "
                      "expected ok with none or poor with at least one")
    return status, tuple(reasons)


def _shape(r: _Reader) -> dict:
    """γ, Σc and g by the rule of ``ShapeFit.estimates`` (SE and mesh uncertainty in
    quadrature; the mesh uncertainties are 0 in files without them)."""
    params = {}
    for name in ("poisson", "viscosity_sum", "g"):
        mesh_se = r.number("shape", f"{name}_mesh_se", required=False, low=0.0)
        value = (r.number("shape", name, low=-1.0, high=0.5, strict=True) if name == "poisson"
                 else r.number("shape", name, low=0.0, strict=True))
        params[name] = Estimate.normal(value, r.number("shape", f"{name}_se", low=0.0),
                                       mesh_se or 0.0, UNITS[name])
    stats = {"rmse_held_shape": (r.number("shape", "held_rms", low=0.0), "m"),
             "rmse_final_shape": (r.number("shape", "final_rms", low=0.0), "m")}
    noise = r.number("shape", "marker_noise", required=False, low=0.0)
    if noise is not None:
        stats["noise_markers"] = (noise, "m")
    stats["n_markers"] = (r.count("shape", "n_markers"), "1")
    return {"mode": "shape", "route": "", "protocol": "push-hold", "parameters": params,
            "statistics": stats}


def _force(r: _Reader) -> dict:
    mode = r.text("mode", choices=FORCE_MODES)
    protocol = r.text("protocol", choices=PROTOCOLS, required=False, default="push-hold")
    if r.node("force", "route", required=False) is not None:
        route = r.text("force", "route", choices=ROUTES)
    else:
        route = r.text("route", choices=ROUTES, required=False, default="analytic")
    block = ("joint",) if mode == "joint" else ("force",)
    params = r.estimates(*block, "parameters")
    _layers_complete(r, (*block, "parameters"), params)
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
                stats[f"{group}_{name}"] = (r.number("force", group, key, low=0.0), unit)
    elif mode == "joint":
        stats["rmse_force"] = (r.number("joint", "force_rmse_N", low=0.0), "N")
        stats["noise_force"] = (r.number("joint", "force_noise_N", low=0.0), "N")
        stats["r_squared"] = (r.number("joint", "r_squared", high=1.0), "1")
    else:
        stats["rmse_force"] = (r.number("force", "rmse_N", low=0.0), "N")
        stats["r_squared"] = (r.number("force", "r_squared", high=1.0), "1")
    stats["n_samples"] = (r.count(*block, "n_samples"), "1")
    fe = r.number("selfcheck", "fe_force_rmse", required=False, low=0.0)
    if fe is not None:
        stats["rmse_force_fe_check"] = (fe, "N")
    c = [e.value for k, e in params.items() if k.startswith("c") and k[1:].isdigit()]
    total = r.number("viscosity_sum_used", required=False, low=0.0, strict=True)
    stats["viscosity_sum"] = (total if total is not None else float(math.fsum(c)), "Pa·s")
    return {"mode": mode, "route": route, "protocol": protocol, "parameters": params,
            "statistics": stats}


def _layers_complete(r: _Reader, keys: tuple, params: dict) -> None:
    """Every Maxwell layer has its E_i and c_i, numbered 1..n (a deleted E1 left a table
    with c1, E2, c2 and no word)."""
    index = {p: sorted(int(k[len(p):]) for k in params if k.startswith(p) and k[len(p):].isdigit())
             for p in ("E", "c")}
    n = max(len(index["E"]), len(index["c"]))
    want = list(range(1, n + 1))
    for p in ("E", "c"):
        missing = sorted(set(want) - set(index[p]))
        if missing or index[p] != want:
            name = f"{p}{missing[0]}" if missing else p
            raise r.error((*keys, name), f"missing; expected E_i and c_i for every layer 1..{n}")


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
    """Where the fit came from. Every fit of this version records it; the experiment id is
    required (``report`` compares it with the results file's: a file without one was reported
    beside the results of another experiment, exit 0)."""
    prov = r.node("provenance")
    if not isinstance(prov, dict):
        raise r.error(("provenance",), "expected a mapping (config_file, experiment_id, …)")
    if not isinstance(prov.get("experiment_id"), str) or not prov["experiment_id"]:
        raise r.error(("provenance", "experiment_id"),
                      f"expected the experiment's id (text), got {prov.get('experiment_id')!r}")
    config = str(prov.get("config_file") or r.fit.get("config", ""))
    inputs = prov.get("inputs") if isinstance(prov.get("inputs"), dict) else {}
    data = {str(p): str(h) for p, h in inputs.items()
            if Path(str(p)) != Path(config) and not str(p).endswith((".yaml", ".yml"))}
    return Provenance(config_file=config, config_sha256=str(prov.get("config_file_sha256", "")),
                      data_files=data, experiment_id=str(prov.get("experiment_id", "")))
