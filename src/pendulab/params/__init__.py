"""Shipped parameter sets and named linear models (TOML files beside this module).

A parameter set file ``<system>/<name>.toml`` gives every value with its unit and
source (a file with ``base = "<other set>"`` lists only what it changes)::

    description = "..."
    variant = "thesis"        # optional: the model variant the set is for (default: the system's first)
    [parameters]
    m1 = { value = 0.107, unit = "kg", source = "F Table 3.5" }
    R  = { from = "motor-characterization", unit = "ohm", source = "..." }

``from = "motor-characterization"`` takes the value that pendulab's own regression
computes from the shipped test data (:mod:`pendulab.identification.motor`; ``method`` names the
regression, default ``"origin"``).

A user's own file in the same format is accepted wherever a set name is (a path ending in
``.toml``, or any existing file); ``pendulab params SYSTEM --set NAME --toml`` prints a shipped
set as such a file, complete, to start from.
"""

from __future__ import annotations

import json
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError, ModelError, ParameterError, named, unknown_key_error
from pendulab.identification.motor import METHODS, characterize
from pendulab.io.config import Key, Mapping, read_toml, validate
from pendulab.plants import LinearModel

_declarations: dict = {}  # system reference -> its parameter-file declaration (one pydantic model each)


@dataclass(frozen=True)
class ParameterSet:
    """Named parameter values (SI) with units and sources."""

    name: str
    system: str
    values: dict[str, float]
    units: dict[str, str] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    description: str = ""
    variant: str | None = None  # the model variant the set is for (None: a set built by hand)

    def vector(self, model) -> np.ndarray:
        """Values in the order of ``model.compiled.param_names``, after validation."""
        return _validated_rows(model, [self])[0]

    def notes(self) -> list[str]:
        """What is physically inconsistent in the values though each passes its own rule: a DC motor's torque
        constant km (N m/A) and back-EMF constant ke (V s/rad) are one constant in SI units (the power
        km i ω leaving the shaft is the power ke ω i entering the armature)."""
        v = self.values
        if not {"km", "ke", "R"} <= set(v) or v["ke"] <= 0 or abs(v["km"] / v["ke"] - 1) < 0.05:
            return []
        damping, consistent = v["km"] * v["ke"] / v["R"], v["km"] ** 2 / v["R"]
        return [f"km = {v['km']:.4g} N m/A but ke = {v['ke']:.4g} V s/rad (km/ke = {v['km'] / v['ke']:.3g}): in SI "
                f"units a DC motor's two constants are equal. The model's back-EMF damping km ke/R = {damping:.4g} "
                f"N m s/rad would be km²/R = {consistent:.4g} with ke = km, {consistent / damping:.3g}× more; "
                "one of the two is wrong, and a run recorded on the rig tells which (docs/rig.md)"]

    def perturbed(self, spread: float, seed: int, units: tuple[str, ...] = ("kg", "kg m^2", "N m s/rad", "N m")):
        """Copy with every value whose unit is in ``units`` scaled by U(1 − spread, 1 + spread).

        The default leaves lengths and g alone (thesis B §5.5.1 varies "the parameters, not the
        lengths", so the closed-chain geometry stays as built). Draws come from
        ``numpy.random.default_rng(seed)`` in the file's parameter order.
        """
        if not 0 <= spread < 1:
            raise ParameterError(f"spread = {spread!r}: must be in [0, 1)")
        varied = [k for k in self.values if self.units.get(k) in units]
        factors = dict(zip(varied, np.random.default_rng(seed).uniform(1 - spread, 1 + spread, len(varied)).tolist()))
        values = {k: v * factors[k] if k in factors else v for k, v in self.values.items()}
        return replace(self, values=values, name=f"{self.name}±{spread:g}(seed {seed})")

    def with_values(self, **values: float) -> "ParameterSet":
        """Copy with some values replaced (for sweeps and perturbed plants)."""
        for k in values:
            if k not in self.values:
                raise unknown_key_error(ParameterError, f"parameter set {self.name!r}", k, list(self.values))
        return replace(self, values={**self.values, **values}, name=f"{self.name}*")


def parameter_rows(model, sets) -> np.ndarray:
    """One row per parameter set of ``sets``: the vector ``model.plant(s).p`` would hold (validated, extended by
    the derived parameters), with the checks applied to all rows at once."""
    return np.array([model.compiled.interpreted.extend(row) for row in _validated_rows(model, sets)]).reshape(len(sets), -1)


def _validated_rows(model, sets) -> np.ndarray:
    names = model.compiled.param_names
    for s in sets:
        missing = [n for n in names if n not in s.values]
        if missing:
            raise ParameterError(f"{s.name}: parameters.{missing[0]} is required: {model.name} ({model.variant}) uses "
                                 f"{', '.join(missing)}, which the set does not give")
    P = np.array([[s.values[n] for n in names] for s in sets], dtype=float).reshape(len(sets), len(names))
    check_physical(model, sets, P)
    return P


def check_physical(model, sets, P: np.ndarray) -> None:
    """Apply each parameter's declared rule and the rigid-body inertia conditions to each row of ``P``
    (the values of ``sets[row]`` in the model's order), all rows at once."""
    names = model.compiled.param_names

    def fail(row: int, text: str):
        where = f"parameter set {sets[row].name!r}: " if len(sets) > 1 else ""
        raise ParameterError(where + text)
    for j, name in enumerate(names):
        spec, col = model.system.spec(name), P[:, j]
        for rule, ok, text in (("", np.isfinite(col), "must be a finite number"),
                               ("positive", col > 0, f"{spec.description} must be > 0"),
                               ("nonnegative", col >= 0, f"{spec.description} must be >= 0")):
            if rule in ("", spec.rule) and not ok.all():
                row = int(np.argmin(ok))
                fail(row, f"{name} = {float(col[row])!r}: {text} ({spec.unit})")
    columns = dict(zip(names, P.T))
    if model.system.check_params is not None:
        for row in range(len(P)):
            model.system.check_params({k: float(v[row]) for k, v in columns.items()})
    for name, col in columns.items():  # possible but suspicious: a centre of mass beyond its link's far end
        length = columns.get("l" + name[2:]) if name.startswith("lc") else None
        if length is not None and (col > length).any():
            row = int(np.argmax(col > length))
            warnings.warn(f"{name} = {float(col[row])!r} m > l{name[2:]} = {float(length[row])!r} m in parameter set "
                          f"{sets[row].name!r}{f' (and {int((col > length).sum()) - 1} more)' if len(P) > 1 else ''}: "
                          "the centre of mass lies beyond the link's far end (a counterweighted link?); check the value",
                          stacklevel=4)
    if model.compiled.inertia_labels:
        tensors = np.array([model.compiled.interpreted.inertia_tensors(row) for row in P])  # rows × bodies × 3 × 3
        for b, label in enumerate(model.compiled.inertia_labels):
            problem = inertia_problem(tensors[:, b])
            if problem is not None:
                fail(problem[0], f"inertia of {label}{problem[1]}")


def inertia_problem(I: np.ndarray, tol: float = 1e-12) -> tuple[int, str] | None:
    """The first of the tensors ``I`` (rows × 3 × 3) that is not symmetric, positive semidefinite with
    principal moments obeying the triangle inequality, and what is wrong: ``(row, text)``; None if all are."""
    scale = np.maximum(np.abs(I).max(axis=(1, 2)), tol)[:, None]
    asym = ~np.isclose(I, np.swapaxes(I, 1, 2), atol=tol * scale[:, :, None]).all(axis=(1, 2))  # np.allclose per row
    if asym.any():
        row = int(np.argmax(asym))
        return row, f" = {I[row].tolist()}: tensor must be symmetric"
    ev = np.linalg.eigvalsh(I)
    negative = ev[:, 0] < -tol * scale[:, 0]
    if negative.any():
        row = int(np.argmax(negative))
        return row, f": principal moments {ev[row].tolist()} must be >= 0"
    a, b, c = ev.T
    bad = a + b < c - tol * scale[:, 0]
    if bad.any():
        row = int(np.argmax(bad))
        return row, (f": principal moments {ev[row].tolist()} violate the triangle inequality I1 + I2 >= I3 "
                     f"({a[row] + b[row]:.6g} < {c[row]:.6g}); no rigid body has this inertia")
    return None


def _read_toml(package: str, path: str) -> dict:
    try:
        return tomllib.loads(resources.files(package).joinpath(path).read_text())
    except FileNotFoundError as e:
        raise ModelError(f"no shipped file {path!r}") from e


ENTRY = {
    "value": Key(float, "the value, in the unit the system declares"),
    "from": Key(str, "instead of a value: 'motor-characterization' takes pendulab's own regression of thesis F's "
                "motor tables"),
    "method": Key(str, "with from: the regression, 'origin', 'affine' or 'thesis' (pendulab.identification.motor)",
                  "", "origin"),
    "unit": Key(str, "the SI unit the system declares for this parameter (required)"),
    "source": Key(str, "where the value comes from", "", ""),
}


GENERIC = {
    "description": Key(str, "what the set describes", "", ""),
    "base": Key(str, "a set this file changes: values not given here come from it"),
    "variant": Key(str, "the model variant the set is for (default: the base's, else the system's first)"),
    "parameters": Key(Mapping(ENTRY), "name = { value = ..., unit = ..., source = ... } per parameter (required; "
                      "`pendulab schema parameters --model SYSTEM` lists a system's names)"),
}


def declaration(system) -> dict:
    """The parameter file of ``system``: its keys, and one entry per parameter the system declares."""
    return {
        "description": Key(str, "what the set describes", "", ""),
        "base": Key(str, "a set this file changes: values not given here come from it"),
        "variant": Key(str, f"the model variant the set is for ({', '.join(system.variants)}; default: the base's, "
                       "else the first)"),
        "parameters": Key({s.name: Key(ENTRY, s.description + ("" if s.rule == "any" else f" (rule: {s.rule})"),
                                       s.unit) for s in system.params},
                          "name = { value = ..., unit = ..., source = ... } per parameter (required)"),
    }


def is_file(name: str) -> bool:
    """Whether a parameter-set name is a path to the user's own file (not a shipped set's name)."""
    return str(name).endswith(".toml") or Path(name).is_file()


def load_parameter_set(system, name: str) -> ParameterSet:
    """Load ``params/<system.id>/<name>.toml``, or the user's file at path ``name``, checking every
    parameter's name and unit against the system's declarations."""
    if is_file(name) or name in system.parameter_files:
        where = str(system.parameter_files.get(name, name))
        if name in system.parameter_files and not Path(where).is_file():
            raise ConfigError(f"{system.file}: parameter_sets.{name} = {where!r}: no such file (a set's path is "
                              "relative to the mechanism file)")
        data = read_toml(Path(where))
    elif name not in system.parameter_sets:
        raise unknown_key_error(ModelError, f"parameter set of {system.id} (a shipped set's name, or a path to a "
                                "parameter file)", name, list(system.parameter_sets))
    else:
        where = f"{name}.toml"
        data = _read_toml(__name__, f"{system.params_folder or system.id}/{name}.toml")
    if is_file(name) or (name in system.parameter_files and system.ref):  # a user's file (shipped ones: the tests)
        validate(data, _declarations.setdefault((system.reference, system.definition), declaration(system)), where)
    if "variant" in data and data["variant"] not in system.variants:
        raise unknown_key_error(ConfigError, f"{where}: variant", data["variant"], list(system.variants))
    if not isinstance(data.get("parameters"), dict):
        raise ConfigError(f"{where}: needs a [parameters] table (name = {{ value = ..., unit = ..., source = ... }})")
    base = None
    if "base" in data:
        with named(f"{where}: base", data["base"]):
            base = load_parameter_set(system, data["base"])
    values = dict(base.values) if base else {}
    units = dict(base.units) if base else {}
    sources = dict(base.sources) if base else {}
    derived = None
    for key, entry in data["parameters"].items():
        spec = system.spec(key)
        if entry.get("unit") != spec.unit:
            got = "is required" if "unit" not in entry else f"= {entry['unit']!r}"
            raise ParameterError(f"{where}: parameters.{key}.unit {got}: must be {spec.unit!r}, the unit {system.id} "
                                 f"declares for {key}")
        if "from" in entry:
            if entry["from"] != "motor-characterization":
                raise ConfigError(f"{where}: parameters.{key}.from = {entry['from']!r}: must be "
                                  "'motor-characterization' (the only source known)")
            method = entry.get("method", "origin")
            if method not in METHODS:
                raise unknown_key_error(ConfigError, f"{where}: parameters.{key}.method", method, list(METHODS))
            if derived is None:
                derived = characterize()
            values[key] = derived.parameters(method)[key]
        else:
            if "value" not in entry:
                raise ParameterError(f"{where}: parameters.{key}.value is required (or from = 'motor-characterization')")
            values[key] = float(entry["value"])
        units[key], sources[key] = spec.unit, entry.get("source", "")
    return ParameterSet(str(name), system.id, values, units, sources, data.get("description", ""),
                        _variant(system, name, data, base))


def _variant(system, name: str, data: dict, base) -> str:
    """The variant a set is for: its file's ``variant``, else a shipped set's registered one, else its base's,
    else the system's first."""
    if "variant" in data:
        return data["variant"]
    if name in system.parameter_sets:
        return system.parameter_sets[name]
    return base.variant if base else next(iter(system.variants))


def variant_of(system, name: str) -> str:
    """The model variant a parameter set is for: a shipped set's registered one, or a file's ``variant``
    (default: the system's first)."""
    if is_file(name):
        return load_parameter_set(system, name).variant
    if name not in system.parameter_sets:
        raise unknown_key_error(ModelError, f"parameter set of {system.id} (a shipped set's name, or a path to a "
                                "parameter file)", name, list(system.parameter_sets))
    return system.parameter_sets[name]


def as_toml(params: ParameterSet, system) -> str:
    """``params`` as a complete parameter file (every value written to the last bit), which
    :func:`load_parameter_set` reads back unchanged."""
    lines = [f"# {system.id} parameter set {params.name!r}, written by pendulab",
             f"description = {json.dumps(params.description)}"]
    if params.variant is not None:
        lines.append(f"variant = {json.dumps(params.variant)}")
    lines += ["", "[parameters]"]
    for k, v in params.values.items():
        lines.append(f"{k} = {{ value = {v!r}, unit = {json.dumps(params.units[k])}, "
                     f"source = {json.dumps(params.sources.get(k, ''))} }}")
    return "\n".join(lines) + "\n"


# --- named linear models ------------------------------------------------------------------


def linear_model_names() -> list[str]:
    folder = resources.files(__name__).joinpath("linear")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_linear_model(name: str):
    """A printed linear model shipped in ``params/linear/<name>.toml`` as a LinearModel."""
    if name not in linear_model_names():
        raise unknown_key_error(ModelError, "linear model", name, linear_model_names())
    d = _read_toml(__name__, f"linear/{name}.toml")
    A, B, C = (np.array(d[k], dtype=float) for k in ("A", "B", "C"))
    return LinearModel(
        A=A, B=B, C=C, D=np.zeros((C.shape[0], B.shape[1])),
        x_eq=np.array(d["x_eq"], float), u_eq=np.array(d["u_eq"], float),
        state_names=tuple(d["state_names"]), input_names=tuple(d["input_names"]),
        name=name, source=d["source"], system=d.get("system", ""), angles=tuple(d.get("angles", ())),
        input_units=tuple(d.get("input_units", ())),
    )
