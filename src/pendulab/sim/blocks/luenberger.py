"""Observer block: the linear (Luenberger) observer, a predictor on deviations from the operating point.

``Z[:NX] = x̂ − x_ref`` (then scratch: the new estimate, ``y − y_eq``); at sample k the estimate is ``Z`` (formed from the measurements up to
k − 1), and after the input is decided ``Z ← A_o Z + B_u (u − u_ref) + B_y (y − y_eq)``
with the sampled matrices of :meth:`pendulab.estimation.luenberger.LuenbergerObserver.sampled`.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.estimation.luenberger import LuenbergerObserver
from pendulab.sim.blocks.base import Block, kernel, record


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
def luenberger_update(P, L, Z, u, y):
    """``Z ← A_o Z + B_u (u − u_ref) + B_y (y − y_eq)``, formed in ``Z[NX:2NX]``."""
    for j in range(NY):
        Z[2 * NX + j] = y[j] - L.y_eq[j]
    for i in range(NX):
        s = 0.0
        for j in range(NX):
            s += P.Ao[i, j] * Z[j]
        for j in range(NU):
            s += P.Bo_u[i, j] * (u[j] - L.u_ref[j])
        for j in range(NY):
            s += P.Bo_y[i, j] * Z[2 * NX + j]
        Z[NX + i] = s
    for i in range(NX):
        Z[i] = Z[NX + i]


class Luenberger(Block):
    key = "luenberger"
    role = "observer"
    keyword = "observer"
    hooks = {"sample": luenberger_estimate, "update": luenberger_update}

    @classmethod
    def build(cls, observer, ctx):
        if not isinstance(observer, LuenbergerObserver) or observer.predict:  # a predictor: .luenberger_predictor
            return None
        Ao, Bo_u, Bo_y = observer.sampled(ctx.dt)
        xh0 = ctx.notes.get("xhat0")
        z0 = np.zeros(ctx.nx) if xh0 is None else xh0 - ctx.x_ref
        return cls(record(LuenbergerParams, Ao=Ao, Bo_u=Bo_u, Bo_y=Bo_y), state=np.concatenate([z0, np.zeros(ctx.nx + ctx.ny)]),
                   meta={"observer": observer.as_dict()})

    def ref_start(self):
        return self.state[: self.params.Ao.shape[0]].copy()

    def ref_sample(self, z, s):
        s.e[:] = z
        s.xh[:] = s.L.x_ref + z

    def ref_update(self, z, s):
        P, L = self.params, s.L
        z[:] = P.Ao @ z + P.Bo_u @ (s.u - L.u_ref) + P.Bo_y @ (s.y - L.y_eq)
