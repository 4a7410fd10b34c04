"""Validation of time records used for identification: errors name the column and the row."""

from __future__ import annotations

import numpy as np

from pendulab.errors import ConfigError


def check_record(t, *columns, names: tuple[str, ...] | None = None):
    """Return ``(t, *columns)`` as float arrays after checking them.

    Rules: ``t`` strictly increasing (no duplicated or unsorted stamps), every column as long
    as ``t``, no NaN or infinity anywhere.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    names = names or tuple(f"column {i + 1}" for i in range(len(columns)))
    if t.size < 2:
        raise ConfigError(f"t has {t.size} samples: a record needs at least 2")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ConfigError(f"t, row {bad[0]}: value {float(t[bad[0]])!r} is not a finite number")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicated" if dt[bad[0]] == 0 else "unsorted"
        raise ConfigError(f"t, row {k}: time stamp {float(t[k])!r} is {what} (previous {float(t[k - 1])!r}); "
                          "t must increase strictly")
    out = []
    for name, c in zip(names, columns):
        c = np.asarray(c, dtype=float)
        if c.shape[0] != t.size:
            raise ConfigError(f"{name} has {c.shape[0]} rows but t has {t.size}: lengths must match")
        bad = np.argwhere(~np.isfinite(c))
        if bad.size:
            raise ConfigError(f"{name}, row {int(bad[0][0])}: value {float(c[tuple(bad[0])])!r} is not a finite number")
        out.append(c)
    return (t, *out)
