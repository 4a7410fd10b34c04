"""Controller block: delay-aware state feedback, ``v = u_ff[k] − K d − K_h [δv_{k−1} … δv_{k−n}]``.

For a discrete design that accounts for ``n`` samples of delay between the command and the input
it acts through (:func:`pendulab.control.dlqr` with ``delay_samples``): besides the state, it feeds
back the commands it sent over the last ``n`` samples, the inputs still in flight
(``δv = v − u_ref``). ``Z`` holds them, the most recent first.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.control.statefeedback import StateFeedback as Design
from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX


class DelayedFeedbackParams(typing.NamedTuple):
    Kh: np.ndarray  # gain on the commands in flight (NU × n·NU)


@kernel
def delayed_feedback(P, L, K, Z, k, d, v):
    """``v = u_ff[k] − K d − K_h Z``."""
    for j in range(NU):
        s = L.u_ff[k, j]
        for i in range(NX):
            s -= K[j, i] * d[i]
        for i in range(Z.size):
            s -= P.Kh[j, i] * Z[i]
        v[j] = s


@kernel
def remember_command(L, Z, v):
    """Shift the commands in flight by one sample and put ``v − u_ref`` first."""
    for i in range(Z.size - 1, NU - 1, -1):
        Z[i] = Z[i - NU]
    for j in range(NU):
        Z[j] = v[j] - L.u_ref[j]


class DelayedFeedback(Block):
    key = "delayed_feedback"
    role = "controller"
    placement = "board"
    title = "delay-aware state feedback"
    keyword = "controller"
    hooks = {"sample": delayed_feedback, "update": remember_command}
    tunable = ("Kh",)

    @classmethod
    def build(cls, controller, ctx):
        if not isinstance(controller, Design) or not controller.delay_samples:
            return None
        n = controller.delay_samples
        if controller.dt is not None and abs(controller.dt - ctx.dt) > 1e-12 * ctx.dt:
            raise ConfigError(f"controller: a delay-aware design at dt = {controller.dt} s runs at that period; "
                              f"the loop samples every {ctx.dt} s")
        return cls(record(DelayedFeedbackParams, Kh=controller.K_history), state=np.zeros(n * ctx.nu),
                   meta={"controller": controller.as_dict()})
