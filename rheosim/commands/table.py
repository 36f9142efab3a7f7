"""``rheosim table``: one row per fit file, one CSV (or JSON) for many fits.

Columns (the union over all files: a column a file does not have is left blank), units in the
CSV header as ``name [unit]``, numbers at full precision (``repr``: the round-trip digits;
rounding is for the report):

* ``file``, ``kind`` (shape | force), ``mode``, ``route``, ``protocol``, ``status``,
  ``status_reasons`` (``fit.status`` where the fit file has it);
* ``poisson`` (γ: fitted by a shape fit, used by a force fit), ``viscosity_sum`` (Σc: the shape
  fit's, the value fixed in a viscosity-sum fit, else Σ c_i);
* for every parameter P (E1.., c1.., alpha1.., c_d, E_s; γ, Σc, g of shape fits): ``P``,
  ``P_se``, ``P_ci95_low``, ``P_ci95_high``;
* statistics: RMSEs and noise per observable, R², sample counts; TPA figures (``tpa_*``);
* provenance: ``config_file``, ``config_sha256``, ``data_files``, ``data_sha256`` (``;``-
  separated when several), ``experiment_id``, ``created``, ``rheosim_version``.

JSON: ``{"columns": [{"name", "unit"}], "rows": [{name: value}]}`` (blanks as null).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

from rheosim.commands.common import Summary
from rheosim.errors import ConfigError
from rheosim.io.fitfiles import FitFile, read_fit_file

FORMATS = ("csv", "json")
_HEAD = ("file", "kind", "mode", "route", "protocol", "status", "status_reasons", "poisson",
         "viscosity_sum")
_TAIL = ("config_file", "config_sha256", "data_files", "data_sha256", "experiment_id",
         "created", "rheosim_version")
_PARAM_ORDER = ("E", "c", "alpha", "c_d", "E_s", "poisson", "viscosity_sum", "g")


def _param_key(name: str) -> tuple:
    m = re.fullmatch(r"([A-Za-z_]+?)(\d*)", name)
    stem, index = (m.group(1), int(m.group(2) or 0)) if m else (name, 0)
    rank = _PARAM_ORDER.index(stem) if stem in _PARAM_ORDER else len(_PARAM_ORDER)
    return rank, stem, index


_SUFFIXES = ("_ci95_high", "_ci95_low", "_se")


def _param_column(key: str) -> tuple:
    """Sort key of a parameter column: by parameter, then value, SE, interval low, high."""
    name = key[len("param "):]
    for rank, suffix in enumerate(_SUFFIXES):
        if name.endswith(suffix):
            return _param_key(name[: -len(suffix)]), 3 - rank
    return _param_key(name), 0


def fit_row(fit: FitFile) -> dict[str, tuple[object, str]]:
    """One table row: column name → (value, unit) (value None: blank)."""
    row: dict[str, tuple[object, str]] = {
        "file": (str(fit.path), ""), "kind": (fit.kind, ""), "mode": (fit.mode, ""),
        "route": (fit.route, ""), "protocol": (fit.protocol, ""), "status": (fit.status, ""),
        "status_reasons": ("; ".join(fit.status_reasons), ""), "poisson": (fit.poisson, "1")}
    if "viscosity_sum" in fit.statistics:
        row["viscosity_sum"] = fit.statistics["viscosity_sum"]
    elif "viscosity_sum" in fit.parameters:
        row["viscosity_sum"] = (fit.parameters["viscosity_sum"].value, "Pa·s")
    for name in sorted(fit.parameters, key=_param_key):
        e = fit.parameters[name]
        if name not in _HEAD:  # γ and Σc of a shape fit: their values are in the head columns
            row[f"param {name}"] = (e.value, e.unit)
        row[f"param {name}_se"] = (e.standard_error, e.unit)
        row[f"param {name}_ci95_low"] = (None if e.ci95 is None else e.ci95[0], e.unit)
        row[f"param {name}_ci95_high"] = (None if e.ci95 is None else e.ci95[1], e.unit)
    for name, (value, unit) in fit.statistics.items():
        if name != "viscosity_sum":
            row[f"stat {name}"] = (value, unit)
    for name, e in fit.texture.items():
        row[f"tpa {name}"] = (e.value, e.unit)
        if e.standard_error is not None:
            row[f"tpa {name}_se"] = (e.standard_error, e.unit)
    p = fit.provenance
    row.update(config_file=(p.config_file, ""), config_sha256=(p.config_sha256, ""),
               data_files=(";".join(p.data_files), ""),
               data_sha256=(";".join(p.data_files.values()), ""),
               experiment_id=(p.experiment_id, ""), created=(fit.created, ""),
               rheosim_version=(fit.version, ""))
    return row


def _columns(rows: list[dict]) -> list[tuple[str, str]]:
    """(key, unit) of every column: head, parameters, statistics, TPA, provenance."""
    units: dict[str, str] = {}
    for row in rows:
        for key, (_, unit) in row.items():
            units[key] = unit or units.get(key, "")
    params = sorted((k for k in units if k.startswith("param ")), key=_param_column)
    middle = [k for k in units if k.startswith(("stat ", "tpa "))]
    order = [k for k in _HEAD if k in units] + params + middle + [k for k in _TAIL if k in units]
    return [(k, units[k]) for k in order]


def _name(key: str) -> str:
    for prefix, new in (("param ", ""), ("stat ", ""), ("tpa ", "tpa_")):
        if key.startswith(prefix):
            return new + key[len(prefix):]
    return key


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if value == value else "nan"
    return str(value)


def write_table(rows: list[dict], path: Path, fmt: str) -> None:
    """The rows as CSV or JSON into ``path`` (a temporary name, renamed when complete)."""
    import csv
    import io

    from rheosim.io.results import atomic_output

    columns = _columns(rows)
    if fmt == "json":
        data = {"columns": [{"name": _name(k), "unit": u} for k, u in columns],
                "rows": [{_name(k): row.get(k, (None, ""))[0] for k, _ in columns}
                         for row in rows]}
        text = json.dumps(data, indent=1, ensure_ascii=False, allow_nan=True) + "\n"
    else:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow([f"{_name(k)} [{u}]" if u else _name(k) for k, u in columns])
        for row in rows:
            writer.writerow([_cell(row.get(k, (None, ""))[0]) for k, _ in columns])
        text = buffer.getvalue()
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def run_table(fits: Sequence[Path | str], output: Path | str, fmt: str | None = None) -> Summary:
    """``rheosim table``: read every fit file (typed, :mod:`rheosim.io.fitfiles`), write one row
    per file (CSV or JSON; ``fmt`` None: by the output's suffix, .json JSON, else CSV).

    Raises
    ------
    ConfigError
        No fit files, an unknown format, or an output that is also an input.
    DataError
        A fit file that is missing, malformed or of another kind or version (one line).
    """
    from rheosim.io.results import check_output_file

    if not fits:
        raise ConfigError("table: no fit files given; expected FIT.yaml... (a shell glob such "
                          "as out/*/*fit*.yaml works)")
    if fmt is None:
        fmt = "json" if Path(output).suffix.lower() == ".json" else "csv"
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt}: expected one of {', '.join(FORMATS)}")
    check_output_file(output, "--output", list(fits), kind=fmt)
    # a file given twice (overlapping globs: out/*/fit.yaml out/tpa/fit.yaml) is one fit: a
    # second row would count it twice in any statistic over the table
    unique, seen, twice = [], set(), []
    for p in fits:
        key = Path(p).resolve()
        if key in seen:
            twice.append(str(p))
            continue
        seen.add(key)
        unique.append(p)
    rows = [fit_row(read_fit_file(p)) for p in unique]
    write_table(rows, Path(output), fmt)
    kinds = sorted({r["mode"][0] for r in rows})
    warnings = [f"{len(twice)} fit file(s) given more than once, tabulated once: "
                f"{', '.join(twice[:3])}{' …' if len(twice) > 3 else ''}"] if twice else []
    return Summary("table", [("fit files", str(len(rows))), ("modes", ", ".join(kinds)),
                             ("columns", str(len(_columns(rows))))], [Path(output)], warnings)
