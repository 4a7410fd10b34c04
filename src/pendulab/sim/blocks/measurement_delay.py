"""Sensor block: transport delay of ``n`` samples on the measurement.

The reading the loop uses at sample ``k`` is the one taken at ``k − n`` (after
quantization and noise); before the first ``n`` samples have passed it is the first
reading, as if the plant had rested at its initial state. ``Z`` holds the last ``n``
readings, slot ``k mod n`` the one taken ``n`` samples ago.
"""

from __future__ import annotations

import typing
from collections import deque

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import SAMPLES, Key
from pendulab.sim.blocks.base import Block, check_number, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NY


class DelayParams(typing.NamedTuple):
    n: int  # delay in samples (>= 1)


@kernel
def delay_line(Z, slot, v):
    """Swap ``v`` with the ``v.size`` values in flight at ``Z[slot:]``: the oldest out, the newest in."""
    for i in range(v.size):
        old = Z[slot + i]
        Z[slot + i] = v[i]
        v[i] = old


@kernel
def delay_measurement(P, Z, k, y):
    """``y ← y_{k−n}``; ``Z[j·NY + i]`` holds channel i of the readings in flight, slot ``k mod n``
    the one taken n samples ago (the first reading, before n samples have passed)."""
    if k == 0:
        for j in range(P.n):
            for i in range(NY):
                Z[j * NY + i] = y[i]
    delay_line(Z, (k % P.n) * NY, y)


def check_delay(value, field: str, samples: int) -> int:
    """A delay in samples: a whole number >= 0, shorter than the run's ``samples`` (a longer one delays everything
    past its end, and its delay line alone would hold it)."""
    n = check_number(value, field, "a whole number of samples >= 0", lambda v: v >= 0, whole=True)
    if n >= samples:
        raise ConfigError(f"{field} = {n!r}: must be shorter than the run, {samples} samples")
    return n


class MeasurementDelay(Block):
    key = "measurement_delay"
    role = "sensor"
    placement = "plant"
    title = "measurement delay"
    keyword = "measurement_delay"
    keyword_doc = ("int, optional",
                   "Transport delay of the measurement, in samples.")
    schema = {"sensors": {"delay_samples": Key(int, "whole samples between a measurement and its arrival at the "
                                             "observer or controller", "samples", 0, rule=SAMPLES)}}
    hooks = {"sample": delay_measurement}
    helpers = (delay_line,)

    @classmethod
    def build(cls, n, ctx):
        n = check_delay(0 if n is None else n, "measurement_delay (sensors.delay_samples)", ctx.t.size)
        if n == 0:
            return None
        return cls(record(DelayParams, n=n), state=np.zeros(n * ctx.ny), meta={"measurement_delay_samples": n})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("sensors", {}).get("delay_samples")

    def ref_start(self):
        return deque()

    def ref_sample(self, z, s):
        if s.k == 0:
            z.extend([s.y.copy()] * self.params.n)
        z.append(s.y.copy())
        s.y[:] = z.popleft()
