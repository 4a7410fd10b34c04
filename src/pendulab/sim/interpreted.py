"""The blocks' kernels run as Python: the hooks of the reference loop and of the twin board.

A kernel is a plain function (:func:`~pendulab.sim.kernels.kernel` only marks it), whose source the generator
copies into a loop module, where the plant's sizes and functions are defined. Here the function's own code is
bound to a namespace that defines the same names: the plant's generated module run as Python
(:func:`pendulab.mechanics.codegen.interpreted`), ``NY``, the loops' shared kernels and constants, the constants
and types the kernels read from their modules, and the functions a block binds (a user's controller). So every
hook of the compiled loop has one Python twin, the same code (a debugger steps through the block's own source),
and nothing is compiled: the two can differ only by rounding where the compiled code contracts or vectorizes.

A block whose NumPy reference is an independent check (:attr:`~pendulab.sim.blocks.base.Block.independent`: the
model-copy observer) runs its ``ref_*`` methods instead.
"""

from __future__ import annotations

import functools
import math
import sys
from types import FunctionType, SimpleNamespace

import numpy as np

from pendulab.mechanics import codegen, vecmath
from pendulab.sim import kernels
from pendulab.sim.assemble import callers_of, kernel_functions, kernel_names
from pendulab.sim.blocks.base import Block, hook_arguments


def _bound(f, ns: dict):
    """``f``'s code with the globals ``ns``."""
    return FunctionType(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)


def _read(functions) -> dict:
    """The constants and types the kernels ``functions`` read from their modules, by name."""
    return {n: getattr(sys.modules[module], n) for module, names in kernel_names(functions).items() for n in names}


@functools.cache
def namespace(code, ny: int) -> dict:
    """What a loop module of the plant module ``code`` with ``ny`` measurements defines, every function as Python
    (one per process: not to be changed)."""
    ns = dict(vars(codegen.interpreted(code)))
    ns.update(math=math, np=np, NY=ny, **vecmath.PYTHON, **{n: getattr(kernels, n) for n in kernels.CONSTANTS})
    functions = kernel_functions()
    ns.update(_read(functions))
    ns.update({f.__name__: _bound(f, ns) for f in functions})
    return ns


class Hooks:
    """The hooks of ``blocks`` on ``plant`` with ``ny`` measurements, run as Python.

    :meth:`run` passes a hook what its parameters name, as the generated loop does: ``P`` the block's parameters,
    ``Z`` and ``S`` its discrete and continuous states (made by :meth:`start`), a record by its name from
    ``s.rec``, a port's signal (a delay's ``s``) and every other signal from the namespace ``s``, unless ``stage``
    gives it (``xt``, ``tau``, ``out`` of a derivative hook; the host's ``u``)."""

    def __init__(self, plant, ny: int, blocks):
        self.ns = ns = namespace(plant.code, ny)
        self._calls = {}
        for b in blocks:
            own = ns
            if b.binds:  # its hooks call the functions it binds (a user's), by their names in the loop
                hooks = (*b.helpers, *b.hooks.values())
                own = {**ns, **b.functions, **_read(hooks)}
                own.update({f.__name__: _bound(f, own) for f in hooks})
            for phase, f in b.hooks.items():
                self._calls[b.key, phase] = _caller(b, phase, own[f.__name__], [b.ports.get(a, a) for a in
                                                                                hook_arguments(f)], _draws(f))

    def function(self, f):
        """The kernel ``f`` (a block's helper) as Python; the draws' integers wrap without a warning."""
        g = self.ns[f.__name__]
        if not _draws(f):
            return g

        def quiet(*args):
            with np.errstate(over="ignore"):
                return g(*args)

        return quiet

    def signals(self, plant, L, ts: float, seed: int, rec: dict) -> SimpleNamespace:
        """The loop's signals at rest, as the generated loop allocates them, with the records ``rec``."""
        nx, nu, ny, nq = self.ns["NX"], self.ns["NU"], self.ns["NY"], self.ns["NQ"]
        return SimpleNamespace(L=L, x_ref=L.x_ref, ts=ts, seed=seed, p=plant.p, k=0, r=0, y=np.zeros(ny),
                               e=np.zeros(nx), xh=np.zeros(nx), d=np.zeros(nx), v=np.zeros(nu), u=np.zeros(nu),
                               w=np.zeros(nq), gh=np.zeros(nq), wm=np.empty(self.ns["WM_SHAPE"]),
                               wv=np.empty(self.ns["NWV"]), rec=rec)

    @staticmethod
    def start(block: Block):
        """The block's states for one run: ``z.Z`` and ``z.S``, copies of its initial ones (its own, if it is
        :attr:`~pendulab.sim.blocks.base.Block.independent`)."""
        if block.independent:
            return block.ref_start()
        Z = block.state
        Z = type(Z)(*(a.copy() for a in Z)) if isinstance(Z, tuple) else Z.copy()
        return SimpleNamespace(Z=Z, S=block.continuous.copy())

    def run(self, block: Block, phase: str, z, s, **stage):
        """Block ``block``'s hook of ``phase`` on the signals ``s`` and its states ``z``; returns what it returns."""
        if block.independent:
            return getattr(block, f"ref_{phase}")(z, s, **stage)
        return self._calls[block.key, phase](z, s, stage)


STAGE = ("S", "xt", "tau", "out")  # what a derivative hook takes at an integrator stage (the caller's ``stage``)


def _caller(block: Block, phase: str, f, names: list, quiet: bool):
    """``call(z, s, stage)``: ``f`` on what its parameter ``names`` say, as the generated loop passes them: ``P`` the
    block's parameters, ``Z`` and ``S`` its states in ``z``, a record by its name from ``s.rec``, a derivative
    hook's stage values from ``stage``, every other signal from ``s``. Written once per hook as source, so that a
    call costs what the kernel does; ``quiet``: within NumPy's errstate, for the draws' wrapping integers."""
    args = []
    for a in names:
        if a == "P":
            args.append("b.params")
        elif phase == "derivative" and a in STAGE:
            args.append(f"stage[{a!r}]")
        elif a in ("Z", "S"):
            args.append(f"z.{a}")
        elif a in block.records:
            args.append(f"s.rec[{a!r}]")
        else:
            args.append(f"s.{a}")
    body = f"f({', '.join(args)})"
    lines = (["def call(z, s, stage):", "    with np.errstate(over='ignore'):", f"        return {body}"] if quiet
             else ["def call(z, s, stage):", f"    return {body}"])
    ns = {"f": f, "b": block, "np": np}
    exec("\n".join(lines), ns)  # noqa: S102 - source made above from the hook's own parameter names
    return ns["call"]


@functools.cache
def _drawing() -> frozenset:
    """The kernels that call the counter-based draws (``_mix64``), directly or through other kernels."""
    return callers_of(kernel_functions(), {"_mix64"})


def _draws(f) -> bool:
    """Whether the kernel ``f`` (a registered one, or a hook a block binds) calls the draws."""
    return f.__name__ in callers_of((f,), _drawing())
