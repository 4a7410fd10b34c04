"""Observer block: the Luenberger observer as a predictor across a measurement delay of ``m`` samples.

The reading at sample k is the one taken at k − m (``[sensors] delay_samples``). The observer keeps
``ξ``, its estimate of the state the reading belongs to, corrects it with the reading and the input
applied then, ``ξ ← A_o ξ + B_u (u_{k−m} − u_ref) + B_y (y − y_eq)`` (now ``x̂_{k−m+1}``), and predicts
it ``m − 1`` samples forward with the inputs applied since, ``p ← Φ p + Γ (u_j − u_ref)``: the estimate
of the state now, ``x̂_k``. ``Z = [ξ (NX), scratch (NX), y − y_eq (NY), applied inputs u_{k−m} … u_{k−1}
(m·NU), prediction (NX)]``, deviations from the operating point.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.control.statefeedback import discretize
from pendulab.errors import ConfigError
from pendulab.estimation.luenberger import LuenbergerObserver
from pendulab.sim.blocks.base import Block, kernel, record
from pendulab.sim.blocks.luenberger import initial_deviation, luenberger_correct

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, NY


class PredictorParams(typing.NamedTuple):
    Ao: np.ndarray
    Bo_u: np.ndarray
    Bo_y: np.ndarray
    Phi: np.ndarray
    Gam: np.ndarray
    m: int


@kernel
def predictor_estimate(P, L, Z, y, e, xh):
    """Correct ``ξ`` with the delayed reading, predict ``m − 1`` samples: ``e = x̂_k − x_ref``."""
    h = 2 * NX + NY  # the applied inputs, oldest first
    q = h + P.m * NU  # the prediction
    for j in range(NY):
        Z[2 * NX + j] = y[j] - L.y_eq[j]
    luenberger_correct(P, Z, h)
    for i in range(NX):
        Z[q + i] = Z[i]
    for step in range(1, P.m):
        for i in range(NX):
            s = 0.0
            for j in range(NX):
                s += P.Phi[i, j] * Z[q + j]
            for j in range(NU):
                s += P.Gam[i, j] * Z[h + step * NU + j]
            Z[NX + i] = s
        for i in range(NX):
            Z[q + i] = Z[NX + i]
    for i in range(NX):
        e[i] = Z[q + i]
        xh[i] = L.x_ref[i] + Z[q + i]


@kernel
def predictor_update(P, L, Z, u):
    """The input applied over this period joins the history; the oldest leaves."""
    h = 2 * NX + NY
    for i in range(h, h + (P.m - 1) * NU):
        Z[i] = Z[i + NU]
    for j in range(NU):
        Z[h + (P.m - 1) * NU + j] = u[j] - L.u_ref[j]


class LuenbergerPredictor(Block):
    key = "luenberger_predictor"
    role = "observer"
    placement = "board"
    title = "Luenberger observer with delay prediction"
    exportable = False
    keyword = "observer"
    hooks = {"sample": predictor_estimate, "update": predictor_update}
    tunable = ("Ao", "Bo_u", "Bo_y", "Phi", "Gam")
    helpers = (luenberger_correct,)

    @classmethod
    def build(cls, observer, ctx):
        if not isinstance(observer, LuenbergerObserver) or not observer.predict:
            return None
        m = ctx.notes.get("measurement_delay", 0)
        if not m:  # (a checked whole number: the measurement delay's own block checks it)
            raise ConfigError("observer.predict = true predicts across a measurement delay: give [sensors] delay_samples")
        Ao, Bo_u, Bo_y = observer.sampled(ctx.dt)
        Phi, Gam = discretize(observer.A, observer.B, ctx.dt)  # the design's continuous model, sampled
        state = np.concatenate([initial_deviation(ctx), np.zeros(ctx.nx + ctx.ny + m * ctx.nu + ctx.nx)])
        return cls(record(PredictorParams, Ao=Ao, Bo_u=Bo_u, Bo_y=Bo_y, Phi=Phi, Gam=Gam, m=m), state=state,
                   meta={"observer": observer.as_dict(), "predicted_samples": m})
