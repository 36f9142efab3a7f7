"""Experiment data files: plate force and marker positions (CSV), converted to SI once, here.

* Force: header ``time_s,force_N`` (also ``time_ms``; ``force_mN``, ``force_gf``, ``force_kgf``),
  one sample per row; a texture analyser's export may add the plate travel ``distance_mm`` (or
  ``distance_m``, positive down: into the body).
* Plate path (a ``{file: ...}`` protocol step): ``time_s`` and ``displacement_m`` (or
  ``displacement_mm``, ``distance_m``, ``distance_mm``): the plate's downward displacement from
  first touch; a texture analyser's export (with its force column) serves as it is.
* Markers: header ``x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m`` (also ``_mm`` columns),
  one marker per row: its initial position, its position in the held shape (end of holding) and
  in the final shape (after recovery).

Lines starting with ``#`` and blank lines are skipped. Every error names the file, the line (as
in the file, the header being line 1 when it comes first) and the column.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rheosim.errors import DataError
from rheosim.fit.markers import MarkerData
from rheosim.io.textfiles import read_text, short

#: unit suffix -> factor to SI
_GRAM_FORCE = 9.80665e-3  # N: standard gravity × 1 g (texture analysers report gf, kgf)
_UNITS = {"s": 1.0, "ms": 1e-3, "N": 1.0, "mN": 1e-3, "gf": _GRAM_FORCE, "kgf": 1e3 * _GRAM_FORCE,
          "m": 1.0, "mm": 1e-3, "um": 1e-6}
FORCE_COLUMNS = ("time", "force")
MARKER_COLUMNS = ("x0", "y0", "x_held", "y_held", "x_final", "y_final")
_ALLOWED_UNITS = {"time": ("s", "ms"), "force": ("N", "mN", "gf", "kgf"),
                  "distance": ("m", "mm"), "displacement": ("m", "mm")}
MAX_CSV_BYTES = 64 * 2**20  # ~2 million force samples (1 kHz for 30 min is 1.8 million)
MIN_FORCE_SAMPLES = 20  # a two-layer fit has 4 parameters; fewer samples cannot determine them


@dataclass(frozen=True)
class ForceData:
    """Measured plate force.

    Attributes
    ----------
    time : sample times, s, shape (N,), strictly increasing.
    force : plate force, N, shape (N,), positive in compression.
    path : the file it came from.
    distance : the plate's downward travel from first touch, m, shape (N,), when the file has a
        ``distance_*`` column (a texture analyser's export), else None.
    """

    time: np.ndarray
    force: np.ndarray
    path: Path
    distance: np.ndarray | None = None


@dataclass(frozen=True)
class PlatePathData:
    """A plate displacement history read from a file (a ``{file: ...}`` protocol step).

    time : s, strictly increasing, shape (N,); displacement : m, downward from first touch,
    shape (N,); path : the file; lines : the file line of each sample.
    """

    time: np.ndarray
    displacement: np.ndarray
    path: Path
    lines: tuple[int, ...] = ()


@dataclass(frozen=True)
class MarkerFile:
    """A markers CSV as read: the markers and where each came from.

    Attributes
    ----------
    markers : the measured positions (``rheosim.fit.markers.MarkerData``, m); their
        ``final_time`` is not set here: it is a time of the config's protocol.
    path : the file.
    lines : the file's line number of each marker row (for messages).
    """

    markers: MarkerData
    path: Path
    lines: tuple[int, ...] = ()


def _separator_hint(header: list[str]) -> str:
    """A hint when the header looks separated by ';' or tabs (a spreadsheet's export)."""
    for sep, name in ((";", "semicolon"), ("\t", "tab")):
        if len(header) == 1 and sep in header[0]:
            return (f"; the file looks {name}-separated: expected comma-separated values with a "
                    "decimal point (export as 'CSV, comma-separated')")
    return ""


def _columns(where: str, header: list[str], names: tuple[str, ...],
             units: dict[str, tuple[str, ...]], optional: tuple[str, ...] = ()
             ) -> tuple[dict, dict, dict]:
    """Column index, SI factor and header column of each name (DataError if missing/twice);
    names in ``optional`` may be missing (then absent from the dicts)."""
    for j, h in enumerate(header):
        if h and header.index(h) != j:
            raise DataError(f"{where}: column {short(h, 30)} appears twice "
                            f"(columns {header.index(h) + 1} and {j + 1}); expected each "
                            "column once")
    index, factor, column = {}, {}, {}
    for name in names:
        found = [f"{name}_{u}" for u in units[name] if f"{name}_{u}" in header]
        if len(found) > 1:
            raise DataError(f"{where}: columns {' and '.join(found)} both given; "
                            "expected one unit per quantity")
        if not found and name in optional:
            continue
        if not found:
            want = " or ".join(f"{name}_{u}" for u in units[name])
            raise DataError(f"{where}: missing column {want} (header has: "
                            f"{short(','.join(header), 80)}){_separator_hint(header)}")
        index[name] = header.index(found[0])
        factor[name] = _UNITS[found[0][len(name) + 1:]]
        column[name] = found[0]
    return index, factor, column


def _read_table(path: Path, names: tuple[str, ...], units: dict[str, tuple[str, ...]],
                kind: str, optional: tuple[str, ...] = ()
                ) -> tuple[dict[str, np.ndarray], list[int], dict[str, str]]:
    """Read a numeric CSV whose columns are ``<name>_<unit>``; return SI values by name.

    Returns the values of each name found (``optional`` names may be missing), the file line of
    each row, and the header column of each name found.
    """
    path = Path(path)
    text = read_text(path, DataError, kind, MAX_CSV_BYTES)
    try:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(io.StringIO(text, newline="")))
                if r and not r[0].lstrip().startswith("#") and any(x.strip() for x in r)]
    except csv.Error as exc:  # e.g. a field over csv.field_size_limit()
        raise DataError(f"{path}: not a readable CSV file ({short(str(exc), 80)}); expected "
                        "comma-separated numbers") from None
    required = [n for n in names if n not in optional]
    if not rows:
        raise DataError(f"{path}: empty {kind} file; expected a header line "
                        f"{','.join(n + '_' + units[n][0] for n in required)}")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    index, factor, column = _columns(f"{path}:{header_line}", header, names, units, optional)
    values = {name: np.empty(len(rows) - 1) for name in index}
    lines = []
    for k, (line, row) in enumerate(rows[1:]):
        lines.append(line)
        for name, col in index.items():
            values[name][k] = _number(path, line, row, col, column[name]) * factor[name]
    return values, lines, column


def _number(path: Path, line: int, row: list[str], col: int, column: str) -> float:
    """The finite number in a CSV cell (DataError naming file, line and column).

    Strict: a plain decimal number (``12``, ``-0.5``, ``1.5e-3``); Python's extras are refused:
    digit separators (``1_0`` would read as 10), ``nan``, ``inf`` and ``infinity``. A cell is
    quoted in a message only when it is short and looks like a number (never a file's text).
    """
    if col >= len(row) or not row[col].strip():
        raise DataError(f"{path}:{line}: column {column}: value missing")
    cell = row[col].strip()
    shown = repr(cell) if len(cell) <= 24 and cell.isprintable() else f"{len(cell)} characters"
    if "_" in cell:
        raise DataError(f"{path}:{line}: column {column}: expected a plain number, got {shown} "
                        "(digit separators '_' are not accepted)")
    try:
        v = float(cell)
    except ValueError:
        raise DataError(f"{path}:{line}: column {column}: expected a number, got "
                        f"{shown}") from None
    if not math.isfinite(v):
        raise DataError(f"{path}:{line}: column {column}: expected a finite number, got {shown} "
                        "(a missing or out-of-range sample: remove the row)")
    return v


def _increasing_times(path: Path, t: np.ndarray, lines: list[int], column: str) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise DataError(f"{path}:{lines[k]}: column {column}: times must be strictly "
                        f"increasing, got {t[k]:g} s after {t[k - 1]:g} s")


def read_force(path: Path | str, min_samples: int = MIN_FORCE_SAMPLES) -> ForceData:
    """Read a force CSV (``time_s,force_N``; also ``time_ms``, ``force_mN|gf|kgf`` and an
    optional ``distance_m|mm`` column, the plate's downward travel, as texture analysers export).

    Raises
    ------
    DataError
        Missing file or column, a non-numeric or non-finite value, times not strictly increasing,
        fewer than ``min_samples`` samples.
    """
    path = Path(path)
    values, lines, cols = _read_table(path, (*FORCE_COLUMNS, "distance"), _ALLOWED_UNITS,
                                      "force", optional=("distance",))
    t = values["time"]
    _increasing_times(path, t, lines, cols["time"])
    if len(t) < min_samples:
        raise DataError(f"{path}: {len(t)} force samples; expected at least {min_samples} "
                        "to fit the force")
    return ForceData(time=t, force=values["force"], path=path, distance=values.get("distance"))


def read_plate_path(path: Path | str) -> PlatePathData:
    """Read a plate displacement history (``time_s`` or ``time_ms`` and ``displacement_m|mm``
    or ``distance_m|mm``, downward from first touch; other columns, e.g. a force, ignored).

    Raises
    ------
    DataError
        Missing file or columns, both a displacement and a distance column, a non-numeric value,
        times not strictly increasing, fewer than two samples.
    """
    path = Path(path)
    values, lines, cols = _read_table(path, ("time", "displacement", "distance"),
                                      _ALLOWED_UNITS, "plate path",
                                      optional=("displacement", "distance"))
    given = [n for n in ("displacement", "distance") if n in values]
    if len(given) != 1:
        got = " and ".join(cols[n] for n in given) or "none"
        raise DataError(f"{path}: expected one plate column, displacement_m|mm or "
                        f"distance_m|mm, got {got}")
    t = values["time"]
    _increasing_times(path, t, lines, cols["time"])
    if len(t) < 2:
        raise DataError(f"{path}: {len(t)} plate sample; expected at least two")
    return PlatePathData(time=t, displacement=values[given[0]], path=path, lines=tuple(lines))


def read_markers(path: Path | str) -> MarkerFile:
    """Read a markers CSV (``x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m``; ``_mm`` too).

    Raises
    ------
    DataError
        Missing file or column, a non-numeric or non-finite value, no marker rows.
    """
    path = Path(path)
    units = {n: ("m", "mm") for n in MARKER_COLUMNS}
    table, lines, _ = _read_table(path, MARKER_COLUMNS, units, "markers")
    values = np.column_stack([table[n] for n in MARKER_COLUMNS])
    if len(values) == 0:
        raise DataError(f"{path}: no markers; expected one row per marker after the header")
    markers = MarkerData(initial=values[:, 0:2].copy(), held=values[:, 2:4].copy(),
                         final=values[:, 4:6].copy())
    return MarkerFile(markers, path, tuple(lines))


def write_force_csv(path: Path | str, time: np.ndarray, force: np.ndarray) -> None:
    """Write ``time_s,force_N`` (atomically)."""
    from rheosim.io.results import atomic_output

    with atomic_output(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time_s", "force_N"])
        w.writerows(zip((f"{t:.6f}" for t in time), (f"{v:.6e}" for v in force), strict=True))


def write_markers_csv(path: Path | str, initial: np.ndarray, held: np.ndarray,
                      final: np.ndarray) -> None:
    """Write ``x0_m,y0_m,x_held_m,y_held_m,x_final_m,y_final_m`` (atomically)."""
    from rheosim.io.results import atomic_output

    with atomic_output(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"{c}_m" for c in MARKER_COLUMNS])
        for row in np.hstack([initial, held, final]):
            w.writerow([f"{v:.7e}" for v in row])
