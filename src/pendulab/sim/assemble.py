"""Generate the compiled loop of one configuration from its block list (cached on disk).

A configuration is a plant module, an ordered list of blocks and an integrator. Its loop
module holds the kernels (:mod:`pendulab.sim.kernels`, the blocks' hooks), the integrator
step written out from its tableau (:mod:`pendulab.sim.integrators`), and four drivers:

- ``run``: one rollout, recording every sample (or, with one-row records, scoring it); it
  allocates the scratch and runs the samples in ``run_samples`` (``lanes`` likewise), compiled
  without reference counting where nothing it calls allocates (:attr:`Configuration.borrows`);
- ``batch``: a chunk of rollouts, each scored on the fly, without the GIL: :func:`pendulab.sim.batch.run_prepared`
  runs the chunks on a thread per core (as fast as Numba's ``prange``, and a fraction of its compile time);
- ``lanes`` / ``lanes_batch``: for open chains with a fixed-step integrator, no joint
  friction and no continuous block state, ``LANES`` rollouts advanced in lock-step, the
  sines of their angles by SIMD; per rollout the same arithmetic as ``run``, bit for bit;
- ``observe`` (observer-only configurations, :mod:`pendulab.sim.replay`): the observer over
  a recorded run;
- ``host_step`` (host configurations, :class:`pendulab.rig.HostLoop`): one sample of the
  decision blocks on a measurement, the lines ``run`` executes between measuring and actuating.

A configuration pays only for its blocks: the drivers call each block's hooks in the order
of :mod:`pendulab.sim.blocks.base`, sized by compile-time constants. The module's file is
named by a hash of its own source, so any change to a block, a kernel, the generator or the
plant's code regenerates it.
"""

from __future__ import annotations

import ast
import builtins
import dis
import functools
import hashlib
import sys
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from pendulab.mechanics.codegen import HEADER, cache_root, cached_module
from pendulab.sim import kernels
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.base import Block, hook_arguments, kernel_source
from pendulab.sim.integrators import Tableau, adaptive_interval_source, fixed_step_lines
from pendulab.sim.schedule import (ACTUATE, DEVIATION, FEEDFORWARD, MEASURE, RECORD_U, RECORD_Y, Hook, Schedule,
                                   observer_of)
from pendulab.version import __version__

LOOP_NAMES = {"k", "r", "ts", "seed", "x", "y", "e", "xh", "d", "v", "u", "w", "gh", "L", "p", "K", "pc", "wm", "wv"}
STAGE_NAMES = {"xt", "tau", "out", "S"}


@dataclass
class Configuration:
    """What fixes a loop's code: the plant module, the blocks (in registry order), the integrator."""

    code: ModuleType  # the plant's generated module
    blocks: tuple  # Block instances
    tableau: Tableau
    nxp: int  # integrated plant states: NX plus the joint-friction states
    friction: bool  # joint friction table present
    ny: int
    decimated: bool = False  # the records keep every m-th sample (and the sensors then run in the loop)
    observe_only: bool = False  # the observer alone, over recorded runs (pendulab.sim.replay)
    host: bool = False  # the decision blocks alone, stepped on measured samples (pendulab.rig.HostLoop)
    injected: dict = field(default_factory=dict)  # user functions bound into the module

    def signature(self) -> tuple:
        """What the generated source depends on besides the code of pendulab itself."""
        return (self.code.__name__, tuple(b.signature() for b in self.blocks), self.tableau.name, self.nxp,
                self.friction, self.ny, self.decimated, self.observe_only, self.host)

    @functools.cached_property
    def schedule(self) -> Schedule:
        """The order the blocks run in (:mod:`pendulab.sim.schedule`)."""
        return Schedule(self.blocks)

    @property
    def observer(self):
        """The loop's observer (or None): read on every rollout, so without building the schedule."""
        return observer_of(self.blocks)

    @property
    def continuous(self) -> list:
        return [b for b in self.blocks if b.continuous.size]

    @property
    def consumes_y(self) -> bool:
        """Whether the measurement is formed during the run: a block other than the sensors reads it, or
        the records keep only some samples (otherwise the sensors run after it, over the records)."""
        return self.decimated or any("y" in b.signals() for b in self.blocks if b.role != "sensor")

    @property
    def borrows(self) -> bool:
        """Whether the sample loops are compiled without reference counting (``run_samples``,
        ``lanes_samples``): every pendulab function they call either borrows too or, if it
        allocates, says ``**COUNTED``; a user function might allocate without saying so."""
        return not self.injected

    @property
    def lock_step(self) -> bool:
        """Whether batches of this configuration can advance in lock-step lanes."""
        return (self.tableau.error is None and hasattr(self.code, "trig_args") and not self.friction
                and not self.continuous and all(isinstance(b.state, np.ndarray) for b in self.blocks)
                and not self.observe_only and not self.host)


# --- naming ---------------------------------------------------------------------------------


def _arg(block: Block, name: str, stage: dict | None = None) -> str:
    """The generated expression passed for a hook parameter ``name`` of ``block``."""
    if name == "P":
        return f"P_{block.key}"
    if name == "Z":
        return f"Z_{block.key}"
    name = block.ports.get(name, name)  # a port: the signal this block is bound to
    if stage is not None and name in stage:
        return stage[name]
    if name == "S":
        return f"S_{block.key}"
    if name in block.records or name in LOOP_NAMES or name in STAGE_NAMES:
        return name
    raise ValueError(f"block {block.key}: hook parameter {name!r} is not a loop signal "
                     f"({', '.join(sorted(LOOP_NAMES | STAGE_NAMES))}) nor one of its records")


def _call(block: Block, phase: str, stage: dict | None = None) -> str:
    f = block.hooks[phase]
    return f"{f.__name__}({', '.join(_arg(block, a, stage) for a in hook_arguments(f))})"


def block_parameters(blocks) -> list[tuple[str, object]]:
    """The drivers' arguments for ``blocks``, by name and value: each block's parameters (one NamedTuple), its
    initial discrete state and, if it has one, its continuous state. The generated signatures take the names,
    the callers pass the values, from this one list."""
    out = []
    for b in blocks:
        out += [(f"P_{b.key}", b.params), (f"Z0_{b.key}", b.state)]
        out += [(f"S0_{b.key}", b.continuous)] if b.continuous.size else []
    return out


def block_args(cfg: Configuration) -> list[str]:
    """The names of :func:`block_parameters`, in the drivers' signatures."""
    return [name for name, _ in block_parameters(cfg.blocks)]


def record_names(cfg: Configuration) -> list[str]:
    """Records of ``run`` after X: XH (with an observer), U, Y, then the blocks' own."""
    names = ["X"] + (["XH"] if cfg.observer is not None else []) + ["U", "Y"]
    for b in cfg.blocks:
        names += list(b.records)
    return names


def record_widths(cfg: Configuration) -> dict:
    """The width of each record, as a constant of the generated module ("NX", ...) or a number."""
    widths = {"X": "NX", "XH": "NX", "U": "NU", "Y": "NY"}
    for b in cfg.blocks:
        widths.update({name: r.width for name, r in b.records.items()})
    return {name: widths[name] for name in record_names(cfg)}


def _one_row_records(cfg: Configuration) -> list[str]:
    """Allocation of one-row records, for rollouts that are scored, not recorded."""
    return [f"{name} = np.empty((1, {w}))" for name, w in record_widths(cfg).items()]


def _stateful(cfg: Configuration) -> list:
    """The blocks whose hooks read or write a discrete state."""
    return [b for b in cfg.blocks if any("Z" in hook_arguments(f) for f in b.hooks.values())]


def _copy_state(name: str, value) -> str:
    """Source copying an initial state (an array, or a NamedTuple of arrays) into a rollout's own."""
    if isinstance(value, tuple):
        fields = ", ".join(f"{name.replace('Z_', 'Z0_')}.{f}.copy()" for f in value._fields)
        return f"{name} = {type(value).__name__}({fields})"
    return f"{name} = {name.replace('Z_', 'Z0_').replace('S_', 'S0_')}.copy()"


def _indent(lines, n: int) -> list[str]:
    return [" " * n + ln for ln in lines]


# --- the phases of a sample -----------------------------------------------------------------


def _driver(name: str, sig: list[str], doc: str, prelude: list[str], loop: list[str], cache: bool,
            borrowed: bool, python: bool = False) -> str:
    """``name(sig)``: allocates its scratch (``prelude``), then runs ``loop`` in ``name_samples``.

    The sample loop only reads and writes arrays that ``name`` owns, so with ``borrowed``
    (:attr:`Configuration.borrows`) it is compiled without reference counting
    (:mod:`pendulab.mechanics.jitflags`): its views of the parameter rows and of the blocks'
    records cost no atomic instructions per sample. ``python``: also ``name_python``, the same
    allocations run by NumPy, for a caller in Python: it compiles ``name_samples`` alone (Numba's
    array constructors and an allocating driver take as long to compile as the sample loop itself).
    """
    tree = ast.parse("\n".join(prelude))
    scratch = [t.id for node in tree.body if isinstance(node, ast.Assign) for t in node.targets
               if isinstance(t, ast.Name)]
    args = sig + [n for n in dict.fromkeys(scratch) if n not in sig]
    flags = ", **BORROWED" if borrowed else ""
    outer = [f"def {name}({', '.join(sig)}):", "    " + doc, *_indent(prelude, 4),
             f"    return {name}_samples({', '.join(args)})"]
    twin = ([f"def {name}_python({', '.join(sig)}):", f'    """{name} called from Python: its allocations by NumPy."""',
             *_indent(prelude, 4), f"    args = ({', '.join(args)},)", f"    ensure_compiled({name}_samples, args)",
             f"    return {name}_samples(*args)", "", ""] if python else [])
    return "\n".join([f'@njit(cache={cache}, error_model="numpy")', *outer, "", "", *twin,
                      f'@njit(cache={cache}, error_model="numpy"{flags})', f"def {name}_samples({', '.join(args)}):",
                      *_indent(loop, 4)]) + "\n"


def sample_lines(cfg: Configuration) -> list[str]:
    """Sample and command phases at sample ``k`` into record row ``r``, as :attr:`Configuration.schedule` orders
    them: measurement, decision, actuators; records X, Y, XH, U."""
    lines = ["for i in range(NX):", "    X[r, i] = x[i]"]
    if cfg.consumes_y:  # Y: the reading as the rig's sensors deliver it, before the board's own (a filter)
        lines += _steps(cfg, cfg.schedule.measurement)
    lines += decision_lines(cfg)
    return lines + _steps(cfg, cfg.schedule.actuation)


def decision_lines(cfg: Configuration) -> list[str]:
    """From the measurement ``y`` to the command ``v`` (:attr:`pendulab.sim.schedule.Schedule.decision`): estimate
    (record XH), deviation, supervisor, controller, the observer's and supervisor's command hooks. The
    simulation's ``run`` and the host's ``host_step`` both emit these lines."""
    return _steps(cfg, cfg.schedule.decision)


def phase_lines(cfg: Configuration, phase: str) -> list[str]:
    return _steps(cfg, cfg.schedule.phase(phase))


SIGNAL_LINES = {  # the generated loop's lines for the schedule's signal steps (the host's: y is given, u is its)
    MEASURE: ["linear_output(L.Cm, x, y)"],
    RECORD_Y: ["for i in range(NY):", "    Y[r, i] = y[i]"],
    FEEDFORWARD: ["for j in range(NU):", "    v[j] = L.u_ff[k, j]"],
    ACTUATE: ["for j in range(NU):", "    u[j] = v[j]"],
    RECORD_U: ["for j in range(NU):", "    U[r, j] = u[j]"],
}


def _steps(cfg: Configuration, steps) -> list[str]:
    """The generated lines of schedule ``steps`` (:mod:`pendulab.sim.schedule`), for the loop (or, with
    ``cfg.host``, the host's step: the measurement is given, nothing is recorded, and the board's actuators,
    its saturation, turn ``v`` into the command ``cmd`` it sends)."""
    lines = []
    for step in steps:
        if isinstance(step, Hook):  # the host's actuators shape its command, not the input the plant receives
            host_command = cfg.host and step.block.role == "actuator"
            lines.append(_call(step.block, step.phase, {"u": "cmd"} if host_command else None))
        elif cfg.host and step == ACTUATE:
            lines += ["for j in range(NU):", "    cmd[j] = v[j]"]
        elif step == DEVIATION:
            if cfg.observer is not None:
                lines += ["for i in range(NX):", "    XH[r, i] = xh[i]",
                          "    d[i] = e[i] if L.feedback_estimate else x[i] - L.x_ref[i]"]
            else:
                lines += ["for i in range(NX):", "    d[i] = x[i] - L.x_ref[i]"]
        elif not (cfg.host and step in (MEASURE, RECORD_Y, RECORD_U)):
            lines += SIGNAL_LINES[step]
    return lines


def _stage_derivative_source(cfg: Configuration, cache: bool) -> tuple[str, list[str]]:
    """An out-of-line function evaluating the plant (with friction) and every continuous block at
    one stage; returns its source and its parameter list (for the call)."""
    params = ["xt"] + [f"st_{b.key}" for b in cfg.continuous] + ["tau", "u", "w", "p", "FR"]
    body = ["loop_rhs(xt, u, w, p, FR, kx, wm, wv, fw)"]
    extra = []
    for b in cfg.continuous:
        stage = {"S": f"st_{b.key}", "out": f"k_{b.key}"}
        body.append(_call(b, "derivative", stage))
        for a in hook_arguments(b.hooks["derivative"]):
            name = _arg(b, a, stage)
            if name not in params and name not in extra and name not in ("kx", "wm", "wv", "fw", f"k_{b.key}"):
                extra.append(name)
    params += extra + ["kx"] + [f"k_{b.key}" for b in cfg.continuous] + ["wm", "wv", "fw"]
    src = "\n".join([f'@njit(cache={cache}, error_model="numpy")', f"def stage_derivative({', '.join(params)}):",
                     '    """The plant and the continuous block states at one integrator stage."""',
                     *_indent(body, 4)]) + "\n"
    return src, params


def integration_lines(cfg: Configuration, params: list[str] | None) -> list[str]:
    """One sample period of the plant (and the continuous block states)."""
    tb = cfg.tableau
    if tb.error is not None:
        ks = ", ".join(f"K{j + 1}" for j in range(tb.stages))
        return [f"hstep = adaptive_interval(x, ts, hstep, tol[0], tol[1], u, w, p, FR, wm, wv, fw, {ks}, xt)"]
    states = [("x", "NXP", "xt", "kx{}")] + [(f"S_{b.key}", f"S_{b.key}.size", f"st_{b.key}", f"k_{b.key}{{}}")
                                              for b in cfg.continuous]
    if params is None:  # the bare plant: the model's own compiled right-hand side, which every configuration
        # shares (compiled once per model; as fast as inlining it at every stage, and far cheaper to compile)
        def derivative(j, args, ks, tau):
            return f"plant_rhs({args[0]}, u, w, p, {ks[0]}, wm, wv)"
    else:
        def derivative(j, args, ks, tau):
            names = dict(zip(["xt"] + [f"st_{b.key}" for b in cfg.continuous], args))
            names["tau"] = tau
            names["kx"] = ks[0]
            names.update({f"k_{b.key}": k for b, k in zip(cfg.continuous, ks[1:])})
            return f"stage_derivative({', '.join(names.get(a, a) for a in params)})"
    return ["for sub in range(nsub):", "    tau = sub * h",
            *_indent(fixed_step_lines(tb, states, derivative), 4)]


def _scratch_lines(cfg: Configuration) -> list[str]:
    tb = cfg.tableau
    lines = ["xt = np.empty(NXP)"]
    if tb.error is not None:
        lines += [f"K{j + 1} = np.empty(NXP)" for j in range(tb.stages)] + ["hstep = ts / 4.0"]
        return lines
    lines += [f"kx{j + 1} = np.empty(NXP)" for j in range(tb.stages)]
    for b in cfg.continuous:
        lines += [f"st_{b.key} = np.empty(S_{b.key}.size)"]
        lines += [f"k_{b.key}{j + 1} = np.empty(S_{b.key}.size)" for j in range(tb.stages)]
    return lines


def _signals_lines() -> list[str]:
    return ["y = np.zeros(NY)", "e = np.zeros(NX)", "xh = np.zeros(NX)", "d = np.empty(NX)", "v = np.empty(NU)",
            "u = np.empty(NU)", "w = np.zeros(NQ)", "gh = np.zeros(NQ)", "wm = np.empty(WM_SHAPE)",
            "wv = np.empty(NWV)", "fw = np.empty(3 * NQ)"]


def run_source(cfg: Configuration, cache: bool, params: list[str] | None) -> str:
    blocks = block_args(cfg)
    records = record_names(cfg)
    sig = ["x0", "p", "K", "pc", "seed", "ts", "nsub", "tol", "m", "FR", "L", *blocks, *records, "metric", "score"]
    body = ["N = L.u_ff.shape[0] - 1", "h = ts / max(nsub, 1)", "x = np.zeros(NXP)", "for i in range(NX):",
            "    x[i] = x0[i]", *_signals_lines()]
    body += [_copy_state(f"Z_{b.key}", b.state) for b in _stateful(cfg)]
    body += [_copy_state(f"S_{b.key}", b.continuous) for b in cfg.continuous]
    body += _scratch_lines(cfg)
    body += [f"{name}[:, :] = 0.0  # rows the loop does not reach stay zero" for b in cfg.blocks for name in b.records]
    # np.int64(-1), not -1: a literal would type run_samples apart for the batch driver's call (a second compile)
    body += ["rows = X.shape[0]", "scoring = score.size > 0", "sc = SCORE_START", "fail = np.int64(-1)"]
    samples = ["for k in range(N + 1):", "    if not finite_state(x):", "        fail = k", "        break",
               # row r keeps sample r m, its last write: the samples after (r - 1) m up to r m land in it
               "    r = min((k + m - 1) // m, rows - 1)" if cfg.decimated else "    r = min(k, rows - 1)"]
    loop = sample_lines(cfg)
    loop += ["if scoring:", "    sc = score_sample(sc, k, ts, x, L.x_ref, u, L.wrap, metric)", "if k == N:", "    break"]
    loop += phase_lines(cfg, "update") + integration_lines(cfg, params) + phase_lines(cfg, "after")
    samples += _indent(loop, 4)
    if not cfg.consumes_y:  # nothing in the loop reads y: the sensors run after it, over the recorded states
        samples += ["if rows > N:", "    for k in range(N + 1 if fail < 0 else fail):", "        for i in range(NX):",
                    "            x[i] = X[k, i]", "        linear_output(L.Cm, x, y)",
                    *_indent([_call(b, "sample") for b in cfg.schedule.of("sensor", "plant")], 8),
                    "        for i in range(NY):", "            Y[k, i] = y[i]"]
    samples += ["if scoring:", "    score_final(sc, fail, N, ts, metric, score)", "return fail"]
    doc = ('"""One rollout from x0 with plant parameters p, gain K, controller model pc and noise seed; '
           'records every sample (decimated configurations: every m-th; one-row records: the latest only, '
           'scored into score). Returns -1 or the first sample whose state is not finite."""')
    return _driver("run", sig, doc, body, samples, cache, cfg.borrows, python=True)


def batch_source(cfg: Configuration, cache: bool) -> str:
    blocks = block_args(cfg)
    records = record_names(cfg)
    alloc = _one_row_records(cfg)
    sig = ["X0", "P", "K", "PC", "seeds", "ts", "nsub", "tol", "FR", "L", *blocks, "metric", "OUT", "first", "last"]
    call = ["X0[r]", "P[r]", "K[r]", "PC[r]", "seeds[r]", "ts", "nsub", "tol", "np.int64(1)", "FR", "L", *blocks, *records,
            "metric", "OUT[r]"]
    return "\n".join([
        f'@njit(cache={cache}, nogil=True, error_model="numpy")',
        f"def batch({', '.join(sig)}):",
        '    """Rollouts first..last − 1: X0[r], P[r], K[r], PC[r], seeds[r], scored into OUT[r] (score_final). Rollouts',
        '    are independent: the result does not depend on the threads that run the chunks, nor on the chunking."""',
        *_indent(alloc, 4),
        "    for r in range(first, last):",
        f"        run({', '.join(call)})",
    ]) + "\n"


def lanes_source(cfg: Configuration, cache: bool) -> str:
    """``lanes`` (LANES rollouts in lock-step) and ``lanes_batch`` (same arguments and results as ``batch``)."""
    blocks = block_args(cfg)
    keys = [b.key for b in _stateful(cfg)]
    uses_p = any("p" in hook_arguments(f) for b in cfg.blocks for f in b.hooks.values())
    body = ["LN = LANES", "N = L.u_ff.shape[0] - 1", "h = ts / nsub", "XL = np.empty(NX * LN)",
            "PL = np.empty(P.shape[1] * LN)", "UL = np.zeros(NU * LN)", "SC = np.empty((LN, 7))",
            "fail = np.full(LN, -1, np.int64)"]
    body += [f"ZL_{k} = np.empty((LN, Z0_{k}.size))" for k in keys]
    body += ["for l in range(LN):", "    for i in range(NX):", "        XL[l + i * LN] = X0[rows[l], i]",
             "    for i in range(P.shape[1]):", "        PL[l + i * LN] = P[rows[l], i]",
             *[f"    ZL_{k}[l, :] = Z0_{k}" for k in keys], "    store_score(SC, l, SCORE_START)",
             "x = np.empty(NX)", *_signals_lines(), *[f"Z_{k} = np.empty(Z0_{k}.size)" for k in keys],
             *_one_row_records(cfg), "r = 0",
             *[f"kx{j + 1} = np.empty(NX * LN)" for j in range(cfg.tableau.stages)], "Xt = np.empty(NX * LN)",
             "A = np.empty(NANGLE * LN)  # angle a of lane l at A[l + a LN]",
             "T = np.empty(2 * NANGLE * LN)  # their sines and cosines, as rhs_table reads them"]
    lane = ["if fail[l] >= 0:", "    continue", "for i in range(NX):", "    x[i] = XL[l + i * LN]",
            "if not finite_state(x):", "    fail[l] = k", "    for i in range(NX):", "        XL[l + i * LN] = 0.0",
            "    for j in range(NU):", "        UL[l + j * LN] = 0.0", "    continue",
            *[ln for k in keys for ln in (f"for i in range(Z_{k}.size):", f"    Z_{k}[i] = ZL_{k}[l, i]")],
            "K = KR[rows[l]]", "pc = PC[rows[l]]", "seed = seeds[rows[l]]"] + (["p = P[rows[l]]"] if uses_p else [])
    lane += sample_lines(cfg)
    lane += ["store_score(SC, l, score_sample(score_of(SC, l), k, ts, x, L.x_ref, u, L.wrap, metric))",
             "for j in range(NU):", "    UL[l + j * LN] = u[j]"]
    update = phase_lines(cfg, "update")
    lane += (["if k < N:", *_indent(update, 4)] if update else []) + [
             *[ln for k in keys for ln in (f"for i in range(Z_{k}.size):", f"    ZL_{k}[l, i] = Z_{k}[i]")]]
    states = [("XL", "NX * LN", "Xt", "kx{}")]

    def derivative(j, args, ks, tau):
        return f"lanes_rhs({args[0]}, PL, UL, w, A, T, {ks[0]}, wm, wv)"

    step = fixed_step_lines(cfg.tableau, states, derivative)
    samples = ["for k in range(N + 1):", "    for l in range(LN):", *_indent(lane, 8), "    if k == N:", "        break",
               "    for _ in range(nsub):", *_indent(step, 8),
               "for l in range(LN):", "    score_final(score_of(SC, l), fail[l], N, ts, metric, OUT[rows[l]])"]
    sig = ["rows", "X0", "P", "KR", "PC", "seeds", "ts", "nsub", "L", *blocks, "metric", "OUT"]
    doc = ('"""Rollouts rows (LANES of them, repeats allowed) in lock-step, scored into OUT[rows[l]] as run scores '
           "them, to the last bit: per sample each lane runs the same phases as run; the plant is integrated on "
           "states, inputs and parameters stored lane by lane (element i of lane l at l + i LANES). A lane whose "
           'state stops being finite is frozen at zero state and input, so its neighbours never compute with NaN."""')
    lanes = _driver("lanes", sig, doc, body, samples, cache, cfg.borrows)
    bsig = ["X0", "P", "K", "PC", "seeds", "ts", "nsub", "tol", "FR", "L", *blocks, "metric", "OUT", "first", "last"]
    batch = "\n".join([
        f'@njit(cache={cache}, nogil=True, error_model="numpy")', f"def lanes_batch({', '.join(bsig)}):",
        '    """batch in lock-step: LANES rollouts at a time from first, the last group padded by repeating rollout',
        '    last − 1."""',
        "    rows = np.empty(LANES, np.int64)", "    for c in range(first, last, LANES):",
        "        for l in range(LANES):", "            rows[l] = min(c + l, last - 1)",
        f"        lanes(rows, X0, P, K, PC, seeds, ts, nsub, L, {', '.join(blocks)}{', ' if blocks else ''}metric, OUT)",
    ]) + "\n"
    return lanes + "\n\n" + batch


def observe_source(cfg: Configuration, cache: bool) -> str:
    """``observe(Y, U, ts, nsub, P_obs, Z0_obs, S0_obs, XH, GH, VR)``: the observer alone over a recorded
    run (rows at ``k ts``), its continuous state integrated by ``nsub`` steps per period, the
    measurement and input held."""
    obs = cfg.observer
    tb = cfg.tableau
    key = obs.key
    states = [(f"S_{key}", f"S_{key}.size", f"st_{key}", f"k_{key}{{}}")]
    stage = {"xt": "x", "u": "u"}

    def derivative(j, args, ks, tau):
        return _call(obs, "derivative", {**stage, "S": args[0], "out": ks[0], "tau": tau})

    rec = ", ".join(obs.records)
    body = ["N = Y.shape[0] - 1", "h = ts / nsub", "x = np.zeros(NX)", *_signals_lines(),
            _copy_state(f"Z_{key}", obs.state), _copy_state(f"S_{key}", obs.continuous),
            f"st_{key} = np.empty(S_{key}.size)", *[f"k_{key}{j + 1} = np.empty(S_{key}.size)" for j in range(tb.stages)],
            *[f"{name}[:, :] = 0.0" for name in obs.records],
            "for k in range(N + 1):", "    r = k", "    for i in range(NY):", "        y[i] = Y[k, i]",
            f"    {_call(obs, 'sample')}", "    for i in range(NX):", "        XH[k, i] = xh[i]", "    if k == N:",
            "        break", "    for j in range(NU):", "        u[j] = U[k, j]", f"    {_call(obs, 'update')}",
            "    for sub in range(nsub):", "        tau = sub * h", *_indent(fixed_step_lines(tb, states, derivative), 8),
            f"    {_call(obs, 'after')}"]
    return "\n".join([f'@njit(cache={cache}, error_model="numpy")',
                      f"def observe(Y, U, ts, nsub, L, P_{key}, Z0_{key}, S0_{key}, XH, {rec}):",
                      '    """The observer over recorded measurements Y and inputs U."""', *_indent(body, 4)]) + "\n"


def host_source(cfg: Configuration, cache: bool) -> str:
    """``host_step``: sample ``k`` of the board-side blocks on the measurement ``y``, the input ``u`` the plant
    receives over the coming period given, the command to send written to ``cmd``; the blocks' states ``Z_*``,
    ``S_*`` are advanced in place."""
    args = []
    for b in cfg.blocks:
        args += [f"P_{b.key}", f"Z_{b.key}"] + ([f"S_{b.key}"] if b.continuous.size else [])
    sig = ["k", "y", "u", "ts", "nsub", "L", "K", "pc", "p", *args, *record_names(cfg), "x", "e", "xh", "d", "v",
           "w", "gh", "cmd"]
    body = ["r = 0", "seed = 0", "h = ts / nsub", "wm = np.empty(WM_SHAPE)", "wv = np.empty(NWV)",
            "fw = np.empty(3 * NQ)"]
    body += _steps(cfg, cfg.schedule.measurement)  # y: the rig's reading; the board's own sensors (a filter)
    body += decision_lines(cfg) + _steps(cfg, cfg.schedule.actuation) + phase_lines(cfg, "update")
    if cfg.continuous:  # integrated alone, as in the loop's stages (per component the same arithmetic)
        states = [(f"S_{b.key}", f"S_{b.key}.size", f"st_{b.key}", f"k_{b.key}{{}}") for b in cfg.continuous]
        for b in cfg.continuous:
            body += [f"st_{b.key} = np.empty(S_{b.key}.size)"]
            body += [f"k_{b.key}{j + 1} = np.empty(S_{b.key}.size)" for j in range(cfg.tableau.stages)]

        def derivative(j, stage, ks, tau):
            return "; ".join(_call(b, "derivative", {"xt": "x", "S": a, "out": o, "tau": tau})
                             for b, a, o in zip(cfg.continuous, stage, ks))

        body += ["for sub in range(nsub):", "    tau = sub * h",
                 *_indent(fixed_step_lines(cfg.tableau, states, derivative), 4)]
    body += phase_lines(cfg, "after")
    return "\n".join([f'@njit(cache={cache}, error_model="numpy")', f"def host_step({', '.join(sig)}):",
                      '    """One sample of the decision blocks: y in, the command v out, the blocks\' states advanced."""',
                      *_indent(body, 4)]) + "\n"


def kernel_names(functions) -> dict:
    """Module -> the names the kernels ``functions`` read from the module that defines each: its numeric
    constants and types (their functions are kernels of their own), which generated code that copies the kernels
    imports from there."""
    names = {}
    for f in functions:
        defined = vars(sys.modules[f.__module__])
        for name in global_names(f):
            value = defined.get(name)
            if isinstance(value, (int, float, type)) and not isinstance(value, bool):
                names.setdefault(f.__module__, set()).add(name)
    return names


def state_names(blocks) -> dict:
    """Module -> the types of the ``blocks``' states that are NamedTuples, which a driver copies per rollout."""
    names = {}
    for b in blocks:
        for value in (b.state, b.continuous):
            if isinstance(value, tuple):
                names.setdefault(type(value).__module__, set()).add(type(value).__name__)
    return names


def _imports(names: dict) -> list[str]:
    """The import lines of ``names`` (module -> names), but those of :data:`kernels.CONSTANTS`, which every
    generated module's header imports."""
    names = {mod: set(n) - ({*kernels.CONSTANTS} if mod == kernels.__name__ else set()) for mod, n in names.items()}
    return [f"from {mod} import {', '.join(sorted(n))}" for mod, n in sorted(names.items()) if n]


def _header(doc: str, plant: str) -> list[str]:
    """A generated module's docstring and imports; ``plant``: the import of the plant's names."""
    return [f'"""{doc} Generated by pendulab {__version__}. Do not edit."""', "import math", "import numpy as np",
            "from numba import njit", "from pendulab.mechanics.codegen import ensure_compiled",
            "from pendulab.mechanics.jitflags import BORROWED, COUNTED", plant,
            f"from pendulab.sim.kernels import {', '.join(kernels.CONSTANTS)}"]


SIZES = ("NX", "NU", "NQ")  # the plant's sizes, which kernels may read without calling the plant


def kernel_functions() -> tuple:
    """Every kernel a loop may call from a library: the loops' shared ones, then the registered blocks'."""
    blocks = tuple(h for cls in REGISTRY if not cls.binds for h in (*cls.helpers, *cls.hooks.values()))
    return tuple(dict.fromkeys(kernels.KERNELS + blocks))


@functools.cache
def global_names(f) -> frozenset:
    """The global names a function reads (read once per process: the disassembly takes a third of a ms)."""
    return frozenset(ins.argval for ins in dis.get_instructions(f) if ins.opname == "LOAD_GLOBAL")


@functools.cache
def plant_bound() -> frozenset:
    """The kernels that call the plant (a name the shared library does not define: the plant's functions, its
    constants other than :data:`SIZES`), directly or through another kernel: compiled once per plant, the
    others once per set of sizes, for every plant that has them."""
    fs = kernel_functions()
    known = set(dir(builtins)) | set(vars(codegen_header())) | set(SIZES) | {"NY", *kernels.CONSTANTS}
    known |= {f.__name__ for f in fs} | {name for names in kernel_names(fs).values() for name in names}
    return callers_of(fs, {f.__name__ for f in fs if global_names(f) - known})


def callers_of(functions, names) -> frozenset:
    """``names`` and the names of the kernels among ``functions`` that read one of them, directly or through
    one another."""
    found = set(names)
    while more := {f.__name__ for f in functions if f.__name__ not in found and global_names(f) & found}:
        found |= more
    return frozenset(found)


def codegen_header() -> ModuleType:
    """The names every generated plant module imports before its own code (:data:`pendulab.mechanics.codegen.HEADER`)."""
    module = ModuleType("header")
    exec(compile(HEADER.format(version="", name="", key=""), "header", "exec"), module.__dict__)
    return module


def library_source(code: ModuleType, ny: int, shared: ModuleType | None = None) -> str:
    """The kernels of every registered block and the loops' shared ones, each compiled out of line on first use
    and cached on its own, so that a new configuration of cached parts compiles only its drivers.

    Without ``shared``: the kernels that do not call the plant, for its sizes (``NX``, ``NU``, ``NQ``) and
    ``ny`` measurements, which every plant of those sizes shares. With it (that shared library): the
    kernels that call the plant module ``code``. The blocks that bind a user's functions into the loop
    (:attr:`Block.binds`) keep their hooks in the loop, and so do the loop's small kernels
    (:data:`LOOP_KERNELS`)."""
    bound = plant_bound()
    if shared is None:
        doc = f"The block kernels of every loop on a plant with {', '.join(f'{n} = {getattr(code, n)}' for n in SIZES)}."
        plant = "from pendulab.mechanics.vecmath import sincos, sincos4, sincos_lanes"
        lines = _header(doc, plant) + [f"{n} = {getattr(code, n)}" for n in SIZES]
        chosen = [f for f in kernel_functions() if f.__name__ not in bound]
    else:
        lines = _header(f"The block kernels that call {code.__name__}.", f"from {shared.__name__} import *")
        lines += [f"from {code.__name__} import *"]
        chosen = [f for f in kernel_functions() if f.__name__ in bound]
    lines += _imports(kernel_names(chosen)) + [f"NY = {ny}", ""]
    return "\n\n".join(["\n".join(lines)] + [kernel_source(f, out_of_line=True) for f in chosen])


# the loop's own small kernels, inlined into each loop: the optimizer does not always inline them across
# modules (a sensor pass calling linear_output per recorded sample ran 4 % slower), and they cost little to compile
LOOP_KERNELS = tuple(f for f in kernels.KERNELS if f.pendulab_kernel["inline"])


def library(code: ModuleType, ny: int) -> ModuleType:
    """The kernel library of the plant module ``code`` (:func:`library_source`), from this process, the disk
    cache, or generated now; it imports the shared library of the plant's sizes."""
    shared = _cached_library(library_source(code, ny), f"the block kernels of {', '.join(f'{n} = {getattr(code, n)}' for n in SIZES)}")
    return _cached_library(library_source(code, ny, shared), f"the block kernels of {_model_label(code)}")


def _cached_library(source: str, label: str) -> ModuleType:
    key = hashlib.sha256(source.encode()).hexdigest()[:24]
    return cached_module(f"pendulab_kernels_{key}", cache_root() / "kernels" / key / "kernels.py", lambda: source,
                         label=label)


def _model_label(code: ModuleType) -> str:
    return code.__name__.rsplit("_", 1)[0].removeprefix("pendulab_generated_")


def module_source(cfg: Configuration, cache: bool = True) -> str:
    """The loop module of ``cfg``: its drivers, calling the kernels of :func:`library` (and, in the
    module itself, the hooks of blocks that bind a user's functions), as :func:`tidy` makes it."""
    return _assembled(*_loop_parts(cfg, cache))


def _assembled(lines: list, offered: dict, drivers: list, providers: dict) -> str:
    """The loop module from :func:`_loop_parts`: the kernels its drivers call, then the drivers, made tidy."""
    return tidy("\n\n".join(["\n".join(lines), *_kernels_read(offered, drivers), *drivers]), providers)


def _loop_parts(cfg: Configuration, cache: bool) -> tuple:
    """The loop module's header lines, the loop kernels it may call (name -> source), its drivers' sources and the
    modules it imports every name of (name -> module)."""
    lib = library(cfg.code, cfg.ny)
    lines = _header(f"The loop of {[b.key for b in cfg.blocks]} on {cfg.code.__name__} ({cfg.tableau.name}).",
                    f"from {cfg.code.__name__} import *")
    own = LOOP_KERNELS + tuple(h for b in cfg.blocks if b.binds for h in (*b.helpers, *b.hooks.values()))
    lines += [f"from {lib.__name__} import *"] + _imports({**kernel_names(own), **state_names(cfg.blocks)})
    lines += [f"NXP = {cfg.nxp}", f"NY = {cfg.ny}", ""]
    offered = {}
    for f in own:
        offered.setdefault(f.__name__, kernel_source(f, cache))
    providers = {cfg.code.__name__: cfg.code, lib.__name__: lib}
    if cfg.observe_only or cfg.host:
        return lines, offered, [observe_source(cfg, cache) if cfg.observe_only else host_source(cfg, cache)], providers
    drivers, params = [], None
    if cfg.friction or cfg.continuous:
        src, params = _stage_derivative_source(cfg, cache)
        drivers.append(src)
    if cfg.tableau.error is not None:
        drivers.append(adaptive_interval_source(cfg.tableau, "adaptive_interval",
                                                "loop_rhs({x}, u, w, p, FR, {k}, wm, wv, fw)",
                                                "u, w, p, FR, wm, wv, fw").replace("cache=True", f"cache={cache}"))
    drivers += [run_source(cfg, cache, params), batch_source(cfg, cache)]
    if cfg.lock_step:
        drivers.append(lanes_source(cfg, cache))
    return lines, offered, drivers, providers


def _kernels_read(offered: dict, drivers: list[str]) -> list[str]:
    """The sources of the ``offered`` loop kernels (:data:`LOOP_KERNELS`, and the hooks of blocks that bind a
    user's functions) that the ``drivers`` call, directly or through one another, in their order."""
    wanted, frontier = set(), "\n".join(drivers)
    while True:
        read = {n.id for n in ast.walk(ast.parse(frontier)) if isinstance(n, ast.Name)} & set(offered) - wanted
        if not read:
            return [src for name, src in offered.items() if name in wanted]
        wanted |= read
        frontier = "\n".join(offered[name] for name in read)


_LOADED: dict[str, ModuleType] = {}


PURE = (ast.Constant, ast.Name, ast.BinOp, ast.UnaryOp, ast.Subscript, ast.Attribute, ast.Tuple)


def tidy(source: str, providers: dict) -> str:
    """``source`` as a linter reads it (issue 33): the generic scratch and constants that a function assigns but
    never reads (``seed = 0``, ``tau = sub * h``) left out, each ``from M import *`` of a module in ``providers``
    (name -> module) replaced by the names the source reads from it, and imports nothing reads dropped. Every
    other line is unchanged, so what runs is what ran."""
    return _imports_read(_without_unread(source), providers)


def _without_unread(source: str) -> str:
    tree = ast.parse(source)
    drop = set()
    for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef)):
        loaded = {n.id for n in ast.walk(fn) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
        for st in ast.walk(fn):
            if (isinstance(st, ast.Assign) and len(st.targets) == 1 and isinstance(st.targets[0], ast.Name)
                    and st.targets[0].id not in loaded and (isinstance(st.value, PURE) or _allocation(st.value))):
                drop |= set(range(st.lineno - 1, st.end_lineno))
    return "\n".join(line for i, line in enumerate(source.split("\n")) if i not in drop)


def _imports_read(source: str, providers: dict) -> str:
    tree = ast.parse(source)
    read = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
    taken = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    taken |= {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    replace = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.names[0].name == "*" and node.module in providers:
            names = sorted((read - taken) & set(dir(providers[node.module])) - set(dir(builtins)))
            taken |= set(names)
            replace[node.lineno - 1] = f"from {node.module} import {', '.join(names)}" if names else None
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            kept = [a for a in node.names if (a.asname or a.name) in read]
            taken |= {a.asname or a.name for a in kept}
            if len(kept) < len(node.names):
                head = f"from {node.module} import " if isinstance(node, ast.ImportFrom) else "import "
                replace[node.lineno - 1] = head + ", ".join(
                    a.name + (f" as {a.asname}" if a.asname else "") for a in kept) if kept else None
    lines = source.split("\n")
    return "\n".join(replace.get(i, line) for i, line in enumerate(lines) if replace.get(i, line) is not None)


def _allocation(node) -> bool:
    """``np.empty(...)`` or ``np.zeros(...)``: scratch, dropped when nothing reads it."""
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("empty", "zeros")
            and isinstance(node.func.value, ast.Name) and node.func.value.id == "np")


def load(cfg: Configuration) -> ModuleType:
    """The loop module of ``cfg``: from this process, from the disk cache, or generated now.

    A configuration with user functions is compiled in memory, without the disk cache (the
    functions are bound into the module's namespace)."""
    if cfg.injected:
        source = module_source(cfg, cache=False)
        module = ModuleType(f"pendulab_loop_user_{id(cfg)}")
        module.__dict__.update(cfg.injected)
        exec(compile(source, module.__name__, "exec"), module.__dict__)
        return module
    signature = cfg.signature()
    if signature in _LOADED:
        return _LOADED[signature]
    parts = _loop_parts(cfg, True)
    lines, offered, drivers, _ = parts  # the key hashes them as they come (cheap); the module is assembled on a miss
    key = hashlib.sha256("\n".join([cfg.code.__name__, "tidy", *lines, *offered.values(), *drivers]).encode())
    key = key.hexdigest()[:24]
    module = cached_module(f"pendulab_loop_{key}", cache_root() / "loops" / key / "loop.py", lambda: _assembled(*parts),
                           label=f"the {_model_label(cfg.code)} loop "
                                 f"with {', '.join(b.key for b in cfg.blocks) or 'no blocks (open loop)'}")
    _LOADED[signature] = module
    return module
