"""The sampled-data closed loop: continuous plant, digital blocks, zero-order hold.

At each sample instant ``t_k = k·dt`` the sensors measure the plant, the observer estimates
its state, the controller (under its supervisor, if any) computes a command, the actuators
shape it into the input ``u``, which is held (zero-order hold) while the plant is integrated
over the period: ``substeps`` steps of the classical RK4, or adaptive Dormand–Prince 5(4)
landing on every sample. :func:`prepare` turns the keywords of :func:`pendulab.sim.simulate` into blocks
(:mod:`pendulab.sim.blocks`); :mod:`pendulab.sim.assemble` generates the compiled loop of
that block list, which runs without Python per step (:mod:`pendulab.sim.rollout`,
:mod:`pendulab.sim.batch`), and :mod:`pendulab.sim.reference` runs the same blocks with NumPy.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import inspect
import os
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from pendulab.control.pfl import PartialFeedbackLinearization
from pendulab.control.statefeedback import StateFeedback
from pendulab.control.swingup import Supervisor
from pendulab.errors import ConfigError
from pendulab.estimation.luenberger import LuenbergerObserver
from pendulab.estimation.model_observer import ModelObserver
from pendulab.mechanics.friction import JointFriction
from pendulab.io.config import as_numbers
from pendulab.sim import assemble
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.base import Context, LoopParams
from pendulab.sim.blocks.foreign import ForeignController
from pendulab.sim.blocks.link import Link
from pendulab.sim.blocks.quantizer import Encoder
from pendulab.sim.blocks.user import UserController, UserObserver, compiled
from pendulab.sim.integrators import TABLEAUS
from pendulab.sim.result import SimulationResult

ROLE_KEYWORDS = ("controller", "observer")  # keywords that several blocks compete for (by the design's type)
BLOCK_KEYWORDS = tuple(dict.fromkeys(b.keyword for b in REGISTRY if b.keyword not in ROLE_KEYWORDS))
ORDER = {cls: i for i, cls in enumerate(REGISTRY)}  # the order blocks run in, within their role
NO_METRIC = (0, 0.0, 0.0, 0.0, 0, 0.0)  # the metric tuple of a rollout that is recorded, not scored


def vector(value, size: int, field: str) -> np.ndarray:
    """``value`` as ``size`` finite floats (a scalar is repeated)."""
    v = as_numbers(value, field)
    v = np.full(size, float(v)) if v.ndim == 0 else v
    if v.shape != (size,):
        raise ConfigError(f"{field} = {np.asarray(value).tolist()}: needs {size} values")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{field} = {v.tolist()}: every value must be finite")
    return v


def sample_count(duration: float, dt: float, recorded: int, inputs: int = 0, record_every: int = 1,
                 field: str = "duration") -> int:
    """The number of periods ``N`` of a run, after checking that its arrays fit in memory: ``recorded``
    values per kept sample (every ``record_every``-th) and ``inputs`` per sample (feed-forward,
    disturbance), 8 bytes each, at most half this machine's memory; ``field`` names the duration."""
    N = int(round(duration / dt))
    if N < 1:
        raise ConfigError(f"{field} = {duration!r} s: shorter than one sample period ({dt!r} s)")
    kept, fed = 8.0 * recorded * (N // record_every + 2), 8.0 * inputs * (N + 1)
    have = memory_bytes()
    if kept + fed > have / 2:
        what = (f"its inputs alone (feed-forward, disturbance) would need {fed / 2**30:.3g} GiB" if fed > have / 4 else
                f"its records would need {(kept + fed) / 2**30:.3g} GiB")
        hint = "shorten the run" if fed > have / 4 else (
            "shorten the run, or keep every n-th sample (record_every = n; [simulation] record_every in an "
            "experiment file)")
        raise ConfigError(f"{field} = {duration!r} s at {1.0 / dt:g} Hz is {N:.3g} samples: {what}, this machine has "
                          f"{have / 2**30:.3g} GiB; {hint}")
    return N


def memory_bytes() -> int:
    """This machine's physical memory (8 GiB where the system does not say)."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 8 * 2**30


def check_seed(seed) -> int:
    """A recorded seed: the given one, or a fresh one from the operating system."""
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % 2**32)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**63:
        raise ConfigError(f"seed = {seed!r}: must be an integer in [0, 2**63)")
    return int(seed)


@dataclass
class Loop:
    """A prepared loop: its blocks, the arrays every rollout shares, and its compiled module."""

    plant: object
    t: np.ndarray
    dt: float
    substeps: int  # fixed steps per period (0 for the adaptive integrator)
    tol: np.ndarray  # (rtol, atol) of the adaptive integrator
    FR: np.ndarray  # joint friction table (pendulab.mechanics.friction), one row per component
    L: LoopParams
    K: np.ndarray  # the controller's gain (zeros without a linear one)
    pc: np.ndarray  # the controller's model parameters (PFL, swing-up)
    config: assemble.Configuration
    meta: dict
    output_names: tuple
    record_every: int = 1  # keep every n-th sample in the records (and the last)
    notes: dict = field(default_factory=dict)

    @cached_property
    def recorded_times(self) -> np.ndarray:
        """The instants the records keep: every ``record_every``-th sample and the last."""
        N = self.t.size - 1
        m = self.record_every
        return self.t if m == 1 else self.t[np.minimum(np.arange(-(-N // m) + 1) * m, N)]

    def recorded_rows(self, fail: int) -> int:
        """How many rows of the records are complete when sample ``fail`` failed (−1: none did)."""
        if fail < 0:
            return self.recorded_times.size
        return 0 if fail == 0 else (fail - 1) // self.record_every + 1

    @property
    def blocks(self) -> tuple:
        return self.config.blocks

    @property
    def reference_only(self) -> bool:
        """A user block written in plain Python: only the reference loop can run it."""
        return any(not compiled(f) for f in self.config.injected.values())

    @cached_property
    def module(self):
        """The compiled loop of this configuration (generated and cached on first use)."""
        if self.reference_only:
            names = [k for k, f in self.config.injected.items() if not compiled(f)]
            raise ConfigError(f"{', '.join(names)} is a plain Python function: it runs in the reference loop "
                              "(pendulab.sim.simulate_reference); decorate it with numba.njit to compile it")
        return assemble.load(self.config)

    def block_arguments(self) -> list:
        """The drivers' block arguments (:func:`pendulab.sim.assemble.block_parameters`)."""
        return [value for _, value in assemble.block_parameters(self.blocks)]

    def facts(self) -> dict:
        """What the blocks tell the rig's and the board's stand-ins (:meth:`pendulab.sim.blocks.base.Block.facts`)."""
        return {k: v for b in self.blocks for k, v in b.facts().items()}

    def records(self, rows: int) -> dict[str, np.ndarray]:
        """Record arrays of ``run`` with ``rows`` rows, by name."""
        sizes = {"NX": self.plant.nx, "NU": self.plant.nu, "NY": self.config.ny, "NQ": self.notes["nq"]}
        return {name: np.empty((rows, sizes.get(w, w))) for name, w in assemble.record_widths(self.config).items()}

    def run(self, x0, p, K, pc, seed: int, records: dict, metric=NO_METRIC, score=None) -> int:
        """One rollout into ``records``; returns −1 or the first sample whose state is not finite."""
        return self.module.run_python(x0, p, K, pc, int(seed), self.dt, self.substeps, self.tol, self.record_every,
                               self.FR, self.L, *self.block_arguments(), *records.values(), metric,
                               np.empty(0) if score is None else score)


def _block_values(loop_keywords: dict) -> dict:
    unknown = [k for k in loop_keywords if k not in BLOCK_KEYWORDS]
    if unknown:
        raise ConfigError(_unknown(unknown[0]))
    return loop_keywords


def _unknown(name: str) -> str:
    allowed = sorted(f.name for f in dataclasses.fields(LoopSpec))
    hint = difflib.get_close_matches(name, allowed, n=1)
    return (f"simulate: unknown keyword {name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
            + f" (allowed: {', '.join(allowed)})")


def _build_role(role_keyword: str, value, ctx: Context, roles: tuple) -> list:
    """The blocks a design object becomes (at most one per role)."""
    if value is None:
        return []
    for cls in REGISTRY:
        if cls.keyword == role_keyword and cls.role in roles:
            block = cls.build(value, ctx)
            if block is not None:
                return [block]
    kinds = {"controller": "StateFeedback, PartialFeedbackLinearization, Supervisor, UserController or a function",
             "observer": "LuenbergerObserver, ModelObserver, UserObserver or a function"}
    raise ConfigError(f"{role_keyword} = {type(value).__name__}: not something the loop can run ({kinds[role_keyword]})")


def prepare(plant, *, duration: float, dt: float = 1e-3, substeps: int = 1, integrator: str = "rk4",
            rtol: float = 1e-8, atol: float = 1e-10,
            controller: StateFeedback | PartialFeedbackLinearization | Supervisor | UserController | Callable | None = None,
            observer: LuenbergerObserver | ModelObserver | UserObserver | ForeignController | Callable | None = None,
            feedback: str | None = None, compensate: bool = False, xhat0: ArrayLike | None = None,
            u_ff: Callable | ArrayLike | None = None, friction: JointFriction | None = None, name: str = "simulation",
            record_every: int = 1, **block_keywords) -> Loop:
    """Validate a loop description (the keywords of :func:`simulate`, :class:`LoopSpec`) and build its blocks."""
    _block_values(block_keywords)
    for field_name, value in (("duration", duration), ("dt", dt)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (np.isfinite(value) and value > 0):
            raise ConfigError(f"{field_name} = {value!r}: must be a finite number > 0 s")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigError(f"substeps = {substeps!r}: must be a whole number >= 1")
    if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise ConfigError(f"record_every = {record_every!r}: must be a whole number >= 1 (keep every n-th sample)")
    if integrator not in TABLEAUS:
        raise ConfigError(f"integrator = {integrator!r}: must be 'rk4' (fixed steps) or 'dopri5' (adaptive)")
    if not (rtol > 0 and atol > 0):
        raise ConfigError(f"rtol = {rtol!r}, atol = {atol!r}: tolerances must be > 0")
    tableau = TABLEAUS[integrator]
    nx, nu = plant.nx, plant.nu
    mechanical = hasattr(plant, "compiled")
    nq = plant.compiled.nq if mechanical else 0
    N = sample_count(duration, dt, 4 * nx + 2 * nu, nu + nq, int(record_every))
    t = np.arange(N + 1) * dt

    balance = controller.balance if isinstance(controller, Supervisor) else controller
    design = balance if hasattr(balance, "x_eq") else None
    ref = design or (observer if isinstance(observer, (LuenbergerObserver, ForeignController)) else None)
    x_ref = np.asarray(ref.x_eq, float) if ref is not None else np.zeros(nx)
    u_ref = np.asarray(ref.u_eq, float) if ref is not None else np.zeros(nu)
    if design is not None and isinstance(observer, LuenbergerObserver):
        if not (np.allclose(design.x_eq, observer.x_eq) and np.allclose(design.u_eq, observer.u_eq)):
            raise ConfigError("controller and observer were designed about different operating points")
    if getattr(design, "dt", None) is not None and abs(design.dt - dt) > 1e-12 * dt:
        raise ConfigError(f"controller designed for dt = {design.dt} s used at dt = {dt} s")
    if feedback is None:
        feedback = "estimate" if observer is not None else "state"
    if feedback not in ("state", "estimate"):
        raise ConfigError(f"feedback = {feedback!r}: must be 'state' or 'estimate'")
    if feedback == "estimate" and observer is None:
        raise ConfigError("feedback = 'estimate' needs an observer")

    if u_ff is None:
        U_ff = np.empty((N + 1, nu))
        U_ff[:] = u_ref
    elif callable(u_ff):
        U_ff = np.array([np.broadcast_to(u_ff(tk), (nu,)) for tk in t], dtype=float)
    elif np.size(u_ff) == nu:  # a constant input
        U_ff = np.tile(np.asarray(u_ff, float).reshape(nu), (N + 1, 1))
    else:
        U_ff = np.asarray(u_ff, float)
        if U_ff.size != (N + 1) * nu:
            raise ConfigError(f"u_ff has shape {U_ff.shape}: need ({N + 1}, {nu}), {nu} values or a function of t")
        U_ff = U_ff.reshape(N + 1, nu)
    if u_ff is not None and not np.all(np.isfinite(U_ff)):
        raise ConfigError("u_ff: every feed-forward input must be finite")

    Cm = np.asarray(observer.C if hasattr(observer, "C") else plant.C, float)
    ctx = Context(plant, float(dt), t, nx, nu, nq, x_ref, u_ref, ny=Cm.shape[0], C=Cm, controller=balance, observer=observer)
    if xhat0 is not None:
        ctx.notes["xhat0"] = vector(xhat0, nx, "initial_estimate")
    ctx.notes["compensate"] = bool(compensate)
    ctx.notes["measurement_delay"] = block_keywords.get("measurement_delay") or 0  # what a predicting observer spans

    blocks = _build_role("observer", observer, ctx, ("observer",))
    blocks += _build_role("controller", controller, ctx, ("supervisor",)) if isinstance(controller, Supervisor) else []
    blocks += _build_role("controller", balance, ctx, ("controller",))
    for cls in REGISTRY:
        if cls.keyword in BLOCK_KEYWORDS and block_keywords.get(cls.keyword) is not None:
            block = cls.build(block_keywords[cls.keyword], ctx)
            blocks += [block] if block is not None else []
    blocks.sort(key=lambda b: ORDER[type(b)])
    if compensate and not any(b.compensates for b in blocks):
        raise ConfigError("compensate = true needs a partial-feedback-linearization controller and a sliding-mode "
                          "observer with an uncertainty filter (wc > 0)")
    continuous = [b for b in blocks if b.continuous.size]
    if continuous and tableau.error is not None:
        raise ConfigError(f"a model-copy observer runs in the plant's fixed-step stages: use integrator = 'rk4', "
                          f"not {integrator!r}")

    FR = np.zeros((0, 9))
    if friction is not None:
        if not mechanical:
            raise ConfigError(f"{plant.name} is a linear model: joint friction needs a mechanical plant")
        FR = np.ascontiguousarray(friction.table(list(plant.output_names)))
    nzf = int(np.sum(FR[:, 2] >= 0)) if FR.size else 0
    wrap = ctx.notes.get("wrap", np.zeros(nx))
    L = LoopParams(np.ascontiguousarray(x_ref), np.ascontiguousarray(u_ref), np.ascontiguousarray(U_ff),
                   np.ascontiguousarray(Cm), np.ascontiguousarray(Cm @ x_ref), feedback == "estimate",
                   np.ascontiguousarray(wrap, dtype=float))
    injected = {g: f for b in blocks for g, f in b.functions.items()}
    config = assemble.Configuration(plant.code, tuple(blocks), tableau, nx + nzf, FR.shape[0] > 0, Cm.shape[0],
                                    decimated=record_every > 1, injected=injected)
    K = np.ascontiguousarray(getattr(balance, "K", np.zeros((nu, nx))), dtype=float)
    pc = np.asarray(ctx.notes.get("pc", plant.p), float)
    meta = {
        "name": name,
        "plant": plant.describe(),
        "model": plant.reference,
        "parameter_set": getattr(getattr(plant, "params", None), "name", None),
        "dt": float(dt),
        "substeps": int(substeps),
        "integrator": integrator,
        "tolerances": [rtol, atol] if tableau.error is not None else None,
        "duration": float(N * dt),
        "noise_std": [0.0] * Cm.shape[0],
        "encoder_resolution": 0.0,
        "u_min": [-np.inf] * nu,
        "u_max": [np.inf] * nu,
        "feedback": feedback,
        "compensate": bool(compensate),
        "disturbance_peak": 0.0,
        "friction": None if friction is None else friction.as_dict(),
        "x_ref": x_ref.tolist(),
        "u_ref": u_ref.tolist(),
        "wrap": wrap.tolist() if "wrap" in ctx.notes else None,
        "controller": None,
        "observer": None,
        "blocks": [b.key for b in blocks],
        "record_every": int(record_every),
        "angular_states": [n for n, a in zip(plant.state_names, plant.angular) if a],
        "state_units": list(plant.state_units),
        "input_units": list(plant.input_units),
    }
    for b in blocks:
        meta.update(b.meta)
    if isinstance(controller, Supervisor):
        meta["controller"] = meta.pop("supervisor")
    same_outputs = Cm is plant.C or np.array_equal(Cm, plant.C)
    out_names = tuple(plant.output_names) if same_outputs else tuple(f"y{i + 1}" for i in range(Cm.shape[0]))
    return Loop(plant, t, float(dt), int(substeps) if tableau.error is None else 0, np.array([rtol, atol], float),
                FR, L, K, pc, config, meta, out_names, int(record_every), {**ctx.notes, "nq": nq})


LOOP_DOCS = {  # what each of the loop's own keywords (prepare's) means, for simulate's docstring
    "duration": "Run length, s.",
    "dt": "Sample period, s.",
    "substeps": "Classical RK4 steps per period (integrator 'rk4').",
    "integrator": "'rk4': substeps classical RK4 steps per period; 'dopri5': adaptive Dormand–Prince 5(4) with "
                  "tolerances rtol, atol, landing exactly on every sample instant.",
    "rtol": "Relative tolerance of 'dopri5'.",
    "atol": "Absolute tolerance of 'dopri5'.",
    "controller": "u = u_ff − K (x̂ − x_eq) (or the PFL law, or swing-up under its supervisor); a function "
                  "f(t, x, y, z, u) is a user controller (pendulab.sim.blocks.user); without one u = u_ff.",
    "observer": "Runs in the loop; the controller uses its estimate unless feedback = 'state'. A sliding-mode "
                "observer with a filter also records the uncertainty estimate γ̂; a function f(t, y, u, xhat) is a "
                "user observer.",
    "feedback": "What the controller feeds back with an observer: 'estimate' (its default) or 'state'.",
    "compensate": "Feed the sliding-mode observer's γ̂ to a partial-feedback-linearization controller (thesis B "
                  "§5.4).",
    "xhat0": "The observer's initial estimate (default: the operating point).",
    "u_ff": "Feed-forward input (absolute): a function t -> u, an array (N+1, nu) or (nu,); default the "
            "operating-point input.",
    "friction": "Friction components per joint (pendulab.mechanics.friction), on top of the parameter set's own "
                "viscous/Coulomb terms.",
    "name": "Recorded in the result's meta.",
    "record_every": "Keep every n-th sample in the result (the loop runs every sample).",
}


class _Spec:
    """What every LoopSpec does (the class itself is built from the block list below)."""

    @classmethod
    def of(cls, keywords: dict) -> "LoopSpec":
        """The spec of ``keywords``; a ConfigError names an unknown one (and the nearest it may mean)."""
        if not isinstance(keywords, dict):
            raise ConfigError(f"LoopSpec.of({keywords!r}): needs a dict of simulate's keywords")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = [k for k in keywords if k not in names]
        if unknown:
            raise ConfigError(_unknown(unknown[0]))
        if "duration" not in keywords:
            raise ConfigError("simulate: duration (s) is required")
        return cls(**keywords)

    def keywords(self) -> dict:
        """The keywords this spec gives (the ones not at their default), for ``simulate(plant, x0, **...)``."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.default is dataclasses.MISSING or getattr(self, f.name) is not f.default}


def _type(expression: str, names: dict, owner: str):
    """The type ``expression`` names; a TypeError naming ``owner`` if it names none."""
    try:
        tree = ast.parse(expression, mode="eval")
        odd = next((n for n in ast.walk(tree) if not isinstance(n, TYPE_NODES) or (
            isinstance(n, ast.Constant) and n.value is not None) or (isinstance(n, ast.BinOp) and not isinstance(
            n.op, ast.BitOr))), None)
        if odd is not None:
            raise SyntaxError(f"{type(odd).__name__} in it")
        return eval(compile(tree, owner, "eval"), names)  # noqa: S307 - names, | and [] only, checked above
    except Exception as e:  # noqa: BLE001 - whatever it raises, the declaration is what is wrong
        raise TypeError(f"{owner} = {expression!r}: not a type expression (names joined by |, with [...]) over the "
                        f"builtins, pendulab.sim.loop's names and {sorted(BLOCK_TYPES)} ({type(e).__name__}: {e})") from None


TYPE_NODES = (ast.Expression, ast.Name, ast.Load, ast.Attribute, ast.Subscript, ast.BinOp, ast.BitOr, ast.Tuple,
              ast.List, ast.Constant)  # what a type expression is made of (a constant: None)


def _loop_spec() -> type:
    """LoopSpec: prepare's own keywords (their types and defaults from its signature, their meanings from
    :data:`LOOP_DOCS`), then each block keyword of the registry (its block's ``keyword_doc``, default None)."""
    names = {**globals(), **BLOCK_TYPES}
    fields = []
    for name, par in inspect.signature(prepare).parameters.items():
        if par.kind is inspect.Parameter.KEYWORD_ONLY:
            default = dataclasses.MISSING if par.default is inspect.Parameter.empty else par.default
            fields.append((name, _type(par.annotation, names, f"prepare's {name}"),
                           dataclasses.field(default=default, metadata={"doc": LOOP_DOCS[name], "type": par.annotation})))
    for keyword in BLOCK_KEYWORDS:
        block = next((b for b in REGISTRY if b.keyword == keyword and b.keyword_doc), None)
        kind, doc = block.keyword_doc if block is not None else ("object", "")
        fields.append((keyword, _type(kind, names, f"block {getattr(block, 'key', keyword)!r}: keyword_doc"),
                       dataclasses.field(default=None, metadata={"doc": doc, "type": kind})))
    doc = ("The keywords of :func:`pendulab.sim.simulate`, typed: the loop's own and each registered block's "
           "(``Block.keyword``), built from the block list, so that simulate's signature and docstring list "
           "what it takes. ``LoopSpec.of(keywords)`` checks a dict of them; ``spec.keywords()`` gives them back.")
    return dataclasses.make_dataclass("LoopSpec", fields, bases=(_Spec,), frozen=True, kw_only=True,
                                      namespace={"__doc__": doc, "__module__": __name__})


BLOCK_TYPES = {"ArrayLike": ArrayLike, "Callable": Callable, "Encoder": Encoder, "Link": Link}  # the names the
# blocks' keyword types use (Block.keyword_doc)
LoopSpec = _loop_spec()


def loop_signature(fn) -> inspect.Signature:
    """``fn``'s signature with its ``**loop`` spelled out as :class:`LoopSpec`'s keywords."""
    own = [p for p in inspect.signature(fn).parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    spec = [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, annotation=f.metadata["type"],
                              default=inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default)
            for f in dataclasses.fields(LoopSpec)]
    return inspect.signature(fn).replace(parameters=own + spec)


def loop_doc(indent: int = 4) -> str:
    """LoopSpec's keywords as numpydoc parameters (name : type, then the meaning)."""
    pad = " " * indent
    out = [f"{f.name} : {f.metadata['type']}\n" + textwrap.fill(f.metadata["doc"], 108 - indent, initial_indent=pad + "    ",
                                                    subsequent_indent=pad + "    ")
           for f in dataclasses.fields(LoopSpec)]
    return f"\n{pad}".join(out)


def result_of(loop: Loop, rec: dict, rows: int, meta: dict) -> SimulationResult:
    """The result of a rollout whose records hold ``rows`` samples."""
    plant = loop.plant
    kept = {key: r for b in loop.blocks if b.records for key, r in b.reported().items()}  # as each block declares
    return SimulationResult(
        t=loop.recorded_times[:rows], x=rec["X"][:rows], xhat=rec["XH"][:rows] if "XH" in rec else None, u=rec["U"][:rows],
        y=rec["Y"][:rows], state_names=tuple(plant.state_names), input_names=tuple(plant.input_names),
        output_names=loop.output_names, meta=meta,
        records={r.name: rec[key][:rows, 0] if r.width == 1 else rec[key][:rows] for key, r in kept.items()},
        record_info={r.name: r for r in kept.values()})
