"""A Monte Carlo sweep: the same ensemble run at every value of one or more experiment keys.

``pendulab montecarlo EXPERIMENT --vary actuator.delay_samples=0:5 --vary controller.delay_aware=false,true``
runs the experiment's Monte Carlo (the same draws and seeds in every cell, so cells differ only by the
keys) on the grid of the values, and writes ``sweep.csv`` (one row per cell: the keys, success rate,
failures, ITAE and settling-time medians), ``summary.json`` (``{"sweep": {"keys": …, "cells": […]}}``),
each cell's ``samples.csv``/``summary.json`` under ``cells/NN/``, and ``sweep.png``. Values are
``A:B`` (whole numbers A to B inclusive) or a comma-separated list (numbers, ``true``/``false``, words).
"""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

from pendulab.errors import ConfigError
from pendulab.experiment import montecarlo as mc, runner
from pendulab.experiment.schema import EXPERIMENT, entry
from pendulab.io.config import validate
from pendulab.io.outputs import atomic_write
from pendulab.sim.loop import prepare


@dataclass(frozen=True)
class Vary:
    """One swept key: its table and name, and the values it takes."""

    table: str
    key: str
    values: tuple

    @property
    def label(self) -> str:
        return f"{self.table}.{self.key}"


def parse_vary(text: str) -> Vary:
    """``table.key=VALUES`` (a bare ``key`` when only one table has it) against the experiment's declaration."""
    if "=" not in text:
        raise ConfigError(f"--vary {text!r}: must be KEY=VALUES, e.g. actuator.delay_samples=0:5")
    name, _, spec = text.partition("=")
    table, key, kind = entry(name, f"--vary {text!r}")
    return Vary(table, key, _values(spec, kind, f"--vary {text!r}"))


def _values(spec: str, kind, where: str) -> tuple:
    if ":" in spec:
        try:
            lo, hi = (int(v) for v in spec.split(":"))
        except ValueError:
            raise ConfigError(f"{where}: a range A:B takes whole numbers") from None
        if hi < lo:
            raise ConfigError(f"{where}: the range {lo}:{hi} is empty (A:B needs A <= B)")
        return tuple(range(lo, hi + 1))
    out = []
    for word in (w.strip() for w in spec.split(",")):
        if kind is bool:
            if word not in ("true", "false"):
                raise ConfigError(f"{where}: {word!r} must be true or false")
            out.append(word == "true")
        elif kind in (int, float) or (isinstance(kind, tuple) and float in kind):
            try:
                out.append(int(word) if kind is int else float(word))
            except ValueError:
                raise ConfigError(f"{where}: {word!r} is not a {'whole number' if kind is int else 'number'}") from None
        else:
            out.append(word)
    if not out or "" in out:
        raise ConfigError(f"{where}: no values")
    return tuple(out)


@dataclass
class SweepResult:
    """The Monte Carlo result of every finished cell of the grid."""

    varies: tuple
    cells: list = field(default_factory=list)  # (values, MonteCarloResult)
    interrupted: bool = False

    def rows(self) -> list[dict]:
        rows = []
        for values, res in self.cells:
            s = res.summary()
            d = s["distributions"]
            rows.append({**{v.label: x for v, x in zip(self.varies, values)}, "success_rate": s["success_rate"],
                         "failures": s["failures"], "completed": s["completed"],
                         "itae_median": d["itae"].get("median", float("nan")),
                         "settling_time_median": d["settling_time"].get("median", float("nan"))})
        return rows

    def summary(self) -> dict:
        return {"sweep": {"keys": [v.label for v in self.varies], "values": [list(v.values) for v in self.varies],
                          "cells": self.rows()}, "interrupted": self.interrupted}

    def save(self, out: Path) -> list[Path]:
        from pendulab.sim.result import to_json  # deferred: with the results

        out = Path(out)
        paths = []
        for i, (_, res) in enumerate(self.cells):
            paths += res.save(out / "cells" / f"{i + 1:02d}", replay_worst=False)[:2]
        rows = self.rows()
        header = list(rows[0]) if rows else [v.label for v in self.varies]
        lines = [",".join(header)] + [",".join(_cell(r[h]) for h in header) for r in rows]
        atomic_write(out / "sweep.csv", lambda f: f.write(("\n".join(lines) + "\n").encode()))
        atomic_write(out / "summary.json", lambda f: f.write(to_json(self.summary()).encode()))
        return [out / "sweep.csv", out / "summary.json", *paths]


def _cell(v) -> str:
    return json.dumps(v) if isinstance(v, bool) else f"{v:.6g}" if isinstance(v, float) else str(v)


def run(cfg: dict, spec, varies: tuple, *, client=None, progress=None) -> SweepResult:
    """The Monte Carlo of ``cfg`` at every cell of the grid of ``varies``; Ctrl-C keeps the finished cells and
    the finished samples of the cell it stopped."""
    grid = list(itertools.product(*(v.values for v in varies)))
    configs = []
    for values in grid:  # every cell is checked, and its design made, before any runs
        c = copy.deepcopy(cfg)
        for v, x in zip(varies, values):
            c.setdefault(v.table, {})[v.key] = x
        where = "--vary " + ", ".join(f"{v.label}={x}" for v, x in zip(varies, values))
        configs.append(validate(c, EXPERIMENT, where))
        setup = runner.build(configs[-1])
        prepare(setup.sim_plant, **setup.loop)  # the blocks' own checks, before minutes of other cells
    result = SweepResult(tuple(varies))
    say = progress or (lambda d, t: None)
    for i, (values, c) in enumerate(zip(grid, configs)):
        res = mc.run(c, spec, client=client, progress=lambda d, t, i=i: say(i * spec.n + d, len(grid) * spec.n))
        if len(res.index):  # an interrupted cell keeps the samples it finished (its "completed" says how many)
            result.cells.append((values, res))
        if res.interrupted:
            result.interrupted = True
            break
    return result
