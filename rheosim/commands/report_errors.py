"""``rheosim report``: a fit file whose content is malformed (hand-edited, truncated, of another
tool) named in one line, never an internal error.

A fit file's ``fit:`` block is free-form YAML; the report reads its estimates and statistics
typed (:mod:`rheosim.io.fitfiles`) and many keys of its detailed sections from the block. When
reading them fails (a key missing, a list where a number belongs, text for a number), each fit
file is rendered alone to find the one at fault, and the error names it and the key.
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


#: leaves of a fit block tried when looking for the one at fault (bounded work)
MAX_TRIALS = 400


def _nodes(node, loc: tuple = ()):
    """(location, value) of every value in a fit block, depth first (provenance skipped)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k != "provenance":
                yield (*loc, k), v
                yield from _nodes(v, (*loc, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield (*loc, i), v
            yield from _nodes(v, (*loc, i))


def _replaced(node, loc: tuple, value):
    """A copy of ``node`` with the value at ``loc`` replaced (containers along it copied)."""
    if not loc:
        return value
    head = loc[0]
    out = dict(node) if isinstance(node, dict) else list(node)
    out[head] = _replaced(node[head], loc[1:], value)
    return out


def _culprit(entry: tuple, render) -> str | None:
    """The key whose value breaks the report: a text where a number (or an interval) belongs,
    tried as 1.0 (or [1, 1]), or a list where one value belongs, tried as its first item."""
    from rheosim.io.fitfiles import parse_fit

    path, fit, _ = entry
    tried = 0
    for loc, value in _nodes(fit):
        if isinstance(value, str):
            trials = (1.0, [1.0, 1.0])
        elif isinstance(value, list) and value and not isinstance(value[0], list | dict):
            trials = (value[0],)
        else:
            continue
        for trial in trials:
            tried += 1
            if tried > MAX_TRIALS:
                return None
            try:
                edited = _replaced(fit, loc, trial)
                render((path, edited, parse_fit(path, edited)))
            except Exception:  # noqa: BLE001 -- still broken (or broken otherwise): not this one
                continue
            return "fit." + ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in loc)
    return None


def check_fits_render(loaded: Sequence[tuple], render) -> None:
    """Render every fit file's sections alone before any work (``render(entry)``: the report's
    sections of one fit file, raising what a malformed one raises); a malformed one named."""
    for entry in loaded:
        try:
            render(entry)
        except MALFORMED as exc:
            raise malformed_fit_error(exc, [entry], render) from None


def malformed_fit_error(exc: BaseException, loaded: Sequence[tuple], render,
                        results: Path | str | None = None) -> ConfigError:
    """A one-line ConfigError naming the fit file (and key) whose content broke the report;
    when no fit file alone breaks it, the results file is named too (alone without fits)."""
    for entry in loaded:
        try:
            render(entry)
        except MALFORMED as one:
            key = _culprit(entry, render)
            what = f"{key}: a value of the wrong type or form" if key else _what(one)
            return ConfigError(f"{entry[0]}: {what}; expected a fit file written by "
                               "rheosim fit-shape or fit-force (was it edited by hand?)")
    names = ", ".join(str(Path(p)) for p, _, _ in loaded) or "the fit files"
    if results is not None:
        what = _what(exc).replace("fit key", "key")
        if not loaded:
            return ConfigError(f"{results}: {what}; expected a results file written by rheosim "
                               "simulate (edited by hand?)")
        return ConfigError(f"{results} or {names}: {what}; expected files written by rheosim "
                           "simulate, fit-shape or fit-force (edited by hand?)")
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
        raise malformed_fit_error(exc, [], lambda entry: None) from None  # no entry to try
