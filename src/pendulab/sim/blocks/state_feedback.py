"""Controller block: linear state feedback about the operating point, ``v = u_ff[k] − K d``.

``K`` (NU × NX) is the rollout's gain (:class:`pendulab.control.statefeedback.StateFeedback`:
LQR, discrete LQR, pole placement), ``d`` the deviation the loop feeds back and ``u_ff`` the
feed-forward input (by default the operating-point input).
"""

from __future__ import annotations

import typing

from pendulab.control.statefeedback import StateFeedback as Design
from pendulab.sim.blocks.base import Block, kernel

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX


class NoParams(typing.NamedTuple):
    pass


@kernel
def linear_feedback(L, K, k, d, v):
    """``v = u_ff[k] − K d``."""
    for j in range(NU):
        s = L.u_ff[k, j]
        for i in range(NX):
            s -= K[j, i] * d[i]
        v[j] = s


class StateFeedback(Block):
    key = "state_feedback"
    role = "controller"
    placement = "board"
    title = "state feedback"
    keyword = "controller"
    hooks = {"sample": linear_feedback}

    @classmethod
    def build(cls, controller, ctx):
        if not isinstance(controller, Design) or controller.delay_samples:  # delay-aware: .delayed_feedback
            return None
        return cls(NoParams(), meta={"controller": controller.as_dict()})
