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

Instrument exports (Stable Micro Systems Exponent, Zwick testXpert, Instron Bluehill, Mecmesin,
Brookfield, or any table mapped by ``experiment.columns``/``units``) are read by
:mod:`rheosim.io.exports` (layout, encoding, instrument, units); a file whose header has
rheosim's own ``<name>_<unit>`` columns is read here as before. Force and plate-path records
then start where the test starts (:mod:`rheosim.io.contact`: sign, contact, tare, zero).

Lines starting with ``#`` and blank lines are skipped. Every error names the file, the line (as
in the file, the header being line 1 when it comes first) and the column.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rheosim.errors import DataError
from rheosim.fit.markers import MarkerData, MarkerProjection
from rheosim.io.contact import Start, find_start
from rheosim.io.exports import ImportOptions, read_export
from rheosim.io.textfiles import column_list, read_data_text, short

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
    source : how the file was read (``instrument``, ``columns``, ``units``, ``encoding``, ...,
        and ``start``: the contact, tare and sign, :class:`rheosim.io.contact.Start`).
    start : where the test starts in the record (None: read as written).
    specimen_height : the specimen height the file records, m, else None.
    """

    time: np.ndarray
    force: np.ndarray
    path: Path
    distance: np.ndarray | None = None
    source: dict = field(default_factory=dict)
    start: Start | None = None
    specimen_height: float | None = None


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
    source: dict = field(default_factory=dict)


@dataclass(frozen=True)
class MarkerFile:
    """A markers CSV as read: the markers and where each came from.

    Attributes
    ----------
    markers : the measured positions (``rheosim.fit.markers.MarkerData``, m); their
        ``final_time`` is not set here: it is a time of the config's protocol.
    path : the file.
    lines : the file's line number of each marker row (for messages).
    projection : the initial positions projected onto the body
        (``rheosim.fit.markers.MarkerProjection``), set once by the command that checks them
        against its mesh and passed to every fit step (None until then).
    """

    markers: MarkerData
    path: Path
    lines: tuple[int, ...] = ()
    projection: MarkerProjection | None = None


_NUMBER_CELL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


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
        if not found and header and all(_NUMBER_CELL.fullmatch(h) for h in header):
            want = ",".join(n + "_" + units[n][0] for n in names if n not in optional)
            raise DataError(f"{where}: the file starts with rows of numbers, without a header "
                            f"line; expected a header line naming the columns above them, e.g. "
                            f"{want}")
        if not found:
            want = " or ".join(f"{name}_{u}" for u in units[name])
            raise DataError(f"{where}: missing column {want} (header has: "
                            f"{column_list(header)}){_separator_hint(header)}")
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
    text, _ = read_data_text(path, DataError, kind, MAX_CSV_BYTES)
    return _table_of_text(path, text, names, units, kind, optional)


def _table_of_text(path: Path, text: str, names: tuple[str, ...],
                   units: dict[str, tuple[str, ...]], kind: str, optional: tuple[str, ...]
                   ) -> tuple[dict[str, np.ndarray], list[int], dict[str, str]]:
    try:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(io.StringIO(text, newline="")))
                if r and _data_row(r)]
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
    body = rows[1:]
    lines = [line for line, _ in body]
    _no_extra_cells(path, header, body)
    fast = {name: _column_fast(body, col) for name, col in index.items()}
    if any(v is None for v in fast.values()):  # a cell that is not a plain finite number: the
        # cell-wise check names the first one, row by row as the file reads
        fast = {name: np.empty(len(body)) for name in index}
        for k, (line, row) in enumerate(body):
            for name, col in index.items():
                fast[name][k] = _number(path, line, row, col, column[name])
    return {name: fast[name] * factor[name] for name in index}, lines, column


def _no_extra_cells(path: Path, header: list[str], body: list[tuple[int, list[str]]]) -> None:
    """A row with more values than the header has names (a merged or shifted line) is refused;
    empty trailing cells (``1.0,2.0,``) are not values."""
    n = len(header)
    for line, row in body:
        if len(row) > n and any(c.strip() for c in row[n:]):
            raise DataError(f"{path}:{line}: {len(row)} values, but the header has {n} columns "
                            f"({column_list(header)}); expected one value per column")


def _data_row(row: list[str]) -> bool:
    """Whether a non-empty CSV row holds data: not a ``#`` comment, not all blank cells (the
    first cell decides for nearly every row, so the rest is looked at only when it is blank)."""
    first = row[0].strip()
    if first:
        return not first.startswith("#")
    return any(x.strip() for x in row)


def _column_fast(body: list[tuple[int, list[str]]], col: int) -> np.ndarray | None:
    """A column's numbers when every cell is a plain finite number (what :func:`_number`
    accepts), else None. One ``float`` per cell in C, no per-cell Python checks: a 13 000-row
    record reads in milliseconds instead of ~0.1 s."""
    try:
        cells = [row[col] for _, row in body]
        numbers = np.array(list(map(float, cells)), dtype=float)
    except (IndexError, ValueError):
        return None
    if not np.all(np.isfinite(numbers)) or "_" in "".join(cells):
        return None
    return numbers


#: a number written with digit separators (``1_000``, ``2_5.0``), which float() would take
_UNDERSCORED = re.compile(r"[+-]?[\d_.]*\d_\d[\d_.]*(?:[eE][+-]?[\d_]+)?")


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
    if _UNDERSCORED.fullmatch(cell):
        raise DataError(f"{path}:{line}: column {column}: expected a plain number, got {shown} "
                        "(digit separators '_' are not accepted)")
    try:
        v = float(cell)
        if "_" in cell:  # float() takes separators anywhere between digits
            raise ValueError(cell)
    except ValueError:
        again = " (the header line again?)" if cell == column else ""
        raise DataError(f"{path}:{line}: column {column}: expected a number, got "
                        f"{shown}{again}") from None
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


_OWN_COLUMN = re.compile(r"(time|force|distance|displacement)_[A-Za-zµ]+")


@dataclass(frozen=True)
class ReadOptions:
    """The config's say on reading a force or plate-path record (``experiment``): the export's
    columns, units, delimiter and decimal mark (:class:`rheosim.io.exports.ImportOptions`), the
    contact mode (``auto`` | ``trigger`` | ``at-start``) and trigger force (N, None: from the
    noise), :mod:`rheosim.io.contact`."""

    imports: ImportOptions = field(default_factory=ImportOptions)
    contact: str = "auto"
    trigger_force: float | None = None
    encoding: str | None = None  # experiment.encoding (None: detected)


def _own_format(text: str) -> bool:
    """Whether the header (first line that is not blank or a comment) has rheosim's own
    ``<name>_<unit>`` comma-separated columns."""
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            cells = next(csv.reader([line]), [])
            return any(_OWN_COLUMN.fullmatch(c.strip()) for c in cells)
    return True


def _record(path: Path, kind: str, options: ReadOptions, own: tuple, required: tuple
            ) -> tuple[dict[str, np.ndarray], list[int], dict[str, str], dict, float | None]:
    """(SI values by quantity, file lines, header per quantity, source, specimen height).

    ``own``: (names, optional names) in rheosim's format; ``required``: quantities of an export.
    """
    text, encoding = read_data_text(path, DataError, kind, MAX_CSV_BYTES, options.encoding)
    if _own_format(text) and not options.imports.columns:
        names, optional = own
        values, lines, cols = _table_of_text(path, text, names, _ALLOWED_UNITS, kind, optional)
        given = [n for n in ("displacement", "distance") if n in values]
        if "displacement" in names and len(given) != 1:
            got = " and ".join(cols[n] for n in given) or "none"
            raise DataError(f"{path}: expected one plate column, displacement_m|mm or "
                            f"distance_m|mm, got {got}")
        if "displacement" in values:
            values["distance"] = values.pop("displacement")
            cols["distance"] = cols.pop("displacement")
        source = {"instrument": "rheosim", "columns": dict(cols), "encoding": encoding}
        return values, lines, cols, source, None
    table = read_export(path, text, encoding, options.imports, ("time", "force", "distance"),
                        required)
    return (dict(table.values), table.lines, dict(table.columns), table.describe(),
            table.specimen_height)


def _started(values: dict, lines: list[int], options: ReadOptions
             ) -> tuple[Start | None, dict, list[int]]:
    """The record from the start of the test (:func:`rheosim.io.contact.find_start`)."""
    if "force" not in values:
        return None, values, lines
    start, t, f, d = find_start(values["time"], values["force"], values.get("distance"),
                                options.contact, options.trigger_force)
    out = {"time": t, "force": f}
    if d is not None:
        out["distance"] = d
    return start, out, lines[start.index:]


def read_force(path: Path | str, min_samples: int = MIN_FORCE_SAMPLES,
               options: ReadOptions | None = None) -> ForceData:
    """Read a force record: rheosim's CSV (``time_s,force_N``; also ``time_ms``,
    ``force_mN|gf|kgf`` and an optional ``distance_m|mm`` column, the plate's downward travel)
    or an instrument export (:mod:`rheosim.io.exports`), from the start of the test
    (:mod:`rheosim.io.contact`).

    Raises
    ------
    DataError
        Missing file or column, a non-numeric or non-finite value, times not strictly increasing,
        fewer than ``min_samples`` samples (after the approach is cut).
    """
    path = Path(path)
    options = options or ReadOptions()
    values, lines, cols, source, height = _record(
        path, "force", options, ((*FORCE_COLUMNS, "distance"), ("distance",)),
        ("time", "force"))
    _check_values(path, values, lines, cols)
    start, values, lines = _started(values, lines, options)
    t = values["time"]
    if len(t) < min_samples:
        cut = f" from contact (line {lines[0]})" if start is not None and start.cut else ""
        raise DataError(f"{path}: {len(t)} force samples{cut}; expected at least {min_samples} "
                        "to fit the force")
    _refuse_spikes(path, values["force"], lines, cols["force"])
    source["start"] = start.describe() if start is not None else None
    return ForceData(time=t, force=values["force"], path=path, distance=values.get("distance"),
                     source=source, start=start, specimen_height=height)


#: |value| in SI above which a sample is no measurement (s, N, m): 1e300 N would overflow the
#: fits' squares into inf and NaN
MAX_SAMPLE = 1e12


def _check_values(path: Path, values: dict, lines: list[int], cols: dict) -> None:
    """Finite values within MAX_SAMPLE, strictly increasing times."""
    for q, v in values.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise DataError(f"{path}:{lines[int(bad[0])]}: column {short(cols[q], 40)}: expected "
                            "a finite number")
        bad = np.flatnonzero(np.abs(v) > MAX_SAMPLE)
        if bad.size:
            raise DataError(f"{path}:{lines[int(bad[0])]}: column {short(cols[q], 40)}: "
                            f"{v[bad[0]]:.3g} (SI) is out of range; expected a measured value, "
                            f"|value| <= {MAX_SAMPLE:.0e} s, N or m")
    _increasing_times(path, values["time"], lines, cols["time"])


#: a force sample this many noise SDs off the mean of its two neighbours, which agree with
#: each other and with their own neighbours, is a spike (_refuse_spikes) ...
SPIKE_SDS = 100.0
#: ... when it is also more than this many steps of a quantised channel off them (one count of
#: a coarse load channel between zeros is its resolution, not a glitch: a Mecmesin peel test in
#: 2 gf steps was refused at its first count)
SPIKE_STEPS = 5.0


#: a force record whose range is at most this many noise SDs is noise alone: the range of
#: 10⁵ Gaussian samples is ~9 SDs, a test's peak at 8 % noise 12.5
MIN_SIGNAL_SDS = 12.0


def refuse_noise_only(path: Path, force: np.ndarray) -> None:
    """DataError for a force record a fit cannot use because it is noise alone (the fits' check
    under displacement control, ``rheosim.commands.common.load_experiment``): its range
    max − min at most
    MIN_SIGNAL_SDS noise SDs (the MAD of the first differences / (0.6745·√2), floored at a
    quantised channel's step/√12). The probe never touched the sample in the samples kept (or
    the column is in other units than its header says): a TPA of ±3 mN noise was fitted, E ≈
    1e-6 Pa, 293 lines of fit file and exit 3 instead of a one-line refusal."""
    from rheosim.io.contact import quantisation_step

    f = np.asarray(force, dtype=float)
    if f.size < 7:
        return
    dif = np.diff(f)
    sd = float(np.median(np.abs(dif - np.median(dif)))) / (0.6745 * np.sqrt(2.0))
    sd = max(sd, quantisation_step(f) / np.sqrt(12.0))
    spread = float(f.max() - f.min())
    if sd > 0 and spread <= MIN_SIGNAL_SDS * sd:
        raise DataError(f"{path}: the force spans {spread:.3g} N, "
                        f"{spread / sd:.1f} noise SDs ({sd:.3g} N): noise alone, no contact "
                        "in the record; expected a test whose force rises clearly above its "
                        "noise (the probe touching the sample; a column in the units its "
                        "header names)")
    if spread == 0.0:
        raise DataError(f"{path}: the force is {f[0]:.6g} N throughout: no contact in the "
                        "record; expected a measured test")


def _refuse_spikes(path: Path, force: np.ndarray, lines: list[int], col: str) -> None:
    """DataError at a single-sample spike: a glitch or a mistyped value (a force 20 × its
    neighbours made the TPA fit poor, 'RMSE 35 × the noise: another layer count...', a
    misleading diagnosis, with every constant biased). A spike is a sample i whose second
    difference d_i = f_i − (f_{i−1} + f_{i+1})/2 exceeds SPIKE_SDS noise SDs (the MAD of the
    first differences / (0.6745·√2), floored at 1e-4 of the largest |force|: a quantised flat
    record) and 1 % of the largest |force|, while its neighbours agree (|f_{i+1} − f_{i−1}| ≤
    d_i/5) and the curve around is smooth (|d_{i±2}| ≤ d_i/10): a kink at contact, lift-off or
    fracture has neighbours that disagree, ringing has large d_{i±2}; and d_i exceeds
    SPIKE_STEPS steps of a quantised channel."""
    from rheosim.io.contact import quantisation_step

    f = np.asarray(force, dtype=float)
    if f.size < 7:
        return
    peak = float(np.max(np.abs(f)))
    step = quantisation_step(f)
    sd = float(np.median(np.abs(np.diff(f) - np.median(np.diff(f))))) / (0.6745 * np.sqrt(2.0))
    sd = max(sd, 1e-4 * peak)
    d = np.zeros_like(f)
    d[1:-1] = f[1:-1] - 0.5 * (f[:-2] + f[2:])
    a = np.abs(d)
    i = np.arange(2, f.size - 2)
    spike = ((a[i] > SPIKE_SDS * sd) & (a[i] > 0.01 * peak) & (a[i] > SPIKE_STEPS * step)
             & (np.abs(f[i + 1] - f[i - 1]) <= 0.2 * a[i])
             & (a[i - 2] <= 0.1 * a[i]) & (a[i + 2] <= 0.1 * a[i]))
    if np.any(spike):
        k = int(i[np.flatnonzero(spike)[0]])
        raise DataError(f"{path}:{lines[k]}: column {short(col, 40)}: {f[k]:.6g} N is "
                        f"{a[k] / sd:,.0f} noise SDs off its neighbours ({f[k - 1]:.6g} and "
                        f"{f[k + 1]:.6g} N), a single-sample spike (a glitch or a mistyped "
                        "value); expected a measured curve: delete or correct that row")


def read_plate_path(path: Path | str, options: ReadOptions | None = None) -> PlatePathData:
    """Read a plate displacement history: rheosim's CSV (``time_s`` or ``time_ms`` and
    ``displacement_m|mm`` or ``distance_m|mm``, downward from first touch; other columns
    ignored) or an instrument export with a distance column; a record with a force column
    starts where the test starts, as :func:`read_force` reads it (the same time zero).

    Raises
    ------
    DataError
        Missing file or columns, both a displacement and a distance column, a non-numeric value,
        times not strictly increasing, fewer than two samples.
    """
    path = Path(path)
    options = options or ReadOptions()
    values, lines, cols, source, _ = _record(
        path, "plate path", options,
        (("time", "displacement", "distance", "force"), ("displacement", "distance", "force")),
        ("time", "distance"))
    _check_values(path, values, lines, cols)
    start, values, lines = _started(values, lines, options)
    t = values["time"]
    if len(t) < 2:
        raise DataError(f"{path}: {len(t)} plate sample; expected at least two")
    source["start"] = start.describe() if start is not None else None
    return PlatePathData(time=t, displacement=values["distance"], path=path,
                         lines=tuple(lines), source=source)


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


def read_options(experiment) -> ReadOptions:
    """The :class:`ReadOptions` of a config's ``experiment`` section (None: the defaults)."""
    if experiment is None:
        return ReadOptions()
    names = {"comma": ",", "semicolon": ";", "tab": "\t", "point": ".", None: None}
    cols = {q: v for q, v in experiment.columns.model_dump().items() if v is not None}
    units = {q: v for q, v in experiment.units.model_dump().items() if v is not None}
    return ReadOptions(ImportOptions(cols, units, names[experiment.delimiter],
                                     names[experiment.decimal]),
                       experiment.contact, experiment.trigger_force, experiment.encoding)

