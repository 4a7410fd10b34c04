"""TOML configs validated against a schema: unknown keys are rejected with a "did you mean" hint.

A schema is a dict ``key -> type`` where a type is a Python type, a tuple of types,
or a nested schema dict (a TOML table).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from pendulab.errors import ConfigError, unknown_key_error


def validate(data: dict, schema: dict, where: str = "config") -> dict:
    """Check ``data`` against ``schema`` recursively; returns ``data``."""
    for key, value in data.items():
        if key not in schema:
            raise unknown_key_error(ConfigError, where, key, list(schema))
        expected = schema[key]
        path = f"{where}.{key}" if where != "config" else key
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{path} = {value!r}: must be a table [{path}]")
            validate(value, expected, path)
        elif not isinstance(value, expected) or (isinstance(value, bool) and bool not in _as_tuple(expected)):
            names = " or ".join(t.__name__ for t in _as_tuple(expected))
            raise ConfigError(f"{path} = {value!r}: must be {names}")
    return data


def _as_tuple(t) -> tuple:
    return t if isinstance(t, tuple) else (t,)


def read_toml(path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError as e:
        raise ConfigError(f"config file {str(path)!r} does not exist") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML ({e})") from e
