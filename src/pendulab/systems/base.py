"""Systems, compiled models and plants (a model bound to parameter values).

- :class:`System` names a mechanism, declares its parameters (unit, rule) and
  knows how to derive its symbolic model, per variant.
- :class:`Model` is a system's compiled model plus metadata (outputs,
  equilibria). It holds no values.
- :class:`~pendulab.plants.Plant` (``Model.plant``) binds a model to a
  :class:`~pendulab.params.ParameterSet`: it is what analysis, design and simulation take.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from importlib import resources
from typing import Callable

import numpy as np

from pendulab.errors import ModelError, unknown_key_error
from pendulab.mechanics.compiled import CompiledModel
from pendulab.params import load_parameter_set
from pendulab.plants import Plant
from pendulab.systems import derived
from pendulab.version import __version__


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one parameter: unit (SI), meaning and rule (positive, nonnegative, any)."""

    name: str
    unit: str
    description: str
    rule: str = "positive"



MOTOR_PARAMS = (  # the symbols pendulab.actuators.DCMotor adds, declared for the systems that use it
    ParamSpec("R", "ohm", "motor armature resistance"),
    ParamSpec("km", "N m/A", "motor torque constant"),
    ParamSpec("ke", "V s/rad", "motor back-EMF constant (0: ideal current drive)", "nonnegative"),
    ParamSpec("Jm", "kg m^2", "motor rotor inertia (0: an idealised motor)", "nonnegative"),
    ParamSpec("bm", "N m s/rad", "motor viscous friction", "nonnegative"),
    ParamSpec("L", "H", "motor armature inductance (inductance option)"),
    ParamSpec("i_continuous", "A", "the drive's continuous current rating (not in the equations: a rig's "
              "[actuator] current_limit)"),
    ParamSpec("i_peak", "A", "the drive's peak current limit (not in the equations: a rig's [actuator] current_limit)"),
)


@dataclass
class System:
    """A registered mechanism. ``build(variant, **options)`` returns its MechanicalModel."""

    id: str
    title: str
    source: str
    params: tuple[ParamSpec, ...]
    variants: dict[str, str]
    build: Callable
    parameter_sets: dict[str, str]  # name -> variant
    equilibria: dict[str, Callable[[int], np.ndarray]]  # name -> x_eq(nx)
    angles: tuple[int, ...] = ()  # the coordinates that are angles (rad): their rates are angular rates
    sign_conventions: str = ""
    options: dict[str, object] = field(default_factory=dict)  # option -> default
    compiled_class: type = CompiledModel
    check_state: Callable | None = None  # (plant, x) -> None, raises on an inadmissible state
    check_params: Callable | None = None  # (values) -> None, rules that involve several parameters
    params_folder: str | None = None  # folder of params/ holding the sets (default: the id)
    parameter_files: dict = field(default_factory=dict)  # set name -> path, for sets kept outside params/
    definition: str = ""  # a mechanism file's text: part of the code-cache key, like a module's source
    file: str = ""  # the mechanism file it was read from ("" for the systems written in Python)
    ref: str = ""  # what get_system takes back (default: the id; a user's mechanism file: its absolute path)
    input_units: dict = field(default_factory=dict)  # input name -> SI unit ("V", "N", "N m")
    arm_inertia: Callable | None = None  # (values) -> the actuated link's own inertia, kg m² (swing-up)
    skeleton: tuple = ()  # polylines of named points drawn by the animation
    _models: dict = field(default_factory=dict, repr=False)

    def model(self, variant: str | None = None, **options) -> "Model":
        """Compiled model of ``variant`` (default: the first), loaded from cache when warm."""
        variant = variant or next(iter(self.variants))
        if variant not in self.variants:
            raise unknown_key_error(ModelError, f"variant of {self.id}", variant, list(self.variants))
        for key in options:
            if key not in self.options:
                raise unknown_key_error(ModelError, f"option of {self.id}", key, list(self.options))
        opts = {**self.options, **options}
        cache_id = (variant, tuple(sorted(opts.items())))
        if cache_id not in self._models:
            material = self.material(variant, opts)
            compiled = self.compiled_class.load(
                f"{self.id}-{variant}", material, lambda: self.build(variant, **opts),
                shipped=lambda: derived.source(material))
            self._models[cache_id] = Model(self, variant, opts, compiled)
        return self._models[cache_id]

    def material(self, variant: str, options: dict) -> str:
        """What defines the symbolic model of ``variant`` with ``options``: it keys the code cache."""
        return f"system:{self.id}:{variant}:{sorted(options.items())}:{_source_hash(self)}"

    @property
    def reference(self) -> str:
        """The name that finds this system again (recorded in result files, read back by ``animate``)."""
        return self.ref or self.id

    def spec(self, name: str) -> ParamSpec:
        for s in self.params:
            if s.name == name:
                return s
        raise unknown_key_error(ModelError, f"parameter of {self.id}", name, [s.name for s in self.params])


def rest(nx: int) -> np.ndarray:
    """The equilibrium with every coordinate and rate at zero."""
    return np.zeros(nx)


def inverted(index: int) -> Callable[[int], np.ndarray]:
    """The equilibrium with coordinate ``index`` at π (a pendulum upright), everything else zero."""

    def x_eq(nx: int) -> np.ndarray:
        x = np.zeros(nx)
        x[index] = np.pi
        return x

    return x_eq


def _source_hash(system: System) -> str:
    """Hash of the source that defines a system's symbolic model (keys its code cache)."""
    h = hashlib.sha256(__version__.encode())
    for package, names in (
        ("pendulab.mechanics", ("lagrange.py", "kinematics.py", "recursive.py", "constraints.py")),
        ("pendulab", ("actuators.py",)),
    ):
        for name in names:
            h.update(resources.files(package).joinpath(name).read_bytes())
    module = getattr(system.build, "func", system.build).__module__  # a mechanism file's build is a partial
    package, _, leaf = module.rpartition(".")
    h.update(resources.files(package).joinpath(leaf + ".py").read_bytes())
    h.update(system.definition.encode())
    return h.hexdigest()


@dataclass
class Model:
    """Compiled model of one system variant (no parameter values)."""

    system: System
    variant: str
    options: dict
    compiled: CompiledModel

    @property
    def name(self) -> str:
        return self.system.id

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.compiled.state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.compiled.input_names

    @property
    def state_units(self) -> tuple[str, ...]:
        """SI unit of each state: rad and rad/s for the declared angles, m and m/s for the other
        coordinates, A for an actuator current (the ``inductance`` option's ``i_V``)."""
        nq, angles = self.compiled.nq, self.system.angles
        q = ["rad" if i in angles else "m" for i in range(nq)]
        z = ["A" if n.startswith("i_") else "" for n in self.state_names[2 * nq:]]
        return tuple(q + [u + "/s" for u in q] + z)

    @property
    def input_units(self) -> tuple[str, ...]:
        return tuple(self.system.input_units.get(n, "") for n in self.input_names)

    def output_matrix(self) -> np.ndarray:
        """Measured outputs: the joint positions (encoders), ``y = [I 0 0] x``."""
        C = np.zeros((self.compiled.nq, self.compiled.nx))
        C[:, : self.compiled.nq] = np.eye(self.compiled.nq)
        return C

    def parameters(self, name: str | None = None):
        """Load a shipped parameter set by name (default: the system's first for this variant)."""
        if name is None:
            names = [n for n, v in self.system.parameter_sets.items() if v == self.variant]
            if not names:
                raise ModelError(f"{self.name} variant {self.variant!r} has no shipped parameter set")
            name = names[0]
        return load_parameter_set(self.system, name)

    def plant(self, params=None) -> Plant:
        """Bind parameter values (a ParameterSet, a set name, or None for the default set)."""
        if params is None or isinstance(params, str):
            params = self.parameters(params)
        return Plant(self, params)
