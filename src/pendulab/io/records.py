"""Validation of time records used for identification: errors name the column and the row."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError


def check_record(t, *columns, names: tuple[str, ...] | None = None, where: str = ""):
    """Return ``(t, *columns)`` as float arrays after checking them; an error begins with ``where`` (the
    file the record was read from), if given.

    Rules: ``t`` strictly increasing (no duplicated or unsorted stamps), every column as long
    as ``t``, no NaN or infinity anywhere.
    """
    at = f"{where}: " if where else ""
    t = np.asarray(t, dtype=float).reshape(-1)
    names = names or tuple(f"column {i + 1}" for i in range(len(columns)))
    if t.size < 2:
        raise ConfigError(f"{at}t has {t.size} samples: a record needs at least 2")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ConfigError(f"{at}t, row {bad[0]}: value {float(t[bad[0]])!r} is not a finite number")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicated" if dt[bad[0]] == 0 else "unsorted"
        raise ConfigError(f"{at}t, row {k}: time stamp {float(t[k])!r} is {what} (previous {float(t[k - 1])!r}); "
                          "t must increase strictly")
    out = []
    for name, c in zip(names, columns):
        c = np.asarray(c, dtype=float)
        if c.shape[0] != t.size:
            raise ConfigError(f"{at}{name} has {c.shape[0]} rows but t has {t.size}: lengths must match")
        bad = np.argwhere(~np.isfinite(c))
        if bad.size:
            raise ConfigError(f"{at}{name}, row {int(bad[0][0])}: value {float(c[tuple(bad[0])])!r} is not a "
                              "finite number")
        out.append(c)
    return (t, *out)


def split_header(cell: str) -> tuple[str, str]:
    """``(name, unit)`` of a CSV header cell: ``"q2 [rad]"`` → ``("q2", "rad")``, ``"mode"`` → ``("mode", "")``."""
    cell = cell.strip()
    if cell.endswith("]") and " [" in cell:
        name, _, unit = cell[:-1].rpartition(" [")
        return name.strip(), unit.strip()
    return cell, ""


def parse_columns(lines, where: str, required=()) -> dict[str, np.ndarray]:
    """Named float columns from CSV ``lines`` (a header row, its cells ``name`` or ``name [unit]``;
    ``#`` comment lines skipped), by name.

    Errors name ``where``, the row and the column: a missing column, a cell that is not a number. An empty
    cell is a missing value, NaN (a rig log's lost sample); the record's checks decide whether it may be.
    """
    rows = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    if len(rows) < 3:
        raise ConfigError(f"{where}: needs a header and at least 2 data rows, found {max(len(rows) - 1, 0)}")
    header = [split_header(h)[0] for h in rows[0].split(",")]
    missing = [c for c in required if c not in header]
    if missing:
        raise ConfigError(f"{where}: missing column(s) {missing}; the header is {header}")
    data = np.empty((len(rows) - 1, len(header)))
    for r, line in enumerate(rows[1:], start=1):
        cells = [v.strip() for v in line.split(",")]
        for c, name in enumerate(header):
            try:
                data[r - 1, c] = np.nan if c < len(cells) and cells[c] == "" else float(cells[c])
            except (ValueError, IndexError) as e:
                raise ConfigError(f"{where}: row {r}, column {name!r}: not a number") from e
    return {h: data[:, i] for i, h in enumerate(header)}


def measured_columns(cols: dict, positions) -> list[str]:
    """The columns of ``cols`` that hold the measured ``positions``: ``<name>_meas`` (as
    ``SimulationResult.save`` and ``rig_log.csv`` write them), else ``<name>``."""
    return [f"{p}_meas" if f"{p}_meas" in cols else p for p in positions]


def read_columns(path, required=()) -> dict[str, np.ndarray]:
    """:func:`parse_columns` of a CSV file."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: file does not exist") from e
    except IsADirectoryError as e:
        raise ConfigError(f"{path}: is a folder: must be a CSV file") from e
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: byte {e.start} is not text (UTF-8): must be a CSV file") from e
    return parse_columns(lines, str(path), required)
