"""Weight-matrix syntax for the CLI and experiment files.

Accepted: ``diag(a, b, …)``, ``s*diag(a, b, …)`` (or ``s diag(...)``), a scalar ``s``
(``s·I`` of the required size), ``blockdiag(8 I, 0.2 I)`` (equal identity blocks that
fill the required size, e.g. positions and rates), a nested list ``[[…], […]]`` (TOML) or a path to a
``.csv``/``.txt`` (whitespace or comma separated) or ``.npy`` file.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_DIAG = re.compile(rf"^\s*(?:({_NUM})\s*\*?\s*)?diag\s*\((.*)\)\s*$")
_BLOCK = re.compile(r"^\s*blockdiag\s*\((.*)\)\s*$")
_SCALED_I = re.compile(rf"^\s*({_NUM})?\s*\*?\s*I\s*$")


def parse_matrix(value, size: int, field: str) -> np.ndarray:
    """A ``size × size`` matrix from any accepted form; errors name ``field`` and the value."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _shape(float(value) * np.eye(size), size, field, value)
    if isinstance(value, (list, tuple)):
        try:
            M = np.array(value, dtype=float)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{field} = {value!r}: not a numeric matrix") from e
        if M.ndim == 1 and M.size == size:
            raise ConfigError(f"{field} = {value!r}: a flat list is ambiguous; write diag({', '.join(map(str, value))})")
        return _shape(M, size, field, value)
    if not isinstance(value, str):
        raise ConfigError(f"{field} = {value!r}: expected diag(...), a number, a matrix or a file")
    text = value.strip()
    b = _BLOCK.match(text)
    if b:
        terms = [t for t in b.group(1).split(",") if t.strip()]
        scales = [_SCALED_I.match(t) for t in terms]
        if not terms or not all(scales) or size % len(terms):
            raise ConfigError(f"{field} = {value!r}: blockdiag takes terms 's I' that split {size} states evenly")
        diag = np.repeat([float(m.group(1)) if m.group(1) else 1.0 for m in scales], size // len(terms))
        return _shape(np.diag(diag), size, field, value)
    m = _DIAG.match(text)
    if m:
        scale = float(m.group(1)) if m.group(1) else 1.0
        try:
            entries = [float(v) for v in m.group(2).split(",") if v.strip()]
        except ValueError as e:
            raise ConfigError(f"{field} = {value!r}: diag(...) entries must be numbers") from e
        return _shape(scale * np.diag(entries), size, field, value)
    if re.fullmatch(_NUM, text):
        return _shape(float(text) * np.eye(size), size, field, value)
    path = Path(text)
    if path.is_file():
        try:
            M = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter="," if "," in path.read_text() else None, ndmin=2)
        except (ValueError, OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{field} = {value!r}: the file does not hold a numeric matrix ({e})") from e
        return _shape(np.atleast_2d(np.asarray(M, float)), size, field, value)
    raise ConfigError(f"{field} = {value!r}: expected diag(a,b,...), s*diag(...), a number, or an existing file")


def _shape(M: np.ndarray, size: int, field: str, value) -> np.ndarray:
    if M.shape != (size, size):
        raise ConfigError(f"{field} = {value!r}: gives a {M.shape[0]}×{M.shape[1] if M.ndim > 1 else 1} matrix, need {size}×{size}")
    if not np.all(np.isfinite(M)):
        raise ConfigError(f"{field} = {value!r}: every entry must be a finite number")
    return M
