"""TOML files checked against one declaration of their keys: pydantic models built from :class:`Key` tables.

A file's format is declared once, as nested tables of :class:`Key` entries (type, meaning, SI unit,
default); :func:`model` turns a declaration into a pydantic model, which checks a file
(:func:`validate`: unknown keys rejected with a "did you mean" hint, types strict, numbers finite),
gives its JSON Schema (``pendulab schema``, for editors that read JSON Schema for TOML) and its
reference page (:func:`markdown`). pydantic loads only when a file is checked.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pendulab.errors import ConfigError, unknown_key_error

UNBOUNDED = {"actuator.u_min", "actuator.u_max"}  # the only entries where ±inf means something (no limit)
NUMBER = float  # a number: an int or a float (never a bool)


@dataclass(frozen=True)
class Rule:
    """What a number of the right type must also be: ``ok(value)``, said as ``text`` ("must be TEXT")."""

    ok: Callable[[float], bool]
    text: str


POSITIVE = Rule(lambda v: v > 0, "> 0")
NONNEGATIVE = Rule(lambda v: v >= 0, ">= 0")
SAMPLES = Rule(lambda v: v >= 0, "a whole number of samples >= 0")
FRACTION = Rule(lambda v: 0 < v <= 1, "in (0, 1]")
SEED = Rule(lambda v: v >= 0, "a whole number >= 0 (a random seed)")
SPREAD = Rule(lambda v: 0 <= v < 1, "in [0, 1) (a fraction of each value)")


def one_of(*choices: str) -> Rule:
    """The rule of a string entry that takes one of ``choices``."""
    return Rule(lambda v: v in choices, f"one of {', '.join(map(repr, choices))}")


@dataclass(frozen=True)
class Key:
    """One entry of a file: its type (``float`` for any number, ``int``, ``str``, ``bool``, ``list``, ``dict``,
    a tuple of them, a nested declaration, or a list of one), meaning, SI unit, the value used without it
    (``None``: required, or computed as the meaning says) and, for a number, the :class:`Rule` it obeys."""

    type: object
    description: str
    unit: str = ""
    default: object = None
    rule: Rule | None = None


@dataclass(frozen=True)
class Mapping:
    """A table of entries the user names (parameters by name, equilibria by name), each one ``entry`` (a
    declaration or a type)."""

    entry: object


_MODELS: dict = {}  # id(declaration) -> (declaration, model): each declaration becomes a model once


def model(declaration: dict, name: str, doc: str = ""):
    """The pydantic model of a declaration ``{key: Key}`` (strict types, unknown keys forbidden)."""
    cached = _MODELS.get((id(declaration), name))
    if cached is not None and cached[0] is declaration:
        return cached[1]
    from pydantic import ConfigDict, Field, create_model  # deferred: only a file being checked needs pydantic

    fields = {}
    for key, k in declaration.items():
        extra = {"unit": k.unit} if k.unit else {}
        fields[key] = (_annotation(k.type, f"{name}_{key}"),
                       Field(k.default, description=k.description, json_schema_extra=extra or None))
    m = create_model(name, __config__=ConfigDict(extra="forbid", strict=True), __doc__=doc or None, **fields)
    m.__declaration__ = declaration
    _MODELS[(id(declaration), name)] = (declaration, m)
    return m


def _annotation(t, name: str):
    if isinstance(t, Mapping):
        return dict[str, _annotation(t.entry, name)]
    if isinstance(t, dict):
        return model(t, name)
    if isinstance(t, list):
        return list[_annotation(t[0], name)]
    if isinstance(t, tuple):
        out = _annotation(t[0], name)
        for u in t[1:]:
            out = out | _annotation(u, name)
        return out
    return t


def validate(data: dict, declaration, where: str = "config") -> dict:
    """Check ``data`` against a declaration (or its model); returns ``data`` itself, unchanged.

    The first problem is one :class:`ConfigError` naming the entry, the value and the rule: an unknown key
    (with the keys allowed there), a wrong type, a number that is not finite (NaN nowhere; ±inf only in
    :data:`UNBOUNDED` entries)."""
    from pydantic import ValidationError  # deferred: only a file being checked needs pydantic

    m = model(declaration, "File") if isinstance(declaration, dict) else declaration
    try:
        m.model_validate(data)
    except ValidationError as e:
        errors = sorted(e.errors(), key=lambda err: err["type"] != "extra_forbidden")
        raise _error(errors[0], data, m, where) from None
    _check_all_finite(data, where)
    _check_rules(data, getattr(m, "__declaration__", {}), where, [])
    return data


def _check_rules(data, decl: dict, where: str, path: list[str]) -> None:
    """Every number whose :class:`Key` has a rule obeys it (a type-checked ``data``, its declaration ``decl``)."""
    for key, value in data.items() if isinstance(data, dict) else ():
        k = decl.get(key)
        if not isinstance(k, Key):
            continue
        if k.rule is not None and isinstance(value, (int, float, str)) and not k.rule.ok(value):
            raise ConfigError(f"{_label(where, [*path, key])} = {value!r}: must be {k.rule.text}")
        inner = _inner(k.type)
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, dict) and inner:
                _check_rules(item, inner, where, [*path, key])


def _error(err: dict, data, m, where: str) -> ConfigError:
    """A pydantic error as pendulab's one line: the path as the file spells it, the value, the rule."""
    path, value, decl, declared = [], data, getattr(m, "__declaration__", {}), None
    loc = err["loc"]
    for i, part in enumerate(loc):
        if isinstance(part, int) and isinstance(value, list) and path and part < len(value):
            path[-1] += f"[{part}]"
            value = value[part]
            continue
        if err["type"] == "extra_forbidden" and i == len(loc) - 1:
            return unknown_key_error(ConfigError, _label(where, path) or "config", str(part), list(decl))
        if not isinstance(value, dict) or part not in decl:
            break
        path.append(part)
        value = value.get(part)
        declared = decl[part].type
        decl = _inner(declared)
    rule = f"a table [{'.'.join(path)}]" if err["type"] in ("model_type", "dict_type") and not isinstance(value, dict) \
        else _type_names(declared)
    return ConfigError(f"{_label(where, path)} = {value!r}: must be {rule}")


def _label(where: str, path: list[str]) -> str:
    """``simulation.duration`` in an experiment file (``where = "config"``), ``FILE: parameters.m2`` elsewhere."""
    dotted = ".".join(path)
    if where == "config":
        return dotted
    return f"{where}: {dotted}" if dotted else where


def _inner(t) -> dict:
    """The declaration one level into a table of type ``t`` (a user-named table: every key its entry)."""
    t = t[0] if isinstance(t, list) else t
    if isinstance(t, Mapping):
        return _AnyKey(t.entry)
    return t if isinstance(t, dict) else {}


class _AnyKey(dict):
    """The keys of a :class:`Mapping`: any name, each declared by the mapping's entry."""

    def __init__(self, entry):
        super().__init__()
        self.entry = entry

    def __contains__(self, key) -> bool:
        return True

    def __getitem__(self, key) -> Key:
        return Key(self.entry, "")


def _type_names(t) -> str:
    names = {float: "int or float", int: "int", str: "str", bool: "bool", list: "list", dict: "dict"}
    if isinstance(t, tuple):
        return " or ".join(_type_names(u) for u in t)
    if isinstance(t, (dict, Mapping)):
        return "a table"
    if isinstance(t, list):
        return f"a list of {_type_names(t[0])}"
    return names.get(t, getattr(t, "__name__", str(t)))


def _check_all_finite(value, where: str, path: tuple = ()) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _check_all_finite(v, where, (*path, k))
    elif isinstance(value, list) and any(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            _check_all_finite(v, where, (*path[:-1], f"{path[-1]}[{i}]") if path else (f"[{i}]",))
    else:
        dotted = ".".join(path)
        check_finite(value, _label(where, list(path)), allow_inf=where == "config" and dotted in UNBOUNDED)


def json_schema(declaration, title: str, doc: str = "") -> dict:
    """The JSON Schema (draft 2020-12) of a declared file format, for editors that check TOML against one."""
    schema = model(declaration, title, doc).model_json_schema()

    def tidy(node, names: bool = False):  # pydantic's "default": null and per-key titles say nothing to an editor
        if isinstance(node, dict):
            if not names:  # a map of property names (or of $defs) holds keys, not keywords
                if "default" in node and node["default"] is None:
                    del node["default"]
                if "properties" not in node:
                    node.pop("title", None)
            for k, v in node.items():
                tidy(v, names=not names and k in ("properties", "$defs"))
        elif isinstance(node, list):
            for v in node:
                tidy(v)

    tidy(schema)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


def markdown(declaration: dict, heading: str = "### ") -> str:
    """Reference tables of a declaration: the top-level keys, then one section per table of the file,
    every key with its type, unit, default and meaning."""
    out = []

    def table(decl: dict, prefix: str):
        rows = [f"| `{k}` | {_type_names(v.type)} | {v.unit} | {'' if v.default is None else '`' + _toml(v.default) + '`'} "
                f"| {v.description} |" for k, v in decl.items() if not _is_table(v.type)]
        if rows:
            out.append("| key | type | unit | default | meaning |\n|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
        for k, v in decl.items():
            if not _is_table(v.type):
                continue
            many = isinstance(v.type, list)
            inner = v.type[0] if many else v.type
            named = isinstance(inner, Mapping)
            label = f"{prefix}{k}" + (".NAME" if named and isinstance(inner.entry, dict) else "")
            out.append(f"{heading}`{'[[' + label + ']]' if many else '[' + label + ']'}`\n\n{v.description}\n")
            if named:
                if isinstance(inner.entry, dict):
                    table(inner.entry, f"{label}.")
            else:
                table(inner, f"{label}.")

    table(declaration, "")
    return "\n".join(out)


def _is_table(t) -> bool:
    t = t[0] if isinstance(t, list) and t else t
    return isinstance(t, (dict, Mapping))


def _toml(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def check_finite(value, path: str, allow_inf: bool = False) -> None:
    """Raise unless every number in ``value`` (a number or nested lists of them) is finite."""
    if isinstance(value, float) and (value != value or (not allow_inf and value in (math.inf, -math.inf))):
        raise ConfigError(f"{path} = {value!r}: must be a finite number")
    if isinstance(value, list):
        for v in value:
            check_finite(v, path, allow_inf)


def as_numbers(value, field: str):
    """``value`` (a number or nested lists of numbers) as a float array, or a ConfigError naming ``field``."""
    import numpy as np  # deferred: the schema check itself needs no NumPy

    try:
        if isinstance(value, (str, bool, dict)) or (isinstance(value, list) and any(
                isinstance(v, (str, bool, dict)) for v in value)):
            raise TypeError
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{field} = {value!r}: must be numbers") from e


def read_toml(path) -> dict:
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"config file {str(path)!r} is a directory: give the path of a TOML file")
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError as e:
        raise ConfigError(f"config file {str(path)!r} does not exist") from e
    except (UnicodeDecodeError, PermissionError) as e:
        raise ConfigError(f"config file {str(path)!r} cannot be read as text ({e})") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML ({e})") from e
