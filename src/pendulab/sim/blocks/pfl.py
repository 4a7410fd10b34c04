"""Controller block: partial feedback linearization with a linear outer loop (thesis B §5.3).

``v = u_ff[k] − K d``, ``ϑ = Λ d + Λ3 v`` on the actuated rows, and the inputs that make
the actuated accelerations equal ``ϑ`` for the controller's own model ``pc``, compensating
the uncertainty estimate: the observer's γ̂ when ``compensate`` (thesis B §5.4), else the
design's constant ``gamma`` (design: :class:`pendulab.control.pfl.PartialFeedbackLinearization`;
the law is the plant module's ``pfl_input``).
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.control.pfl import PartialFeedbackLinearization
from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, IntArray, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, pfl_input


class PflParams(typing.NamedTuple):
    Lam: np.ndarray  # actuated rows of the design A (na × NX)
    Lam3: np.ndarray  # actuated rows of the design B (na × NU)
    act: IntArray  # actuated joints
    gamma: np.ndarray  # constant uncertainty compensated (NQ), N·m
    compensate: bool  # compensate the observer's γ̂ instead


class PflScratch(typing.NamedTuple):
    xa: np.ndarray  # the state the law linearizes at
    vv: np.ndarray  # ϑ


@kernel
def pfl_command(P, Z, L, K, pc, k, d, gh, v):
    """``v = pfl(x_ref + d, Λ d + Λ3 (u_ff[k] − K d))``."""
    for j in range(NU):
        s = L.u_ff[k, j]
        for i in range(NX):
            s -= K[j, i] * d[i]
        v[j] = s
    for a in range(P.act.size):
        s = 0.0
        for i in range(NX):
            s += P.Lam[a, i] * d[i]
        for j in range(NU):
            s += P.Lam3[a, j] * v[j]
        Z.vv[a] = s
    for i in range(NX):
        Z.xa[i] = L.x_ref[i] + d[i]
    pfl_input(Z.xa, Z.vv, pc, P.act, gh if P.compensate else P.gamma, v)


class Pfl(Block):
    key = "pfl"
    role = "controller"
    placement = "board"
    title = "partial feedback linearization"
    compensates = True
    keyword = "controller"
    hooks = {"sample": pfl_command}
    tunable = ("Lam", "Lam3", "gamma")

    @classmethod
    def build(cls, controller, ctx):
        if not isinstance(controller, PartialFeedbackLinearization):
            return None
        if not hasattr(ctx.plant, "compiled"):
            raise ConfigError(f"{ctx.plant.name} is a linear model: partial feedback linearization needs the nonlinear model")
        compensate = bool(ctx.notes.get("compensate"))
        if compensate and not ctx.notes.get("gamma_hat"):
            raise ConfigError("compensate = true needs a partial-feedback-linearization controller and a sliding-mode "
                              "observer with an uncertainty filter (wc > 0)")
        gamma = np.zeros(ctx.nq) if controller.gamma is None else controller.gamma
        params = record(PflParams, Lam=controller.Lam, Lam3=controller.Lam3, act=controller.actuated, gamma=gamma,
                        compensate=compensate)
        ctx.notes["pc"] = controller.p
        return cls(params, state=PflScratch(np.zeros(ctx.nx), np.zeros(controller.actuated.size)),
                   meta={"controller": controller.as_dict(), "compensate": compensate})
