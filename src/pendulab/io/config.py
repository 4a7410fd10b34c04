"""TOML configs validated against a schema: unknown keys are rejected with a "did you mean" hint.

A schema is a dict ``key -> type`` where a type is a Python type, a tuple of types,
or a nested schema dict (a TOML table).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from pendulab.errors import ConfigError, unknown_key_error

UNBOUNDED = {"actuator.u_min", "actuator.u_max"}  # the only entries where ±inf means something (no limit)


def validate(data: dict, schema: dict, where: str = "config") -> dict:
    """Check ``data`` against ``schema`` recursively; returns ``data``.

    Numbers must be finite (NaN nowhere; ±inf only in :data:`UNBOUNDED` entries)."""
    for key, value in data.items():
        if key not in schema:
            raise unknown_key_error(ConfigError, where, key, list(schema))
        expected = schema[key]
        path = f"{where}.{key}" if where != "config" else key
        check_finite(value, path, allow_inf=path in UNBOUNDED)
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{path} = {value!r}: must be a table [{path}]")
            validate(value, expected, path)
        elif not isinstance(value, expected) or (isinstance(value, bool) and bool not in _as_tuple(expected)):
            names = " or ".join(t.__name__ for t in _as_tuple(expected))
            raise ConfigError(f"{path} = {value!r}: must be {names}")
    return data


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


def _as_tuple(t) -> tuple:
    return t if isinstance(t, tuple) else (t,)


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
