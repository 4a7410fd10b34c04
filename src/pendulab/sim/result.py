"""Simulation results: named signals, performance metrics and the files a run writes.

Files (``SimulationResult.save(DIR)``): ``trajectory.csv`` (header ``t [s]`` then one
column per named signal, each with its SI unit in brackets: states, estimates ``<name>_hat``,
inputs, measured outputs ``<name>_meas``, e.g. ``q2 [rad]``, ``V [V]``, ``q2_meas [rad]``; every
pendulab reader takes the name before the bracket, see :func:`pendulab.io.records.split_header`),
``summary.json`` (setup and metrics) and ``result.mat`` (the same arrays for MATLAB/Octave, with a
``units`` struct: ``units.t``, and ``units.x``, ``units.u``, ``units.y`` per column);
:func:`pendulab.viz.plots.plot_result` draws the PNG plots.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.outputs import atomic_write


def itae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of time-weighted absolute error ``∫ t |e| dt`` (trapezoidal), units of e·s²."""
    f = t * np.abs(e)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """First time after which ``|e| ≤ band`` for the rest of the record (``inf`` if never)."""
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == e.size - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


@dataclass
class SimulationResult:
    """Time series of one run; arrays have one row per sample instant ``t``."""

    t: np.ndarray
    x: np.ndarray
    xhat: np.ndarray | None
    u: np.ndarray
    y: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    meta: dict = field(default_factory=dict)
    records: dict = field(default_factory=dict)  # the blocks' own records by name (pendulab.sim.blocks.base.Record)
    record_info: dict = field(default_factory=dict)  # name -> its Record: columns and unit

    @property
    def gamma_hat(self) -> np.ndarray | None:
        """Sliding-mode uncertainty estimate per measured joint (N·m), with an uncertainty filter."""
        return self.records.get("gamma_hat")

    @property
    def injection(self) -> np.ndarray | None:
        """Model-copy observer: its injection force over each period (N·m)."""
        return self.records.get("injection")

    @property
    def mode(self) -> np.ndarray | None:
        """Supervised loops: 0 swing-up, 1 balancing, per sample."""
        return self.records.get("mode")

    @property
    def link(self) -> np.ndarray | None:
        """Host ↔ board link: per sample, [command received (1/0), watchdog fault (1/0)]."""
        return self.records.get("link")

    def _columns(self, name: str) -> list[str]:
        """The trajectory.csv columns of record ``name``."""
        cols = self.record_info[name].columns
        return [cols.format(output=n) for n in self.output_names] if isinstance(cols, str) else list(cols)

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Every signal by column name, in file order (``t`` first)."""
        sig = {"t": self.t}
        sig.update({n: self.x[:, i] for i, n in enumerate(self.state_names)})
        if self.xhat is not None:
            sig.update({f"{n}_hat": self.xhat[:, i] for i, n in enumerate(self.state_names)})
        sig.update({n: self.u[:, i] for i, n in enumerate(self.input_names)})
        sig.update({f"{n}_meas": self.y[:, i] for i, n in enumerate(self.output_names)})
        for name, values in self.records.items():
            columns = self._columns(name)
            sig.update(zip(columns, [values] if values.ndim == 1 else values.T))
        return sig

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def units(self) -> dict[str, str]:
        """The SI unit of every signal, by column name ("" where none is known, e.g. ``mode``): the blocks' records
        in the units their blocks declare."""
        states = dict(zip(self.state_names, self.meta.get("state_units") or [""] * len(self.state_names)))
        inputs = dict(zip(self.input_names, self.meta.get("input_units") or [""] * len(self.input_names)))
        force = {"rad": "N m", "m": "N"}  # what acts on a coordinate measured in that unit
        units = {"t": "s", **states}
        units.update({f"{n}_hat": states[n] for n in self.state_names if self.xhat is not None})
        units.update(inputs)
        units.update({f"{n}_meas": states.get(n, "") for n in self.output_names})
        for name, r in self.record_info.items():
            per_channel = isinstance(r.columns, str)
            for i, column in enumerate(self._columns(name)):
                coordinate = states.get(self.output_names[i], "") if per_channel else ""
                units[column] = force.get(coordinate, "") if r.unit == "force" else r.unit
        return {name: units.get(name, "") for name in self.signals}

    def deviation(self) -> np.ndarray:
        """``x − x_ref`` (the operating point the loop regulates to), angles taken modulo their
        period (``meta["wrap"]``, set by supervised loops whose pendulum may wind)."""
        d = self.x - np.asarray(self.meta.get("x_ref", np.zeros(self.x.shape[1])))
        wrap = np.asarray(self.meta.get("wrap") or np.zeros(d.shape[1]))
        per = wrap > 0
        d[:, per] -= wrap[per] * np.floor(d[:, per] / wrap[per] + 0.5)
        return d

    def metrics(self, band: float = np.deg2rad(1.0), band_m: float = 0.01) -> dict:
        """Per-state ITAE, settling time (into ±``band`` rad for angles and their rates, ±``band_m`` m
        for lengths and theirs), peaks; input peaks."""
        e = self.deviation()
        units = self.units
        per_state = {}
        for i, n in enumerate(self.state_names):
            per_state[n] = {
                "final": float(self.x[-1, i]),
                "final_deviation": float(e[-1, i]),
                "max_abs_deviation": float(np.abs(e[:, i]).max()),
                "itae": itae(self.t, e[:, i]),
                "settling_time": settling_time(self.t, e[:, i], band_m if units[n] in ("m", "m/s") else band),
            }
        lo, hi = (np.asarray(self.meta.get(k, [np.nan] * self.u.shape[1])) for k in ("u_min", "u_max"))
        saturated = (self.u <= lo + 1e-12) | (self.u >= hi - 1e-12)
        m = {
            "settling_band": band,
            "settling_band_m": band_m,
            "states": per_state,
            "peak_input": {n: float(np.abs(self.u[:, j]).max()) for j, n in enumerate(self.input_names)},
            "saturation_fraction": {n: float(saturated[:, j].mean()) for j, n in enumerate(self.input_names)},
            "finite": bool(np.all(np.isfinite(self.x))),
        }
        if self.xhat is not None:
            err = self.x - self.xhat
            m["estimation_error_final"] = {n: float(err[-1, i]) for i, n in enumerate(self.state_names)}
            m["estimation_error_max"] = {n: float(np.abs(err[:, i]).max()) for i, n in enumerate(self.state_names)}
        return m

    def summary(self) -> dict:
        return {"setup": self.meta, "metrics": self.metrics()}

    def save(self, folder) -> list[Path]:
        """Write ``trajectory.csv``, ``summary.json`` and ``result.mat`` into ``folder``.

        Each file is written to a temporary name and renamed, so an interrupted run
        never leaves a truncated file.
        """
        from scipy.io import savemat  # deferred: SciPy submodules load on use

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        sig = self.signals
        paths = []
        path = folder / "trajectory.csv"
        units = self.units
        header = ",".join(f"{n} [{units[n]}]" if units[n] else n for n in sig)
        atomic_write(path, lambda f: np.savetxt(f, np.column_stack(list(sig.values())), delimiter=",",
                                           header=header, comments="", fmt="%.10g"))
        paths.append(path)
        path = folder / "summary.json"
        atomic_write(path, lambda f: f.write(to_json(self.summary()).encode()))
        paths.append(path)
        path = folder / "result.mat"
        mat = {"t": self.t, "x": self.x, "u": self.u, "y": self.y,
               "state_names": np.array(self.state_names, dtype=object),
               "input_names": np.array(self.input_names, dtype=object),
               "output_names": np.array(self.output_names, dtype=object),
               "seed": self.meta.get("seed", -1) or -1,
               "units": {"t": "s", "x": _cells(units[n] for n in self.state_names),
                         "u": _cells(units[n] for n in self.input_names),
                         "y": _cells(units[f"{n}_meas"] for n in self.output_names)}}
        if self.xhat is not None:
            mat["xhat"] = self.xhat
        atomic_write(path, lambda f: savemat(f, mat, do_compression=True))
        paths.append(path)
        return paths


    def to_pandas(self):
        """The run as a :class:`pandas.DataFrame`: one column per signal of ``trajectory.csv`` (states, their
        estimate, inputs, measurements, ...), indexed by ``t`` (s); ``df.attrs["units"]`` gives each column's
        unit, ``df.attrs["meta"]`` the run's. Needs pandas (``pip install 'pendulab[data]'``)."""
        pd = _optional("pandas", "to_pandas")
        sig = self.signals
        frame = pd.DataFrame({n: v for n, v in sig.items() if n != "t"}, index=pd.Index(self.t, name="t"))
        frame.attrs.update(units=self.units, meta=dict(self.meta))
        return frame

    def to_xarray(self):
        """The run as an :class:`xarray.Dataset` on the coordinate ``t`` (s): one variable per signal, each with
        its ``units`` attribute; the run's metadata in the dataset's attributes (JSON-able values only).
        Needs xarray (``pip install 'pendulab[data]'``)."""
        xr = _optional("xarray", "to_xarray")
        units = self.units
        sig = self.signals
        data = {n: ("t", v, {"units": units[n]}) for n, v in sig.items() if n != "t"}
        meta = {k: v for k, v in self.meta.items() if isinstance(v, (str, int, float, bool))}
        return xr.Dataset(data, coords={"t": ("t", self.t, {"units": "s"})}, attrs=meta)


def _optional(module: str, method: str):
    """An optional library, or a ConfigError that says how to install it."""
    import importlib  # deferred: only for the optional converters

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(f"SimulationResult.{method}() needs {module}: pip install 'pendulab[data]' (or "
                          f"{module} itself)") from None


def _cells(strings) -> np.ndarray:
    """A MATLAB cell array of strings."""
    return np.array(list(strings), dtype=object)


def to_json(obj) -> str:
    """Strict JSON (non-finite floats become ``null``), numpy values converted."""
    return json.dumps(_finite(obj), indent=2, default=_json_default, allow_nan=False)


def _finite(o):
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, (float, np.floating)) and not np.isfinite(o):
        return None
    return o


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
