"""Observer block: an exported controller (C, loaded as a shared library) running in the loop.

``pendulab export c`` writes the loop's digital controller (observer, supervisor, controller,
saturation) as C; :mod:`pendulab.export.sil` compiles it and gives a :class:`ForeignController`,
which this block runs in place of those blocks (software in the loop). It reads the
measurement like an observer, records the estimate the C code formed (``XH``), and replaces
the command (``command`` phase) with the C code's input. The sensors, input delay and
disturbances of the experiment stay in the loop, as they stay on the rig.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, kernel

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, NY


@dataclass
class ForeignController:
    """An exported controller's C functions (ctypes) and its state after ``init``.

    ``step(c, y, u)`` and ``estimate(c, xhat)`` take pointers; ``state`` holds the C struct
    (8-byte aligned float64 storage); ``single`` is true for a ``float`` build; ``C`` maps the
    plant's state to the measurements the code reads.
    """

    step: object
    estimate: object
    state: np.ndarray
    ny: int
    nu: int
    nx: int
    single: bool
    dt: float | None
    path: str
    C: np.ndarray | None = None
    x_eq: np.ndarray | None = None  # the operating point the exported loop regulates to
    u_eq: np.ndarray | None = None
    wrap: np.ndarray | None = None  # period per state of the deviations (a swing-up's winding angles)
    u_limits: tuple | None = None  # (u_min, u_max) the exported code saturates to, per input
    from_counts: object = None  # from_counts(counts, y): the code's own conversion of encoder counts (C long)
    resolution: np.ndarray | None = None  # rad per count per measurement, with from_counts


class ForeignState(typing.NamedTuple):
    mem: np.ndarray  # the C struct
    yf: np.ndarray  # the measurement in the code's precision
    uf: np.ndarray  # its input
    xf: np.ndarray  # its estimate
    counts: np.ndarray  # the encoder counts of the measurement (with from_counts)


class ForeignParams(typing.NamedTuple):
    """The C functions, passed to the loop as values (ctypes function pointers): the compiled loop is the same
    for every exported library of its shapes, and is cached on disk like any other."""

    step: object  # step(c, y, u)
    estimate: object  # estimate(c, xhat)
    from_counts: object  # from_counts(counts, y), or None: the measurement goes in as it is
    q: np.ndarray  # rad per count per measurement, with from_counts


@kernel
def foreign_sample(P, Z, L, y, e, xh):
    """One step of the C code with ``y``; its estimate is the loop's ``x̂``."""
    for i in range(NY):
        Z.yf[i] = y[i]
    P.step(Z.mem.ctypes.data, Z.yf.ctypes.data, Z.uf.ctypes.data)
    P.estimate(Z.mem.ctypes.data, Z.xf.ctypes.data)
    for i in range(NX):
        xh[i] = Z.xf[i]
        e[i] = Z.xf[i] - L.x_ref[i]


@kernel
def foreign_sample_counts(P, Z, L, y, e, xh):
    """One step of the C code on the encoder counts of ``y``, converted as the board converts them."""
    for i in range(NY):
        Z.counts[i] = math.floor(y[i] / P.q[i] + 0.5)
    P.from_counts(Z.counts.ctypes.data, Z.yf.ctypes.data)
    P.step(Z.mem.ctypes.data, Z.yf.ctypes.data, Z.uf.ctypes.data)
    P.estimate(Z.mem.ctypes.data, Z.xf.ctypes.data)
    for i in range(NX):
        xh[i] = Z.xf[i]
        e[i] = Z.xf[i] - L.x_ref[i]


@kernel
def foreign_command(Z, v):
    """The C code's input replaces the command."""
    for j in range(NU):
        v[j] = Z.uf[j]


class Foreign(Block):
    key = "foreign"
    role = "observer"
    placement = "board"
    title = "exported C controller in the loop"
    exportable = False
    keyword = "observer"
    hooks = {"sample": foreign_sample, "command": foreign_command}
    helpers = (foreign_sample_counts,)  # the sample hook of an instance whose code reads counts

    @classmethod
    def build(cls, fc, ctx):
        if not isinstance(fc, ForeignController):
            return None
        for what, have, need in (("measurements", fc.ny, ctx.ny), ("inputs", fc.nu, ctx.nu), ("states", fc.nx, ctx.nx)):
            if have != need:
                raise ConfigError(f"exported controller {fc.path}: {have} {what}, the loop has {need}")
        if fc.dt is not None and abs(fc.dt - ctx.dt) > 1e-9 * ctx.dt:
            raise ConfigError(f"exported controller {fc.path}: sample period {fc.dt} s, the loop runs at {ctx.dt} s")
        if fc.wrap is not None:
            ctx.notes["wrap"] = np.asarray(fc.wrap, float)
        real = np.float32 if fc.single else np.float64
        counted = fc.from_counts is not None
        state = ForeignState(fc.state.copy(), np.zeros(fc.ny, real), np.zeros(fc.nu, real), np.zeros(fc.nx, real),
                             np.zeros(fc.ny if counted else 0, np.int64))
        meta = {"observer": {"type": "exported C", "library": fc.path},
                "controller": {"type": "exported C", "library": fc.path}}
        if fc.u_limits is not None:  # the code saturates inside: its limits, for the saturation report
            meta.update(u_min=[float(v) for v in fc.u_limits[0]], u_max=[float(v) for v in fc.u_limits[1]])
        q = np.asarray(fc.resolution if counted else np.zeros(0), float)
        block = cls(ForeignParams(fc.step, fc.estimate, fc.from_counts, q), state=state, meta=meta)
        if counted:  # the code reads counts, as on the board
            block.hooks = {**cls.hooks, "sample": foreign_sample_counts}
        return block
