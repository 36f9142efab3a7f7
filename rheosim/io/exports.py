"""Instrument exports read as written: the table's layout, the instrument and its columns.

A texture analyser's software writes its own kind of text file: a title or a preamble of test
settings, a header line, sometimes a line of units, then one sample per row; separated by
commas, semicolons or tabs, with a decimal point or a decimal comma, in UTF-8, UTF-16 or
latin-1 (:func:`rheosim.io.textfiles.read_data_text`). This module finds

* the layout: the delimiter and decimal mark under which the last rows of the file form the
  longest table of numbers whose header has as many columns (one line error when two readings
  fit, e.g. ``1,5`` rows that could be one decimal-comma number or two numbers);
* the header line above the numbers, and a units row between them (``g mm sec``,
  ``(s) (N) (mm)``);
* the instrument and its time, force and distance columns, from :data:`INSTRUMENTS`: one entry
  per instrument, each quantity a tuple of header-name patterns in order of preference (adding
  an instrument is one entry);
* the unit of each column, from the header (``Force (g)``, ``Prüfzeit [s]``, ``time_s``), the
  units row, or ``experiment.units``; converted to SI here, once (:data:`UNITS`);
* the specimen height, where a preamble line records it (``Probenhöhe``, ``specimen height``).

``experiment.columns`` (exact header names) maps any other export. Messages name the file, the
line and what to set; they quote column names only, never other file content.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rheosim.errors import DataError
from rheosim.io.textfiles import column_list, short

_GF = 9.80665e-3  # N: 1 gram-force (texture analysers report "g" for gram-force)
#: quantity -> unit token (lowercase, as written after normalisation) -> factor to SI
UNITS = {
    "time": {"s": 1.0, "sec": 1.0, "secs": 1.0, "ms": 1e-3, "min": 60.0},
    "force": {"n": 1.0, "mn": 1e-3, "kn": 1e3, "g": _GF, "gf": _GF, "kg": 1e3 * _GF,
              "kgf": 1e3 * _GF, "lbf": 4.4482216152605, "lbs": 4.4482216152605,
              "lb": 4.4482216152605},
    "distance": {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "cm": 1e-2,
                 "in": 0.0254},
}
#: config spellings of experiment.units (the keys of UNITS, as a user writes them)
CONFIG_UNITS = {"time": ("s", "ms", "min"), "force": ("N", "mN", "kN", "g", "gf", "kg", "kgf",
                                                       "lbf"),
                "distance": ("m", "mm", "um", "in")}
QUANTITIES = ("time", "force", "distance")
_OTHER_UNITS = {"%", "-", "mm/mm", "1", "mpa", "pa", "kpa", "n/mm2", "n/mm²", "mm/s", "mm/min",
                "j", "mj", "n·mm", "nmm", "#"}


@dataclass(frozen=True)
class Instrument:
    """An instrument's export: its name and, per quantity, header-name patterns (regular
    expressions matched against the lowercase name without its unit) in order of preference;
    ``style``: the unit styles its headers use (None: any)."""

    name: str
    patterns: dict[str, tuple[str, ...]]
    style: tuple[str, ...] | None = None


#: Known exports, tried in order; the one that finds the most quantities names the file.
INSTRUMENTS = (
    Instrument("rheosim", {"time": ("time",), "force": ("force",),
                           "distance": ("distance", "displacement")}, style=("suffix",)),
    Instrument("Stable Micro Systems Exponent", {"time": ("time",), "force": ("force",),
                                                 "distance": ("distance",)}),
    Instrument("Zwick testXpert", {
        "time": ("prüfzeit|pruefzeit|testzeit|test time",),
        "force": ("standardkraft|standard force", "prüfkraft|kraft|force"),
        "distance": ("standardweg|standard travel", "traversenweg|traverse|crosshead travel",
                     "dehnung|strain|weg")}),
    # Bluehill in a Chinese locale writes 时间 (time), 载荷 (load), 位移 (displacement)
    Instrument("Instron Bluehill", {"time": ("time|时间",), "force": ("load|载荷", "force|力"),
                                    "distance": ("extension|位移",)}),
    Instrument("Mecmesin VectorPro", {"time": ("time",), "force": ("load",),
                                      "distance": ("travel", "displacement")}),
    # Shimadzu Trapezium: 時間 (time), 試験力 (test force), ストローク (stroke), or in English
    Instrument("Shimadzu Trapezium", {"time": ("time|時間",), "force": ("試験力|test force|force",),
                                      "distance": ("ストローク|stroke",)}),
    Instrument("Instron WaveMatrix", {"time": ("total time",), "force": ("force",),
                                      "distance": ("position",)}),
    Instrument("Brookfield CT3", {"time": ("time",), "force": ("load",),
                                  "distance": ("distance",)}),
)
_HEIGHT = re.compile(r"probenh(?:ö|oe)he|specimen height|sample height", re.IGNORECASE)
_HEIGHT_UNIT = re.compile(r"(?<![A-Za-zµ])(mm|cm|µm|um|m)(?![A-Za-z])")
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
MAX_FOOTER = 20  # lines of text (results, "end of data") an export may write after its table
_LAYOUTS = (("\t", "."), ("\t", ","), (";", "."), (";", ","), (",", "."))
_NAMES = {"\t": "tab", ";": "semicolon", ",": "comma", ".": "point"}


@dataclass(frozen=True)
class ImportOptions:
    """The config's say on reading an export (``experiment.columns|units|delimiter|decimal``):
    header name and unit per quantity, the delimiter and decimal mark (None: detected)."""

    columns: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    delimiter: str | None = None
    decimal: str | None = None


@dataclass(frozen=True)
class ExportTable:
    """An export as read: SI values by quantity (time s, force N, distance m, each (N,)), the file
    line of each row, and how it was read (instrument, header per quantity, unit per quantity,
    encoding, delimiter, decimal mark, specimen height in m or None)."""

    values: dict[str, np.ndarray]
    lines: list[int]
    instrument: str
    columns: dict[str, str]
    units: dict[str, str]
    encoding: str
    delimiter: str
    decimal: str
    specimen_height: float | None = None

    def describe(self) -> dict:
        """How the file was read (plain types, for the summary and the provenance)."""
        return {"instrument": self.instrument, "columns": dict(self.columns),
                "units": dict(self.units), "encoding": self.encoding,
                "delimiter": _NAMES[self.delimiter], "decimal": _NAMES[self.decimal],
                "specimen_height_m": self.specimen_height}


def _raw_cells(line: str, delimiter: str) -> list[str]:
    """The cells of a line, empty trailing ones included: quoted cells (Bluehill quotes every
    value) read as CSV quoting has it, so a delimiter inside quotes — "1,000.06200", a
    thousands separator — stays in its cell; a line with an unclosed quote is split as it
    stands (the row check names it)."""
    if '"' in line and line.count('"') % 2 == 0:
        try:
            raw = next(csv.reader([line], delimiter=delimiter))
        except csv.Error:
            raw = line.split(delimiter)
    else:
        raw = line.split(delimiter)
    return [c.strip().strip('"').strip() for c in raw]


def _cells(line: str, delimiter: str) -> list[str]:
    cells = _raw_cells(line, delimiter)
    while cells and not cells[-1]:
        cells.pop()
    return cells


#: a number with thousands separators and its decimal mark: 1,000.062 (decimal point) or
#: 1.000,062 (decimal comma) — both marks, so that 0,100 (a decimal comma's 0.1) is never
#: read as a grouped 100
_GROUPED = {".": re.compile(r"[+-]?\d{1,3}(?:,\d{3})+\.\d*(?:[eE][+-]?\d+)?"),
            ",": re.compile(r"[+-]?\d{1,3}(?:\.\d{3})+,\d*(?:[eE][+-]?\d+)?")}


def number_text(cell: str, decimal: str) -> str:
    """A cell's number as Python reads it: the decimal comma made a point, thousands separators
    (the other mark, in groups of three before the decimal mark: Bluehill writes times from
    1000 s on as "1,000.06200") dropped."""
    if _GROUPED[decimal].fullmatch(cell):
        cell = cell.replace("," if decimal == "." else ".", "")
    return cell.replace(",", ".") if decimal == "," else cell


def _numbers(cells: list[str], decimal: str) -> bool:
    if len(cells) < 2:
        return False
    return all(not c or _NUMBER.fullmatch(number_text(c, decimal))
               for c in cells) and sum(1 for c in cells if c) >= 2


def _skip(line: str) -> bool:
    s = line.strip()
    return not s or s.startswith("#")


def _block(lines: list[str], delimiter: str, decimal: str) -> tuple[int, int, int, int]:
    """(first row, end, number of rows, columns) of the last table of numbers in the file
    (a footer of up to MAX_FOOTER lines of text after it is skipped)."""
    k, n, first, end = 0, 0, len(lines), len(lines)
    for i in range(len(lines) - 1, -1, -1):
        if _skip(lines[i]):
            continue
        cells = _cells(lines[i], delimiter)
        if not _numbers(cells, decimal) or (k and len(cells) != k):
            if n == 0 and len(lines) - i <= MAX_FOOTER:
                end = i
                continue
            break
        k, n, first = len(cells), n + 1, i
    return first, end, n, k


def _unit_token(cell: str) -> str:
    return cell.strip().strip("()[]").strip().lower().replace("μ", "µ")


def _units_row(cells: list[str]) -> bool:
    known = set().union(*UNITS.values()) | _OTHER_UNITS
    tokens = [_unit_token(c) for c in cells if c.strip()]
    return bool(tokens) and all(t in known for t in tokens)


def _above(lines: list[str], first: int) -> int:
    i = first - 1
    while i >= 0 and _skip(lines[i]):
        i -= 1
    return i


def layout(path: Path, lines: list[str], options: ImportOptions
           ) -> tuple[str, str, int, tuple[int, int], int | None]:
    """(delimiter, decimal, header line index, (first, end) of the data rows, units row index
    or None).

    Raises DataError when no reading gives a header over a table of numbers, or two readings
    with different delimiters do.
    """
    fits, headless = _readings(lines, options)
    if not fits:
        _no_layout(path, lines, options, headless)
        raise DataError(f"{path}: no header line over rows of numbers found (with comma, "
                        "semicolon or tab delimiters and a decimal point or comma, as many "
                        "header names as numbers per row); expected an instrument's text export "
                        "or time_s,force_N; if it uses a decimal comma with comma delimiters, "
                        "export with semicolons or tabs")
    best = max(f[0] for f in fits)
    fits = [f for f in fits if f[0] == best]
    if len({f[1] for f in fits}) > 1:
        names = " or ".join(_NAMES[f[1]] for f in fits)
        raise DataError(f"{path}: the rows read as {names} separated; set "
                        "experiment.delimiter (comma, semicolon or tab) and experiment.decimal "
                        "(point or comma)")
    _, delimiter, decimal, head, first, units = fits[0]  # same delimiter: decimal point first
    return delimiter, decimal, head, first, units


def _readings(lines: list[str], options: ImportOptions) -> tuple[list[tuple], list[tuple]]:
    """The layouts under which the file is a header over a table of numbers: (rows, delimiter,
    decimal, header index, (first, end), units row index or None) each; and (rows, index of
    the line of text above them or -1 at the top of the file, index of their first row) of the
    tables of numbers without a header of as many names."""
    fits, headless = [], []
    for delimiter, decimal in _LAYOUTS:
        if options.delimiter not in (None, delimiter) or options.decimal not in (None, decimal):
            continue
        if _block(lines[-(MAX_FOOTER + 50):], delimiter, decimal)[2] < 2:
            continue  # the end of the file decides most layouts cheaply
        first, end, n, k = _block(lines, delimiter, decimal)
        head = _above(lines, first)
        if n >= 2 and head < 0:
            headless.append((n, -1, first))  # numbers from the top: no header at all
        if n < 2 or head < 0:
            continue
        units = None
        if _units_row(_cells(lines[head], delimiter)):
            units, head = head, _above(lines, head)
        if head >= 0 and _names_fit(_cells(lines[head], delimiter), lines[first], delimiter,
                                    k):
            fits.append((n, delimiter, decimal, head, (first, end), units))
            continue
        above = head if head >= 0 else units  # the line over the numbers (or their units)
        if len(_cells(lines[above], delimiter)) <= 1:  # text, not names of another count
            headless.append((n, above, first))
    return fits, headless


def _names_fit(names: list[str], row: str, delimiter: str, k: int) -> bool:
    """Whether a header of ``names`` heads rows of ``k`` numbers: as many names, or more names
    when the rows carry that many cells, the last ones empty (an export that writes every
    column of its header and fills only the first k: ``0.12,-0.0072,…,0,,,,,,,,``)."""
    return len(names) == k or (len(names) > k and len(_raw_cells(row, delimiter)) >= len(names))


def _no_layout(path: Path, lines: list[str], options: ImportOptions,
               headless: list[tuple[int, int, int]]) -> None:
    """Name the line when no layout fits because the last row is cut short (a truncated
    export) or a line of text splits the table (the rows below it have no header)."""
    last = max((i for i, line in enumerate(lines) if not _skip(line)), default=-1)
    fits = _readings(lines[:last], options)[0] if last > 0 else []
    if fits:
        _, delimiter, _, head, _, _ = max(fits, key=lambda f: f[0])
        k = len(_cells(lines[head], delimiter))
        m = len(_cells(lines[last], delimiter))
        if m < k:
            raise DataError(f"{path}:{last + 1}: the last row has {m} of the {k} values of the "
                            "rows above it; expected complete rows (a truncated export? remove "
                            "the line or export again)")
    if headless:
        n, head, first = max(headless)
        if head < 0:
            raise DataError(f"{path}:{first + 1}: the file starts with rows of numbers, without a "
                            "header line; expected a header line naming the columns above "
                            "them, e.g. time_s,force_N")
        raise DataError(f"{path}:{head + 1}: this line is no header of the {n} rows of numbers "
                        "below it; expected one table: a header line, an optional units row, "
                        "then the rows (text inside the table, or two exports joined?)")


def split_header(cell: str) -> tuple[str, str | None, str]:
    """(lowercase name, unit token or None, style) of a header cell: ``Force (g)`` (paren),
    ``Prüfzeit [s]`` (bracket), ``time_s`` (suffix), ``Force`` (none)."""
    text = cell.strip()
    m = re.fullmatch(r"(.*?)\s*[(\[]\s*([^()\[\]]*?)\s*[)\]]", text)
    if m and m.group(1):
        return m.group(1).strip().lower(), _unit_token(m.group(2)), \
            "paren" if text.endswith(")") else "bracket"
    m = re.fullmatch(r"([A-Za-z]+)_([A-Za-zµ]+)", text)
    if m and any(m.group(2).lower() in u for u in UNITS.values()):
        return m.group(1).lower(), m.group(2).lower(), "suffix"
    return text.lower(), None, "none"


#: a channel prefix before a column's name (``S:Load``, ``Ch:Position``: sensor and computed
#: channels of an Instron export), ignored when names are matched
_CHANNEL = re.compile(r"^[a-z]{1,3}:\s*")


def _candidates(inst: Instrument, heads: list[tuple], quantity: str) -> list[int]:
    """Columns an instrument's patterns take for a quantity (the first pattern that matches)."""
    for pattern in inst.patterns.get(quantity, ()):
        found = [j for j, (name, unit, style) in enumerate(heads)
                 if name and (re.fullmatch(pattern, name)
                              or re.fullmatch(pattern, _CHANNEL.sub("", name)))
                 and (inst.style is None or style in inst.style)
                 and unit not in _OTHER_UNITS]
        if found:
            return found
    return []


def recognise(path: Path, where: str, header: list[str], options: ImportOptions,
              wanted: tuple[str, ...]) -> tuple[str, dict[str, int]]:
    """The instrument and the column of each wanted quantity found (``experiment.columns``
    first, then the best :data:`INSTRUMENTS` entry); DataError on two candidate columns."""
    heads = [split_header(h) for h in header]
    chosen: dict[str, int] = {}
    for q, name in options.columns.items():
        if q not in wanted:
            continue
        hits = [j for j, h in enumerate(header) if h.strip() == name.strip()]
        if len(hits) != 1:
            what = "appears in more than one column" if hits else "is not in the header"
            raise DataError(f"{where}: experiment.columns.{q} {short(name, 40)!r} {what} (header: "
                            f"{column_list(header, ' | ')}); expected one exact header name")
        chosen[q] = hits[0]
    best, names = {}, []
    for inst in INSTRUMENTS:
        found = {q: _candidates(inst, heads, q) for q in wanted if q not in chosen}
        found = {q: c for q, c in found.items() if c}
        if len(found) > len(best):
            best, names = found, [inst.name]
        elif found and len(found) == len(best) and found == best:
            names.append(inst.name)
    for q, cols in best.items():
        if len(cols) > 1:
            got = " and ".join(repr(short(header[j], 40)) for j in cols)
            raise DataError(f"{where}: two candidate {q} columns, {got}; set "
                            f"experiment.columns.{q} to the header name of the one to use")
        chosen[q] = cols[0]
    instrument = " / ".join(names) if names else "columns set in experiment.columns"
    if options.columns and best:
        instrument += " (columns from experiment.columns)"
    elif options.columns:
        instrument = "columns set in experiment.columns"
    return instrument, chosen


def _unit(where: str, quantity: str, header: str, unit: str | None, row_unit: str | None,
          options: ImportOptions) -> tuple[str, float]:
    """(unit as written, SI factor) of a column: the config's, the header's or the units row's."""
    given = options.units.get(quantity)
    token = given.lower() if given is not None else (unit or row_unit)
    if token is None:
        raise DataError(f"{where}: column {short(header, 40)!r} has no unit; set "
                        f"experiment.units.{quantity} ({'|'.join(CONFIG_UNITS[quantity])})")
    token = token.replace("μ", "µ")
    if token not in UNITS[quantity]:
        raise DataError(f"{where}: column {short(header, 40)!r}: unit {short(token, 12)!r} is not "
                        f"a {quantity} unit rheosim knows; expected "
                        f"{'|'.join(CONFIG_UNITS[quantity])} (or set experiment.units."
                        f"{quantity})")
    shown = {u.lower(): u for u in CONFIG_UNITS[quantity]}.get(token, token)
    return (given if given is not None else shown), UNITS[quantity][token]


def specimen_height(lines: list[str]) -> float | None:
    """The specimen height recorded in a preamble (m; mm when no unit is written), or None."""
    for line in lines:
        key = _HEIGHT.search(line)
        if key is None:
            continue
        rest = line[key.end():]
        number = re.search(r"[+-]?\d+(?:[.,]\d+)?", rest)
        if number is None:
            continue
        unit = _HEIGHT_UNIT.search(rest)
        factor = UNITS["distance"][unit.group(1) if unit else "mm"]
        return float(number.group(0).replace(",", ".")) * factor
    return None


def read_export(path: Path, text: str, encoding: str, options: ImportOptions,
                wanted: tuple[str, ...], required: tuple[str, ...]) -> ExportTable:
    """Read an instrument export's ``wanted`` quantities (SI); ``required`` ones must be found.

    Raises
    ------
    DataError
        No table, an ambiguous layout or column, a missing column or unit, an unknown unit, a
        cell that is not a finite number (its line and column named).
    """
    lines = text.splitlines()
    delimiter, decimal, head, first, units_at = layout(path, lines, options)
    _one_table(path, lines[:head], delimiter, decimal)
    header = _cells(lines[head], delimiter)
    where = f"{path}:{head + 1}"
    instrument, cols = recognise(path, where, header, options, wanted)
    for q in required:
        if q not in cols:
            # names decoded by the fallback with letters beyond ASCII: perhaps another encoding
            garbled = (encoding in ("Windows-1252", "latin-1")
                       and any(ord(ch) > 127 for h in header for ch in h))
            hint = (f"; the header was read as {encoding}: if its names look garbled, set "
                    "experiment.encoding (e.g. shift-jis, gbk)") if garbled else ""
            raise DataError(f"{where}: no {q} column recognised (header: "
                            f"{column_list(header, ' | ')}); expected an export of "
                            f"{', '.join(i.name for i in INSTRUMENTS[1:])}, or set "
                            f"experiment.columns.{q} (and experiment.units.{q}){hint}")
    row_units = _cells(lines[units_at], delimiter) if units_at is not None else []
    values, unit_of, name_of = {}, {}, {}
    for q, j in cols.items():
        _, unit, _ = split_header(header[j])
        row_unit = _unit_token(row_units[j]) if j < len(row_units) and row_units[j] else None
        unit_of[q], factor = _unit(where, q, header[j], unit, row_unit, options)
        name_of[q] = header[j]
        values[q] = factor
    data, rows = _parse_rows(path, lines[first[0]:first[1]], first[0], delimiter, decimal, cols,
                             header)
    return ExportTable({q: data[q] * values[q] for q in cols}, rows, instrument, name_of,
                       unit_of, encoding, delimiter, decimal, specimen_height(lines[:head]))


#: rows of numbers above the table's header that make it a file of several tables
EARLIER_ROWS = 10


def _one_table(path: Path, above: list[str], delimiter: str, decimal: str) -> None:
    """DataError when the lines above the table's header hold another table of numbers (at
    least EARLIER_ROWS rows): tests exported one after another into one file, of which only the
    last would be read, silently."""
    rows = [i for i, line in enumerate(above)
            if not _skip(line) and _numbers(_cells(line, delimiter), decimal)]
    if len(rows) >= EARLIER_ROWS:
        raise DataError(f"{path}:{rows[0] + 1}-{rows[-1] + 1}: {len(rows)} rows of numbers above "
                        f"the table that starts at line {len(above) + 1}: the file holds more than "
                        "one test (exports joined?); expected one test per file: split it")


def _parse_rows(path: Path, lines: list[str], offset: int, delimiter: str, decimal: str,
                cols: dict[str, int], header: list[str]) -> tuple[dict, list[int]]:
    """The numbers of the used columns, by quantity, and the file line of each row."""
    out = {q: [] for q in cols}
    rows = []
    for i, line in enumerate(lines):
        if _skip(line):
            continue
        if line.count('"') % 2:
            raise DataError(f"{path}:{offset + i + 1}: a quote is not closed; expected complete "
                            "rows (a truncated or damaged export?)")
        cells = _cells(line, delimiter)
        for q, j in cols.items():
            cell = number_text(cells[j], decimal) if j < len(cells) else ""
            if not _NUMBER.fullmatch(cell):
                what = "value missing" if not cell else "expected a number"
                raise DataError(f"{path}:{offset + i + 1}: column {short(header[j], 40)!r}: "
                                f"{what}")
            out[q].append(float(cell))
        rows.append(offset + i + 1)
    return {q: np.asarray(v, dtype=float) for q, v in out.items()}, rows
