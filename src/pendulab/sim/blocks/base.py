"""The block contract of the sampled-data loop.

A block is one piece of the loop: a sensor, an actuator, an observer, a controller, a
supervisor or a disturbance. It declares

- its **parameters**: a ``typing.NamedTuple`` of named, typed fields (arrays, floats, ints),
  which the compiled loop reads by name (``P.u_max``);
- its **discrete state** ``Z`` (a float vector, or a NamedTuple of arrays, updated at the
  samples) and, for a block
  integrated with the plant between samples (a model-copy observer), its **continuous
  state** ``S``;
- its **hooks**: small compiled functions (:func:`kernel`) that the loop calls at fixed
  phases of every sample; a hook's parameter names say which loop signals it reads and
  writes (:data:`SIGNALS`), so the generator knows what to pass;
- the ``simulate`` keyword and experiment-file entries that configure it.

The reference loop and the twin board run the same hooks as Python (:mod:`pendulab.sim.interpreted`); a block
whose NumPy reference earns its place as an independent check says :attr:`Block.independent` and writes it.

Phases of sample ``k`` (:mod:`pendulab.sim.assemble` emits them in this order):

1. ``sample``: sensors (in chain order) turn ``y = C x`` into the measurement; the
   observer forms ``xh`` and ``e``; the loop sets ``d = e`` (or ``x − x_ref``); the
   supervisor adjusts ``d``; the controller writes ``v`` (without one: ``v = u_ff[k]``);
2. ``command``: the observer (an exported controller that also estimates, :mod:`.foreign`)
   or the supervisor may replace ``v``; the loop sets ``u = v`` and the actuators
   (in chain order) transform ``u``, the input applied over the coming period;
3. ``update`` (not after the last sample): discrete state updates, the period's disturbance;
4. ``derivative``: continuous states, integrated with the plant in the same stages;
5. ``after``: what needs the state at the end of the period.

Kernels may use the compile-time constants of the generated module: ``NX`` (plant
states without friction states), ``NU``, ``NQ``, ``NY``, and the plant module's functions
(``plant_rhs``, ``mass``, ``energy``, ``pfl_input``, ...).
"""

from __future__ import annotations

import functools
import typing
from dataclasses import dataclass, field

import numpy as np

from pendulab.errors import ConfigError
from pendulab.sim.kernels import hook_arguments, kernel, kernel_source

__all__ = ["Block", "Context", "IntArray", "LoopParams", "PHASES", "PLACEMENTS", "ROLES", "Record", "SIGNALS",
           "check_number", "hook_arguments", "kernel", "kernel_source", "per_channel", "record"]

ROLES = ("sensor", "observer", "supervisor", "controller", "actuator", "disturbance")
PLACEMENTS = ("board", "plant")  # where a block runs on a rig: in the controller, or in the world it controls
PHASES = ("sample", "command", "update", "derivative", "after")

SIGNALS = {
    "k": "sample index",
    "r": "record row of sample k (0 in batches, which keep the latest sample only)",
    "ts": "sample period, s",
    "seed": "noise seed of the rollout",
    "x": "plant state [q, q̇, actuator states] (then friction states)",
    "y": "measurement, NY values in the units of the measured states",
    "xh": "state estimate, absolute (NX)",
    "e": "estimate minus the operating point x_ref (NX)",
    "d": "the deviation the controller feeds back (NX)",
    "v": "controller command (NU), before the actuator chain",
    "u": "input applied over the period (NU), after the actuator chain",
    "w": "generalized disturbance force on the joints over the period (NQ), N·m",
    "gh": "uncertainty estimate on the joints (NQ), N·m",
    "L": "the loop's own parameters (LoopParams)",
    "p": "plant parameter vector of the rollout",
    "K": "controller gain of the rollout (NU × NX)",
    "pc": "parameters of the controller's own model of the plant (PFL, swing-up)",
    "wm": "plant scratch matrix",
    "wv": "plant scratch vector",
    "xt": "plant state at an integrator stage (derivative hooks)",
    "tau": "time since the sample instant, s (derivative hooks)",
    "out": "derivative of S (derivative hooks)",
    "P": "the block's parameters",
    "Z": "the block's discrete state",
    "S": "the block's continuous state",
}


class LoopParams(typing.NamedTuple):
    """What every loop has: operating point, feed-forward input, output map."""

    x_ref: np.ndarray  # operating point the loop regulates to (NX)
    u_ref: np.ndarray  # its input (NU)
    u_ff: np.ndarray  # feed-forward input per sample, absolute ((N + 1) × NU)
    Cm: np.ndarray  # measured outputs y = Cm x (NY × NX)
    y_eq: np.ndarray  # Cm x_ref
    feedback_estimate: bool  # the controller feeds back the estimate (else the true state)
    wrap: np.ndarray  # period per state of the deviations the batch score takes (2π for winding angles; 0: none)


def record(cls, **values):
    """A ``cls`` (NamedTuple) with every value converted to its annotated type: float arrays
    contiguous ``float64`` (``IntArray`` fields ``int64``), floats, ints, bools."""
    hints = _fields(cls)
    out = {}
    for name, kind in hints.items():
        v = values[name]
        if kind is np.ndarray:
            v = np.ascontiguousarray(v, dtype=float)
        elif kind is IntArray:
            v = np.ascontiguousarray(v, dtype=np.int64)
        elif kind in (float, int, bool):
            v = kind(v)
        out[name] = v
    unknown = set(values) - set(hints)
    if unknown:
        raise TypeError(f"{cls.__name__}: no fields {sorted(unknown)}")
    return cls(**out)


def check_number(value, field: str, rule: str, ok, whole: bool = False):
    """``value`` as an int (``whole``) or a float, if it is one (not a bool) and ``ok(value)``; otherwise a
    ConfigError ``field = value: must be rule``."""
    kinds = (int, np.integer) if whole else (int, float, np.integer, np.floating)
    if isinstance(value, bool) or not isinstance(value, kinds) or not ok(value):
        raise ConfigError(f"{field} = {value!r}: must be {rule}")
    return int(value) if whole else float(value)


def per_channel(value, size: int, field: str) -> np.ndarray:
    """``value`` (one number for every channel, or one per channel) as ``size`` floats; a ConfigError
    ``field = value: needs size values`` otherwise."""
    try:
        v = np.asarray(0.0 if value is None else value, float)
    except (TypeError, ValueError):
        raise ConfigError(f"{field} = {value!r}: must be a number or a list of numbers") from None
    v = np.full(size, float(v)) if v.ndim == 0 else v
    if v.shape != (size,):
        raise ConfigError(f"{field} = {np.asarray(value).tolist()}: needs {size} values (or one for all)")
    return v


@functools.cache
def _fields(cls) -> dict:
    return typing.get_type_hints(cls)


class IntArray(np.ndarray):
    """Annotation of an integer array field (indices) in a block's parameters."""


@dataclass
class Context:
    """What a block's ``build`` may read: the plant and the loop being prepared."""

    plant: object
    dt: float
    t: np.ndarray  # sample instants, s
    nx: int
    nu: int
    nq: int  # generalized coordinates (disturbance channels)
    x_ref: np.ndarray
    u_ref: np.ndarray
    ny: int = 0
    C: np.ndarray | None = None  # the measurement matrix, y = C x
    controller: object = None  # the balancing controller (a supervisor's, or the controller itself)
    observer: object = None
    notes: dict = field(default_factory=dict)  # what earlier blocks tell later ones (e.g. "gamma_hat")


@dataclass(frozen=True)
class Record:
    """A signal a block records at every sample: ``width`` values ("NX", "NY", "NQ", "NU" or a number), kept in the
    result as ``name`` (``SimulationResult.records[name]``, one column when ``width`` is 1), written to
    ``trajectory.csv`` as ``columns`` (a name per value, or a pattern with ``{output}`` for one per measured
    channel; none: kept in memory only) in ``unit`` (a unit, or "force": the generalized force on that channel's
    coordinate, N m or N)."""

    width: str | int
    name: str
    columns: tuple | str = ()
    unit: str = ""


class Block:
    """A configured block: its parameters, initial states and what it records in the result.

    Subclasses set the class attributes below and implement :meth:`build`.
    """

    key: typing.ClassVar[str]  # registry name, also the prefix of its arguments in the generated loop
    role: typing.ClassVar[str]  # one of ROLES
    placement: typing.ClassVar[str]  # one of PLACEMENTS: "board", a part of the controller (exported to C, run
    # by a host), or "plant", a part of the rig the controller runs on (simulated, never exported)
    title: typing.ClassVar[str]  # what it is, in a few words ("encoder quantization"), for exports and reports
    feeds_observer: typing.ClassVar[bool] = False  # a plant-side actuator the board knows: its observer's input
    # is the command as it reaches the plant, through this block (an input delay, a PWM bridge)
    exportable: typing.ClassVar[bool] = True  # a board-side block whose hooks the C export translates
    compensates: typing.ClassVar[bool] = False  # a controller that can cancel the observer's uncertainty estimate
    # γ̂ (simulate's compensate = true)
    keyword: typing.ClassVar[str | None] = None  # the keyword of pendulab.sim.simulate that configures it
    keyword_doc: typing.ClassVar[tuple[str, str] | None] = None  # (type, meaning) of that keyword: its type a Python
    # type expression (LoopSpec's field, resolved in pendulab.sim.loop), both in simulate's signature and docstring
    # (the role keywords controller and observer are the loop's own)
    schema: typing.ClassVar[dict] = {}  # experiment-file entries {table: {key: Key}} (pendulab.io.config.Key)
    hooks: typing.ClassVar[dict] = {}  # phase -> kernel
    ports: typing.ClassVar[dict] = {}  # hook parameter -> the loop signal it is bound to (a delay's "s": "y" or "u")
    helpers: typing.ClassVar[tuple] = ()  # further kernels the hooks call
    records: typing.ClassVar[dict] = {}  # record name (as the loop's argument) -> Record
    tunable: typing.ClassVar[tuple] = ()  # parameter fields a board takes from its host between runs (gains,
    # limits): the exported C holds them in RAM; the rest (the model, the structure) is compiled in
    binds: typing.ClassVar[bool] = False  # its hooks call functions an instance binds (``functions``): they are
    # compiled in the loop module, not in the kernel library every loop of a plant shares
    functions: dict = {}  # global name -> function its hooks call (user code; bound into the loop module)
    independent: typing.ClassVar[bool] = False  # the reference loop runs its ``ref_*`` methods, a NumPy reference
    # written apart from its kernels (an independent check), instead of its kernels as Python: ``ref_start()``
    # (its states), then ``ref_<phase>(z, s)`` per hook (``ref_derivative(z, s, S, xt, tau, out)`` writes ``out``)

    def __init__(self, params, state=None, continuous=None, meta: dict | None = None):
        self.params = params
        if state is None:
            state = np.zeros(0)
        self.state = state if isinstance(state, tuple) else np.ascontiguousarray(state, dtype=float)
        self.continuous = np.zeros(0) if continuous is None else np.ascontiguousarray(continuous, dtype=float)
        self.meta = meta or {}

    @classmethod
    def build(cls, value, ctx: Context) -> "Block | None":
        """The block for keyword ``value``, or None when the value means "absent"."""
        raise NotImplementedError

    @classmethod
    def from_config(cls, cfg: dict):
        """The keyword value an experiment file gives (its ``schema`` entries), or None."""
        return None

    def export_refusal(self) -> str | None:
        """Why this board-side block, as configured, cannot run as C on a board (None: it can)."""
        return None if self.exportable else f"block {self.key!r} ({self.role}) has no C export"

    @classmethod
    def signals(cls) -> set:
        """The loop signals and records its hooks take, its ports resolved (a delay on ``u`` takes ``u``)."""
        return {cls.ports.get(a, a) for f in cls.hooks.values() for a in hook_arguments(f)}

    def facts(self) -> dict:
        """What this block tells the back-ends that stand in for the rig or the board (the twin, the host, the
        firmware, the C export's report), by fact: ``encoder_resolution`` (rad per count, per measured channel),
        ``input_delay`` (samples), ``input_limits`` (``(u_min, u_max)``), ``bridge`` (the PWM block: its
        ``params.supply`` and ``applied(u)``), ``link`` (the host ↔ board link block). They ask for a fact, never
        for a block by its key."""
        return {}

    def reported(self) -> dict:
        """The records the result keeps, by record name (default: every one of :attr:`records`)."""
        return self.records

    @property
    def reads_plant(self) -> bool:
        """Whether the block reads the plant's true state (a simulation-only oracle no rig provides)."""
        return False

    @property
    def k_period(self) -> int:
        """How the hooks use the sample index ``k`` once it is past every window: only modulo this period
        (a ring of readings), 1 if not at all. A board's sample counter wraps by a multiple of it."""
        return 1

    def signature(self) -> tuple:
        """What fixes the generated code besides the plant: the block and the shapes of its states."""
        shapes = tuple(np.shape(a) for a in self.state) if isinstance(self.state, tuple) else self.state.shape
        return self.key, shapes, self.continuous.shape
