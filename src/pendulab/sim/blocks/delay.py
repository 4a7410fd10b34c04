"""A transport delay of ``n`` samples on one signal, its port: the measurement (a sensor) or the input (an actuator).

One block, :class:`Delay`, registered twice with its port chosen: :class:`MeasurementDelay` delays the reading the
loop uses (``y``, after quantization and noise), :class:`InputDelay` the command the plant receives (``u``).
``Z`` holds the last ``n`` values, slot ``k mod n`` the one taken ``n`` samples ago. Before ``n`` samples have
passed, a delayed measurement is the first reading (as if the plant had rested at its initial state) and a delayed
input the operating-point input.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import SAMPLES, Key
from pendulab.sim.blocks.base import Block, check_number, kernel, record


class DelayParams(typing.NamedTuple):
    n: int  # delay in samples (>= 1)
    prime: bool  # the first value fills the line at k = 0 (a measurement); else its initial state does (an input)


@kernel
def delay_line(Z, slot, v):
    """Swap ``v`` with the ``v.size`` values in flight at ``Z[slot:]``: the oldest out, the newest in."""
    for i in range(v.size):
        old = Z[slot + i]
        Z[slot + i] = v[i]
        v[i] = old


@kernel
def delay_signal(P, Z, k, s):
    """``s ← s_{k−n}``; ``Z[j·m + i]`` holds value i of the ``m = s.size`` in flight, slot ``k mod n`` the one
    taken n samples ago (with ``prime``, the first value until n samples have passed)."""
    if k == 0 and P.prime:
        for j in range(P.n):
            for i in range(s.size):
                Z[j * s.size + i] = s[i]
    delay_line(Z, (k % P.n) * s.size, s)


def check_delay(value, field: str, samples: int) -> int:
    """A delay in samples: a whole number >= 0, shorter than the run's ``samples`` (a longer one delays everything
    past its end, and its delay line alone would hold it)."""
    n = check_number(value, field, "a whole number of samples >= 0", lambda v: v >= 0, whole=True)
    if n >= samples:
        raise ConfigError(f"{field} = {n!r}: must be shorter than the run, {samples} samples")
    return n


class Delay(Block):
    """The delay of the signal ``ports["s"]`` names; a subclass chooses it, its role and its entries."""

    placement = "plant"
    helpers = (delay_line,)
    field: typing.ClassVar[str]  # how the file and simulate name it, for errors

    @classmethod
    def build(cls, n, ctx):
        n = check_delay(0 if n is None else n, cls.field, ctx.t.size)
        if n == 0:
            return None
        prime = cls.ports["s"] == "y"
        state = np.zeros(n * ctx.ny) if prime else np.tile(ctx.u_ref, n)
        return cls(record(DelayParams, n=n, prime=prime), state=state, meta={f"{cls.key}_samples": n})

    @property
    def k_period(self) -> int:
        return int(self.params.n)  # slot k mod n holds the value taken n samples ago


class MeasurementDelay(Delay):
    key = "measurement_delay"
    role = "sensor"
    ports = {"s": "y"}
    title = "measurement delay"
    field = "measurement_delay (sensors.delay_samples)"
    keyword = "measurement_delay"
    keyword_doc = ("int | None",
                   "Transport delay of the measurement, in samples.")
    schema = {"sensors": {"delay_samples": Key(int, "whole samples between a measurement and its arrival at the "
                                             "observer or controller", "samples", 0, rule=SAMPLES)}}
    hooks = {"sample": delay_signal}

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("sensors", {}).get("delay_samples")


class InputDelay(Delay):
    key = "input_delay"
    role = "actuator"
    ports = {"s": "u"}
    title = "input delay"
    feeds_observer = True
    field = "input_delay (actuator.delay_samples)"
    keyword = "input_delay"
    keyword_doc = ("int | None",
                   "Transport delay of the input, in samples.")
    schema = {"actuator": {"delay_samples": Key(int, "whole samples between the controller's command and the "
                                              "plant's input (a pure transport delay)", "samples", 0, rule=SAMPLES)}}
    hooks = {"command": delay_signal}

    def facts(self) -> dict:
        return {"input_delay": int(self.params.n)}

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("actuator", {}).get("delay_samples")
