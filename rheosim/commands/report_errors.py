"""``rheosim report``: a fit file whose content is malformed (hand-edited, truncated, of another
tool) named in one line, never an internal error.

A fit file's ``fit:`` block is free-form YAML; the report reads many of its keys. When reading
them fails (a key missing, a list where a number belongs, text for a number), each fit file is
rendered alone to find the one at fault, and the error names it and the key.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rheosim.errors import ConfigError
from rheosim.io.textfiles import short

#: what reading a malformed fit block raises (never a RheosimError: those pass unchanged)
MALFORMED = (KeyError, TypeError, ValueError, AttributeError, IndexError, ZeroDivisionError)


def _what(exc: BaseException) -> str:
    if isinstance(exc, KeyError) and exc.args:
        return f"fit key {short(exc.args[0], 40)} missing or misplaced"
    return f"a value of the wrong type or form ({type(exc).__name__}: {short(str(exc), 80)})"


def _render_one(entry: tuple) -> None:
    """The report's sections of one fit file alone (raises what a malformed one raises)."""
    from rheosim.commands import report as r
    from rheosim.commands.report_schedule import is_schedule_fit, schedule_fit_section

    path, fit, _ = entry
    if is_schedule_fit(fit):
        schedule_fit_section([entry], r.sci)
    elif fit["kind"] == "shape":
        r._shape_statistics(path, fit)
    else:
        if fit["mode"] == "dual":
            r.table_two(path, fit)
        else:
            r.table_one([entry])
        r._force_statistics(path, fit)
        r._selfcheck_table([entry])
    r.fit_warnings([entry])


def malformed_fit_error(exc: BaseException, loaded: Sequence[tuple]) -> ConfigError:
    """A one-line ConfigError naming the fit file (and key) whose content broke the report."""
    for entry in loaded:
        try:
            _render_one(entry)
        except MALFORMED as one:
            return ConfigError(f"{entry[0]}: {_what(one)}; expected a fit file written by "
                               "rheosim fit-shape or fit-force (was it edited by hand?)")
    names = ", ".join(str(Path(p)) for p, _, _ in loaded) or "the fit files"
    return ConfigError(f"{names}: {_what(exc)}; expected fit files written by rheosim "
                       "fit-shape or fit-force (edited by hand?)")


def load_fits_named(load, fits: Sequence) -> list[tuple]:
    """``load(fits)`` (the report's fit-file reader), a malformed file named in one line."""
    try:
        return load(fits)
    except MALFORMED as exc:
        for p in fits:
            try:
                load([p])
            except MALFORMED as one:
                raise ConfigError(f"{p}: {_what(one)}; expected a fit file written by rheosim "
                                  "fit-shape or fit-force (was it edited by hand?)") from None
        raise malformed_fit_error(exc, []) from None
