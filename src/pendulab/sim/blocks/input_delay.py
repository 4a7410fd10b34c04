"""Actuator block: transport delay of ``n`` samples on the input.

The input applied over period ``k`` is the one decided at sample ``k − n`` (after the
actuators before it in the chain, e.g. saturation); over the first ``n`` periods it is the
operating-point input ``u_ref``, as if the plant had rested there. ``Z`` holds the inputs
in flight, slot ``k mod n`` the one decided ``n`` samples ago.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from pendulab.io.config import SAMPLES, Key
from pendulab.sim.blocks.base import Block, kernel, record
from pendulab.sim.blocks.measurement_delay import DelayParams, check_delay, delay_line

if TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU


@kernel
def delay_input(P, Z, k, u):
    """``u ← u_{k−n}``."""
    delay_line(Z, (k % P.n) * NU, u)


class InputDelay(Block):
    key = "input_delay"
    role = "actuator"
    placement = "plant"
    title = "input delay"
    feeds_observer = True
    keyword = "input_delay"
    keyword_doc = ("int, optional",
                   "Transport delay of the input, in samples.")
    schema = {"actuator": {"delay_samples": Key(int, "whole samples between the controller's command and the plant's input "
                                              "(a pure transport delay)", "samples", 0, rule=SAMPLES)}}
    hooks = {"command": delay_input}
    helpers = (delay_line,)

    def facts(self) -> dict:
        return {"input_delay": int(self.params.n)}

    @classmethod
    def build(cls, n, ctx):
        n = check_delay(0 if n is None else n, "input_delay (actuator.delay_samples)", ctx.t.size)
        if n == 0:
            return None
        return cls(record(DelayParams, n=n), state=np.tile(ctx.u_ref, n), meta={"input_delay_samples": n})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("actuator", {}).get("delay_samples")

    @property
    def k_period(self) -> int:
        return int(self.params.n)  # slot k mod n holds the input decided n samples ago

    def ref_start(self):
        return deque(self.state.reshape(self.params.n, -1).copy())

    def ref_command(self, z, s):
        z.append(s.u.copy())
        s.u[:] = z.popleft()
