"""The digital controller of a prepared loop as dependency-free C99 (``pendulab export c``).

The exported step is generated the way :mod:`pendulab.sim.assemble` generates the compiled
loop: the same blocks' hooks, called in the same phases, with the same integrator step for
the observer's continuous state, written as Python and translated to C by
:mod:`pendulab.export.ctranslate`. What runs on the board:

- the **observer** (Luenberger in its sampled form, or a model-copy observer integrated over
  each period by the loop's own Runge–Kutta steps, with its uncertainty filter),
- the **supervisor** (swing-up and hand-over), the **controller** (state feedback, PFL),
- the **saturation** of the command.

What stays on the plant's side, because the rig itself does it: the sensors (encoder
quantization, noise, measurement delay), the input delay and the disturbances. So
``pl_controller_step`` called with row k of the run's measurements ``y`` returns row k of its
input ``u`` (for a run without input delay).
"""

from __future__ import annotations

import ast
import inspect
import math
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pendulab.export.ctranslate import (
    REAL,
    Arr,
    Const,
    ExportError,
    Missing,
    Program,
    Scalar,
    Struct,
    Translator,
    contiguous,
    parse_functions,
    real_literal,
)
from pendulab.io.outputs import atomic_write
from pendulab.sim import kernels
from pendulab.sim.assemble import _call
from pendulab.sim.blocks.base import hook_arguments
from pendulab.sim.integrators import fixed_step_lines
from pendulab.sim.schedule import ACTUATE, DEVIATION, FEEDFORWARD, INTEGRATE, MEASURE, Hook, Schedule
from pendulab.version import __version__

K_WRAP = 2**30  # the sample counter stays below it (an int everywhere): it wraps back by k_span
UNAVAILABLE = {"x": "the plant's true state", "xt": "the plant's state between samples", "p": "the plant's own parameters",
               "seed": "the simulation's noise seed", "w": "the disturbance"}


@dataclass
class CExport:
    """The exported files' text and what the header states about them."""

    header: str
    source: str
    readme: str
    info: dict

    def write(self, folder) -> list[Path]:
        """``controller.h``, ``controller.c`` and ``README.md`` into ``folder``, each written whole."""
        Path(folder).mkdir(parents=True, exist_ok=True)
        out = []
        for name, text in (("controller.h", self.header), ("controller.c", self.source), ("README.md", self.readme)):
            path = Path(folder) / name
            atomic_write(path, lambda f, t=text: f.write(t.encode()))
            out.append(path)
        return out


def exported_blocks(loop) -> list:
    """The blocks that run on the board, after checking that every block of the loop is either
    exportable or a part of the rig."""
    out = []
    for b in loop.blocks:
        if b.placement == "plant":
            continue
        refusal = b.export_refusal()
        if refusal:
            raise ExportError(refusal)
        out.append(b)
    if any(b.role == "observer" for b in out):  # its input is what the plant receives: the board's copy of it
        out += [b for b in loop.blocks if b.feeds_observer]
    if not any(b.role in ("observer", "supervisor", "controller") for b in out):
        raise ExportError(f"{loop.meta['name']}: no controller or observer to export (the loop runs open: u = u_ff)")
    observer = [b for b in out if b.role == "observer"]
    if observer and not loop.L.feedback_estimate:
        raise ExportError("feedback = 'state': the controller feeds back the plant's true state, which the board "
                          "cannot measure (feed back the observer's estimate)")
    if not observer:
        C = loop.L.Cm
        if C.shape != (loop.plant.nx, loop.plant.nx) or not np.array_equal(C, np.eye(loop.plant.nx)):
            raise ExportError(f"the controller feeds back the full state but only {C.shape[0]} of {loop.plant.nx} "
                              "states are measured: add an observer to export it")
    return out


def step_source(loop, blocks: list) -> str:
    """Python source of ``controller_step``: the board's sample, walking the loop's schedule over the board's
    ``blocks`` (:mod:`pendulab.sim.schedule`). The measurement ``y`` is given (copied when the board's own
    sensors filter it), nothing is recorded but the estimate ``XHAT``, and the observer's input is the command
    as the plant receives it (through the rig's input delay and PWM, whose board copies only shape it)."""
    schedule = Schedule(blocks)
    used = {a for b in blocks for a in b.signals()}
    cont = [b for b in blocks if b.continuous.size]
    signals = {"e": "np.zeros(NX)", "xh": "np.zeros(NX)", "d": "np.empty(NX)", "v": "np.empty(NU)",
               "gh": "np.zeros(NQ)", "wm": "np.empty(WM_SHAPE)", "wv": "np.empty(NWV)"}
    lines = [f"{n} = {v}" for n, v in signals.items() if n in used or n in ("d", "v", "xh", "e")]
    for b in blocks:
        lines += [f"{name} = np.empty((1, {r.width}))" for name, r in b.records.items()]
    reading = {"y": "ys"} if schedule.of("sensor") else {}  # the board's own sensors (a filter) work on a copy
    feed = [b for b in schedule.of("actuator") if b.feeds_observer]
    observed = {"u": "uo"} if feed else None  # the observer's input: the command as the plant receives it

    def hook(b, phase, stage=None):
        return _call(b, phase, {**reading, **(stage or {})} or None)

    for step in (*schedule.measurement, *schedule.decision, *schedule.actuation, *schedule.period):
        if isinstance(step, Hook):
            b, phase = step.block, step.phase
            if b.feeds_observer and phase == "command":  # u, sent now, reaches the plant later and through the PWM
                if b is feed[0]:
                    lines += ["uo = np.empty(NU)", "for j in range(NU):", "    uo[j] = u[j]"]
                lines.append(hook(b, phase, {"u": "uo"}))
            elif not b.feeds_observer:
                lines.append(hook(b, phase, observed if b.role == "observer" and phase != "sample" else None))
        elif step == MEASURE and reading:
            lines += ["ys = np.empty(NY)", "for i in range(NY):", "    ys[i] = y[i]"]
        elif step == DEVIATION:
            if schedule.observer is not None:
                lines += ["for i in range(NX):", "    d[i] = e[i]", "    XHAT[i] = xh[i]"]
            else:
                y = reading.get("y", "y")
                lines += ["for i in range(NX):", f"    d[i] = {y}[i] - L.x_ref[i]", f"    XHAT[i] = {y}[i]"]
        elif step == FEEDFORWARD:
            lines += ["for j in range(NU):", "    v[j] = L.u_ff[k, j]"]
        elif step == ACTUATE:
            lines += ["for j in range(NU):", "    u[j] = v[j]"]
        elif step == INTEGRATE and cont:  # the observer's model copy, integrated by the loop's own steps
            (b,) = cont
            tb = loop.config.tableau
            lines += [f"st_{b.key} = np.empty(S_{b.key}.size)"]
            lines += [f"k_{b.key}{j + 1} = np.empty(S_{b.key}.size)" for j in range(tb.stages)]

            def derivative(j, args, ks, tau, b=b):
                return hook(b, "derivative", {"S": args[0], "out": ks[0], "tau": tau, **(observed or {})})

            states = [(f"S_{b.key}", f"S_{b.key}.size", f"st_{b.key}", f"k_{b.key}{{}}")]
            lines += ["h = ts / nsub", "for sub in range(nsub):", "    tau = sub * h",
                      *["    " + ln for ln in fixed_step_lines(tb, states, derivative)]]
    state = [f"Z_{b.key}" for b in blocks if _has_state(b)] + [f"S_{b.key}" for b in cont]
    return "def controller_step(k, y, u, XHAT, " + ", ".join(state) + "):\n" + "".join(f"    {ln}\n" for ln in lines)


def _has_state(b) -> bool:
    return any("Z" in hook_arguments(f) for f in b.hooks.values())


def _fields(b) -> list[tuple[str, np.ndarray]]:
    """The board-side state arrays of block ``b``: (C field name, initial value)."""
    if isinstance(b.state, tuple):
        return [(f"Z_{b.key}_{f}", np.asarray(v, float)) for f, v in zip(b.state._fields, b.state)]
    return [(f"Z_{b.key}", np.asarray(b.state, float))]


@dataclass(frozen=True)
class Tunable:
    """A parameter the board holds in RAM and takes from its host between runs: ``name`` (``K``, the loop's
    gain, or ``block.field``), its place in ``c->parameters``, its exported value and what it is."""

    name: str
    offset: int
    value: np.ndarray
    what: str

    def runtime(self):
        """How the translated code reads it: an element of ``c->parameters`` (a scalar) or a view."""
        if self.value.ndim == 0:
            return Scalar(f"c->parameters[{self.offset}]", REAL)
        return Arr("c->parameters", self.value.shape, contiguous(self.value.shape), REAL, True, self.offset)


def tunable_parameters(loop, blocks) -> list[Tunable]:
    """The exported blocks' tunable parameters (:attr:`pendulab.sim.blocks.base.Block.tunable`) and the loop's
    gain ``K`` when a block reads it, laid out one after the other."""
    out, offset = [], 0

    def add(name, value, what):
        nonlocal offset
        value = np.asarray(value, float)
        out.append(Tunable(name, offset, value, what))
        offset += value.size

    if any("K" in hook_arguments(f) for b in blocks for f in b.hooks.values()):
        add("K", loop.K, "the controller's state-feedback gain")
    for b in blocks:
        for f in b.tunable:
            add(f"{b.key}.{f}", getattr(b.params, f), f"{b.role} {b.key}")
    return out


CODE_ID_PLACEHOLDER, PARAMETERS_PLACEHOLDER = "@CODE_ID@", "@PARAMETERS@"


def code_id(header: str, source: str, prefix: str) -> int:
    """CRC-32 of the exported code without its parameters' values and its comments: two exports with the same
    id differ only in what a host may send the board between runs (HELLO announces it)."""
    lines = [ln for text in (header, source) for ln in text.splitlines()
             if not ln.strip().startswith(("/*", "* ", "*/")) and ln.strip() != "*" and CODE_ID_PLACEHOLDER not in ln
             and PARAMETERS_PLACEHOLDER not in ln]
    return zlib.crc32("\n".join(lines).encode()) & 0xFFFFFFFF


def _parameter_table(tunables, prefix: str) -> str:
    values = [real_literal(float(v)) for t in tunables for v in t.value.ravel()]
    return f"static const pl_real {prefix}_parameters_exported[{max(len(values), 1)}] = {{{', '.join(values) or '0'}}};"


def export_c(loop, *, experiment: str, prefix: str = "pl", real: str = "double") -> CExport:
    """The C99 files of ``loop``'s digital controller (a :class:`pendulab.sim.loop.Loop`)."""
    if real not in ("double", "float"):
        raise ExportError(f"--real = {real!r}: must be 'double' or 'float'")
    if not prefix.isidentifier() or not prefix.isascii() or prefix.startswith("_"):
        raise ExportError(f"--prefix = {prefix!r}: must be a C identifier (letters, digits, _; not starting with _ "
                          "or a digit)")
    blocks = exported_blocks(loop)
    plant = loop.plant
    nx, nu, ny, nq = plant.nx, plant.nu, loop.config.ny, loop.notes["nq"]
    src = step_source(loop, blocks)

    code = loop.config.code
    functions = parse_functions([open(code.__file__).read()])
    hooks = [f for b in blocks for f in (*b.helpers, *b.hooks.values())] + list(kernels.KERNELS)
    functions.update(parse_functions([inspect.getsource(f) for f in hooks]))
    functions["controller_step"] = ast.parse(src).body[0]
    consts = {n: v for n, v in vars(code).items() if n.isupper() and isinstance(v, (int, float, tuple))
              and not isinstance(v, bool)}
    for b in blocks:
        mod = sys.modules[type(b).__module__]
        consts.update({n: v for n, v in vars(mod).items() if n.isupper() and isinstance(v, (int, float))
                       and not isinstance(v, bool)})
    consts.update(NX=nx, NU=nu, NQ=nq, NY=ny, NXP=nx)
    prog = Program(prefix, functions, consts)

    L = loop.L
    uff = L.u_ff
    if not np.all(uff == uff[0]):
        raise ExportError("the loop's feed-forward input u_ff varies with time: a board controller has no "
                          "time table (export a loop whose feed-forward input is constant)")
    L = L._replace(u_ff=np.lib.stride_tricks.as_strided(uff[0], shape=uff.shape, strides=(0, uff.itemsize)))
    t = Translator(prog, "controller_step")
    env = {"L": Const(L), "K": Const(np.asarray(loop.K, float)), "pc": Const(np.asarray(loop.pc, float)),
           "ts": Const(float(loop.dt)), "nsub": Const(int(max(loop.substeps, 1))), "r": Const(0),
           "k": Scalar("c->k", "int"), "y": Arr("y", (ny,), (1,), REAL, True), "u": Arr("u", (nu,), (1,)),
           "XHAT": Arr("c->xhat", (nx,), (1,))}
    for n, why in UNAVAILABLE.items():
        env[n] = Missing(n, why)
    tunables = tunable_parameters(loop, blocks)
    at = {t.name: t for t in tunables}
    if "K" in at:
        env["K"] = at["K"].runtime()
    fields = [("xhat", np.asarray(loop.L.x_ref, float))]
    for b in blocks:
        env[f"P_{b.key}"] = Const(b.params)
        if any(f"{b.key}.{f}" in at for f in b.params._fields):
            env[f"P_{b.key}"] = Struct(tuple((f, at[f"{b.key}.{f}"].runtime() if f"{b.key}.{f}" in at else Const(
                v.item() if isinstance(v, np.generic) else v)) for f, v in zip(b.params._fields, b.params)))
        if _has_state(b):
            fl = _fields(b)
            fields += [(n, v) for n, v in fl]
            if isinstance(b.state, tuple):
                env[f"Z_{b.key}"] = Struct(tuple((f, Arr(f"c->{n}", v.shape, contiguous(v.shape)))
                                                 for f, (n, v) in zip(b.state._fields, fl)))
            else:
                env[f"Z_{b.key}"] = Arr(f"c->Z_{b.key}", fl[0][1].shape, contiguous(fl[0][1].shape))
        if b.continuous.size:
            fields.append((f"S_{b.key}", b.continuous.copy()))
            env[f"S_{b.key}"] = Arr(f"c->S_{b.key}", b.continuous.shape, (1,))
    t.env.update(env)
    t.params.update({"c", "y", "u"})
    body, flops = t.function_body(functions["controller_step"])
    info = _info(loop, blocks, prog, fields, tunables, flops, experiment, real, prefix, nx, nu, ny)
    header = _header(info, fields, prefix, real)
    source = _source(info, prog, fields, body, prefix)
    info["code_id"] = code_id(_header(info, fields, prefix, "double"), source, prefix)  # of either precision
    header = header.replace(CODE_ID_PLACEHOLDER, f"0x{info['code_id']:08X}UL")
    source = source.replace(PARAMETERS_PLACEHOLDER, _parameter_table(tunables, prefix))
    readme = _readme(info, prefix)
    return CExport(header, source, readme, info)


def _unit(plant, row: np.ndarray) -> str:
    """The unit of a measurement ``y = row · x`` (the plant's unit of a state, when the row picks one)."""
    picked = np.flatnonzero(row)
    if picked.size != 1 or row[picked[0]] != 1.0:
        return "model units"
    return plant.state_units[int(picked[0])] or "model units"


def _info(loop, blocks, prog, fields, tunables, flops, experiment, real, prefix, nx, nu, ny) -> dict:
    plant = loop.plant
    count = sum(t.value.size for t in tunables)
    reals = sum(max(v.size, 1) for _, v in fields) + max(count, 1)
    const_double = sum(c[2] for c in prog.constants.values())
    const_float = sum(c[3] for c in prog.constants.values())
    facts = loop.facts()
    q = facts.get("encoder_resolution")
    if q is not None and not np.all(q > 0):
        q = None  # a channel no encoder reads (a cart's position): the board gives y itself, not counts
    limits = facts.get("input_limits")
    return {
        "experiment": experiment, "pendulab": __version__, "model": plant.reference,
        "parameter_set": loop.meta.get("parameter_set"), "prefix": prefix, "real": real,
        "nx": nx, "nu": nu, "ny": ny, "dt": float(loop.dt), "substeps": int(max(loop.substeps, 1)),
        "measurements": [{"name": f"{n}_meas", "unit": _unit(plant, loop.L.Cm[i])} for i, n in enumerate(loop.output_names)],
        "inputs": [{"name": n, "unit": u or "model units"} for n, u in zip(plant.input_names, plant.input_units)],
        "states": list(plant.state_names),
        "exported": [b.key for b in blocks if not b.feeds_observer],
        "observer_input": [b.title for b in blocks if b.feeds_observer],
        "plant_side": [b.title for b in loop.blocks if b.placement == "plant"],
        "flops_per_step": int(flops),
        "state_reals": int(reals),
        "state_bytes": {"double": _struct_bytes(reals, 8, 8), "float": _struct_bytes(reals, 4, 8)},  # 64-bit host
        "state_bytes_32bit": {"double": _struct_bytes(reals, 8, 4), "float": _struct_bytes(reals, 4, 4)},
        "constant_bytes": {"double": int(const_double), "float": int(const_float)},
        "math": sorted(prog.math_used),
        "encoder_resolution": None if q is None else [float(v) for v in q],
        "u_min": None if limits is None else [float(v) for v in limits[0]],
        "u_max": None if limits is None else [float(v) for v in limits[1]],
        "x_ref": [float(v) for v in loop.L.x_ref],
        "k_span": _k_span(blocks),
        "parameter_count": int(count),
        "parameters": [{"name": t.name, "offset": t.offset, "shape": list(t.value.shape), "what": t.what}
                       for t in tunables],
        "parameter_values": [float(v) for t in tunables for v in t.value.ravel()],
    }


def _struct_bytes(reals: int, real: int, long: int) -> int:
    """sizeof the controller's struct: a ``long`` counter then ``reals`` reals, padded to the larger alignment."""
    offset = -(-long // real) * real  # the first real after the counter
    return -(-(offset + reals * real) // max(real, long)) * max(real, long)


def _k_span(blocks) -> int:
    """By how much the board's sample counter wraps back at :data:`K_WRAP`: the largest multiple of every
    block's ``k_period`` in half of it (far above every window), so that no hook sees the wrap."""
    period = math.lcm(*(b.k_period for b in blocks))
    if period > K_WRAP // 4:
        raise ExportError(f"the blocks use the sample index modulo {period}: beyond what a board's counter wraps by")
    return (K_WRAP // 2) // period * period


def _header(info: dict, fields, prefix: str, real: str) -> str:
    P, p = prefix.upper(), prefix
    meas = "\n".join(f" *   y[{i}]  {m['name']:<14} {m['unit']}" for i, m in enumerate(info["measurements"]))
    inputs = "\n".join(f" *   u[{j}]  {m['name']:<14} {m['unit']}" for j, m in enumerate(info["inputs"]))
    lim = ""
    if info["u_min"] is not None:
        lim = " (saturated to [" + ", ".join(f"{a:g} .. {b:g}" for a, b in zip(info["u_min"], info["u_max"])) + "])"
    enc = ""
    if info["encoder_resolution"] is not None:
        enc = (f"\n * Encoders: {P}_RESOLUTION rad per count per channel; {p}_measurement_from_counts() turns\n"
               " * counts, zeroed at the model's zero position, into y.")
    struct = "\n".join(f"    pl_real {n}[{max(v.size, 1)}];" for n, v in fields).replace("pl_real", f"{p}_real")
    params = "\n".join(f" *   {'[' + str(t['offset']) + ']':<6} {t['name']:<22} {' x '.join(map(str, t['shape'])) or 'scalar'}"
                        for t in info["parameters"]) or " *   (none)"
    default = f"#ifndef {P}_REAL_FLOAT\n#define {P}_REAL_FLOAT 1\n#endif\n" if real == "float" else ""
    math_note = ", ".join(info["math"]) or "none"
    text = f"""/* Generated by pendulab {info['pendulab']} from experiment {info['experiment']!r}
 * (model {info['model']}, parameter set {info['parameter_set']}). Do not edit: re-export instead.
 *
 * The digital controller as it runs in pendulab's loop: {', '.join(info['exported'])}.
 * Left to the rig (not in this code): {', '.join(info['plant_side']) or 'nothing'}.
 *
 * Every {info['dt']:g} s call {p}_controller_step(c, y, u) with the sample's measurements y and
 * apply u until the next sample. y, in the order, units and signs of trajectory.csv's columns:
{meas}
 * u, the input to apply over the next period{lim}:
{inputs}
 * States (NX = {info['nx']}) for {p}_controller_estimate(): {', '.join(info['states'])}.{enc}
 *
 * Cost: at most {info['flops_per_step']} floating-point operations per step (+ - * /, comparisons
 * and math calls; loops at their largest trip counts). State: {info['state_reals']} reals and a
 * sample counter (sizeof: {info['state_bytes']['double']} bytes in double, {info['state_bytes']['float']} in float on a 64-bit
 * host; {info['state_bytes_32bit']['double']} and {info['state_bytes_32bit']['float']} on a 32-bit board, whose long has 4 bytes).
 * Constants: {info['constant_bytes']['double']} bytes in double ({info['constant_bytes']['float']} in float).
 * <math.h> functions used: {math_note}.
 *
 * Parameters: {P}_NPARAM reals in c->parameters, from {p}_controller_init; a host may change them between runs
 * ({p}_controller_set_parameters, then {p}_controller_restart). Where each starts, row-major:
{params}
 * {P}_CODE_ID identifies everything else in this code (the model, the structure, the rate).
 */
#ifndef {P}_CONTROLLER_H
#define {P}_CONTROLLER_H

{default}#define {P}_NY {info['ny']}   /* measurements per sample */
#define {P}_NU {info['nu']}   /* inputs per sample */
#define {P}_NX {info['nx']}   /* states of the estimate */
#define {P}_DT {real_literal(info['dt']).replace('PL_K(', '(')}   /* sample period, s */
#define {P}_NPARAM {info['parameter_count']}   /* tunable parameters */
#define {P}_CODE_ID {CODE_ID_PLACEHOLDER}   /* the code beside its parameters (CRC-32) */

#ifdef {P}_REAL_FLOAT
typedef float {p}_real;
#else
typedef double {p}_real;
#endif

typedef struct {{
    long k;  /* samples taken since the run began */
    {p}_real parameters[{max(info['parameter_count'], 1)}];  /* the tunable parameters (above) */
{struct}
}} {p}_controller;  /* all state, fixed size */

/* the exported parameters and the initial state */
void {p}_controller_init({p}_controller *c);
/* a new run: the initial state, the parameters kept */
void {p}_controller_restart({p}_controller *c);
/* parameters[first .. first + n - 1] = values; 0, or -1 (nothing changed) beyond {P}_NPARAM */
int {p}_controller_set_parameters({p}_controller *c, unsigned first, unsigned n, const {p}_real *values);
void {p}_controller_parameters(const {p}_controller *c, {p}_real values[]);  /* all {P}_NPARAM of them */
unsigned {p}_controller_parameter_count(void);
unsigned long {p}_controller_code_id(void);
void {p}_controller_step({p}_controller *c, const {p}_real y[{P}_NY], {p}_real u[{P}_NU]);
/* the state estimate formed at the last step (absolute, NX values; the measured state without an observer) */
void {p}_controller_estimate(const {p}_controller *c, {p}_real xhat[{P}_NX]);
/* sizeof({p}_controller) and sizeof({p}_real), for hosts that hold the state as bytes */
unsigned {p}_controller_bytes(void);
unsigned {p}_controller_real_bytes(void);
"""
    if info["encoder_resolution"] is not None:
        res = ", ".join(real_literal(q).replace("PL_K(", "(") for q in info["encoder_resolution"])
        text += (f"\n#define {P}_RESOLUTION {{{res}}}  /* rad per count, per measurement */\n"
                 f"void {p}_measurement_from_counts(const long counts[{P}_NY], {p}_real y[{P}_NY]);\n")
    text += f"\n#endif /* {P}_CONTROLLER_H */\n"
    return text


def _source(info: dict, prog: Program, fields, body: str, prefix: str) -> str:
    P, p = prefix.upper(), prefix
    lines = [f"/* Generated by pendulab {info['pendulab']} from experiment {info['experiment']!r}. Do not edit. */",
             '#include "controller.h"']
    uses_math = bool(info["math"]) or any("NAN" in t or "INFINITY" in t for t in
                                              [em.source for em in prog.emitted] + [c[1] for c in prog.constants.values()] + [body])
    if uses_math:
        lines.append("#include <math.h>")
    lines += [""] + ([f"typedef {p}_real pl_real;"] if p != "pl" else []) + [f"#ifdef {P}_REAL_FLOAT", "#define PL_K(x) x##f"]
    lines += [ln for m in sorted(prog.math_used) for ln in (f"#ifndef PL_{m.upper()}", f"#define PL_{m.upper()} {m}f",
                                                             "#endif")]
    lines += ["#else", "#define PL_K(x) x"]
    lines += [ln for m in sorted(prog.math_used) for ln in (f"#ifndef PL_{m.upper()}", f"#define PL_{m.upper()} {m}",
                                                             "#endif")]
    lines += ["#endif"]  # a build may bind a function to its own (-DPL_SIN=...: the board runtime's pl_math)
    if "sin" in prog.math_used:  # the vector sines of the simulation (sincos); a host may bind them to its own
        lines += ["#ifndef PL_VSIN", "#define PL_VSIN PL_SIN", "#define PL_VCOS PL_COS", "#endif"]
    lines += [""] + [c[1] for c in prog.constants.values()]
    init_tables = []
    init = []
    for n, v in fields:
        flat = v.ravel()
        if flat.size and np.any(flat != 0):
            table = prog.fresh("initial")
            init_tables.append(f"static const pl_real {table}[{flat.size}] = {{{', '.join(real_literal(float(x)) for x in flat)}}};")
            init.append(f"    for (i = 0; i < {flat.size}; i++) c->{n}[i] = {table}[i];")
        else:
            init.append(f"    for (i = 0; i < {max(flat.size, 1)}; i++) c->{n}[i] = 0;")
    lines += [PARAMETERS_PLACEHOLDER, *init_tables, ""]
    lines += [em.source for em in prog.emitted]
    n = info["parameter_count"]
    lines += [f"void {p}_controller_init({p}_controller *c)", "{", "    int i;",
              f"    for (i = 0; i < {P}_NPARAM; i++) c->parameters[i] = {p}_parameters_exported[i];",
              f"    {p}_controller_restart(c);", "}", ""]
    lines += [f"void {p}_controller_restart({p}_controller *c)", "{", "    int i;", "    c->k = 0;", *init, "}", ""]
    lines += [f"int {p}_controller_set_parameters({p}_controller *c, unsigned first, unsigned n, const {p}_real *values)",
              "{", "    unsigned i;", f"    if (first > {n}u || n > {n}u - first)", "        return -1;",
              "    for (i = 0; i < n; i++) c->parameters[first + i] = values[i];", "    return 0;", "}", "",
              f"void {p}_controller_parameters(const {p}_controller *c, {p}_real values[])", "{", "    int i;",
              f"    for (i = 0; i < {P}_NPARAM; i++) values[i] = c->parameters[i];", "}", "",
              f"unsigned {p}_controller_parameter_count(void) {{ return {P}_NPARAM; }}",
              f"unsigned long {p}_controller_code_id(void) {{ return {P}_CODE_ID; }}", ""]
    span = info["k_span"]
    lines += [f"void {p}_controller_step({p}_controller *c, const {p}_real y[{P}_NY], {p}_real u[{P}_NU])", "{",
              body.rstrip("\n"), "    c->k = c->k + 1;",
              f"    if (c->k >= {K_WRAP}L) c->k -= {span}L;  /* the counter wraps by a multiple of what its "
              "rings need */", "}", ""]
    lines += [f"void {p}_controller_estimate(const {p}_controller *c, {p}_real xhat[{P}_NX])", "{", "    int i;",
              f"    for (i = 0; i < {P}_NX; i++) xhat[i] = c->xhat[i];", "}", ""]
    lines += [f"unsigned {p}_controller_bytes(void) {{ return (unsigned)sizeof({p}_controller); }}",
              f"unsigned {p}_controller_real_bytes(void) {{ return (unsigned)sizeof({p}_real); }}", ""]
    if info["encoder_resolution"] is not None:
        lines += [f"void {p}_measurement_from_counts(const long counts[{P}_NY], {p}_real y[{P}_NY])", "{",
                  f"    static const {p}_real q[{P}_NY] = {P}_RESOLUTION;", "    int i;",
                  f"    for (i = 0; i < {P}_NY; i++) y[i] = q[i] * ({p}_real)counts[i];", "}", ""]
    return "\n".join(lines)


def _readme(info: dict, prefix: str) -> str:
    P, p = prefix.upper(), prefix
    meas = "\n".join(f"| `y[{i}]` | `{m['name']}` | {m['unit']} |" for i, m in enumerate(info["measurements"]))
    inputs = "\n".join(f"| `u[{j}]` | `{m['name']}` | {m['unit']} |" for j, m in enumerate(info["inputs"]))
    if info["encoder_resolution"] is not None:
        read = (f"    long counts[{P}_NY];\n    read_encoders(counts);                /* yours: counts since power-up */\n"
                f"    {p}_measurement_from_counts(counts, y);")
    else:
        read = "    read_sensors(y);                      /* yours: the measurements, in the units above */"
    rate = 1.0 / info["dt"]
    return f"""# Controller exported by pendulab {info['pendulab']}

From experiment `{info['experiment']}` (model `{info['model']}`, parameter set `{info['parameter_set']}`):
{', '.join(info['exported'])}, at {rate:g} Hz. Plain C99: no allocation, no global state, no recursion;
{f"`<math.h>` only for {', '.join(info['math'])}" if info['math'] else "no `<math.h>`"}.

| file | |
|---|---|
| `controller.h` | the API and what it costs (flops, bytes) |
| `controller.c` | the controller, generated from the same block descriptions as pendulab's simulated loop |

Build: `gcc -std=c99 -O2 -c controller.c` (add `-DPL_REAL_FLOAT` for single precision; exported with
`--real {info['real']}`). On a board, add `controller.c` to the firmware project.

## Contract

`{p}_controller_step(&c, y, u)` is called once per sample period ({info['dt']:g} s) with

| | column of trajectory.csv | unit |
|---|---|---|
{meas}

and writes the input to apply until the next sample:

| | column of trajectory.csv | unit |
|---|---|---|
{inputs}

Called with row k of an experiment's measurements it returns row k of the experiment's input
(for a run without input delay: a delay is the rig's, after this code).
`pendulab simulate {info['experiment']} --controller-from DIR` runs this very code in the simulated loop.
Left to the rig: {', '.join(info['plant_side']) or 'nothing'}.
Cost per step: at most {info['flops_per_step']} floating-point operations; state
{info['state_bytes']['double']} bytes (double) / {info['state_bytes']['float']} (float); constants
{info['constant_bytes']['double']} / {info['constant_bytes']['float']} bytes.

## Parameters

The tunable parameters ({info['parameter_count']} reals: {', '.join(t['name'] for t in info['parameters']) or 'none'})
are `c.parameters`, laid out as `controller.h` lists them. `{p}_controller_init` loads the exported ones;
to run other gains of the same design, call `{p}_controller_set_parameters(&c, first, n, values)` between
runs, then `{p}_controller_restart(&c)`. `{P}_CODE_ID` identifies the rest of the code (the model, the
blocks, the rate): pendulab's board runtime announces it, and `pendulab rig run --mode board` sends the
experiment's parameters to a board whose code is the experiment's.

## A main loop for a board

```c
#include "controller.h"

static {p}_controller c;   /* all the controller's state */

void control_timer_isr(void)   /* every {P}_DT seconds */
{{
    {p}_real y[{P}_NY], u[{P}_NU];
{read}
    {p}_controller_step(&c, y, u);
    write_actuators(u);                   /* yours: e.g. PWM duty = u / supply voltage */
}}

int main(void)
{{
    board_init();                         /* yours: clocks, encoders, PWM, timer at {rate:g} Hz */
    {p}_controller_init(&c);
    start_control_timer();
    for (;;) {{ }}
}}
```

Zero the encoders with the mechanism at the model's zero position, and check the signs of
every channel against the table above before closing the loop: a sign error is the usual
reason a controller that works in simulation throws the pendulum on the rig.
"""
