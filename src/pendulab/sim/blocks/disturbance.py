"""Disturbance block: a generalized force on the joints, held over each period (N·m per joint).

``w = W[k]`` over period ``k``: a table with one row per sample (taps, induced uncertainty),
added to the plant's generalized forces (``M q̈ = F + w``).
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NQ


class DisturbanceParams(typing.NamedTuple):
    W: np.ndarray  # (N + 1) × NQ


@kernel
def hold_disturbance(P, k, w):
    """``w = W[k]``, copied rather than viewed (no reference counting in the loop)."""
    for i in range(NQ):
        w[i] = P.W[k, i]


class Disturbance(Block):
    key = "disturbance"
    role = "disturbance"
    placement = "plant"
    title = "disturbance"
    keyword = "disturbance"
    keyword_doc = ("Callable | ArrayLike | None",
                   "Generalized disturbance force on the joints (N m), held over each period: a function t -> w, "
                   "or an array (N+1, nq).")
    hooks = {"update": hold_disturbance}

    @classmethod
    def build(cls, disturbance, ctx):
        if disturbance is None:
            return None
        if not hasattr(ctx.plant, "compiled"):
            raise ConfigError(f"{ctx.plant.name} is a linear model: generalized disturbances need a mechanical plant")
        shape = (ctx.t.size, ctx.nq)
        if callable(disturbance):
            W = np.array([np.broadcast_to(disturbance(tk), (ctx.nq,)) for tk in ctx.t], float)
        else:
            W = np.asarray(disturbance, float)
            if W.size != ctx.t.size * ctx.nq:
                raise ConfigError(f"disturbance has shape {W.shape}: need {shape}, or a function of t")
            W = W.reshape(shape)
        if not np.all(np.isfinite(W)):
            raise ConfigError("disturbance: every value must be finite")
        return cls(record(DisturbanceParams, W=W), meta={"disturbance_peak": float(np.abs(W).max())})
