"""YAML with line marks, and one-line messages for pydantic validation errors.

PyYAML's node API gives the start line of every node; :func:`read_yaml` returns, beside the data,
the line of every YAML path (tuples such as ``('material', 'branches', 1, 'E')``, the form of
pydantic's error locations). :func:`validate_data` turns the first validation error into
``file:line: dotted.path: what was expected, what came`` (:class:`rheosim.errors.ConfigError`).
"""

from __future__ import annotations

import difflib
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from rheosim.errors import ConfigError
from rheosim.io.textfiles import read_text, short

Loc = tuple[str | int, ...]


def format_loc(loc: Loc) -> str:
    """('material', 'branches', 1, 'E') -> 'material.branches[1].E'."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def place(source: Path, marks: dict[Loc, int], loc: Loc) -> str:
    """``file:line: dotted.path`` (``--set KEY (over file): path`` for command-line overrides)."""
    line = line_of(marks, loc)
    if isinstance(line, str) and line.startswith("--set"):
        head = f"{line} (over {source})"
    else:
        head = f"{source}:{line}"
    return f"{head}: {format_loc(loc) or '(top level)'}"


def line_of(marks: dict[Loc, int], loc: Loc) -> int | str:
    """Line of ``loc``, or of its nearest existing ancestor (the parent of a missing key)."""
    for k in range(len(loc), -1, -1):
        if tuple(loc[:k]) in marks:
            return marks[tuple(loc[:k])]
    return "?"


MAX_YAML_BYTES = 4 * 2**20  # a config or fit file is a few kB
MAX_YAML_NODES = 100_000  # after alias expansion; a config has ~100
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
OCTAL = re.compile(r"^[-+]?0[0-7_]+$")  # YAML 1.1 reads 012 as 10
SEXAGESIMAL = re.compile(r"^[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?$")  # 1:30 is 90


#: digits a number may have (a float carries 17; Python refuses to read integers of more than
#: 4,300 digits, which was an internal error)
MAX_NUMBER_CHARS = 100


def number_trap(value: str) -> str | None:
    """Why a plain YAML scalar would not read as the decimal number it looks like (or None)."""
    if len(value) > MAX_NUMBER_CHARS and re.fullmatch(r"[-+]?[0-9_.eE+-]+", value):
        return (f"a number of {len(value)} characters; expected a number such as 0.05 or "
                "4.0e4 (at most 100 characters)")
    if OCTAL.match(value):
        return (f"{value} is read by YAML as the octal number {yaml.safe_load(value)}; expected a "
                f"decimal number without leading zeros ({value.lstrip('+-0_') or '0'})")
    if SEXAGESIMAL.match(value):
        return (f"{value} is read by YAML as the base-60 number {yaml.safe_load(value)}; expected "
                "a plain number (quote it if it is text)")
    return None


def _expanded_size(node: yaml.Node, path: Path) -> None:
    """Refuse YAML whose aliases expand to more than MAX_YAML_NODES nodes ("billion laughs").

    Linear in the node graph (sizes memoized per node), not in its expansion.
    """
    sizes: dict[int, int] = {}

    def size(n: yaml.Node) -> int:
        key = id(n)
        if key not in sizes:
            sizes[key] = 0  # a recursive alias counts once
            if isinstance(n, yaml.MappingNode):
                total = 1 + sum(size(k) + size(v) for k, v in n.value)
            elif isinstance(n, yaml.SequenceNode):
                total = 1 + sum(size(v) for v in n.value)
            else:
                total = 1
            sizes[key] = min(total, MAX_YAML_NODES + 1)
        return sizes[key]

    if size(node) > MAX_YAML_NODES:
        raise ConfigError(f"{path}:{node.start_mark.line + 1}: YAML aliases expand to more than "
                          f"{MAX_YAML_NODES} values (an alias bomb?); expected a plain config")


def _collect_marks(node: yaml.Node, loc: Loc, out: dict[Loc, int], path: Path) -> None:
    out[loc] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                line = key.start_mark.line + 1
                if key.value in seen:
                    raise ConfigError(f"{path}:{line}: {format_loc((*loc, key.value))}: key "
                                      f"repeated (first on line {seen[key.value]}); expected "
                                      "each key once")
                seen[key.value] = line
            _collect_marks(value, (*loc, key.value), out, path)
            out[(*loc, key.value)] = key.start_mark.line + 1  # a key's own line reads best
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _collect_marks(item, (*loc, i), out, path)
    elif node.tag in (_INT, _FLOAT) and node.style is None:
        why = number_trap(node.value)
        if why:
            raise ConfigError(f"{path}:{node.start_mark.line + 1}: {format_loc(loc)}: {why}")


def read_yaml(path: Path, what: str = "config") -> tuple[Any, dict[Loc, int], str]:
    """Parse a YAML file, returning (data, line of every YAML path, text).

    Raises
    ------
    ConfigError
        The file is missing, unreadable, not UTF-8, too large, not valid YAML (message with the
        line), an alias bomb, or has a repeated key or an octal-looking number.
    """
    path = Path(path)
    text = read_text(path, ConfigError, what, MAX_YAML_BYTES)
    try:
        loader = yaml.SafeLoader(text)
    except yaml.YAMLError as exc:  # the reader's check of unprintable characters
        raise ConfigError(f"{path}: not YAML text ({short(exc, 120)})") from None
    try:
        node = loader.get_single_node()
        marks: dict[Loc, int] = {}
        if node is not None:  # before constructing: merge keys (<<) rewrite the nodes
            _expanded_size(node, path)
            _collect_marks(node, (), marks, path)
        data = loader.construct_document(node) if node is not None else None
    except ValueError as exc:  # a value YAML parses but Python cannot hold (e.g. a huge int)
        raise ConfigError(f"{path}: a value cannot be read ({short(str(exc), 80)}); expected "
                          "plain numbers and text") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        line = mark.line + 1 if mark is not None else "?"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}:{line}: malformed YAML: {short(problem, 120)}") from None
    except RecursionError:
        raise ConfigError(f"{path}: YAML nested too deeply; expected a config of a few "
                          "levels") from None
    finally:
        loader.dispose()
    return data, marks, text


_INDEXED = re.compile(r"^([^\[\]]*)((?:\[\d+\])+)$")


def override_key(key: str) -> tuple[Any, ...] | None:
    """The YAML path of a ``--set`` key: dotted names, a list item by its index as a dotted
    integer or in brackets (``material.branches.0.E`` = ``material.branches[0].E``); None when
    a part is empty or a bracket is malformed."""
    parts: list[Any] = []
    for part in key.strip().split("."):
        m = _INDEXED.match(part)
        if m:
            if m.group(1):
                parts.append(m.group(1))
            parts += [int(i) for i in re.findall(r"\d+", m.group(2))]
        elif not part or "[" in part or "]" in part:
            return None
        else:
            parts.append(int(part) if part.isdigit() else part)
    return tuple(parts) if parts else None


def apply_overrides(data: dict, overrides: typing.Sequence[str]) -> dict:
    """Apply ``dotted.key=value`` overrides (the value parsed as YAML) to a config mapping.

    Used by ``--set solver.dt=0.05`` on the command line, e.g. for quick smoke runs; a list
    item by its index: ``--set material.branches.1.E=4e4`` or ``protocol.steps[0].speed=2e-3``.
    """
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = override_key(key)
        if not sep or parts is None:
            raise ConfigError(f"--set {short(item)}: expected KEY=VALUE, e.g. solver.dt=0.05 "
                              "(a list item by index: material.branches.0.E=4e4)")
        if not raw.strip():  # 'solver.dt=' is a value forgotten, not a request to unset it
            raise ConfigError(f"--set {short(key, 40)}: no value after '='; expected KEY=VALUE, "
                              f"e.g. {short(key.strip(), 40)}=0.05 (or {short(key.strip(), 40)}"
                              "=null to unset it)")
        why = number_trap(raw.strip())
        if why:
            raise ConfigError(f"--set {short(key, 40)}: {why}")
        node: Any = data
        for depth, part in enumerate(parts[:-1]):
            node = _child(node, part, parts[:depth], key, create=True)
        _child(node, parts[-1], parts[:-1], key, create=False)  # checks the place
        if isinstance(node, list):
            node[parts[-1]] = _override_value(key, raw)
        else:
            node[str(parts[-1])] = _override_value(key, raw)
    return data


def _child(node: Any, part: Any, where: tuple, key: str, create: bool) -> Any:
    """``node[part]`` of a ``--set`` path (a section made when ``create`` and missing); a
    ConfigError naming the path when ``node`` is not a section or a list index is out of
    range (an override replaces an item, it does not append one)."""
    if isinstance(node, list):
        if not isinstance(part, int) or part >= len(node):
            raise ConfigError(f"--set {short(key, 40)}: '{short(format_loc(where), 40)}' is a "
                              f"list of {len(node)} item(s); expected an index 0 to "
                              f"{len(node) - 1}, got '{part}'")
        return node[part]
    if not isinstance(node, dict):
        raise ConfigError(f"--set {short(key, 40)}: '{short(format_loc(where), 30)}' is not a "
                          "section")
    return node.setdefault(str(part), {}) if create else node.get(str(part))


def _override_value(key: str, raw: str) -> Any:
    """The YAML value of a ``--set`` (aliases bounded as in a file: an alias bomb is refused
    before it is expanded)."""
    loader = yaml.SafeLoader(raw)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            _expanded_size(node, Path(f"--set {short(key, 40)}"))
        except ConfigError:
            raise ConfigError(f"--set {short(key, 40)}: the value's YAML aliases expand to more "
                              f"than {MAX_YAML_NODES} values (an alias bomb?); expected a plain "
                              "value") from None
        return loader.construct_document(node)
    except ValueError as exc:  # e.g. an integer of more than 4,300 digits in a flow list
        raise ConfigError(f"--set {short(key, 40)}: the value cannot be read "
                          f"({short(str(exc), 60)}); expected plain numbers and text") from None
    except yaml.YAMLError:
        raise ConfigError(f"--set {short(key, 40)}: the value is not valid YAML "
                          f"({short(raw, 40)})") from None
    except RecursionError:
        raise ConfigError(f"--set {short(key, 40)}: the value is nested too deeply") from None
    finally:
        loader.dispose()


# ----------------------------------------------------------------------- error messages
def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The BaseModel classes inside an annotation (unwrapping Optional, list, Union)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType, list, tuple):
        return [m for a in typing.get_args(annotation) for m in _models_in(a)]
    return []


def _field_at(root: type[BaseModel], loc: Loc) -> tuple[list[type[BaseModel]], Any]:
    """The models that own ``loc[-1]`` and the FieldInfo of ``loc[-1]`` (None if unknown)."""
    owners: list[type[BaseModel]] = [root]
    info = None
    names = [p for p in loc if isinstance(p, str)]
    for k, name in enumerate(names):
        infos = [m.model_fields[name] for m in owners if name in m.model_fields]
        if not infos:
            return (owners, None) if k == len(names) - 1 else ([], None)
        info = infos[0]
        if k == len(names) - 1:
            break
        owners = _models_in(info.annotation)
    if loc and isinstance(loc[-1], int):
        return owners, None
    return owners, info


_EXPECT = {
    "greater_than": "a number > {gt}",
    "greater_than_equal": "a number >= {ge}",
    "less_than": "a number < {lt}",
    "less_than_equal": "a number <= {le}",
    "float_parsing": "a number",
    "float_type": "a number",
    "finite_number": "a finite number",
    "int_parsing": "an integer",
    "int_type": "an integer",
    "int_from_float": "an integer",
    "bool_parsing": "true or false",
    "bool_type": "true or false",
    "string_type": "a string",
    "literal_error": "one of {expected}",
    "model_type": "a mapping of keys",
    "model_attributes_type": "a mapping of keys",
    "dict_type": "a mapping of keys",
    "list_type": "a list",
    "too_short": "at least {min_length} item(s)",
    "too_long": "at most {max_length} item(s)",
    "tuple_type": "a list [low, high]",
    "path_type": "a file path",
}


def error_line(err: dict, root: type[BaseModel], marks: dict[Loc, int], source: Path) -> str:
    """One line for one pydantic error: file, line, YAML path, what was expected, what came."""
    loc: Loc = tuple(err["loc"])
    where = place(source, marks, loc)
    kind = err["type"]
    owners, info = _field_at(root, loc)
    doc = f" ({info.description})" if info is not None and info.description else ""
    if kind == "extra_forbidden" and loc:
        allowed = sorted({k for m in owners for k in m.model_fields})
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return f"{where}: unknown key, expected one of: {', '.join(allowed)}{hint}"
    if kind == "missing" and len(loc) == 1:  # a whole section: no line to point at
        return f"{source}: {loc[0]}: missing required section"
    if kind == "missing":
        return f"{where}: missing required field{doc}"
    if kind in ("value_error", "assertion_error"):
        return f"{where}: {str(err['msg']).removeprefix('Value error, ')}"
    template = _EXPECT.get(kind)
    expected = template.format(**(err.get("ctx") or {})) if template else str(err["msg"]).lower()
    return f"{where}: expected {expected}{doc}, got {_shown(err.get('input'))}"


def _shown(value: Any) -> str:
    """A value for a message, its text bounded before it is built (a long list, a long text)."""
    return short(repr(value[:200])) if isinstance(value, str) else short(value)


def validate_data(model: type[BaseModel], data: Any, marks: dict[Loc, int], source: Path):
    """Validate ``data`` against ``model``; raise a one-line ConfigError on the first error."""
    if not isinstance(data, dict):
        kind = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ConfigError(f"{source}:1: expected a mapping of sections, got {kind}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # a misspelt key also shows up as a missing field; the unknown key is the better message
        err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        raise ConfigError(error_line(err, model, marks, source)) from None
