"""Frozen dataclass configurations as text: field docs, TOML, and dotted `PATH=VALUE` edits.

TOML has no null. An absent optional part (a sub-configuration that is None, such as the memory
reservoir) is written `"none"`; an optional number that is chosen per world until the
configuration is resolved is written `"auto"`. Both read back as None.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import math
import numbers
import textwrap
import tomllib
import types
import typing
from collections.abc import Mapping
from typing import Any

from rcnav.errors import ConfigError

#: how None is written for an optional sub-configuration and for an optional value
ABSENT, AUTO = "none", "auto"


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstring of each field of dataclass `cls` (the string below the field)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _optional(tp: Any) -> tuple[Any, bool]:
    """(the type inside `X | None`, whether None is allowed)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = args[0] if len(args) == 1 else typing.Union[tuple(args)]  # noqa: UP007
        return inner, len(args) < len(typing.get_args(tp))
    return tp, False


def _dataclass_in(tp: Any) -> type | None:
    inner, _ = _optional(tp)
    return inner if dataclasses.is_dataclass(inner) else None


def _coerce(tp: Any, value: Any, where: str, current: Any = None) -> Any:
    """`value` (from TOML, JSON or a command-line string) as a value of type `tp`."""
    inner, none_ok = _optional(tp)
    if none_ok and isinstance(value, str) and value.strip().lower() in (ABSENT, AUTO, "null"):
        return None
    sub = _dataclass_in(tp)
    if sub is not None:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table of {sub.__name__} fields, got {value!r}")
        base = current if current is not None else sub()
        return from_mapping(base, value, where)
    if typing.get_origin(inner) is tuple:
        if isinstance(value, str):
            value = [v for v in value.strip("[]()").split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        kinds = typing.get_args(inner)
        if len(kinds) == 2 and kinds[1] is Ellipsis:
            kinds = (kinds[0],) * len(value)
        if len(kinds) != len(value):
            raise ConfigError(f"{where}: expected {len(kinds)} values, got {len(value)}")
        return tuple(_coerce(k, v, where) for k, v in zip(kinds, value, strict=True))
    return _scalar(inner, value, where)


def _scalar(tp: Any, value: Any, where: str) -> Any:
    text = value.strip() if isinstance(value, str) else None
    if tp is bool:
        if isinstance(value, bool):
            return value
        if text is not None and text.lower() in ("true", "false"):
            return text.lower() == "true"
        raise ConfigError(f"{where}: expected true or false, got {_short(value)}")
    if tp in (int, float):
        kind = "an integer" if tp is int else "a number"
        number = (int,) if tp is int else (int, float)
        if isinstance(value, number) and not isinstance(value, bool):
            return tp(value)
        try:
            if text is None:
                raise ValueError
            return tp(text.replace("_", ""))
        except ValueError:
            raise ConfigError(f"{where}: expected {kind}, got {_short(value)}") from None
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {_short(value)}")
    raise ConfigError(f"{where}: cannot set a value of type {tp!r}")


def from_mapping(base: Any, values: Mapping[str, Any], source: str) -> Any:
    """Dataclass `base` with the fields named in `values` (nested tables for sub-configurations)
    replaced; an unknown field or a bad value raises ConfigError naming `source` and the field."""
    hints, names = _hints(type(base)), {f.name for f in dataclasses.fields(base)}
    changes = {}
    for key, value in values.items():
        where = f"{source}.{key}" if source else key
        if key not in names:
            known = ", ".join(sorted(names))
            raise ConfigError(f"{where}: unknown field (fields of {type(base).__name__}: {known})")
        current = getattr(base, key)
        if current is None and isinstance(value, Mapping):
            make = next(f for f in dataclasses.fields(base) if f.name == key).default_factory
            current = None if make is dataclasses.MISSING else make()
        changes[key] = _coerce(hints[key], value, where, current)
    try:
        return dataclasses.replace(base, **changes)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}" if source else str(e)) from None
    except TypeError as e:
        raise ConfigError(f"{source}: {e}") from None


def set_path(cfg: Any, path: str, value: Any, source: str = "--set") -> Any:
    """`cfg` with the field at dotted `path` set to `value` (a string is parsed by the field's
    type); a path through an absent sub-configuration starts from that part's defaults."""
    nested: Any = value
    for key in reversed(path.split(".")):
        nested = {key: nested}
    try:
        return from_mapping(cfg, nested, "")
    except ConfigError as e:
        raise ConfigError(f"{source} {e}") from None


def parse_assignment(text: str) -> tuple[str, str]:
    """`PATH=VALUE` -> (PATH, VALUE)."""
    path, sep, value = text.partition("=")
    if not sep or not path.strip():
        raise ConfigError(f"--set {text!r}: expected PATH=VALUE (a dotted field path)")
    return path.strip(), value.strip()


def load_toml(base: Any, path: str) -> Any:
    """`base` with the fields a TOML file sets."""
    try:
        with open(path, "rb") as f:
            values = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror or e})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    return from_mapping(base, values, path)


def to_toml(cfg: Any, docs: bool = True) -> str:
    """`cfg` as TOML text, each field preceded by its docstring as a comment (`docs`)."""
    lines: list[str] = []
    _table(cfg, [], lines, docs)
    return "\n".join(lines).strip() + "\n"


def _table(cfg: Any, path: list[str], lines: list[str], docs: bool) -> None:
    notes = dict(field_docs(type(cfg))) if docs else {}
    for key, bounds in getattr(type(cfg), "RANGES", {}).items():
        if key in notes:
            notes[key] += f" Range {range_text(bounds)}."
    if path:
        lines += ["", f"[{'.'.join(path)}]"]
    subs = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            subs.append(f.name)
            continue
        if docs and f.name in notes:
            lines.append(f"# {notes[f.name]}")
        if v is None:
            v = ABSENT if _dataclass_in(_hints(type(cfg))[f.name]) else AUTO
        lines.append(f"{f.name} = {_toml_value(v)}")
    for name in subs:
        if docs and name in notes:
            lines += ["", f"# {notes[name]}"]
        _table(getattr(cfg, name), [*path, name], lines, docs)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {v!r} as TOML")


#: a field's allowed values: (lowest, highest, whether the lowest itself is allowed)
Range = tuple[float, float] | tuple[float, float, bool]


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"


def check_ranges(cfg: Any, ranges: Mapping[str, Range]) -> None:
    """Refuse, naming the field, a numeric field of `cfg` outside its range (None is allowed
    where the field is optional)."""
    name = type(cfg).__name__
    hints = _hints(type(cfg))
    for field_name, bounds in ranges.items():
        v = getattr(cfg, field_name)
        if v is None:
            continue
        lo, hi, closed = (*bounds, True) if len(bounds) == 2 else bounds
        want_int = _optional(hints[field_name])[0] is int
        ok_type = isinstance(v, numbers.Integral if want_int else numbers.Real)
        if isinstance(v, bool) or not ok_type:
            kind = "an integer" if want_int else "a number"
            raise ConfigError(f"{name}.{field_name}: must be {kind}, got {_short(v)}")
        inside = (lo <= v if closed else lo < v) and v <= hi
        if not inside or (isinstance(v, float) and not math.isfinite(v)):
            raise ConfigError(
                f"{name}.{field_name}: must be in {range_text(bounds)}, got {_short(v)}"
            )


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


def range_text(bounds: Range) -> str:
    """A range as the docs show it: [lo, hi] or (lo, hi]."""
    lo, hi, closed = (*bounds, True) if len(bounds) == 2 else bounds
    return f"{'[' if closed else '('}{_num(lo)}, {_num(hi)}]"


def ranged_fields(cls: type, prefix: str = "") -> list[tuple[str, Range]]:
    """(dotted path, range) of every ranged field of configuration class `cls` and its parts."""
    out = [(prefix + name, bounds) for name, bounds in getattr(cls, "RANGES", {}).items()]
    for f in dataclasses.fields(cls):
        inner = _dataclass_in(_hints(cls)[f.name])
        if inner is not None:
            out += ranged_fields(inner, f"{prefix}{f.name}.")
    return out
