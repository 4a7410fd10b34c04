"""Systems, compiled models and plants (a model bound to parameter values).

- :class:`System` names a mechanism, declares its parameters (unit, rule) and
  knows how to derive its symbolic model, per variant.
- :class:`Model` is a system's compiled model plus metadata (outputs,
  equilibria). It holds no values.
- :class:`Plant` binds a model to a :class:`~pendulab.params.ParameterSet`:
  it is what analysis, design and simulation take. A
  :class:`~pendulab.analysis.linearize.LinearModel` offers the same interface.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from typing import Callable

import numpy as np

from pendulab import __version__
from pendulab.errors import EquilibriumError, ModelError, unknown_key_error
from pendulab.mechanics.compiled import CompiledModel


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
    ParamSpec("Jm", "kg m^2", "motor rotor inertia"),
    ParamSpec("bm", "N m s/rad", "motor viscous friction", "nonnegative"),
    ParamSpec("L", "H", "motor armature inductance (inductance option)"),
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
    positions_measured: bool = True
    angle_states: tuple[int, ...] = ()
    sign_conventions: str = ""
    options: dict[str, object] = field(default_factory=dict)  # option -> default
    compiled_class: type = CompiledModel
    check_state: Callable | None = None  # (plant, x) -> None, raises on an inadmissible state
    check_params: Callable | None = None  # (values) -> None, rules that involve several parameters
    params_folder: str | None = None  # folder of params/ holding the sets (default: the id)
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
            material = f"system:{self.id}:{variant}:{sorted(opts.items())}:{_source_hash(self)}"
            compiled = self.compiled_class.load(
                f"{self.id}-{variant}", material, lambda: self.build(variant, **opts)
            )
            self._models[cache_id] = Model(self, variant, opts, compiled)
        return self._models[cache_id]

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
        ("pendulab.mechanics", ("lagrange.py", "kinematics.py")),
        ("pendulab", ("actuators.py",)),
    ):
        for name in names:
            h.update(resources.files(package).joinpath(name).read_bytes())
    module = system.build.__module__
    package, _, leaf = module.rpartition(".")
    h.update(resources.files(package).joinpath(leaf + ".py").read_bytes())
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

    def output_matrix(self) -> np.ndarray:
        """Measured outputs: the joint positions (encoders), ``y = [I 0 0] x``."""
        C = np.zeros((self.compiled.nq, self.compiled.nx))
        C[:, : self.compiled.nq] = np.eye(self.compiled.nq)
        return C

    def parameters(self, name: str | None = None):
        """Load a shipped parameter set by name (default: the system's first for this variant)."""
        from pendulab.params import load_parameter_set

        if name is None:
            names = [n for n, v in self.system.parameter_sets.items() if v == self.variant]
            if not names:
                raise ModelError(f"{self.name} variant {self.variant!r} has no shipped parameter set")
            name = names[0]
        return load_parameter_set(self.system, name)

    def plant(self, params=None) -> "Plant":
        """Bind parameter values (a ParameterSet, a set name, or None for the default set)."""
        if params is None or isinstance(params, str):
            params = self.parameters(params)
        return Plant(self, params)


class Plant:
    """A compiled model bound to validated parameter values ``p``.

    Interface shared with :class:`~pendulab.analysis.linearize.LinearModel`:
    ``state_names``, ``input_names``, ``output_names``, ``C``, ``code`` (generated
    module with ``rhs`` and ``closed_loop``), ``p``, ``rhs``, ``jacobians``,
    ``equilibrium``.
    """

    def __init__(self, model: Model, params):
        self.model = model
        self.params = params
        self.p = model.compiled.extend(params.vector(model))
        self.compiled = model.compiled
        self.code = model.compiled.code
        self.state_names = model.state_names
        self.input_names = model.input_names
        self.C = model.output_matrix()
        self.output_names = tuple(self.state_names[i] for i in range(self.C.shape[0]))
        self.name = model.name

    @property
    def nx(self) -> int:
        return self.compiled.nx

    @property
    def nu(self) -> int:
        return self.compiled.nu

    def describe(self) -> str:
        return f"{self.model.name} ({self.model.variant}) with parameter set {self.params.name!r}"

    def rhs(self, x, u=None) -> np.ndarray:
        return self.compiled.rhs(x, u, self.p)

    def check_state(self, x) -> None:
        """Raise if ``x`` is not an admissible state of this mechanism (e.g. outside a workspace)."""
        if self.model.system.check_state is not None:
            self.model.system.check_state(self, np.asarray(x, float))

    def jacobians(self, x, u=None) -> tuple[np.ndarray, np.ndarray]:
        return self.compiled.jacobians(x, u, self.p)

    def energy(self, x) -> float:
        return self.compiled.energy(x, self.p)

    @cached_property
    def equilibria(self) -> dict[str, np.ndarray]:
        return {name: f(self.nx) for name, f in self.model.system.equilibria.items()}

    def equilibrium(self, at) -> tuple[np.ndarray, np.ndarray]:
        """``(x_eq, u_eq)`` for a named equilibrium or a state vector.

        For a state vector the input is the least-squares solution of ``f(x, u) = 0``;
        raises :class:`EquilibriumError` when no input makes ``x`` an equilibrium.
        """
        if isinstance(at, str):
            if at not in self.equilibria:
                raise unknown_key_error(EquilibriumError, f"equilibrium of {self.name}", at, list(self.equilibria))
            x = self.equilibria[at]
        else:
            x = np.asarray(at, dtype=float).reshape(-1)
            if x.shape != (self.nx,):
                raise EquilibriumError(
                    f"--at has {x.size} values but {self.name} has {self.nx} states {list(self.state_names)}"
                )
        self.check_state(x)
        u = np.zeros(self.nu)
        f0 = self.rhs(x, u)
        if self.nu and np.linalg.norm(f0) > 0:
            _, B = self.jacobians(x, u)
            u = np.linalg.lstsq(B, -f0, rcond=None)[0]
        check_equilibrium(self, x, u)
        return x, u


def check_equilibrium(plant, x, u, tol: float = 1e-9) -> None:
    """Raise :class:`EquilibriumError` unless ``‖f(x, u)‖ ≤ tol (1 + ‖x‖)``."""
    r = plant.rhs(x, u)
    if not np.linalg.norm(r) <= tol * (1.0 + np.linalg.norm(x)):
        raise EquilibriumError(
            f"x = {np.round(x, 6).tolist()}: not an equilibrium of {plant.name} "
            f"(‖f(x, u)‖ = {np.linalg.norm(r):.3g} with the best input u = {np.round(u, 6).tolist()}); "
            "pass affine=True (CLI: --affine) for the affine linearization at a non-equilibrium point"
        )
