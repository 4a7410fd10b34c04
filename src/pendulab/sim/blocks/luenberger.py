"""Observer block: the linear (Luenberger) observer, a predictor on deviations from the operating point.

``Z[:NX] = x̂ − x_ref`` (then scratch: the new estimate, ``y − y_eq``, ``u − u_ref``); at sample k the estimate is ``Z`` (formed from the measurements up to
k − 1), and after the input is decided ``Z ← A_o Z + B_u (u − u_ref) + B_y (y − y_eq)``
with the sampled matrices of :meth:`pendulab.estimation.luenberger.LuenbergerObserver.sampled`.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.estimation.luenberger import LuenbergerObserver
from pendulab.sim.blocks.base import Block, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, NY


class LuenbergerParams(typing.NamedTuple):
    Ao: np.ndarray
    Bo_u: np.ndarray
    Bo_y: np.ndarray


@kernel
def luenberger_estimate(L, Z, e, xh):
    """``e = Z``, ``x̂ = x_ref + Z``."""
    for i in range(NX):
        e[i] = Z[i]
        xh[i] = L.x_ref[i] + Z[i]


@kernel
def luenberger_correct(P, Z, off):
    """``Z[:NX] ← A_o Z[:NX] + B_u Z[off:off+NU] + B_y Z[2NX:2NX+NY]``, formed in ``Z[NX:2NX]``."""
    for i in range(NX):
        s = 0.0
        for j in range(NX):
            s += P.Ao[i, j] * Z[j]
        for j in range(NU):
            s += P.Bo_u[i, j] * Z[off + j]
        for j in range(NY):
            s += P.Bo_y[i, j] * Z[2 * NX + j]
        Z[NX + i] = s
    for i in range(NX):
        Z[i] = Z[NX + i]


@kernel
def luenberger_update(P, L, Z, u, y):
    """``Z ← A_o Z + B_u (u − u_ref) + B_y (y − y_eq)``."""
    for j in range(NY):
        Z[2 * NX + j] = y[j] - L.y_eq[j]
    for j in range(NU):
        Z[2 * NX + NY + j] = u[j] - L.u_ref[j]
    luenberger_correct(P, Z, 2 * NX + NY)


def initial_deviation(ctx) -> np.ndarray:
    """The estimate an observer starts from, ``x̂0 − x_ref`` (``initial_estimate``; default: the operating point)."""
    xh0 = ctx.notes.get("xhat0")
    return np.zeros(ctx.nx) if xh0 is None else xh0 - ctx.x_ref


class Luenberger(Block):
    key = "luenberger"
    role = "observer"
    placement = "board"
    title = "Luenberger observer"
    keyword = "observer"
    hooks = {"sample": luenberger_estimate, "update": luenberger_update}
    tunable = ("Ao", "Bo_u", "Bo_y")
    helpers = (luenberger_correct,)

    @classmethod
    def build(cls, observer, ctx):
        if not isinstance(observer, LuenbergerObserver) or observer.predict:  # a predictor: .luenberger_predictor
            return None
        Ao, Bo_u, Bo_y = observer.sampled(ctx.dt)
        state = np.concatenate([initial_deviation(ctx), np.zeros(ctx.nx + ctx.ny + ctx.nu)])
        return cls(record(LuenbergerParams, Ao=Ao, Bo_u=Bo_u, Bo_y=Bo_y), state=state,
                   meta={"observer": observer.as_dict()})
